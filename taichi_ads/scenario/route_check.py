"""Is a route drivable? Five checks every route builder runs (explored, via, random, generated).

A route is a fair test only if a good driver can complete it, so each route line must:
- `clearance`: keep at least CLEARANCE_M from every wall whose z range meets the route's height
  there (a car on the line then clears the kerb by CLEARANCE_M less half its width);
- `grade`: climb or fall at most MAX_GRADE over any GRADE_SPAN_M of its length;
- `level`: stay on the road surface at its own height (within LEVEL_TOL_M): a line that steps
  between levels without a ramp, or runs off the surface, leaves the road there;
- `turn`: turn no sharper than the car can, measured as the explorer measures it (MAX_TURN_DEG
  over TURN_SPANS_M: 120 deg over 10 m is a radius of 4.8 m, the default car's tightest circle of
  3.9 m, wheelbase 2.7 m / tan 35 deg, plus a margin; over 40 m it rules out U-turns);
- `start`: a car body (START_CAR_M) at the route's spawn keeps START_CLEARANCE_M from every wall.
Each check reports where it fails as stretches of metres along the route. Imports numpy, shapely,
`scenario.core` and `scenario.explore` (its turn rule).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely

from .core import Scenario
from .explore import MAX_TURN_DEG, TURN_SPANS_M, route_turns_deg

CLEARANCE_M = 1.0  # least distance from the route line to a wall at its height [m]
MAX_GRADE = 0.12  # steepest rise or fall over any GRADE_SPAN_M [-]
GRADE_SPAN_M = 10.0  # the span the grade is measured over [m]
LEVEL_TOL_M = 0.5  # the road surface under the route lies within this of the route's height [m]
SAMPLE_M = 1.0  # the route is checked at points at most this far apart [m]
START_CAR_M = (4.5, 1.8)  # the car body at the route's spawn: the default car's length and width [m]
START_CLEARANCE_M = 0.5  # ... keeps this far from every wall at its height [m]
CHECKS = ("clearance", "grade", "level", "turn", "start")
UNITS = {"clearance": "m", "grade": "%", "level": "m", "turn": "deg", "start": "m"}


@dataclass(frozen=True)
class Failure:
    """One stretch of the route where a check fails: metres along it, the worst value there."""

    check: str  # one of CHECKS
    s_from_m: float  # where the stretch starts, along the route [m]
    s_to_m: float  # where it ends [m]
    worst: float  # the worst value in the stretch (clearance and level gap [m], grade [%], turn [deg])
    limit: float  # the allowed bound, same unit
    xy: tuple[float, float]  # where the worst value is [m]
    street: str = ""  # the road there, when the builder knows its names

    def describe(self) -> str:
        unit = UNITS[self.check]
        what = {
            "clearance": f"passes {self.worst:.2f} m from a wall (at least {self.limit:g} m)",
            "grade": f"has a grade of {self.worst:.0f} % over {GRADE_SPAN_M:g} m (at most {self.limit:g} %)",
            "level": (
                f"leaves the road surface: the nearest surface at its height is {self.worst:.1f} m "
                f"away in height (at most {self.limit:g} m)"
                if math.isfinite(self.worst)
                else "runs off the road surface"
            ),
            "turn": f"turns {self.worst:.0f} deg (at most {self.limit:g} {unit})",
            "start": f"starts a car {self.worst:.2f} m from a wall (its body at least {self.limit:g} m)",
        }[self.check]
        on = f" on '{self.street}'" if self.street else ""
        return f"{self.check}: {self.s_from_m:.0f}-{self.s_to_m:.0f} m along the route{on} {what}"


@dataclass(frozen=True)
class RouteCheck:
    """The four checks of one route: each one's worst value over the route, and the failures."""

    length_m: float
    min_clearance_m: float  # inf on a map without walls
    max_grade: float  # [-]
    max_level_gap_m: float  # inf where the route runs off the surface
    max_turn_deg: float
    failures: list[Failure] = field(default_factory=list)
    start_clearance_m: float = float("inf")  # the car body at the spawn to the nearest wall [m]

    @property
    def ok(self) -> bool:
        return not self.failures

    def failed(self, check: str) -> bool:
        return any(f.check == check for f in self.failures)

    def value(self, check: str) -> float:
        """The worst value of a check in its display unit (grade in %)."""
        return {
            "clearance": self.min_clearance_m,
            "grade": 100.0 * self.max_grade,
            "level": self.max_level_gap_m,
            "turn": self.max_turn_deg,
            "start": self.start_clearance_m,
        }[check]


