"""Explored routes on a bare extract: a drivable loop (or open path) near the centre, and the auto spawn.

A loop of about `route.length_m` (1 km by default) on through roads, with no turn sharper than a car
can take (no U-turns, no hops between the carriageways of a divided road), found by a search bounded
in steps and seconds; the spawn on a straight stretch heading along it. Loops and paths keep to
one-way directions (see `routing`). When no such loop exists the best open path is used and the
Route carries a note saying so. Imports numpy, shapely, networkx, `errors` and `scenario.{roads, routing}`.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import replace
from functools import cached_property

import networkx as nx
import numpy as np
from shapely.geometry import Point

from ..errors import ScenarioError
from .roads import RoadMap
from .routing import Route, WayIndex, _finish, _flat, _path_points, directed, drivable, road_graph, trim_dead_ends

# ---------------------------------------------------------------- explored routes

# The turn at a route point is the heading change between the chords from the point TURN_SPANS_M
# behind it and to the point as far ahead. Over 10 m a square junction corner measures 90 deg and the
# hairpin where two carriageways meet 150-180; an arc of radius R measures 10 m / R rad, so 120 deg
# is R = 4.8 m, about the tightest turning radius of a car. Over 40 m a U-turn through a median
# crossover d wide measures 180 - 2 atan(d / (80 m - d)) deg, above 120 for d < 29 m, though each of
# its two corners passes the 10 m test alone. The 40 m test also rules out driving round a block
# narrower than 29 m, or more than 80 m round a roundabout of radius under 19 m.
MAX_TURN_DEG = 120.0  # sharpest turn allowed anywhere on an explored route [deg]
TURN_SPANS_M = (10.0, 40.0)  # chord lengths a turn is measured over: a corner, a U-turn [m]
_HALF = math.tan(math.radians(90.0 - MAX_TURN_DEG / 2))  # tan of the chords' angle at the bound
UTURN_GAP_M = 2 * _HALF * TURN_SPANS_M[1] / (1 + _HALF)  # widest crossover the 40 m test catches (29 m) [m]
JUNCTION_TURN_DEG = 30.0  # a heading change above this at a junction is a turn, not straight on [deg]
EXPLORE_LENGTH_M = 1000.0  # default length of an explored route [m]
EXPLORE_LENGTH_RANGE_M = (200.0, 5000.0)  # allowed route.length_m [m]
EXPLORE_TOLERANCE = 0.25  # a loop within this fraction of the target length is on target (no note)
EXPLORE_CLOSE_ENOUGH = 0.1  # the loop search stops deepening once its best is this close
EXPLORE_LONGEST = 1.6  # loops longer than this times the target are not searched
EXPLORE_RADIUS_M = 700.0  # explore junctions within max(this, 0.6 x target) of the centre [m]
EXPLORE_SEEDS = 16  # the widest chains nearest the centre start the search
EXPLORE_SEED_NEAR_M = 300.0  # "nearest": within this of the distance of the nearest chain [m]
EXPLORE_MAX_TURNS = 12  # junction turns an open path may have; a loop: half this per half, plus 2
EXPLORE_BUDGET = 250000  # arcs appended or halves joined at most, over the whole search
EXPLORE_BUDGET_S = 2.0  # ... or seconds spent at most, all searches together [s]
EXPLORE_LOOP_SHARE = 0.65  # the share of those seconds the loop search may use
EXPLORE_CHECKS = 30  # best candidates resampled and turn-checked at most
EXPLORE_MIN_ROUNDNESS = 0.02  # enclosed area / length^2 below this is a thin loop (a square: 0.0625)
WIDE_ROAD_M = 12.0  # a two-way primary's default width: roads this wide score as through roads [m]
MINOR_CLASSES = frozenset({"service", "living_street", "track", "road"})  # parking aisles, driveways
# the score of a candidate (lower is better), in units of "one target length off":
TURN_COST = 0.03  # per junction turn: a 1 km block loop (4 turns) costs 0.12
WIDTH_COST = 0.5  # times the share by which the mean width falls short of WIDE_ROAD_M
MINOR_COST = 0.5  # times the share of length on MINOR_CLASSES
THIN_COST = 1.0  # a thin loop: out along one road and back along its neighbour


def _wrap_deg(a):
    return np.abs((np.asarray(a) + 180.0) % 360.0 - 180.0)


def route_turns_deg(xy, closed: bool, span_m: float) -> np.ndarray:
    """(n,) heading change at each point of a polyline between the chords from the point span_m behind
    and to the point span_m ahead [deg]; 0 on an open line where a chord would run off an end."""
    xy = np.asarray(xy, dtype=np.float64)[:, :2]
    pts = np.vstack([xy, xy[:1]]) if closed else xy
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    here, total = s[: len(xy)], s[-1]
    if total <= 0.0:
        return np.zeros(len(xy))

    def at(q):
        q = np.mod(q, total) if closed else q
        return np.stack([np.interp(q, s, pts[:, 0]), np.interp(q, s, pts[:, 1])], 1)

    back, ahead = xy - at(here - span_m), at(here + span_m) - xy
    turn = _wrap_deg(np.degrees(np.arctan2(ahead[:, 1], ahead[:, 0]) - np.arctan2(back[:, 1], back[:, 0])))
    if not closed:
        turn[(here < span_m) | (here > total - span_m)] = 0.0
    return turn


def max_turn_deg(xy, closed: bool) -> float:
    """The sharpest turn of a route over TURN_SPANS_M [deg] (0 for a route shorter than a span)."""
    return max((float(route_turns_deg(xy, closed, span).max()) for span in TURN_SPANS_M), default=0.0)


def _heading_deg(p, span_m: float) -> float:
    """Heading of the chord from p[0] to the point span_m along the polyline p [(x, y)] [deg]."""
    x0, y0 = p[0]
    done = 0.0
    for (xa, ya), (xb, yb) in zip(p[:-1], p[1:]):
        step = math.hypot(xb - xa, yb - ya)
        if done + step >= span_m and step > 0.0:
            f = (span_m - done) / step
            return math.degrees(math.atan2(ya + f * (yb - ya) - y0, xa + f * (xb - xa) - x0))
        done += step
    return math.degrees(math.atan2(p[-1][1] - y0, p[-1][0] - x0))


class _Arcs:
    """The junction-to-junction chains near the centre as directed arcs 2c (forward) and 2c + 1.

    Per arc: ends, length, width x length, minor length, twice its shoelace area, the headings
    leaving and entering over TURN_SPANS_M[0] and whether one-way directions allow it; whether a
    chain's own bends are drivable is worked out when the search first reaches it, so the cost
    follows the search, not the map. Walks are grown only along allowed arcs; `back` is the same
    arcs for walks that are reversed into the route (arc i usable when i ^ 1 is allowed).
    """

    def __init__(self, g: nx.Graph, index: WayIndex, nodes: list, xy: np.ndarray, centre: np.ndarray, radius_m: float):
        inside = set(np.asarray(nodes)[np.linalg.norm(xy - centre, axis=1) <= radius_m].tolist())
        self.g, self.chains = g, []
        seen = set()
        # chains from the junctions inside (ending anywhere), then from a bend of each chain that
        # passes through with no junction inside, or of a ring with none at all
        starts = [n for n in inside if g.degree(n) != 2]
        for u in starts + [n for n in inside if g.degree(n) == 2]:
            for first in g.neighbors(u):
                if (u, first) in seen:
                    continue
                path, prev, cur = [u, first], u, first
                while g.degree(cur) == 2 and cur != u:
                    prev, cur = cur, next(n for n in g.neighbors(cur) if n != prev)
                    path.append(cur)
                for a, b in zip(path[:-1], path[1:]):
                    seen.add((a, b))
                    seen.add((b, a))
                self.chains.append(path)
        self.u, self.v, self.len, self.wl, self.minor, self.area2 = [], [], [], [], [], []
        self.h_out, self.h_in, self.allowed = [], [], []
        span = TURN_SPANS_M[0]
        for path in self.chains:  # arc 2c runs path[0] -> path[-1], arc 2c + 1 back
            p = [tuple(g.nodes[n]["xy"]) for n in path]
            edges = [g.edges[a, b] for a, b in zip(path[:-1], path[1:])]
            length = sum(e["length"] for e in edges)
            wl = sum(e["length"] * e["width"] for e in edges)
            minor = sum(e["length"] for e in edges if index.ways[e["way"]].highway in MINOR_CLASSES)
            area2 = sum(xa * yb - xb * ya for (xa, ya), (xb, yb) in zip(p[:-1], p[1:]))
            h0, h1 = _heading_deg(p, span), _heading_deg(p[::-1], span) + 180.0
            self.u += [path[0], path[-1]]
            self.v += [path[-1], path[0]]
            self.len += [length, length]
            self.wl += [wl, wl]
            self.minor += [minor, minor]
            self.area2 += [area2, -area2]
            self.h_out += [h0, h1 + 180.0]
            self.h_in += [h1, h0 + 180.0]
            self.allowed += [
                all(drivable(e, a, b) for e, a, b in zip(edges, path[:-1], path[1:])),
                all(drivable(e, b, a) for e, a, b in zip(edges, path[:-1], path[1:])),
            ]
        self.out_all: dict = {}  # node -> arcs leaving it, allowed or not
        for i, a in enumerate(self.u):
            if self.u[i] != self.v[i]:
                self.out_all.setdefault(a, []).append(i)
        self.out = {a: [i for i in arcs if self.allowed[i]] for a, arcs in self.out_all.items()}
        self.has_oneway = not all(self.allowed)
        self._ok: dict[int, bool] = {}
        self._succ: dict[int, list] = {}

    @cached_property
    def back(self) -> "_Arcs":
        """These arcs for walks driven in reverse: arc i may be walked when arc i ^ 1 is allowed."""
        m = copy.copy(self)
        m.allowed = [self.allowed[i ^ 1] for i in range(len(self.allowed))]
        m.out = {a: [i for i in arcs if m.allowed[i]] for a, arcs in self.out_all.items()}
        m._succ = {}
        return m

    def xy(self, c: int) -> np.ndarray:
        """(n, 2) chain c's node positions [m]."""
        return np.array([self.g.nodes[n]["xy"] for n in self.chains[c]], dtype=np.float64)

    def distances(self, centre: np.ndarray) -> np.ndarray:
        """(n_chains,) distance from centre to each chain [m], over all segments at once."""
        a, b, owner = [], [], []
        for c, path in enumerate(self.chains):
            for m, n in zip(path[:-1], path[1:]):
                a.append(self.g.nodes[m]["xy"])
                b.append(self.g.nodes[n]["xy"])
                owner.append(c)
        if not owner:
            return np.zeros(0)
        a, d = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64) - np.asarray(a)
        t = np.clip(np.einsum("ij,ij->i", centre - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-12), 0, 1)
        out = np.full(len(self.chains), np.inf)
        np.minimum.at(out, np.asarray(owner), np.linalg.norm(a + t[:, None] * d - centre, axis=1))
        return out

    def ok(self, i: int) -> bool:
        """Whether arc i's own bends (away from its ends) are drivable."""
        c = i >> 1
        if c not in self._ok:
            self._ok[c] = len(self.chains[c]) < 3 or max_turn_deg(self.xy(c), False) <= MAX_TURN_DEG
        return self._ok[c]

    def turn(self, i: int, j: int) -> float:
        return float(_wrap_deg(self.h_out[j] - self.h_in[i]))

    def succ(self, i: int) -> list:
        """[(arc, turn [deg])] drivable after arc i: straight on first, then the widest."""
        if i not in self._succ:
            nxt = [(j, self.turn(i, j)) for j in self.out.get(self.v[i], []) if j >> 1 != i >> 1]
            nxt = [(j, t) for j, t in nxt if t <= MAX_TURN_DEG and self.ok(j)]
            nxt.sort(key=lambda jt: (jt[1] > JUNCTION_TURN_DEG, -self.wl[jt[0]] / max(self.len[jt[0]], 1e-9)))
            self._succ[i] = nxt
        return self._succ[i]

    def joins(self, p, i: int, j: int) -> bool:
        """Whether j may follow i (which followed p, or None): no sharp turn, no U-turn through a
        connector shorter than UTURN_GAP_M."""
        if self.turn(i, j) > MAX_TURN_DEG:
            return False
        return p is None or self.len[i] >= UTURN_GAP_M or self.turn(p, j) <= MAX_TURN_DEG

    def nodes(self, arcs) -> list:
        """OSM node path of an arc walk."""
        out = []
        for i in arcs:
            path = self.chains[i >> 1] if i % 2 == 0 else self.chains[i >> 1][::-1]
            out.extend(path[(1 if out else 0) :])
        return out


