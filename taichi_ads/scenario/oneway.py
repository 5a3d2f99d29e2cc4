"""One-way streets as data: the way pieces the `rules.oneway` kernel reads, and that rule in NumPy.

A one-way way's nodes run in its allowed direction (`osm.py` reverses `oneway=-1`). Each way near a
one-way way is cut into straight pieces of at most PIECE_M, each with a z range about the road's
height there and the way's half width. A piece of a one-way way outside its junction areas carries
the direction x0, y0 -> x1, y1 (oneway = 1); every other piece (a two-way road, a junction area)
carries none (oneway = 0). The junction area of a one-way way is where its centre-line comes within
its own half width plus JUNCTION_MARGIN_M of the band of a way that joins it: one sharing a node
with it, or crossing it unjoined at its level (merged streets), but not its one-way continuation.
Two-way pieces are kept only within reach of a one-way way, so a map without one-way ways carries
no pieces and the rule costs nothing there.

The rule (`wrong_way`, the reference `sim.track.TrackFields.wrong_way` is tested against): a car is
on the piece whose centre-line is nearest its centre, among the pieces whose z range holds its road
height and whose centre-line (with round caps) lies within their half width of it; it drives the
wrong way when that piece is one-way and its heading is more than 90 degrees from the piece's
direction. Taking the nearest piece, two-way ones included, keeps a car on the next carriageway or a
parallel two-way street from counting as on the one-way way. Imports numpy and shapely; no Taichi.
"""

from __future__ import annotations

import numpy as np
import shapely

PIECE_M = 10.0  # longest piece, so its z range follows the road [m]
CLASSIFY_M = 1.0  # junction areas end to within this along a way [m]
DZ_M = 2.0  # a piece holds cars whose road height is within this of the way's [m] (levels: 6 m)
JUNCTION_MARGIN_M = 1.0  # a junction area reaches this far past the joining way's band [m]
CONTINUATION_DEG = 90.0  # a one-way way starting where another ends, turning less, continues it [deg]
COLUMNS = ("x0", "y0", "x1", "y1", "z_min", "z_max", "half_width_m", "oneway")  # of the pieces array


def _continues(a, b) -> bool:
    """Does one-way way b start where one-way way a ends, turning by less than CONTINUATION_DEG?"""
    if not (a.oneway and b.oneway) or int(a.node_ids[-1]) != int(b.node_ids[0]):
        return False
    da, db = a.xy[-1] - a.xy[-2], b.xy[1] - b.xy[0]
    cos = float(np.dot(da, db)) / max(float(np.linalg.norm(da) * np.linalg.norm(db)), 1e-12)
    return cos > np.cos(np.radians(CONTINUATION_DEG))


def _ways_at_nodes(ways) -> dict[int, set]:
    at: dict[int, set] = {}
    for w, way in enumerate(ways):
        for n in way.node_ids.tolist():
            at.setdefault(int(n), set()).add(w)
    return at


def junction_area(index, w: int, level, crossings, at_node: dict | None = None):
    """The shapely region within which one-way way w's centre-line is in a junction area (None: none).

    at_node: OSM node id -> indices of the ways through it (worked out when not given)."""
    ways = index.ways
    way = ways[w]
    at_node = _ways_at_nodes(ways) if at_node is None else at_node
    joining = {o for n in way.node_ids.tolist() for o in at_node[int(n)]}
    joining = {o for o in joining if o != w and not _continues(way, ways[o]) and not _continues(ways[o], way)}
    joining |= {o for _, o in crossings[w] if level[o] == level[w]}
    if not joining:
        return None
    reach = 0.5 * way.width_m + JUNCTION_MARGIN_M
    return shapely.union_all([index.lines[o].buffer(0.5 * ways[o].width_m + reach) for o in sorted(joining)])


