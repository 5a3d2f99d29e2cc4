"""What a fitness value means: the one Taichi-free table of fitness kinds (as `methods.py` is for the
GA and `ends.py` for end reasons). A run's kind comes from two keys, the formula (`fitness`) and the
scale (`fitness_scale`); config validation, the progress lines and the figures' axes read it.
Imports nothing."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FitnessKind:
    formula: str  # the `fitness` key's value the kernels compute
    unit: str  # what the figures' fitness axis says
    digits: int  # decimals a progress line shows


FITNESS_KINDS: dict[str, FitnessKind] = {
    "route": FitnessKind("route", "m of route progress", 1),  # laps accumulate; less the rules' penalties
    "route_fraction": FitnessKind("route", "fraction of the route driven, 1 = completed", 3),  # fitness_scale
    "seed": FitnessKind("seed", "thesis waypoint score, unitless", 1),  # the thesis's waypoint formula
}
FORMULAS = tuple(dict.fromkeys(k.formula for k in FITNESS_KINDS.values()))  # the `fitness` key's values


def fitness_kind(formula: str, scale: str) -> str:
    """The kind of a run's fitness: its formula, or route_fraction for `fitness_scale: route_fraction`."""
    return "route_fraction" if scale == "route_fraction" else formula