def densify(route: np.ndarray, closed: bool, step_m: float = SAMPLE_M):
    """(m, 3) points along the route line at most step_m apart, their arc length (m,) [m] and the row
    of each waypoint among them (n,); a loop ends with its first point again."""
    pts = np.asarray(route, dtype=np.float64)
    if closed:
        pts = np.vstack([pts, pts[:1]])
    out, s_out, rows, s0 = [pts[:1]], [np.zeros(1)], [0], 0.0
    for a, b in zip(pts[:-1], pts[1:]):
        ln = float(np.linalg.norm(b[:2] - a[:2]))
        n = max(1, int(math.ceil(ln / step_m)))
        t = np.arange(1, n + 1) / n
        out.append(a + t[:, None] * (b - a))
        s_out.append(s0 + t * ln)
        rows.append(rows[-1] + n)
        s0 += ln
    return np.vstack(out), np.concatenate(s_out), np.asarray(rows[: len(route)], dtype=np.int64)


def clearance_per_piece(walls: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(m - 1,) the distance from each piece pts[k] -> pts[k + 1] of the route line to the nearest wall
    whose z range meets the piece's [m] (inf where none is within reach of the check)."""
    out = np.full(len(pts) - 1, np.inf)
    w = np.asarray(walls, dtype=np.float64).reshape(-1, 6)
    if not len(w) or len(pts) < 2:
        return out
    wall_lines = shapely.linestrings(np.stack([w[:, 0:2], w[:, 2:4]], axis=1))
    piece_lines = shapely.linestrings(np.stack([pts[:-1, :2], pts[1:, :2]], axis=1))
    tree = shapely.STRtree(wall_lines)
    reach = 5.0 * CLEARANCE_M  # report the least clearance up to this far
    piece, wall = tree.query(piece_lines, predicate="dwithin", distance=reach)
    if not len(piece):
        return out
    zlo = np.minimum(pts[:-1, 2], pts[1:, 2])[piece]
    zhi = np.maximum(pts[:-1, 2], pts[1:, 2])[piece]
    meets = (zlo <= w[wall, 5]) & (zhi >= w[wall, 4])
    piece, wall = piece[meets], wall[meets]
    d = shapely.distance(piece_lines[piece], wall_lines[wall])
    np.minimum.at(out, piece, d)
    return out


def grades(pts: np.ndarray, s: np.ndarray, closed: bool, span_m: float = GRADE_SPAN_M) -> np.ndarray:
    """(m,) |rise| / span over the span_m starting at each point [-] (an open route's last span ends
    at its end: the points within span_m of it measure over what is left, at least 1 m)."""
    total = s[-1]
    if total <= 0.0:
        return np.zeros(len(s))
    if closed:
        z_at = lambda q: np.interp(np.mod(q, total), s, pts[:, 2])  # noqa: E731
        ahead = s + span_m
        run = np.full(len(s), span_m)
    else:
        z_at = lambda q: np.interp(q, s, pts[:, 2])  # noqa: E731
        ahead = np.minimum(s + span_m, total)
        run = np.maximum(ahead - s, 1.0)
    return np.abs(z_at(ahead) - pts[:, 2]) / run


def surface_gaps(sc: Scenario, pts: np.ndarray) -> np.ndarray:
    """(m,) per point: the height difference to the nearest road surface under it [m] (inf off the
    surface). Every triangle containing the point counts, so a bridge over a street is found on the
    bridge at deck height and on the street at its own."""
    grid, verts, faces = sc.surface_grid, np.asarray(sc.vertices), np.asarray(sc.faces)
    out = np.full(len(pts), np.inf)
    for n, (x, y, z) in enumerate(pts):
        ix, iy = grid.cell_of(x, y)
        cand = grid.items_in(ix, iy)
        if not len(cand):
            continue
        a, b, c = (verts[faces[cand, k]] for k in range(3))
        d = (b[:, 1] - c[:, 1]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 1] - c[:, 1])
        good = d != 0.0
        d = np.where(good, d, 1.0)
        l1 = ((b[:, 1] - c[:, 1]) * (x - c[:, 0]) + (c[:, 0] - b[:, 0]) * (y - c[:, 1])) / d
        l2 = ((c[:, 1] - a[:, 1]) * (x - c[:, 0]) + (a[:, 0] - c[:, 0]) * (y - c[:, 1])) / d
        l3 = 1.0 - l1 - l2
        inside = good & (np.minimum(np.minimum(l1, l2), l3) >= -1e-6)
        if inside.any():
            zf = l1 * a[:, 2] + l2 * b[:, 2] + l3 * c[:, 2]
            out[n] = float(np.min(np.abs(zf[inside] - z)))
    return out


def _stretches(
    check: str,
    bad: np.ndarray,
    value: np.ndarray,
    s: np.ndarray,
    pts: np.ndarray,
    limit: float,
    worst_is_max: bool,
    street_of=None,
    extend_m: float = 0.0,
) -> list[Failure]:
    """Runs of consecutive failing samples as Failures, each with its worst value and where; a
    stretch reaches extend_m past its last sample (a grade measured over the span ahead of it)."""
    out = []
    idx = np.flatnonzero(bad)
    if not len(idx):
        return out
    breaks = np.flatnonzero(np.diff(idx) > 1)
    for run in np.split(idx, breaks + 1):
        v = value[run]
        k = int(run[np.argmax(v) if worst_is_max else np.argmin(v)])
        xy = (float(pts[k, 0]), float(pts[k, 1]))
        end = min(
            float(s[min(run[-1] + 1, len(s) - 1)]) if not extend_m else float(s[run[-1]]) + extend_m, float(s[-1])
        )
        out.append(
            Failure(check, float(s[run[0]]), end, float(value[k]), limit, xy, street_of(xy) if street_of else "")
        )
    return out