def _pieces(index, w: int, area, z_of) -> list[tuple]:
    """(x0, y0, x1, y1, z_min, z_max, half width, oneway) of way w: each node segment cut where it
    enters or leaves `area` (to CLASSIFY_M) and into pieces of at most PIECE_M."""
    way, s_nodes = index.ways[w], index.s_nodes[w]
    one = 1.0 if way.oneway else 0.0
    out = []
    for k in range(len(s_nodes) - 1):
        s0, s1 = float(s_nodes[k]), float(s_nodes[k + 1])
        if s1 - s0 <= 1e-9:
            continue
        cuts = np.linspace(s0, s1, max(1, int(np.ceil((s1 - s0) / CLASSIFY_M))) + 1)
        if one and area is not None:
            xy = index.point_at(w, cuts)
            inside = shapely.intersects(area, shapely.linestrings(np.stack([xy[:-1], xy[1:]], 1)))
        else:
            inside = np.zeros(len(cuts) - 1, dtype=bool)
        start = 0
        for j in range(1, len(inside) + 1):  # runs of cells on one side of the area's edge
            if j < len(inside) and inside[j] == inside[start]:
                continue
            a, b = cuts[start], cuts[j]
            edges = np.linspace(a, b, max(1, int(np.ceil((b - a) / PIECE_M - 1e-9))) + 1)
            xy = index.point_at(w, edges)
            z = np.asarray(z_of(w, edges), dtype=np.float64)
            for m in range(len(edges) - 1):
                zlo, zhi = min(z[m], z[m + 1]), max(z[m], z[m + 1])
                out.append(
                    (*xy[m], *xy[m + 1], zlo - DZ_M, zhi + DZ_M, 0.5 * way.width_m, 0.0 if inside[start] else one)
                )
            start = j
    return out


def way_pieces(index, level, crossings, z_of) -> tuple[np.ndarray, np.ndarray]:
    """(pieces (n, 8) f64 as COLUMNS, way (n,) i64 index of each piece's way) of a road map.

    index: `routing.WayIndex`; level: (n_ways,) each way's level; crossings: per way [(s, other)]
    where it crosses another way without a shared node (`city.Levels`); z_of(w, s): road height [m].
    """
    ways = index.ways
    oneway = [w for w, way in enumerate(ways) if way.oneway]
    if not oneway:
        return np.zeros((0, len(COLUMNS))), np.zeros(0, dtype=np.int64)
    rows, owner = [], []
    at_node = _ways_at_nodes(ways)
    for w in oneway:
        rows += (p := _pieces(index, w, junction_area(index, w, level, crossings, at_node), z_of))
        owner += [w] * len(p)
    # two-way pieces within reach of a one-way way: a car there may be nearer them
    widest = max(0.5 * ways[w].width_m for w in oneway)
    tree = shapely.STRtree([index.lines[w] for w in oneway])
    lines = np.array(index.lines, dtype=object)
    half = np.array([0.5 * way.width_m for way in ways])
    near = np.unique(tree.query(lines, predicate="dwithin", distance=half + widest + JUNCTION_MARGIN_M)[0])
    for w in near.tolist():
        if ways[w].oneway:
            continue
        p = np.array(_pieces(index, w, None, z_of))
        seg = shapely.linestrings(np.stack([p[:, 0:2], p[:, 2:4]], 1))
        keep = np.unique(tree.query(seg, predicate="dwithin", distance=p[:, 6] + widest + JUNCTION_MARGIN_M)[0])
        rows += [tuple(r) for r in p[keep]]
        owner += [w] * len(keep)
    return np.array(rows, dtype=np.float64).reshape(-1, len(COLUMNS)), np.array(owner, dtype=np.int64)


def piece_under(pieces: np.ndarray, x: float, y: float, z: float) -> int:
    """Index of the piece a car centred at (x, y) with road height z is on, or -1 (the NumPy reference:
    the nearest centre-line within its half width, of the pieces whose z range holds z; ties: the lower index)."""
    p = np.asarray(pieces, dtype=np.float64).reshape(-1, len(COLUMNS))
    if len(p) == 0:
        return -1
    a, d = p[:, 0:2], p[:, 2:4] - p[:, 0:2]
    q = np.array([x, y], dtype=np.float64) - a
    t = np.clip((q * d).sum(1) / np.maximum((d * d).sum(1), 1e-12), 0.0, 1.0)
    dist = np.linalg.norm(q - t[:, None] * d, axis=1)
    ok = (dist <= p[:, 6]) & (p[:, 4] <= z) & (z <= p[:, 5])
    if not ok.any():
        return -1
    return int(np.flatnonzero(ok)[np.argmin(dist[ok])])


def wrong_way(pieces: np.ndarray, x: float, y: float, z: float, heading_rad: float) -> bool:
    """Is a car at (x, y), road height z, heading heading_rad driving a one-way piece the wrong way?"""
    k = piece_under(pieces, x, y, z)
    if k < 0 or pieces[k, 7] == 0.0:
        return False
    dx, dy = pieces[k, 2] - pieces[k, 0], pieces[k, 3] - pieces[k, 1]
    return bool(np.cos(heading_rad) * dx + np.sin(heading_rad) * dy < 0.0)


__all__ = ["way_pieces", "junction_area", "piece_under", "wrong_way", "COLUMNS", "PIECE_M", "DZ_M", "JUNCTION_MARGIN_M"]
