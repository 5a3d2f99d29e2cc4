"""`taichi-ads scenario check`: is every route of a scenario a fair test? The four route checks
(`scenario.route_check`) and a drive of the reference driver (`policy: follower`) along each route.

A route passes when every check passes and the follower completes it from the route's own spawn
without touching a wall (an open route: to its end; a loop: one lap). Joins `scenario` and, through
`evaluate`, `sim`; needs Taichi started before `follower_drives`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..config import RunConfig
from ..scenario.core import Scenario
from ..scenario.route_check import CHECKS, UNITS, RouteCheck, check_route
from ..scenario.route_check import CLEARANCE_M, LEVEL_TOL_M, MAX_GRADE, START_CLEARANCE_M
from ..scenario.explore import MAX_TURN_DEG

FOLLOWER_MIN_SPEED_MPS = 2.0  # the follower's drive may last route length / this + FOLLOWER_SLACK_S [s]
FOLLOWER_SLACK_S = 30.0
LIMITS = {
    "clearance": f">= {CLEARANCE_M:g} m",
    "grade": f"<= {100 * MAX_GRADE:g} %",
    "level": f"<= {LEVEL_TOL_M:g} m",
    "turn": f"<= {MAX_TURN_DEG:g} deg",
    "start": f">= {START_CLEARANCE_M:g} m",
}


@dataclass(frozen=True)
class FollowerDrive:
    """How the follower drove one route from its own spawn."""

    completed: bool
    progress_m: float
    time_s: float
    end: str  # the end reason's name (`ends.END_NAMES`)
    collisions: int


@dataclass(frozen=True)
class RouteVerdict:
    index: int
    scenario: Scenario  # the scenario with this route as its route
    check: RouteCheck
    follower: FollowerDrive | None

    @property
    def drivable(self) -> bool:
        return self.check.ok and (self.follower is None or self.follower.completed)


def routes_of(sc: Scenario) -> list[Scenario]:
    """The scenario once per route it holds, each with that route as its only one."""
    return [sc.with_route(r) for r in range(sc.n_routes)]


def follower_config(base: RunConfig, sc: Scenario) -> RunConfig:
    """The base config driven by the follower, long enough for the route at a crawl."""
    from .evaluate import follower_config as driven_by_follower

    max_s = min(3600.0, sc.route_length_m / FOLLOWER_MIN_SPEED_MPS + FOLLOWER_SLACK_S)
    cfg = driven_by_follower(base)
    return dataclasses.replace(cfg, episode=dataclasses.replace(cfg.episode, max_s=max_s))


def follower_drives(base: RunConfig, name: str, sc: Scenario) -> FollowerDrive:
    """The follower from the route's own spawn: completed means the route's end (open) or a lap (loop),
    with no wall touched."""
    from .evaluate import evaluate_loaded
    from ..sim.policy import genome_size

    cfg = follower_config(base, sc)
    row = evaluate_loaded(cfg, np.zeros((1, genome_size(cfg.layer_sizes)), np.float32), [(name, sc)], 1)[0]
    done = row["end"] == "route_end" if not sc.route_closed else row["progress_m"] >= sc.route_length_m - 1.0
    return FollowerDrive(
        bool(done and row["collisions"] == 0), row["progress_m"], row["time_s"], row["end"], row["collisions"]
    )


def check_scenario(base: RunConfig | None, name: str, sc: Scenario) -> list[RouteVerdict]:
    """Each route's checks and, with a base config (Taichi started), the follower's drive."""
    out = []
    for n, route_sc in enumerate(routes_of(sc)):
        check = check_route(route_sc)
        drive = follower_drives(base, name, route_sc) if base is not None else None
        out.append(RouteVerdict(n, route_sc, check, drive))
    return out


def report_lines(name: str, verdicts: list[RouteVerdict]) -> list[str]:
    """What the command prints: per route, each check's worst value against its limit, its failing
    stretches, the follower's drive, then how many routes are drivable."""
    lines = [f"scenario {name}: {len(verdicts)} route{'s' if len(verdicts) != 1 else ''}"]
    for v in verdicts:
        sc = v.scenario
        lines.append(f"route {v.index}: {'loop' if sc.route_closed else 'open path'} of {sc.route_length_m:.0f} m")
        for check in CHECKS:
            value = v.check.value(check)
            shown = (
                "none near"
                if not np.isfinite(value) and check in ("clearance", "start")
                else ("off the road" if not np.isfinite(value) else f"{value:.2f} {UNITS[check]}")
            )
            lines.append(f"  {check:10s} {shown:>14s}  {LIMITS[check]:12s} {'FAIL' if v.check.failed(check) else 'ok'}")
            lines += [f"    {f.describe()}" for f in v.check.failures if f.check == check]
        if v.follower is not None:
            d = v.follower
            what = "completes it" if d.completed else "does not complete it"
            lines.append(
                f"  {'follower':10s} {what}: {d.progress_m:.0f} m in {d.time_s:.1f} s, ends {d.end}, "
                f"{d.collisions} wall contact{'s' if d.collisions != 1 else ''}"
            )
    good = sum(v.drivable for v in verdicts)
    lines.append(f"drivable: {good} of {len(verdicts)} route{'s' if len(verdicts) != 1 else ''}")
    return lines


MARK_MERGE_M = 5.0  # failures this close together share one mark and one label [m]


def failure_marks(verdicts: list[RouteVerdict]) -> list[tuple[float, float, str]]:
    """(x, y, label) of the failures, for the drawing; those within MARK_MERGE_M of a mark join its label."""
    marks: list[list] = []
    for v in verdicts:
        for f in v.check.failures:
            what = f"route {v.index}: {f.check}"
            near = next((m for m in marks if np.hypot(m[0] - f.xy[0], m[1] - f.xy[1]) <= MARK_MERGE_M), None)
            if near is None:
                marks.append([f.xy[0], f.xy[1], [what]])
            elif what not in near[2]:
                near[2].append(what)
    return [(x, y, ", ".join(labels)) for x, y, labels in marks]


__all__ = ["check_scenario", "report_lines", "failure_marks", "RouteVerdict", "FollowerDrive", "routes_of"]