def _score(length, wl, minor, n_turns, target, closed=True) -> float:
    """Lower is better, in target lengths off: off target (doubly beyond EXPLORE_TOLERANCE; an open
    path only for falling short), junction turns, roads narrower than WIDE_ROAD_M, minor roads."""
    off = abs(length / target - 1.0) if closed else max(0.0, 1.0 - length / target)
    width = wl / max(length, 1e-9)
    return (
        off
        + 2.0 * max(off - EXPLORE_TOLERANCE, 0.0)
        + TURN_COST * n_turns
        + WIDTH_COST * max(0.0, 1.0 - width / WIDE_ROAD_M)
        + MINOR_COST * minor / max(length, 1e-9)
    )


def _paths_from(
    arcs: _Arcs, seed: int, target: float, max_turns: int, steps: int, deadline: float, found: dict, visited0=()
) -> tuple[int, bool]:
    """Open paths starting with arc `seed`, up to the target length, with at most max_turns junction
    turns, no sharp turn and no junction twice (nor one of visited0), into `found` {chains: (score,
    arcs)}. Returns the steps (arcs appended) used and whether the turn limit cut a path."""
    path = [seed]
    visited = set(visited0) | {arcs.u[seed], arcs.v[seed]}
    sums = [(arcs.len[seed], arcs.wl[seed], arcs.minor[seed], 0)]
    stack = [iter(arcs.succ(seed))]
    used, capped = 0, False
    found.setdefault(frozenset([seed >> 1]), (_score(*sums[0][:3], 0, target, closed=False), (seed,)))
    while stack and used < steps:
        if used % 256 == 0 and time.perf_counter() > deadline:
            break
        step = next(stack[-1], None)
        if step is None:
            stack.pop()
            visited.discard(arcs.v[path.pop()])
            sums.pop()
            continue
        j, t = step
        length, wl, minor, turns = sums[-1]
        turns += t > JUNCTION_TURN_DEG
        if turns > max_turns:
            capped = True
            continue
        w = arcs.v[j]
        if w in visited or not arcs.joins(path[-2] if len(path) > 1 else None, path[-1], j):
            continue
        used += 1
        row = (length + arcs.len[j], wl + arcs.wl[j], minor + arcs.minor[j], turns)
        key = frozenset(a >> 1 for a in path + [j])
        score = _score(*row[:3], turns, target, closed=False)
        if key not in found or score < found[key][0]:
            found[key] = (score, tuple(path + [j]))
        if row[0] < target:
            path.append(j)
            visited.add(w)
            sums.append(row)
            stack.append(iter(arcs.succ(j)))
    return used, capped or bool(stack)


