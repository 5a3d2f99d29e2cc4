"""Start poses along a scenario's route: where the episodes of one evaluation begin.

Training on several spawns (`episode.spawns`) and `eval --spawns K` both start cars at K poses
spread evenly along the route, so a driver meets every junction of it from the first generation.
Each pose sits on the route polyline (whose heights are the road's at the right level, a bridge
rather than the street under it) and heads along the route. NumPy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .core import Scenario

MAX_SPAWNS = 64
HEADING_SPAN_M = 5.0  # the heading is the route's direction over +-5 m around the pose


@dataclass(frozen=True)
class SpawnSet:
    """K start poses, the route each follows and the segment of it each projects onto (the progress origin)."""

    poses: np.ndarray  # (K, 4) f64 x, y, z [m], heading [rad, 0 = east, ccw]
    segments: np.ndarray  # (K,) i32 segment of its route under each pose
    route_s: np.ndarray  # (K,) f64 arc length of each pose along its route [m]
    routes: np.ndarray | None = None  # (K,) i32 the scenario's route each pose follows (None: route 0)

    def route_of(self) -> np.ndarray:
        return np.zeros(len(self.poses), np.int32) if self.routes is None else np.asarray(self.routes, np.int32)


def route_ahead_m(sc: Scenario, starts: SpawnSet) -> np.ndarray:
    """(K,) per start: the route left to drive from it [m] (an open route's rest, a loop's lap), what
    a route fraction divides by."""
    out = []
    for r, s in zip(starts.route_of(), starts.route_s):
        one = sc.with_route(int(r))
        out.append(one.route_length_m if one.route_closed else max(one.route_length_m - float(s), 1e-9))
    return np.asarray(out, np.float64)


def project_on_route(sc: Scenario, x: float, y: float) -> tuple[int, float]:
    """(segment, arc length) of the route point nearest (x, y): the NumPy reference, O(n)."""
    a, vec, length = sc.route_segments
    p = np.array([x, y])
    t = np.clip(((p - a[:, :2]) * vec[:, :2]).sum(1) / np.maximum(length**2, 1e-12), 0.0, 1.0)
    d2 = ((a[:, :2] + t[:, None] * vec[:, :2] - p) ** 2).sum(1)
    k = int(np.argmin(d2))
    return k, float(sc.route_s[k] + t[k] * length[k])


def point_at(sc: Scenario, s: float) -> tuple[np.ndarray, int]:
    """(x, y, z) on the route at arc length s [m] (wrapped on a loop, clamped on a path), and its segment."""
    a, vec, length = sc.route_segments
    total = sc.route_length_m
    s = s % total if sc.route_closed else min(max(s, 0.0), total)
    k = int(np.searchsorted(sc.route_s, s, side="right")) - 1
    k = min(max(k, 0), len(a) - 1)
    t = 0.0 if length[k] <= 0.0 else min(max((s - sc.route_s[k]) / length[k], 0.0), 1.0)
    return a[k] + t * vec[k], k


def heading_at(sc: Scenario, s: float) -> float:
    """The route's direction around arc length s [rad], over +-HEADING_SPAN_M."""
    p0, _ = point_at(sc, s - HEADING_SPAN_M)
    p1, _ = point_at(sc, s + HEADING_SPAN_M)
    return float(np.arctan2(p1[1] - p0[1], p1[0] - p0[0]))


def episode_starts(sc: Scenario, routes, k: int) -> SpawnSet:
    """K poses along each of the given routes of the scenario (`route_spawns` of each), route-major:
    start r_index * K + spawn."""
    sets = [route_spawns(sc.with_route(int(r)), k) for r in routes]
    return SpawnSet(
        np.vstack([s.poses for s in sets]),
        np.concatenate([s.segments for s in sets]).astype(np.int32),
        np.concatenate([s.route_s for s in sets]),
        np.repeat(np.asarray(routes, np.int32), k),
    )


def route_spawns(sc: Scenario, k: int) -> SpawnSet:
    """K poses spread evenly along the route; pose 0 is the scenario's own spawn, unchanged.

    On a loop they divide the lap into K equal parts from the spawn; on an open path they divide
    the stretch from the spawn to the route's end.
    """
    if not 1 <= k <= MAX_SPAWNS:
        raise ValueError(f"spawns must be 1 to {MAX_SPAWNS}, got {k}")
    if sc.more_routes:
        sc = sc.with_route(0)
    spawn = np.asarray(sc.spawns[0], dtype=np.float64)
    seg0, s0 = project_on_route(sc, spawn[0], spawn[1])
    poses, segments, arc = [spawn], [seg0], [s0]
    span = sc.route_length_m if sc.route_closed else max(sc.route_length_m - s0, 0.0)
    for n in range(1, k):
        s = s0 + n * span / k
        p, seg = point_at(sc, s)
        poses.append(np.array([p[0], p[1], p[2], heading_at(sc, s)]))
        segments.append(seg)
        arc.append(s % sc.route_length_m if sc.route_closed else s)
    return SpawnSet(np.array(poses), np.array(segments, dtype=np.int32), np.array(arc))


def poses_along(sc: Scenario, s, offset_m: float = 0.0) -> np.ndarray:
    """(len(s), 5) poses x, y, z, heading, speed 0 at arc lengths s along the route [m] (wrapped on a
    loop, clipped on an open route), `offset_m` to the left of it: synthetic drives for tests and
    benchmarks of what draws or reads poses."""
    s = np.asarray(s, np.float64)
    r = np.vstack([sc.route, sc.route[:1]]) if sc.route_closed else sc.route
    lap = sc.route_length_m

    def at(a):
        a = a % lap if sc.route_closed else np.clip(a, 0.0, lap)
        return np.stack([np.interp(a, sc.route_s, r[:, c]) for c in range(3)], -1)

    p, ahead, behind = at(s), at(s + 1.0), at(s - 1.0)
    h = np.arctan2(ahead[:, 1] - behind[:, 1], ahead[:, 0] - behind[:, 0])
    out = np.zeros((len(s), 5))
    out[:, 0], out[:, 1] = p[:, 0] - np.sin(h) * offset_m, p[:, 1] + np.cos(h) * offset_m
    out[:, 2], out[:, 3] = p[:, 2], h
    return out
