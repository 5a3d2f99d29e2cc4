"""The GA's named methods in one Taichi-free table: config validation, the GA kernels' dispatch and
the analysis all read it, so a method's name, code and label are written once.

Stdlib only (below `config` in the layering).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Selection:
    """A parent selection method."""

    code: int  # what the GA kernels branch on
    label: str  # its name in the thesis's tables; {percent} is random_fraction in percent
    tournament: bool  # parents come from the thesis's tournament (tournament_size applies)
    resets_worst: bool  # the worst floor(random_fraction * n) cars get fresh random genomes

    def title(self, random_fraction: float) -> str:
        return self.label.format(percent=f"{100 * random_fraction:g}")


SELECTIONS: dict[str, Selection] = {
    "tournament": Selection(0, "Tournament", tournament=True, resets_worst=False),
    "elitist": Selection(1, "Elitist", tournament=False, resets_worst=False),
    "tournament_random": Selection(2, "Tournament + {percent}% Random", tournament=True, resets_worst=True),
    "roulette": Selection(3, "Roulette Wheel", tournament=False, resets_worst=False),
}


@dataclass(frozen=True)
class Mutation:
    """A mutation kind (r = mutation_rate / 100)."""

    code: int  # what the offspring kernel branches on
    formula: str


MUTATIONS: dict[str, Mutation] = {
    "multiplicative": Mutation(0, "w *= U(1-r, 1+r)"),
    "gaussian": Mutation(1, "w += N(0, r^2)"),
}

ELITIST = SELECTIONS["elitist"].code
ROULETTE = SELECTIONS["roulette"].code
MULTIPLICATIVE = MUTATIONS["multiplicative"].code