def _find_paths(arcs: _Arcs, seeds, target: float, steps: int, deadline: float, found: dict, visited0=()) -> None:
    """_paths_from every seed allowing 0, 1, 2, ... junction turns, until the steps or the time run
    out or the turn limit cut no path: paths with the fewest turns come first, from every seed."""
    for max_turns in range(EXPLORE_MAX_TURNS + 1):
        cut = False
        for s in seeds:
            used, capped = _paths_from(arcs, s, target, max_turns, steps, deadline, found, visited0)
            steps -= used
            cut |= capped
            if steps <= 0 or time.perf_counter() > deadline:
                return
        if not cut:
            return


def _halves(
    arcs: _Arcs, firsts, u0, max_turns: int, max_len: float, hi: float, dist_back: dict, steps: int, deadline: float
) -> tuple[list, int]:
    """Every walk from u0 starting with an arc of `firsts`, with at most max_turns junction turns, no
    sharp turn and no junction twice (u0 only at its start), extended while shorter than max_len
    and able to get back to u0 within hi: [(end, length, turns, wl, minor, area2, arcs, junctions
    passed between u0 and the end)], and the steps (arcs appended) used."""
    out, used = [], 0
    for a in firsts:
        if used >= steps or time.perf_counter() > deadline:
            break
        path, visited = [a], {u0, arcs.v[a]}
        sums = [(arcs.len[a], 0, arcs.wl[a], arcs.minor[a], arcs.area2[a])]
        out.append((arcs.v[a], *sums[0], (a,), frozenset()))
        stack = [iter(arcs.succ(a))] if sums[0][0] < max_len else []
        while stack and used < steps:
            if used % 256 == 0 and time.perf_counter() > deadline:
                break
            step = next(stack[-1], None)
            if step is None:
                stack.pop()
                visited.discard(arcs.v[path.pop()])
                sums.pop()
                continue
            j, t = step
            length, turns, wl, minor, area2 = sums[-1]
            turns += t > JUNCTION_TURN_DEG
            w = arcs.v[j]
            length += arcs.len[j]
            if (
                turns > max_turns
                or w in visited
                or length + dist_back.get(w, math.inf) > hi
                or not arcs.joins(path[-2] if len(path) > 1 else None, path[-1], j)
            ):
                continue
            used += 1
            row = (length, turns, wl + arcs.wl[j], minor + arcs.minor[j], area2 + arcs.area2[j])
            out.append((w, *row, tuple(path) + (j,), frozenset(visited) - {u0}))
            if length < max_len:
                path.append(j)
                visited.add(w)
                sums.append(row)
                stack.append(iter(arcs.succ(j)))
    return out, used