def start_clearance(walls: np.ndarray, pose, car_m=START_CAR_M) -> float:
    """Distance from the car body (length x width, centred on pose x, y, heading) to the nearest wall whose
    z range holds the pose's z [m] (0 when they touch; inf where none is near)."""
    x, y, z, h = (float(v) for v in np.asarray(pose).reshape(4))
    half_l, half_w = car_m[0] / 2.0, car_m[1] / 2.0
    c, s = np.cos(h), np.sin(h)
    corners = [
        (x + a * c - b * s, y + a * s + b * c)
        for a, b in ((half_l, half_w), (-half_l, half_w), (-half_l, -half_w), (half_l, -half_w))
    ]
    body = shapely.Polygon(corners)
    w = np.asarray(walls, np.float64).reshape(-1, 6)
    near = (
        (np.minimum(w[:, 0], w[:, 2]) < x + 10)
        & (np.maximum(w[:, 0], w[:, 2]) > x - 10)
        & (np.minimum(w[:, 1], w[:, 3]) < y + 10)
        & (np.maximum(w[:, 1], w[:, 3]) > y - 10)
        & (w[:, 4] <= z)
        & (z <= w[:, 5])
    )
    if not near.any():
        return float("inf")
    lines = shapely.linestrings(np.stack([w[near, 0:2], w[near, 2:4]], axis=1))
    return float(shapely.distance(body, lines).min())


def check_route(
    sc: Scenario, route: np.ndarray | None = None, closed: bool | None = None, street_of=None, spawn=None
) -> RouteCheck:
    """The five checks of a route over the scenario's walls and surface (default: its own route and
    spawn; a given route is checked from `spawn`, or without the start check).

    street_of: optional (x, y) -> road name, to say on which street a failure lies.
    """
    if route is None:
        spawn = sc.spawns[0] if spawn is None else spawn
    route = np.asarray(sc.route if route is None else route, dtype=np.float64)
    closed = sc.route_closed if closed is None else bool(closed)
    pts, s, rows = densify(route, closed)
    failures: list[Failure] = []

    clear = clearance_per_piece(sc.walls, pts)  # per piece: the piece's start carries it
    clear_pt = np.append(clear, clear[-1] if len(clear) else np.inf)
    failures += _stretches("clearance", clear_pt < CLEARANCE_M, clear_pt, s, pts, CLEARANCE_M, False, street_of)

    grade = grades(pts, s, closed)
    failures += _stretches(
        "grade",
        grade > MAX_GRADE + 1e-9,
        100.0 * grade,
        s,
        pts,
        100.0 * MAX_GRADE,
        True,
        street_of,
        extend_m=GRADE_SPAN_M,
    )

    gap = surface_gaps(sc, pts)
    failures += _stretches("level", gap > LEVEL_TOL_M, gap, s, pts, LEVEL_TOL_M, True, street_of)

    turn = np.zeros(len(route))
    if len(route) > 2:
        turn = np.max([route_turns_deg(route, closed, span) for span in TURN_SPANS_M], axis=0)
    wp_s = s[rows]
    failures += _stretches("turn", turn > MAX_TURN_DEG, turn, wp_s, route, MAX_TURN_DEG, True, street_of)

    start = float("inf")
    if spawn is not None:
        start = start_clearance(sc.walls, spawn)
        if start < START_CLEARANCE_M:
            xy = (float(spawn[0]), float(spawn[1]))
            failures.append(
                Failure("start", 0.0, 0.0, start, START_CLEARANCE_M, xy, street_of(xy) if street_of else "")
            )

    failures.sort(key=lambda f: (f.s_from_m, CHECKS.index(f.check)))
    return RouteCheck(
        length_m=float(s[-1]),
        min_clearance_m=float(clear.min(initial=np.inf)),
        max_grade=float(grade.max(initial=0.0)),
        max_level_gap_m=float(gap.max(initial=0.0)),
        max_turn_deg=float(turn.max(initial=0.0)),
        failures=failures,
        start_clearance_m=start,
    )


__all__ = [
    "check_route",
    "RouteCheck",
    "Failure",
    "densify",
    "clearance_per_piece",
    "grades",
    "surface_gaps",
    "CHECKS",
    "CLEARANCE_M",
    "MAX_GRADE",
    "GRADE_SPAN_M",
    "LEVEL_TOL_M",
]
