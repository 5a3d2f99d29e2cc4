"""Route lines that follow the road at corners: arcs a car can drive instead of the centre-lines'
kinks.

A shortest path along centre-lines turns on the spot at every junction node; resampled, its chords
cut through the kerb. `round_corners` replaces each kink by an arc of CORNER_RADIUS_M tangent to
both legs (narrower where two kinks leave no room, which the route check then judges), `round_loop`
does the same for a closed loop, its seam included, and `resample_curved` keeps the arcs while
thinning the straights to the waypoint spacing. NumPy only.
"""

from __future__ import annotations

import math

import numpy as np

CORNER_RADIUS_M = 5.0  # a corner's arc: the car's tightest circle (4.8 m, the route check's turn rule) [m]
MIN_KINK_DEG = 2.0  # smaller heading changes at a node are left as they are [deg]
UTURN_DEG = 150.0  # via and explored routes leave kinks sharper than this (a U-turn at a spur's tip) as they
# are: no arc makes one drivable, and the route check must see it [deg]
ARC_STEP_M = 0.5  # arcs carry a point at least this often before resampling [m]
MAX_SAGITTA_M = 0.1  # resampled chords keep within this of the rounded line [m]


def _wrap(angle):
    """An angle [rad] (or array of them) in [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _arc_lengths(p: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1))])


def round_corners(points: np.ndarray, radius_m: float = CORNER_RADIUS_M, max_kink_deg: float = 180.0) -> np.ndarray:
    """(m, 3) the open polyline with every kink up to max_kink_deg rounded by a tangent arc; z follows
    arc length."""
    p = np.asarray(points, np.float64)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1) > 1e-9])
    p = p[keep]
    if len(p) < 3:
        return p
    s = _arc_lengths(p)
    d = np.diff(p[:, :2], axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    turn = _wrap(heading[1:] - heading[:-1])  # at vertices 1 .. n-2
    kinks = [
        i + 1
        for i in np.flatnonzero(
            (np.abs(turn) > math.radians(MIN_KINK_DEG)) & (np.abs(turn) <= math.radians(max_kink_deg))
        )
    ]
    tangent = {i: radius_m * math.tan(abs(turn[i - 1]) / 2.0) for i in kinks}
    # two kinks may not share a stretch: shrink both tangents to fit (a tighter arc), and stay off the ends
    for a, b in zip(kinks[:-1], kinks[1:]):
        room = s[b] - s[a]
        if tangent[a] + tangent[b] > room:
            f = room / (tangent[a] + tangent[b])
            tangent[a] *= f
            tangent[b] *= f
    for i in kinks:
        tangent[i] = min(tangent[i], s[i] - s[0], s[-1] - s[i])

    def at(q):
        return np.array([np.interp(q, s, p[:, c]) for c in range(3)])

    out, last = [p[0]], 0.0
    for i in kinks:
        t = tangent[i]
        if t <= 1e-6:
            continue
        a0, a1 = s[i] - t, s[i] + t
        inner = (s > last) & (s < a0)
        out.extend(p[inner])
        start, end = at(a0), at(a1)
        h0, dh = heading[i - 1], turn[i - 1]
        r = t / math.tan(abs(dh) / 2.0)
        left = np.array([-math.sin(h0), math.cos(h0)]) * (1.0 if dh > 0 else -1.0)
        centre = start[:2] + left * r
        phi0 = math.atan2(start[1] - centre[1], start[0] - centre[0])
        n = max(2, int(math.ceil(abs(dh) * r / ARC_STEP_M)) + 1)
        phi = phi0 + np.linspace(0.0, dh, n)
        z = np.linspace(start[2], end[2], n)
        out.extend(np.column_stack([centre[0] + r * np.cos(phi), centre[1] + r * np.sin(phi), z]))
        last = a1
    out.extend(p[s > last])
    q = np.vstack(out)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(q[:, :2], axis=0), axis=1) > 1e-6])
    return q[keep]


def round_loop(points: np.ndarray, radius_m: float = CORNER_RADIUS_M, max_kink_deg: float = 180.0) -> np.ndarray:
    """(m, 3) a closed loop (first point not repeated) with every kink rounded, its seam's included;
    the result starts near the loop's first point, heading along its first segment, and repeats that
    point at the end.

    The loop is cut open for rounding at the vertex farthest along it from every kink, so no arc is
    squeezed against the cut, then turned back to start where it did."""
    p = np.asarray(points, np.float64)
    if np.linalg.norm(p[0, :2] - p[-1, :2]) < 1e-9:
        p = p[:-1]
    ring = np.vstack([p, p[:1]])
    s = _arc_lengths(ring)
    d = np.diff(ring[:, :2], axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])  # segment i runs from vertex i to vertex i + 1
    turn = _wrap(heading - np.roll(heading, 1))  # at vertex i
    kinks = np.flatnonzero(np.abs(turn) > math.radians(MIN_KINK_DEG))  # U-turns too: no cut at one
    if len(kinks) == 0:
        return ring
    gap = np.abs(s[:-1, None] - s[kinks][None, :])
    cut = int(np.argmax(np.minimum(gap, s[-1] - gap).min(axis=1)))
    opened = np.roll(p, -cut, axis=0)
    line = round_corners(np.vstack([opened, opened[:1]]), radius_m, max_kink_deg)[:-1]
    start = int(np.argmin(np.linalg.norm(line[:, :2] - p[0, :2], axis=1)))
    # a first point on a corner's arc moves on to the arc's end, so the loop starts heading along its
    # first road, as the loop did (a spawn given there heads that way)
    first = heading[0]
    for _ in range(len(line)):
        d = line[(start + 1) % len(line), :2] - line[start, :2]
        off = _wrap(math.atan2(d[1], d[0]) - first)
        if abs(off) <= math.radians(MIN_KINK_DEG):
            break
        start = (start + 1) % len(line)
    line = np.roll(line, -start, axis=0)
    return np.vstack([line, line[:1]])


def resample_curved(points: np.ndarray, spacing_m: float, max_sagitta_m: float = MAX_SAGITTA_M) -> np.ndarray:
    """(n, 3) waypoints of an open polyline: its ends, and greedily the farthest point up to spacing_m
    on whose chord every point between keeps within max_sagitta_m (arcs keep their shape)."""
    p = np.asarray(points, np.float64)
    s = _arc_lengths(p)
    out, i = [0], 0
    while i < len(p) - 1:
        j = i + 1
        while j + 1 < len(p) and s[j + 1] - s[i] <= spacing_m + 1e-9:
            a, b = p[i, :2], p[j + 1, :2]
            ab = b - a
            ln = float(np.hypot(*ab))
            mid = p[i + 1 : j + 1, :2] - a
            off = np.abs(ab[0] * mid[:, 1] - ab[1] * mid[:, 0]) / max(ln, 1e-12)
            if len(off) and off.max() > max_sagitta_m:
                break
            j += 1
        out.append(j)
        i = j
    return p[out]


__all__ = ["round_corners", "round_loop", "resample_curved", "CORNER_RADIUS_M", "UTURN_DEG"]
