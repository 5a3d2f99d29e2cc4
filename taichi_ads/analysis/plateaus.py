"""Plateaus: runs that end on the same value or at the same place, which a table of means hides.

Several runs sharing one best max fitness to a few centimetres usually hit the same wall: a junction
their cars could not take. Their mean has a bootstrap CI of zero width that reads like precision,
and a comparison between configurations whose runs all stop there compares nothing. This module
finds such groups from runs.csv's values and from where each run's best car stopped (its recording
of the best generation: RUN/recordings/, first scenario, first spawn), and says where that is along
the route. Imports `errors`, `files`, `scenario` (no Taichi), `load` and `places`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, ScenarioError
from ..files import recordings
from ..files.rundir import RunDir
from ..scenario.spawns import project_on_route
from .load import Run, Sweep
from .places import Places, route_places

SHARED_MAX_TOL = 0.05  # best max fitness values this close are one plateau [fitness units: m for route]
SHARED_STOP_M = 5.0  # best cars stopping this close along the route stopped at the same place [m]
START_TOL_M, START_TOL_RAD = 2.0, 0.2  # a recorded start this far from the scenario's spawn: another scenario
OFF_ROUTE_M = 10.0  # a car ending farther than this from the route left it [m]
STOP_SAMPLES = 60  # recorded generations read per run for the figure's grey dots (reading one: ~0.6 ms)


@dataclass
class Stop:
    """Where one recorded generation's best car stopped."""

    generation: int
    fitness: float  # the fitness it was ranked by
    x: float  # final position [m]
    y: float
    s: float  # its projection's arc length along the route [m]
    off_route_m: float  # distance from that projection [m]
    end: str  # why it stopped: collided, stalled, timed_out, route_end, driving


@dataclass
class RunStops:
    run: Run
    scenario: str  # the scenario the recording drove (the run's first)
    stops: list[Stop]  # recorded generations (at most STOP_SAMPLES, evenly spread), in order
    best: Stop | None  # the stop of the best generation's car (or of the best recorded one)
    best_is_exact: bool  # the best generation itself was recorded


@dataclass
class Plateau:
    kind: str  # "max": shared best max fitness; "stop": best cars stopped at the same route position
    members: list[str]  # run labels ("<configuration> s<seed>")
    value: float  # the shared max (kind max) or the mean stop position [m] (kind stop)
    spread: float  # max - min of the values [fitness units or m]
    where: str  # a description of the place (route position, street, junction, turn), or ""
    configurations: list[str]  # the configurations whose every seed is in the group
    scenario: str = ""
    left_route: int = 0  # members whose best car ended more than OFF_ROUTE_M off the route


def clusters(values, tol: float) -> list[list[int]]:
    """Groups of 2 or more indices whose values all lie within `tol` of the group's smallest (greedy over
    the sorted values), so a chain of small steps never joins values further apart than tol."""
    v = np.asarray(values, dtype=np.float64)
    keep = [i for i in np.argsort(v, kind="stable") if np.isfinite(v[i])]
    out, current = [], []
    for i in keep:
        if current and v[i] - v[current[0]] > tol + 1e-12:
            out.append(current)
            current = []
        current.append(int(i))
    out.append(current)
    return [sorted(c) for c in out if len(c) >= 2]


def _stop(rec, sc, generation: int) -> Stop:
    car = rec.best()
    pose = rec.path(car)[-1]
    x, y = float(pose[0]), float(pose[1])
    seg, s = project_on_route(sc, x, y)
    a, vec, length = sc.route_segments
    t = float(np.clip((s - sc.route_s[seg]) / max(length[seg], 1e-12), 0.0, 1.0))
    px, py = a[seg, :2] + t * vec[seg, :2]
    return Stop(generation, float(rec.fitness[car]), x, y, float(s), float(np.hypot(x - px, y - py)), rec.end_name(car))


def _start_matches(rec, sc) -> bool:
    """Did the recorded car start at the scenario's spawn pose? A scenario file edited after the run (another
    route, another spawn) would put every stop at a wrong place along today's route."""
    start = rec.path(rec.best())[0]
    pose = sc.spawns[0]
    turn = (float(start[3]) - float(pose[3]) + np.pi) % (2 * np.pi) - np.pi
    return bool(np.hypot(start[0] - pose[0], start[1] - pose[1]) <= START_TOL_M and abs(turn) <= START_TOL_RAD)