def _loops_through(
    arcs: _Arcs, seed: int, target: float, max_turns: int, dist_back: dict, steps: int, deadline: float, found: dict
) -> int:
    """Loops that start with arc `seed`, met in the middle: a walk out from the seed and a walk out
    of the seed's start the other way (driven backwards), each with at most max_turns junction
    turns, joined where they end at one junction and share no other; into `found` {chains: (score,
    arcs)}. Returns the steps used. Meeting in the middle keeps a 4-turn block loop in a dense grid
    within reach: a single walk would have to try every 3-turn walk first."""
    u0, hi = arcs.u[seed], EXPLORE_LONGEST * target
    outs, used = _halves(arcs, [seed], u0, max_turns, 0.5 * hi, hi, dist_back, steps, deadline)
    back = arcs.back  # the back half is walked out of u0, then driven reversed
    firsts = [
        r for r in back.out.get(u0, []) if r >> 1 != seed >> 1 and arcs.ok(r) and arcs.turn(r ^ 1, seed) <= MAX_TURN_DEG
    ]
    backs, more = _halves(back, firsts, u0, max_turns, 0.5 * hi, hi, dist_back, steps - used, deadline)
    used += more
    by_end: dict = {}
    for b in backs:
        by_end.setdefault(b[0], []).append(b)
    for m, l_f, t_f, wl_f, mi_f, a_f, w_f, j_f in outs:
        if used >= steps or time.perf_counter() > deadline:
            break
        for _, l_b, t_b, wl_b, mi_b, a_b, w_b, j_b in by_end.get(m, ()):
            used += 1
            length = l_f + l_b
            if length > hi or not j_f.isdisjoint(j_b):  # they may share only u0 and m
                continue
            f, rb, rr = w_f[-1], w_b[-1] ^ 1, w_b[0] ^ 1  # rb leaves m, rr enters u0
            after_rb = w_b[-2] ^ 1 if len(w_b) > 1 else seed
            before_rr = w_b[1] ^ 1 if len(w_b) > 1 else f
            if not (
                f >> 1 != rb >> 1
                and arcs.joins(w_f[-2] if len(w_f) > 1 else rr, f, rb)
                and arcs.joins(f, rb, after_rb)
                and arcs.joins(before_rr, rr, seed)
                and arcs.joins(rr, seed, w_f[1] if len(w_f) > 1 else rb)
            ):
                continue
            turns = t_f + t_b + (arcs.turn(f, rb) > JUNCTION_TURN_DEG) + (arcs.turn(rr, seed) > JUNCTION_TURN_DEG)
            walk = w_f + tuple(i ^ 1 for i in reversed(w_b))
            key = frozenset(i >> 1 for i in walk)
            thin = 0.5 * abs(a_f - a_b) < EXPLORE_MIN_ROUNDNESS * length**2
            score = _score(length, wl_f + wl_b, mi_f + mi_b, turns, target) + THIN_COST * thin
            if key not in found or score < found[key][0]:
                found[key] = (score, walk)
    return used


def _find_loops(arcs: _Arcs, seeds, target: float, steps: int, deadline: float, found: dict) -> None:
    """_loops_through every seed allowing 0, 1, 2, ... junction turns per half, sharing the steps
    out evenly, until they or the time run out or the best loop so far is within EXPLORE_CLOSE_ENOUGH
    of the target: the loops with the fewest turns come first, from every seed."""
    jg = nx.Graph()  # junctions, joined by their shortest chain: distances back to a seed's start
    for i in range(0, len(arcs.u), 2):
        a, b = arcs.u[i], arcs.v[i]
        if a != b and (not jg.has_edge(a, b) or jg.edges[a, b]["length"] > arcs.len[i]):
            jg.add_edge(a, b, length=arcs.len[i])
    backs: dict = {}
    for max_turns in range(EXPLORE_MAX_TURNS // 2 + 1):
        for n, s in enumerate(seeds):
            if time.perf_counter() > deadline:
                return
            if s not in backs:
                backs[s] = nx.single_source_dijkstra_path_length(
                    jg, arcs.u[s], cutoff=EXPLORE_LONGEST * target, weight="length"
                )
            steps -= _loops_through(arcs, s, target, max_turns, backs[s], steps // (len(seeds) - n), deadline, found)
        best = min(found.values(), default=None)
        if (
            steps <= 0
            or time.perf_counter() > deadline
            or best is not None
            and abs(sum(arcs.len[i] for i in best[1]) / target - 1.0) <= EXPLORE_CLOSE_ENOUGH
        ):
            return


def _route_of(index, g, arcs: _Arcs, walk, closed: bool, spacing_m: float, z_of) -> Route:
    nodes = arcs.nodes(walk)
    points = _path_points(index, g, nodes, z_of)
    return _finish(points[:-1] if closed else trim_dead_ends(points, g, nodes), spacing_m, closed)


def _first_drivable(index, g, arcs, found: dict, closed: bool, spacing_m, z_of, accept=None) -> Route | None:
    """The best-scoring candidate whose resampled route has no turn above MAX_TURN_DEG and that
    `accept` (the builder's route check, when given) passes."""
    for _, walk in sorted(found.values())[:EXPLORE_CHECKS]:
        rt = _route_of(index, g, arcs, walk, closed, spacing_m, z_of)
        if max_turn_deg(rt.waypoints, closed) <= MAX_TURN_DEG and (accept is None or accept(rt)):
            return rt
    return None


def explore_route(
    roadmap: RoadMap,
    spacing_m: float = 10.0,
    *,
    length_m: float = EXPLORE_LENGTH_M,
    centre=None,
    z_of=_flat,
    index: WayIndex | None = None,
    graph: nx.Graph | None = None,
    accept=None,
) -> Route:
    """A route a car can drive near the centre: the best loop of about length_m with no turn above
    MAX_TURN_DEG, on wide roads with few junction turns; else the best open path, saying so in `note`.
    accept: Route -> bool, the builder's route check (`route_check`); a candidate it fails is skipped.

    Loops are met in the middle from the widest chains nearest the centre, open paths walked
    depth-first from them, all within EXPLORE_RADIUS_M (or 0.6 x length_m) of the centre;
    EXPLORE_BUDGET steps and EXPLORE_BUDGET_S seconds bound the cost on any map.
    """
    lo, hi = EXPLORE_LENGTH_RANGE_M
    if not lo <= length_m <= hi:
        raise ScenarioError(
            f"expected a length from {lo:.0f} to {hi:.0f} m, got {length_m!r}",
            file=roadmap.source,
            key="route.length_m",
        )
    index = index or WayIndex(roadmap)
    g = graph or road_graph(index)
    if g.number_of_edges() == 0:
        raise ScenarioError("no drivable road to explore", file=roadmap.source, key="route")
    nodes = list(g)
    xy = np.array([g.nodes[n]["xy"] for n in nodes])
    centre = np.asarray(centre if centre is not None else 0.5 * (xy.min(0) + xy.max(0)), dtype=np.float64)
    t0 = time.perf_counter()
    # the region is centred on the road nearest the centre, which may lie in a gap between roads
    hub = xy[int(np.argmin(np.linalg.norm(xy - centre, axis=1)))]
    arcs = _Arcs(g, index, nodes, xy, hub, max(EXPLORE_RADIUS_M, 0.6 * length_m))
    n_chains = len(arcs.chains)
    dist = arcs.distances(centre)
    closest = float(dist.min()) if n_chains else 0.0
    near = [
        c
        for c in np.flatnonzero(dist <= closest + EXPLORE_SEED_NEAR_M).tolist()
        if arcs.ok(2 * c) and (arcs.allowed[2 * c] or arcs.allowed[2 * c + 1])
    ]
    near.sort(key=lambda c: (-round(arcs.wl[2 * c] / max(arcs.len[2 * c], 1e-9), 1), dist[c]))
    # a loop through a chain runs along it one way or the other: forward seeds find every loop, unless
    # one-way arcs allow some loops only one way round; then each allowed direction seeds
    seeds = [
        i
        for c in near[:EXPLORE_SEEDS]
        if arcs.u[2 * c] != arcs.v[2 * c]
        for i in ((2 * c, 2 * c + 1) if arcs.has_oneway else (2 * c,))
        if arcs.allowed[i]
    ]

    loops: dict = {}
    for c in near:  # a ring off one junction is a loop by itself
        i = 2 * c if arcs.allowed[2 * c] else 2 * c + 1
        if arcs.u[i] == arcs.v[i] and arcs.turn(i, i) <= MAX_TURN_DEG:
            thin = 0.5 * abs(arcs.area2[i]) < EXPLORE_MIN_ROUNDNESS * arcs.len[i] ** 2
            loops[frozenset([c])] = (
                _score(arcs.len[i], arcs.wl[i], arcs.minor[i], 0, length_m) + THIN_COST * thin,
                (i,),
            )
    _find_loops(arcs, seeds, length_m, EXPLORE_BUDGET, t0 + EXPLORE_LOOP_SHARE * EXPLORE_BUDGET_S, loops)
    loop = _first_drivable(index, g, arcs, loops, True, spacing_m, z_of, accept)
    if loop is not None and abs(loop.length_m / length_m - 1.0) <= EXPLORE_TOLERANCE:
        return loop
    off_target = loop and replace(
        loop, note=f"no drivable loop of about {length_m:.0f} m near the centre; using a loop of {loop.length_m:.0f} m"
    )
    if loop is not None and loop.length_m >= 0.5 * length_m:
        return off_target

    # no loop, or only short ones: the best open path, grown from the seeds, then back from its start
    paths: dict = {}
    t_end = t0 + EXPLORE_BUDGET_S
    _find_paths(
        arcs,
        [i for i in dict.fromkeys(seeds + [i ^ 1 for i in seeds]) if arcs.allowed[i]],
        length_m,
        EXPLORE_BUDGET // 2,
        max(t_end - 0.5 * (t_end - time.perf_counter()), time.perf_counter() + 0.1),
        paths,
    )
    best = min(paths.values(), default=None)
    if best is not None and sum(arcs.len[i] for i in best[1]) < length_m:
        walk, back_paths = best[1], {}
        start = walk[0] ^ 1  # the first arc reversed: walks from it extend the path backwards
        _find_paths(
            arcs.back,
            [start],
            length_m - sum(arcs.len[i] for i in walk) + arcs.len[start],
            EXPLORE_BUDGET // 4,
            max(t_end, time.perf_counter() + 0.1),
            back_paths,
            visited0=arcs.nodes(walk),
        )
        ext = min(back_paths.values(), default=(0.0, (start,)))[1]
        longer = tuple(i ^ 1 for i in reversed(ext[1:])) + tuple(walk)
        paths[frozenset(i >> 1 for i in longer)] = (best[0] - 1.0, longer)  # checked first
    path = _first_drivable(index, g, arcs, paths, False, spacing_m, z_of, accept)
    if path is not None and (loop is None or path.length_m > loop.length_m):
        why = "found" if loop is None else f"longer than {loop.length_m:.0f} m"
        return replace(
            path, note=f"no drivable loop {why} near the centre; using an open path of {path.length_m:.0f} m"
        )
    if off_target:
        return off_target
    # every path near the centre turns sharply somewhere: the longest shortest path (double sweep)
    start = min(g, key=lambda n: float(np.linalg.norm(g.nodes[n]["xy"] - centre)))
    dg = directed(g)
    far = nx.single_source_dijkstra_path_length(dg, start, weight="length")
    a = max(far, key=far.get)
    dist_a, sweep = nx.single_source_dijkstra(dg, a, weight="length")
    b = max(dist_a, key=dist_a.get)
    if a == b:
        raise ScenarioError("the road network near the centre has no path to drive", file=roadmap.source, key="route")
    rt = _finish(trim_dead_ends(_path_points(index, g, sweep[b], z_of), g, sweep[b]), spacing_m, False)
    return replace(
        rt,
        note=f"no loop or path without sharp turns near the centre; using an open path of "
        f"{rt.length_m:.0f} m that turns by up to {max_turn_deg(rt.waypoints, False):.0f} degrees",
    )


SPAWN_STRAIGHT_M = 20.0  # an auto spawn needs the route nearly straight this far either side [m]
SPAWN_MAX_BEND_DEG = 10.0  # ... every route segment there within this of the spawn heading [deg]


def route_bends_deg(waypoints: np.ndarray, closed: bool, within_m: float = SPAWN_STRAIGHT_M) -> np.ndarray:
    """(n,) per waypoint: the largest heading difference between its segment and any segment whose
    middle lies within within_m along the route [deg] (an open route's last point uses its last segment)."""
    wp = np.asarray(waypoints, dtype=np.float64)[:, :2]
    seg = (np.roll(wp, -1, axis=0) - wp) if closed else np.diff(wp, axis=0)
    heading = np.degrees(np.arctan2(seg[:, 1], seg[:, 0]))
    gap = np.linalg.norm(seg, axis=1)
    s = np.concatenate([[0.0], np.cumsum(gap)])
    total, mid = s[-1], s[:-1] + 0.5 * gap
    own = np.minimum(np.arange(len(wp)), len(seg) - 1)
    bend = np.zeros(len(wp))
    reach = int(np.ceil(within_m / max(float(gap.min()), 1e-9))) + 1
    for k in range(-reach, reach + 1):
        j = own + k
        if closed:
            j %= len(seg)
            d = np.abs(mid[j] - s[: len(wp)])
            d = np.minimum(d, total - d)
        else:
            ok = (j >= 0) & (j < len(seg))
            j = np.clip(j, 0, len(seg) - 1)
            d = np.where(ok, np.abs(mid[j] - s[: len(wp)]), np.inf)
        bend = np.maximum(bend, np.where(d <= within_m, _wrap_deg(heading[j] - heading[own]), 0.0))
    return bend


def auto_spawn(
    roadmap: RoadMap,
    *,
    route: Route | None = None,
    centre=None,
    z_of=_flat,
    index: WayIndex | None = None,
    near_m: float = 300.0,
) -> np.ndarray:
    """(1, 4) spawn x, y, z, heading: on the widest road among those nearest the centre.

    "Nearest" means within near_m of the nearest road's distance. With a route the spawn sits on a
    route waypoint heading along the route, where it runs straight for SPAWN_STRAIGHT_M either side
    (a car started in a corner meets a wall before it learns to steer); else on the straightest.
    """
    index = index or WayIndex(roadmap)
    if centre is None:
        allxy = np.vstack([w.xy for w in index.ways])
        centre = 0.5 * (allxy.min(0) + allxy.max(0))
    centre = np.asarray(centre, dtype=np.float64)
    if route is not None:
        wp = route.waypoints
        d = np.linalg.norm(wp[:, :2] - centre, axis=1)
        width = np.array([index.ways[index.nearest(p)[0]].width_m for p in wp[:, :2]])
        bend = route_bends_deg(wp, route.closed) if len(wp) > 1 else np.zeros(1)
        straight = np.flatnonzero(bend <= SPAWN_MAX_BEND_DEG)
        if len(straight):
            cand = straight[d[straight] <= d[straight].min() + near_m]
            k = int(min(cand, key=lambda i: (-width[i], d[i])))
        else:
            k = int(min(range(len(wp)), key=lambda i: (bend[i], d[i])))
        nxt = wp[(k + 1) % len(wp)] if (route.closed or k + 1 < len(wp)) else 2 * wp[k] - wp[k - 1]
        heading = float(np.arctan2(nxt[1] - wp[k, 1], nxt[0] - wp[k, 0]))
        return np.array([[wp[k, 0], wp[k, 1], wp[k, 2], heading]])
    c = Point(*centre)
    d = np.array([ln.distance(c) for ln in index.lines])
    cand = np.flatnonzero(d <= d.min() + near_m)
    w = int(min(cand, key=lambda i: (-index.ways[i].width_m, d[i])))
    length = index.s_nodes[w][-1]
    s = float(np.clip(index.lines[w].project(c), min(1.0, length / 2), max(length - 1.0, length / 2)))
    p0, p1 = index.point_at(w, [s - 0.5, s + 0.5])
    heading = float(np.arctan2(p1[1] - p0[1], p1[0] - p0[0]))
    p = index.point_at(w, s)[0]
    return np.array([[p[0], p[1], float(np.asarray(z_of(w, np.array([s])))[0]), heading]])


__all__ = [
    "explore_route",
    "auto_spawn",
    "route_turns_deg",
    "max_turn_deg",
    "route_bends_deg",
    "MAX_TURN_DEG",
    "TURN_SPANS_M",
    "EXPLORE_LENGTH_M",
    "EXPLORE_LENGTH_RANGE_M",
]