def run_stops(run: Run, scenario_cache: dict) -> tuple[RunStops | None, str]:
    """The best-car stop of up to STOP_SAMPLES recorded generations, or None and why: the run recorded
    nothing, its scenario cannot be loaded, or the scenario is not the one it ran on any more."""
    from ..scenario.store import load_scenario

    rd = RunDir(run.dir)
    files = recordings.recorded_generations(rd.path)  # listed once: RunDir.recording lists it per call
    if not files:
        return None, "no recordings"
    target = int(run.metrics()["best_generation"])
    gens = list(files)
    if len(gens) > STOP_SAMPLES:  # evenly spread, with the last and the best generation
        picked = {gens[int(i)] for i in np.linspace(0, len(gens) - 1, STOP_SAMPLES)}
        gens = sorted(picked | ({target} & set(gens)))
    ref = run.cfg.scenarios[0]
    if ref not in scenario_cache:
        try:
            scenario_cache[ref] = load_scenario(ref)
        except ScenarioError:
            scenario_cache[ref] = None
    sc = scenario_cache[ref]
    if sc is None:
        return None, f"scenario `{ref}` cannot be loaded"
    stops = []
    for g in gens:
        try:
            rec = recordings.load(files[g], paths_only=True)
        except ConfigError:
            continue  # a damaged recording: the others still say where the run went
        if not _start_matches(rec, sc):
            return None, (
                f"scenario `{ref}` has changed since the run (its cars started elsewhere or heading another way)"
            )
        stops.append(_stop(rec, sc, g))
    if not stops:
        return None, "no readable recordings"
    exact = [s for s in stops if s.generation == target]
    best = exact[0] if exact else max(stops, key=lambda s: s.fitness)
    return RunStops(run, ref, stops, best, bool(exact)), ""


def sweep_stops(sweep: Sweep) -> tuple[dict[str, RunStops], dict[str, Places], str]:
    """Stops of every run that has recordings, route places per scenario, and a note on what is missing."""
    cache: dict = {}
    out = {}
    why: dict[str, list[str]] = {}
    for r in sweep.runs:
        rs, reason = run_stops(r, cache)
        if rs is not None:
            out[r.label] = rs
        else:
            why.setdefault(reason, []).append(r.label)
    used = {rs.scenario for rs in out.values()}
    places = {ref: route_places(sc, ref) for ref, sc in cache.items() if sc is not None and ref in used}
    note = " ".join(
        f"Where the best car stopped is not known for {len(labels)} of {len(sweep.runs)} runs: {reason}."
        for reason, labels in why.items()
    )
    return out, places, note


def find_plateaus(
    sweep: Sweep,
    stops: dict[str, RunStops],
    places: dict[str, Places],
    tol_max: float = SHARED_MAX_TOL,
    tol_stop_m: float = SHARED_STOP_M,
) -> list[Plateau]:
    """Groups of runs (per scenario) sharing a best max within tol_max, and groups whose best cars stopped
    within tol_stop_m of each other along the route."""
    out = []
    by_config = sweep.configs()
    scenarios = sorted({r.scenario for r in sweep.runs})
    for scen in scenarios:
        runs = [r for r in sweep.runs if r.scenario == scen]
        best = [r.metrics()["best_max_fitness"] for r in runs]
        for group in clusters(best, tol_max):
            members = [runs[i] for i in group]
            where, left = _where_members(members, stops, places)
            vals = [best[i] for i in group]
            out.append(
                Plateau(
                    "max",
                    [m.label for m in members],
                    float(np.mean(vals)),
                    float(np.ptp(vals)),
                    where,
                    _whole_configs(members, by_config),
                    scen,
                    left,
                )
            )
        have = [r for r in runs if r.label in stops]
        pos = [stops[r.label].best.s for r in have]
        for group in clusters(pos, tol_stop_m):
            members = [have[i] for i in group]
            labels = [m.label for m in members]
            if any(p.kind == "max" and set(labels) <= set(p.members) for p in out):
                continue  # already said: the same runs share their max
            vals = [pos[i] for i in group]
            where, left = _where_members(members, stops, places)
            out.append(
                Plateau(
                    "stop",
                    labels,
                    float(np.mean(vals)),
                    float(np.ptp(vals)),
                    where,
                    _whole_configs(members, by_config),
                    scen,
                    left,
                )
            )
    return out


def _whole_configs(members: list[Run], by_config: dict[str, list[Run]]) -> list[str]:
    names = {m.name for m in members}
    return [n for n in by_config if n in names and {r.label for r in by_config[n]} <= {m.label for m in members}]


def _where_members(members: list[Run], stops: dict[str, RunStops], places: dict[str, Places]) -> tuple[str, int]:
    """A description of where the members' best cars stopped, and how many of them had left the route."""
    known = [stops[m.label] for m in members if m.label in stops]
    if not known:
        return "", 0
    s = float(np.median([k.best.s for k in known]))
    ref = known[0].scenario
    pl = places.get(ref)
    spread = float(np.ptp([k.best.s for k in known]))
    ends = sorted({k.best.end for k in known})
    text = pl.describe(s) if pl else f"{s:.0f} m along the route"
    if len(known) > 1:
        text += f"; stops within {spread:.1f} m of each other along the route"
    off = np.array([k.best.off_route_m for k in known])
    if off.max() > OFF_ROUTE_M:
        text += (
            f"; {int((off > OFF_ROUTE_M).sum())} of these cars ended {off.min():.0f} to {off.max():.0f} m off the "
            "route, so they left it there (a car off the route projects onto its nearest point)"
        )
    return (
        f"{text} (best cars' end: {', '.join(ends)}; {len(known)} of {len(members)} runs recorded)",
        int((off > OFF_ROUTE_M).sum()),
    )
