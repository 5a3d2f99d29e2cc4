"""Generated training maps: road networks chained from blocks, as MetaDrive's block generator grows them.

`generate_roadmap(seed, params)` grows a `RoadMap` offline from one NumPy generator: a first straight,
then `params.blocks` blocks (straight, curve, T and X junction, roundabout, divided road, bridge), each
attached to an open socket (a road end with its heading) and kept only where its carriageways, grown
by MARGIN_M, keep clear of every road already there; a block that does not fit is tried again with
other random choices, TRIES times, then skipped. Open sockets are then joined in pairs, or into the
side of a road at a right angle, by Dubins connectors (arcs of CONNECTOR_RADII_M and straights), and
whatever still ends nowhere is trimmed back to its junction: a car can drive on from anywhere without
a U-turn, and the directed road graph is strongly connected (the largest component is kept).

Ways meet only at shared node ids; a one-way way's nodes run in its driving direction (right-hand
traffic: roundabouts run counter-clockwise, a divided road's forward carriageway is on the right).
Widths follow lanes (`width_rule="lanes"`); classes are never motorway or trunk, so the city builder
lifts nothing by itself: only a bridge block's deck (`layer=1`) is raised. `build_procedural` turns
the map into a `Scenario` with `city.build_city`. Imports numpy, shapely, networkx, `config.option`,
`errors` and `scenario.{core, roads, city}`; no Taichi.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass

import networkx as nx
import numpy as np
import shapely
from shapely.geometry import LineString, Point

from ..config import option
from ..errors import ScenarioError
from .city import RAMP_CLEARANCE_M, RAMP_M, build_city
from .core import Scenario
from .roads import RoadMap, Way

BLOCK_KINDS = ("straight", "curve", "t_junction", "x_junction", "roundabout", "divided", "bridge")
DEFAULT_MIX = (
    ("straight", 3.0),
    ("curve", 2.0),
    ("t_junction", 2.0),
    ("x_junction", 1.0),
    ("roundabout", 1.0),
    ("divided", 1.0),
    ("bridge", 1.0),
)
HIGHWAY_OF_LANES = {1: "residential", 2: "secondary", 3: "primary"}  # lanes per direction -> class
CREDITS = "taichi-ads procedural map (no map data)"

STEP_M = 2.0  # arcs, tapers and connectors carry a point at least this often [m]
MARGIN_M = 3.0  # a new road's kerb keeps at least this far from every other road's kerb [m]
ATTEMPTS = 3  # maps grown at most for one seed, should all of one be trimmed away (none of 1,020 test maps)
TRIES = 10  # placements tried per block (socket, kind and sizes drawn anew) before it is skipped
START_M = (40.0, 80.0)  # the first straight, both of its ends open [m]
STRAIGHT_M = (30.0, 150.0)  # a straight block's length [m]
CURVE_TURN_DEG = (30.0, 120.0)  # a curve block's heading change [deg]
CURVE_KERB_M = 4.0  # a curve's radius exceeds its half width by at least this (inner kerb radius) [m]
APPROACH_M = (20.0, 40.0)  # from a junction block's socket to its centre [m]
ARM_M = (30.0, 60.0)  # from a junction's centre (or a roundabout's ring) to the arm's open end [m]
RING_RADIUS_M = (15.0, 30.0)  # a roundabout's ring, on its centre line [m]
RING_ARMS = (3, 4)  # entries and exits of a roundabout, the one it is reached by included
RING_JITTER_DEG = 10.0  # the arms sit this far at most from an even spacing round the ring [deg]
RING_WIDE_ARMS_M = 22.0  # rings at least this large take two-lane arms [m]
DIVIDED_GAP_M = (6.0, 10.0)  # between a divided road's carriageway centre lines [m]
DIVIDED_MEDIAN_M = 2.0  # a carriageway is at most the gap less this wide: the median's width [m]
TAPER_M = (25.0, 35.0)  # a divided road's carriageways part (and meet) over this, a half cosine [m]
DIVIDED_M = (40.0, 120.0)  # a divided road's parallel stretch [m]
STUB_M = (20.0, 40.0)  # two-way road after a divided road or before and after a bridge [m]
# A deck ramps from its ground joint to LAYER_HEIGHT_M over RAMP_M (city.WayHeights), shortened only
# where the crossing road's kerb plus RAMP_CLEARANCE_M comes nearer; a joint 110 m or more from the
# crossing leaves the full ramp and a flat deck over a 21 m wide road crossing at 60 deg.
BRIDGE_CROSSING_M = (110.0, 130.0)  # along the deck from each ground joint to the crossing [m]
UNDER_M = (40.0, 80.0)  # the road under a bridge, from the crossing to each open end [m]
# the widest road under a deck (2 lanes of 5 m each way, at 60 deg) reaches 20.2 m along it from the crossing
assert BRIDGE_CROSSING_M[0] >= RAMP_M + 20.2 + RAMP_CLEARANCE_M
CLAIM_M = 30.0  # a block keeps clear of this much road ahead of every open socket, its own sockets too [m]
LEAD_M = 10.0  # a connector leaves its socket and meets a road straight for at least this [m]
CONNECTOR_RADII_M = (20.0, 35.0, 60.0)  # radii of a connector's arcs [m]
CONNECTOR_MAX_M = 20000.0  # longest connector: a map of straights alone is closed round its length [m]
CONNECTOR_MAX_TURN_DEG = 450.0  # a connector's arcs turn at most this much in all [deg]
JOIN_CLEAR_M = 25.0  # a connector meets a road's side at least this far from the road's ends [m]
JOIN_STEP_M = 10.0  # candidate meeting points along a road's side [m]
SIDE_NEAR_M = 300.0  # connectors to road sides are sought within this of the socket [m]
CHECKS = 600  # shortest candidate connectors examined per round
BATCH = 40  # ... drawn and queried this many at a time
HAIRPIN_DEG = 30.0  # two one-way ways leaving a node within this of each other end a road [deg]
SPLIT = " (split)"  # ends the name of each part of a way a connector joined into its side
WORDS = ("LSL", "RSR", "LSR", "RSL", "RLR", "LRL")  # Dubins words: turn left, right, go straight


def _pair(lo, hi, doc):
    return option((lo, hi), doc, lo=lo, hi=hi)


@dataclass(frozen=True)
class ProceduralParams:
    """How a generated map is grown; every range is inclusive."""

    blocks: int = option(8, "blocks chained after the first straight (1-40)", lo=1, hi=40)
    mix: tuple = option(
        DEFAULT_MIX,
        "relative weight of each block kind, each >= 0 and one above 0 "
        f"(kinds: {', '.join(BLOCK_KINDS)}; a kind left out weighs 0)",
        lo=0.0,
        hi=1e6,
    )
    lanes: tuple = option((1, 2), "fewest and most lanes per direction (1-3)", lo=1, hi=3)
    lane_width_m: float = option(3.5, "width of one lane [m] (2.5-5)", lo=2.5, hi=5.0)
    curve_radius_m: tuple = _pair(10.0, 200.0, "smallest and largest curve radius, on the centre line [m] (10-200)")
    junction_angle_deg: tuple = _pair(
        60.0, 120.0, "smallest and largest angle between a junction's side road and its through road [deg] (60-120)"
    )

    def __post_init__(self):
        """Ranges checked once here, so a map is only ever grown from valid parameters; keys are
        named as in a scenario file (`parse_params` adds the file)."""
        f = {x.name: x for x in dataclasses.fields(self)}

        def fail(key, message):
            raise ScenarioError(message, key=f"scenario.{key}")

        def within(name, v, key=None):
            m = f[name].metadata
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                fail(key or name, f"expected a number, got {v!r}; {m['doc']}")
            if not m["lo"] <= v <= m["hi"]:
                fail(key or name, f"{v!r} is out of range; {m['doc']}")

        if isinstance(self.blocks, bool) or not isinstance(self.blocks, int):
            fail("blocks", f"expected an integer, got {self.blocks!r}; {f['blocks'].metadata['doc']}")
        within("blocks", self.blocks)
        within("lane_width_m", self.lane_width_m)
        object.__setattr__(self, "lane_width_m", float(self.lane_width_m))
        for name in ("lanes", "curve_radius_m", "junction_angle_deg"):
            v = getattr(self, name)
            if not isinstance(v, (tuple, list)) or len(v) != 2:
                fail(name, f"expected [smallest, largest], got {v!r}; {f[name].metadata['doc']}")
            for x in v:
                within(name, x)
            if v[0] > v[1]:
                fail(name, f"the smallest {v[0]!r} exceeds the largest {v[1]!r}; {f[name].metadata['doc']}")
            if name == "lanes" and any(isinstance(x, float) and not x.is_integer() for x in v):
                fail(name, f"expected whole lane counts, got {v!r}")
            cast = int if name == "lanes" else float
            object.__setattr__(self, name, (cast(v[0]), cast(v[1])))
        mix = self.mix.items() if isinstance(self.mix, dict) else self.mix
        seen = {}
        for item in mix:
            if not (isinstance(item, (tuple, list)) and len(item) == 2):
                fail("mix", f"expected (kind, weight) pairs, got {item!r}")
            kind, w = item
            if kind not in BLOCK_KINDS:
                near = difflib.get_close_matches(str(kind), BLOCK_KINDS, n=1)
                hint = f" (did you mean '{near[0]}'?)" if near else ""
                fail(f"mix.{kind}", f"unknown block kind{hint}; allowed: {', '.join(BLOCK_KINDS)}")
            within("mix", w, f"mix.{kind}")
            seen[kind] = float(w)
        if not any(w > 0 for w in seen.values()):
            fail("mix", f"needs a weight above 0; {f['mix'].metadata['doc']}")
        object.__setattr__(self, "mix", tuple((k, seen.get(k, 0.0)) for k in BLOCK_KINDS))

    def weights(self) -> np.ndarray:
        """(len(BLOCK_KINDS),) f64 probability of each kind, in BLOCK_KINDS order."""
        w = np.array([dict(self.mix)[k] for k in BLOCK_KINDS], dtype=np.float64)
        return w / w.sum()

    def as_dict(self) -> dict:
        """The parameters as a scenario file writes them (JSON-able, for metadata)."""
        return {
            "blocks": self.blocks,
            "mix": dict(self.mix),
            "lanes": list(self.lanes),
            "lane_width_m": self.lane_width_m,
            "curve_radius_m": list(self.curve_radius_m),
            "junction_angle_deg": list(self.junction_angle_deg),
        }


# ---------------------------------------------------------------- geometry


def _unit(h: float) -> np.ndarray:
    return np.array([math.cos(h), math.sin(h)])


def _arc(p: np.ndarray, h: float, radius: float, turn: float) -> tuple[np.ndarray, float]:
    """((n, 2) points from p along an arc of radius [m] turning by turn [rad, + left], a point at
    least every STEP_M; the heading at its end [rad])."""
    side = 1.0 if turn > 0 else -1.0
    c = p + radius * _unit(h + side * math.pi / 2)
    n = max(2, int(math.ceil(abs(turn) * radius / STEP_M)))
    a = (h - side * math.pi / 2) + np.linspace(0.0, turn, n + 1)
    pts = c + radius * np.stack([np.cos(a), np.sin(a)], 1)
    pts[0] = p  # exactly the socket, which another way shares
    return pts, h + turn


def _mod2pi(a):
    return np.mod(a, 2 * np.pi)


def _dubins(q0: np.ndarray, q1: np.ndarray, radius: float) -> np.ndarray:
    """(n, 6, 3) lengths of the three segments of each Dubins word (WORDS) from poses q0 to q1 (n, 3)
    x, y [m], heading [rad]: arcs as turns [rad], the straight in radii; NaN where a word has no path.
    The standard closed forms (Shkel and Lumelsky 2001); `_dubins_points` checks each path's end."""
    dx, dy = q1[:, 0] - q0[:, 0], q1[:, 1] - q0[:, 1]
    d = np.hypot(dx, dy) / radius
    th = np.arctan2(dy, dx)
    a, b = _mod2pi(q0[:, 2] - th), _mod2pi(q1[:, 2] - th)
    sa, ca, sb, cb, cab = np.sin(a), np.cos(a), np.sin(b), np.cos(b), np.cos(a - b)
    out = np.full((len(d), 6, 3), np.nan)
    with np.errstate(invalid="ignore"):
        p2 = 2 + d * d - 2 * cab + 2 * d * (sa - sb)  # LSL
        t = np.arctan2(cb - ca, d + sa - sb)
        out[:, 0] = np.stack([_mod2pi(t - a), np.sqrt(p2), _mod2pi(b - t)], 1)
        p2 = 2 + d * d - 2 * cab + 2 * d * (sb - sa)  # RSR
        t = np.arctan2(ca - cb, d - sa + sb)
        out[:, 1] = np.stack([_mod2pi(a - t), np.sqrt(p2), _mod2pi(t - b)], 1)
        p = np.sqrt(-2 + d * d + 2 * cab + 2 * d * (sa + sb))  # LSR
        t = np.arctan2(-ca - cb, d + sa + sb) - np.arctan2(-2.0, p)
        out[:, 2] = np.stack([_mod2pi(t - a), p, _mod2pi(t - b)], 1)
        p = np.sqrt(-2 + d * d + 2 * cab - 2 * d * (sa + sb))  # RSL
        t = np.arctan2(ca + cb, d - sa - sb) - np.arctan2(2.0, p)
        out[:, 3] = np.stack([_mod2pi(a - t), p, _mod2pi(b - t)], 1)
        c = (6 - d * d + 2 * cab + 2 * d * (sa - sb)) / 8  # RLR
        p = _mod2pi(2 * np.pi - np.arccos(c))
        t = _mod2pi(a - np.arctan2(ca - cb, d - sa + sb) + p / 2)
        out[:, 4] = np.stack([t, p, _mod2pi(a - b - t + p)], 1)
        c = (6 - d * d + 2 * cab + 2 * d * (sb - sa)) / 8  # LRL
        p = _mod2pi(2 * np.pi - np.arccos(c))
        t = _mod2pi(-a - np.arctan2(ca - cb, d + sa - sb) + p / 2)
        out[:, 5] = np.stack([t, p, _mod2pi(b - a - t + p)], 1)
    return out


def _dubins_points(q0, q1, radius: float, word: int, seg) -> np.ndarray | None:
    """(n, 2) points of one Dubins path, or None when it does not end at q1 (a word without a path)."""
    p, h = np.asarray(q0[:2], dtype=np.float64), float(q0[2])
    out = [p[None]]
    for kind, t in zip(WORDS[word], seg):
        if t * radius < 1e-6:
            continue
        if kind == "S":
            p = p + t * radius * _unit(h)
            out.append(p[None])
        else:
            arc, h = _arc(p, h, radius, t if kind == "L" else -t)
            out.append(arc[1:])
            p = arc[-1]
    if np.linalg.norm(p - q1[:2]) > 1e-3 * radius + 1e-6 or abs(math.remainder(h - q1[2], 2 * math.pi)) > 1e-4:
        return None
    return np.vstack(out)


def _dedup(xy: np.ndarray, tol_m: float = 0.1) -> np.ndarray:
    """Points closer than tol_m to the one before dropped, both ends kept (other ways share them)."""
    keep = np.concatenate([[True], np.linalg.norm(np.diff(xy, axis=0), axis=1) >= tol_m])
    keep[-1] = True
    before = np.flatnonzero(keep[:-1])[-1]  # the point kept before the last
    if before > 0 and np.linalg.norm(xy[-1] - xy[before]) < tol_m:
        keep[before] = False
    return xy[keep]


# ---------------------------------------------------------------- the network being grown


@dataclass
class _Draft:
    """A way being grown: node ids and points are final; ids are renumbered at the end."""

    name: str
    node_ids: list
    xy: np.ndarray  # (n, 2) f64 [m]
    lanes: int  # per direction (a one-way way: in all)
    oneway: bool = False
    layer: int = 0
    bridge: bool = False


@dataclass(frozen=True)
class _Socket:
    """An open road end a block or connector may start from, heading out of the network."""

    node: int
    xy: np.ndarray  # (2,) f64 [m]
    heading_rad: float
    lanes: int


@dataclass
class _Block:
    """A block's new ways and the sockets it leaves open."""

    drafts: list
    sockets: list


class _Net:
    """The ways grown so far, their footprints (an STRtree, rebuilt after changes) and open sockets."""

    def __init__(self, params: ProceduralParams, rng: np.random.Generator):
        self.p, self.rng = params, rng
        self.ways: list[_Draft] = []
        self.sockets: list[_Socket] = []
        self.n_nodes = 0
        self._tree = None
        self._polys: list = []

    def node(self) -> int:
        self.n_nodes += 1
        return self.n_nodes

    def lanes(self, cap: int = 3) -> int:
        lo, hi = self.p.lanes
        return int(self.rng.integers(min(lo, cap), min(hi, cap) + 1))

    def half_m(self, lanes: int, oneway: bool) -> float:
        return 0.5 * lanes * self.p.lane_width_m * (1 if oneway else 2)

    def footprint(self, d: _Draft, grow_m: float = 0.0):
        return shapely.buffer(LineString(d.xy), self.half_m(d.lanes, d.oneway) + grow_m, cap_style="flat")

    @property
    def tree(self):
        if self._tree is None:
            self._polys = [self.footprint(d) for d in self.ways]
            self._tree = shapely.STRtree(self._polys)
        return self._tree

    def changed(self):
        self._tree = None

    def own(self, node: int, radius_m: float) -> dict:
        """{way index: [disc]} for the ways ending at node: a new road may touch them within the disc."""
        disc = Point(*self.node_xy(node)).buffer(radius_m)
        return {w: [disc] for w, d in enumerate(self.ways) if node in (d.node_ids[0], d.node_ids[-1])}

    def node_xy(self, node: int) -> np.ndarray:
        for d in self.ways:
            if d.node_ids[0] == node:
                return d.xy[0]
            if d.node_ids[-1] == node:
                return d.xy[-1]
        raise KeyError(node)

    def clear(self, geom, own: dict, lines=(), ends=()) -> bool:
        """Does geom (a grown footprint) keep off every road, except own ways inside their discs, and
        do the centre-lines `lines` meet own ways' centre-lines only at the shared points `ends`?"""
        if not self.ways:
            return True
        tree = self.tree
        for w in tree.query(geom, predicate="intersects").tolist():
            if w not in own or shapely.difference(geom, shapely.union_all(own[w])).intersects(self._polys[w]):
                return False
        ends = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
        for w in own:
            way = LineString(self.ways[w].xy)
            for line in lines:
                met = shapely.get_coordinates(shapely.intersection(line, way))
                if len(met) and (
                    not len(ends) or np.min(np.linalg.norm(met[:, None] - ends[None], axis=2), axis=1).max() > 0.01
                ):
                    return False
        return True

    def claim(self, s: _Socket):
        """The room a socket keeps ahead of it, so a connector or block can still leave it."""
        a = s.xy + 0.5 * _unit(s.heading_rad)  # clear of the way ending at the socket
        return shapely.buffer(
            LineString([a, s.xy + CLAIM_M * _unit(s.heading_rad)]),
            self.half_m(s.lanes, False) + MARGIN_M,
            cap_style="flat",
        )

    def grown(self, drafts) -> object:
        return shapely.union_all([self.footprint(d, MARGIN_M) for d in drafts])


# ---------------------------------------------------------------- blocks


def _straight(net: _Net, s: _Socket, k: int) -> _Block:
    rng, n = net.rng, net.lanes()
    end = s.xy + rng.uniform(*STRAIGHT_M) * _unit(s.heading_rad)
    e = net.node()
    return _Block(
        [_Draft(f"Block {k} straight", [s.node, e], np.array([s.xy, end]), n)], [_Socket(e, end, s.heading_rad, n)]
    )


def _curve(net: _Net, s: _Socket, k: int) -> _Block:
    rng, n = net.rng, net.lanes()
    r_lo, r_hi = net.p.curve_radius_m
    while n > 1 and net.half_m(n, False) + CURVE_KERB_M > r_hi:  # too wide to bend that tight
        n -= 1
    lo = min(max(r_lo, net.half_m(n, False) + CURVE_KERB_M), r_hi)
    radius = float(math.exp(rng.uniform(math.log(lo), math.log(r_hi))))  # log-uniform: 10-20 m as often as 100-200 m
    turn = math.radians(rng.uniform(*CURVE_TURN_DEG)) * (1 if rng.random() < 0.5 else -1)
    pts, h = _arc(s.xy, s.heading_rad, radius, turn)
    ids = [s.node] + [net.node() for _ in range(len(pts) - 1)]
    return _Block([_Draft(f"Block {k} curve", ids, pts, n)], [_Socket(ids[-1], pts[-1], h, n)])


def _junction(net: _Net, s: _Socket, k: int, kind: str, sides) -> _Block:
    """A through road with side roads leaving its centre to the left (+1) and/or right (-1); the
    approach is long enough that no side road's kerb reaches back to the socket."""
    rng, n = net.rng, net.lanes()
    h = s.heading_rad
    angles = [math.radians(rng.uniform(*net.p.junction_angle_deg)) for _ in sides]
    lanes = [net.lanes(cap=n) for _ in sides]
    behind = net.half_m(max(n, s.lanes), False)  # the wider of the road behind and the through road
    reach = max(
        net.half_m(m, False) / math.sin(a) + behind * abs(math.cos(a) / math.sin(a)) for a, m in zip(angles, lanes)
    )
    centre = s.xy + max(rng.uniform(*APPROACH_M), reach + MARGIN_M) * _unit(h)
    j = net.node()
    drafts = [_Draft(f"Block {k} {kind}", [s.node, j], np.array([s.xy, centre]), n)]
    socks = []
    arms = [(h, n, "")] + [(h + side * a, m, " side") for side, a, m in zip(sides, angles, lanes)]
    for ha, na, what in arms:
        end, e = centre + rng.uniform(*ARM_M) * _unit(ha), net.node()
        drafts.append(_Draft(f"Block {k} {kind}{what}", [j, e], np.array([centre, end]), na))
        socks.append(_Socket(e, end, ha, na))
    return _Block(drafts, socks)


def _t_junction(net, s, k):
    return _junction(net, s, k, "t_junction", [1 if net.rng.random() < 0.5 else -1])


def _x_junction(net, s, k):
    return _junction(net, s, k, "x_junction", [1, -1])


def _roundabout(net: _Net, s: _Socket, k: int) -> _Block:
    """A counter-clockwise ring of one-way ways between its arms, reached by a radial approach."""
    rng = net.rng
    radius = rng.uniform(*RING_RADIUS_M)
    m = int(rng.integers(RING_ARMS[0], RING_ARMS[1] + 1))
    n_ring, n_arm = net.lanes(cap=2), net.lanes(cap=2 if radius >= RING_WIDE_ARMS_M else 1)
    h = s.heading_rad
    c = s.xy + (rng.uniform(*APPROACH_M) + radius) * _unit(h)
    jitter = np.radians(rng.uniform(-RING_JITTER_DEG, RING_JITTER_DEG, m))
    jitter[0] = 0.0
    phi = (h + math.pi) + 2 * math.pi * np.arange(m) / m + jitter  # arm angles, counter-clockwise
    ids = [net.node() for _ in range(m)]
    at = [c + radius * _unit(a) for a in phi]
    drafts = [_Draft(f"Block {k} roundabout", [s.node, ids[0]], np.array([s.xy, at[0]]), n_arm)]
    socks = []
    for i in range(m):
        a0, a1 = phi[i], (phi[i + 1] if i + 1 < m else phi[0] + 2 * math.pi)
        a = np.linspace(a0, a1, max(2, int(math.ceil((a1 - a0) * radius / STEP_M))) + 1)
        pts = c + radius * np.stack([np.cos(a), np.sin(a)], 1)
        pts[0], pts[-1] = at[i], at[(i + 1) % m]
        inner = [net.node() for _ in range(len(pts) - 2)]
        drafts.append(
            _Draft(f"Block {k} roundabout ring", [ids[i], *inner, ids[(i + 1) % m]], pts, n_ring, oneway=True)
        )
    for i in range(1, m):
        end, e = at[i] + rng.uniform(*ARM_M) * _unit(phi[i]), net.node()
        drafts.append(_Draft(f"Block {k} roundabout arm", [ids[i], e], np.array([at[i], end]), n_arm))
        socks.append(_Socket(e, end, float(phi[i]), n_arm))
    return _Block(drafts, socks)


def _divided(net: _Net, s: _Socket, k: int) -> _Block:
    """Two one-way carriageways parting from the socket and meeting again by half-cosine tapers."""
    rng, h = net.rng, s.heading_rad
    gap = rng.uniform(*DIVIDED_GAP_M)
    fit = max(1, int((gap - DIVIDED_MEDIAN_M) // net.p.lane_width_m))  # lanes that leave a median
    n_cw = min(net.lanes(), fit)
    taper, mid = rng.uniform(*TAPER_M), rng.uniform(*DIVIDED_M)
    length = 2 * taper + mid
    t = np.linspace(0.0, length, int(math.ceil(length / STEP_M)) + 1)
    f = np.where(
        t < taper,
        0.5 * (1 - np.cos(np.pi * t / taper)),
        np.where(t > taper + mid, 0.5 * (1 - np.cos(np.pi * (length - t) / taper)), 1.0),
    )
    base = s.xy + t[:, None] * _unit(h)
    off = (0.5 * gap * f)[:, None] * _unit(h + math.pi / 2)
    right, left = base - off, base + off
    right[0] = left[0] = s.xy
    e = net.node()
    drafts = [
        _Draft(f"Block {k} divided", [s.node, *[net.node() for _ in t[2:]], e], right, n_cw, oneway=True),
        _Draft(f"Block {k} divided", [e, *[net.node() for _ in t[2:]], s.node], left[::-1], n_cw, oneway=True),
    ]
    n = net.lanes()
    end, o = base[-1] + rng.uniform(*STUB_M) * _unit(h), net.node()
    drafts.append(_Draft(f"Block {k} divided", [e, o], np.array([base[-1], end]), n))
    return _Block(drafts, [_Socket(o, end, h, n)])


def _bridge(net: _Net, s: _Socket, k: int) -> _Block:
    """A deck (layer 1) over a road of its own, joined to the ground far enough from the crossing for
    the city builder's ramps, with no node at the crossing."""
    rng, n, h = net.rng, net.lanes(), s.heading_rad
    u = _unit(h)
    b0 = s.xy + rng.uniform(*STUB_M) * u
    to_crossing = rng.uniform(*BRIDGE_CROSSING_M)
    b1 = b0 + 2 * to_crossing * u
    p2 = b1 + rng.uniform(*STUB_M) * u
    i0, i1, i2 = net.node(), net.node(), net.node()
    under_h = h + math.radians(rng.uniform(*net.p.junction_angle_deg)) * (1 if rng.random() < 0.5 else -1)
    crossing, nu = b0 + to_crossing * u, net.lanes(cap=2)
    ua = crossing - rng.uniform(*UNDER_M) * _unit(under_h)
    ub = crossing + rng.uniform(*UNDER_M) * _unit(under_h)
    ja, jb = net.node(), net.node()
    drafts = [
        _Draft(f"Block {k} bridge", [s.node, i0], np.array([s.xy, b0]), n),
        _Draft(f"Block {k} bridge deck", [i0, i1], np.array([b0, b1]), n, layer=1, bridge=True),
        _Draft(f"Block {k} bridge", [i1, i2], np.array([b1, p2]), n),
        _Draft(f"Block {k} bridge under-road", [ja, jb], np.array([ua, ub]), nu),
    ]
    return _Block(drafts, [_Socket(i2, p2, h, n), _Socket(ja, ua, under_h + math.pi, nu), _Socket(jb, ub, under_h, nu)])


BUILDERS = {
    "straight": _straight,
    "curve": _curve,
    "t_junction": _t_junction,
    "x_junction": _x_junction,
    "roundabout": _roundabout,
    "divided": _divided,
    "bridge": _bridge,
}
assert tuple(BUILDERS) == BLOCK_KINDS


def _start(net: _Net) -> None:
    """The first straight, both of its ends open."""
    rng, n = net.rng, net.lanes()
    h = rng.uniform(-math.pi, math.pi)
    a, b = np.zeros(2), rng.uniform(*START_M) * _unit(h)
    i, j = net.node(), net.node()
    net.ways.append(_Draft("Block 0 start", [i, j], np.array([a, b]), n))
    net.sockets += [_Socket(i, a, h + math.pi, n), _Socket(j, b, h, n)]


def _grow(net: _Net) -> None:
    """Attach params.blocks blocks at random sockets, each clear of the roads there and of the room
    ahead of every open socket, its own sockets' room clear too; a block that fits nowhere in TRIES
    draws is skipped."""
    rng, weights = net.rng, net.p.weights()
    for k in range(1, net.p.blocks + 1):
        for _ in range(TRIES if net.sockets else 0):
            i = int(rng.integers(len(net.sockets)))
            s = net.sockets[i]
            kind = BLOCK_KINDS[int(rng.choice(len(BLOCK_KINDS), p=weights))]
            block = BUILDERS[kind](net, s, k)
            half = max(net.half_m(d.lanes, d.oneway) for d in block.drafts)
            lines = [LineString(d.xy) for d in block.drafts]
            grown = net.grown(block.drafts)
            others = [net.claim(o) for o in net.sockets if o is not s]
            new = [net.claim(o) for o in block.sockets]
            if (
                net.clear(grown, net.own(s.node, half + MARGIN_M + 1.0), lines, [s.xy])
                and not any(shapely.intersects(grown, others))
                and all(net.clear(c, {}) and not any(shapely.intersects(c, others)) for c in new)
            ):
                net.ways += block.drafts
                net.changed()
                net.sockets[i : i + 1] = []
                net.sockets += block.sockets
                break


# ---------------------------------------------------------------- closing the network


def _candidates(q0: np.ndarray, q1: np.ndarray) -> list[tuple[float, int, float, int, np.ndarray]]:
    """[(length [m], row, radius [m], word, segments)] of the CHECKS shortest Dubins paths from q0[row]
    to q1[row] with CONNECTOR_RADII_M, no longer than CONNECTOR_MAX_M (ties: by row, radius, word)."""
    seg = np.stack([_dubins(q0, q1, r) for r in CONNECTOR_RADII_M])  # (n_radii, n, 6, 3)
    middle_turns = np.array([w[1] != "S" for w in WORDS])
    turns = seg[..., 0] + seg[..., 2] + np.where(middle_turns, seg[..., 1], 0.0)
    length = np.asarray(CONNECTOR_RADII_M)[:, None, None] * seg.sum(axis=3)
    ok = np.isfinite(length) & (length <= CONNECTOR_MAX_M) & (turns <= math.radians(CONNECTOR_MAX_TURN_DEG))
    r, row, word = np.nonzero(ok)
    order = np.lexsort((word, r, row, length[r, row, word]))[:CHECKS]
    return [
        (
            float(length[r[k], row[k], word[k]]),
            int(row[k]),
            CONNECTOR_RADII_M[r[k]],
            int(word[k]),
            seg[r[k], row[k], word[k]],
        )
        for k in order.tolist()
    ]


def _connector_line(a: np.ndarray, ha: float, b: np.ndarray, hb: float, lead_b: float, radius, word, seg):
    """(n, 2) points from a (leaving along ha) to b (arriving along hb), straight for LEAD_M after a
    and lead_b before b, or None."""
    q0 = np.array([*(a + LEAD_M * _unit(ha)), ha])
    q1 = np.array([*(b - lead_b * _unit(hb)), hb])
    mid = _dubins_points(q0, q1, radius, word, seg)
    if mid is None:
        return None
    return _dedup(np.vstack([a, mid, b]))


def _best_connector(net: _Net, cands: list, make) -> tuple | None:
    """The first of the sorted candidates whose connector make(candidate) -> (points, own discs,
    lanes, payload) or None is simple and keeps clear of the roads (apart from its own ways within
    their discs); drawn and bulk-queried BATCH at a time, at most CHECKS."""
    for lo in range(0, min(len(cands), CHECKS), BATCH):
        tries = [t for t in map(make, cands[lo : min(lo + BATCH, CHECKS)]) if t is not None and len(t[0]) >= 2]
        if not tries:
            continue
        lines = np.array([LineString(t[0]) for t in tries], dtype=object)
        half = np.array([net.half_m(t[2], False) for t in tries])
        hit: dict[int, set] = {}
        if net.ways:
            rows, ways = net.tree.query(lines, predicate="dwithin", distance=half + MARGIN_M)
            for r, w in zip(rows.tolist(), ways.tolist()):
                hit.setdefault(r, set()).add(w)
        for r, t in enumerate(tries):
            if not hit.get(r, set()) <= set(t[1]) or not lines[r].is_simple:
                continue
            if net.clear(
                shapely.buffer(lines[r], half[r] + MARGIN_M, cap_style="flat"), t[1], [lines[r]], t[0][[0, -1]]
            ):
                return t
    return None


def _islands(net: _Net) -> tuple[dict, dict, int]:
    """({node: island}, {island: open sockets}, islands): the network's connected pieces."""
    g = nx.Graph()
    for d in net.ways:
        g.add_edges_from(zip(d.node_ids[:-1], d.node_ids[1:]))
    of = {n: c for c, nodes in enumerate(nx.connected_components(g)) for n in nodes}
    count: dict[int, int] = {}
    for sk in net.sockets:
        count[of[sk.node]] = count.get(of[sk.node], 0) + 1
    return of, count, nx.number_connected_components(g)


def _join_pairs(net: _Net, made: int, strict: bool) -> int:
    """Join open sockets in pairs by the shortest connectors that fit; returns how many were made.

    strict: no pair may close an island's last two sockets while other islands exist (the road under
    a bridge would become a loop of its own and be dropped as not the largest component)."""
    while len(net.sockets) >= 2:
        socks = net.sockets
        i, j = np.triu_indices(len(socks), 1)
        if strict:
            of, count, islands = _islands(net)
            c = np.array([of[sk.node] for sk in socks])
            keep = (c[i] != c[j]) | (np.array([count[x] for x in c])[i] > 2) | (islands == 1)
            i, j = i[keep], j[keep]
            if not len(i):
                break
        xy = np.array([s.xy for s in socks])
        h = np.array([s.heading_rad for s in socks])
        start = np.column_stack([xy[i] + LEAD_M * np.stack([np.cos(h[i]), np.sin(h[i])], 1), h[i]])
        end = np.column_stack([xy[j] + LEAD_M * np.stack([np.cos(h[j]), np.sin(h[j])], 1), h[j] + np.pi])

        def make(c):
            _, row, radius, word, seg = c
            a, b = socks[i[row]], socks[j[row]]
            pts = _connector_line(a.xy, a.heading_rad, b.xy, b.heading_rad + math.pi, LEAD_M, radius, word, seg)
            if pts is None:
                return None
            lanes = min(a.lanes, b.lanes)
            r = net.half_m(lanes, False) + MARGIN_M + 1.0
            own = net.own(a.node, r)
            for w, discs in net.own(b.node, r).items():
                own.setdefault(w, []).extend(discs)
            return pts, own, lanes, (a, b)

        best = _best_connector(net, _candidates(start, end), make)
        if best is None:
            break
        pts, _, lanes, (a, b) = best
        made += 1
        ids = [a.node, *[net.node() for _ in pts[2:]], b.node]
        net.ways.append(_Draft(f"Loop {made} connector", ids, pts, lanes))
        net.changed()
        net.sockets = [s for s in net.sockets if s.node not in (a.node, b.node)]
    return made


def _sides(net: _Net, near: np.ndarray) -> list[tuple[int, float, np.ndarray, float]]:
    """[(way index, arc length [m], point, heading [rad])] where a connector may meet a road's side:
    two-way ground ways, every JOIN_STEP_M at least JOIN_CLEAR_M from their ends, within SIDE_NEAR_M."""
    out = []
    for w, d in enumerate(net.ways):
        if d.oneway or d.layer != 0 or d.bridge:
            continue
        seg = np.linalg.norm(np.diff(d.xy, axis=0), axis=1)
        s_nodes = np.concatenate([[0.0], np.cumsum(seg)])
        for s in np.arange(JOIN_CLEAR_M, s_nodes[-1] - JOIN_CLEAR_M + 1e-9, JOIN_STEP_M):
            k = min(int(np.searchsorted(s_nodes, s, side="right")) - 1, len(seg) - 1)
            f = (s - s_nodes[k]) / seg[k]
            p = d.xy[k] + f * (d.xy[k + 1] - d.xy[k])
            if np.linalg.norm(p - near) <= SIDE_NEAR_M:
                dv = d.xy[k + 1] - d.xy[k]
                out.append((w, float(s), p, math.atan2(dv[1], dv[0])))
    return out


def _split(net: _Net, w: int, s: float, p: np.ndarray) -> int:
    """Split way w at arc length s (point p) into two ways sharing a node there, their names ending
    in SPLIT; returns the node's id (an existing point within 0.5 m is used as it is)."""
    d = net.ways[w]
    s_nodes = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(d.xy, axis=0), axis=1))])
    near = int(np.argmin(np.abs(s_nodes - s)))
    if abs(s_nodes[near] - s) < 0.5 and 0 < near < len(s_nodes) - 1:
        k, node, ids, xy = near, d.node_ids[near], list(d.node_ids), d.xy
    else:
        k = int(np.searchsorted(s_nodes, s))
        node = net.node()
        ids = list(d.node_ids[:k]) + [node] + list(d.node_ids[k:])
        xy = np.vstack([d.xy[:k], p[None], d.xy[k:]])
    name = d.name if d.name.endswith(SPLIT) else d.name + SPLIT
    net.ways[w : w + 1] = [
        dataclasses.replace(d, name=name, node_ids=ids[: k + 1], xy=xy[: k + 1]),
        dataclasses.replace(d, name=name, node_ids=ids[k:], xy=xy[k:]),
    ]
    net.changed()
    return node


def _join_sides(net: _Net, made: int, strict: bool) -> int:
    """Join each open socket left into the side of a road at a right angle, where a connector fits;
    returns how many connectors there are. strict: not into its own island when that has no other
    open socket and other islands exist."""
    for sock in list(net.sockets):
        sides = _sides(net, sock.xy)
        if strict:
            of, count, islands = _islands(net)
            c = of[sock.node]
            if count[c] == 1 and islands > 1:
                sides = [x for x in sides if of[net.ways[x[0]].node_ids[0]] != c]
        if not sides:
            continue
        rows, goals = [], []
        for n, (w, s, p, hw) in enumerate(sides):
            half = net.half_m(net.ways[w].lanes, False)
            for side in (1.0, -1.0):  # arrive from the road's left (+1) or right side
                hb = hw - side * math.pi / 2
                rows.append((n, hb, half))
                goals.append([*(p - (half + LEAD_M) * _unit(hb)), hb])
        start = np.array([[*(sock.xy + LEAD_M * _unit(sock.heading_rad)), sock.heading_rad]] * len(goals))

        def make(c):
            _, row, radius, word, seg = c
            n, hb, half = rows[row]
            w, s, p, _ = sides[n]
            pts = _connector_line(sock.xy, sock.heading_rad, p, hb, half + LEAD_M, radius, word, seg)
            if pts is None:
                return None
            lanes = min(sock.lanes, net.ways[w].lanes)
            own = net.own(sock.node, net.half_m(lanes, False) + MARGIN_M + 1.0)
            own.setdefault(w, []).append(Point(*p).buffer(half + net.half_m(lanes, False) + MARGIN_M + 1.0))
            return pts, own, lanes, (w, s, p)

        best = _best_connector(net, _candidates(start, np.array(goals)), make)
        if best is None:
            continue
        pts, _, lanes, (w, s, p) = best
        node = _split(net, w, s, p)
        pts[-1] = net.node_xy(node)
        made += 1
        ids = [sock.node, *[net.node() for _ in pts[2:]], node]
        net.ways.append(_Draft(f"Loop {made} connector", ids, pts, lanes))
        net.changed()
        net.sockets = [x for x in net.sockets if x.node != sock.node]
    return made


def _trim(net: _Net) -> None:
    """Drop every way that ends nowhere (a node of one way end, or a hairpin where two one-way ways
    leave within HAIRPIN_DEG of each other), again and again, then keep the largest strongly connected
    component of the directed graph; until nothing changes."""
    while True:
        ends: dict[int, list] = {}
        inner: set = set()
        for w, d in enumerate(net.ways):
            ends.setdefault(d.node_ids[0], []).append((w, d.xy[1] - d.xy[0]))
            ends.setdefault(d.node_ids[-1], []).append((w, d.xy[-2] - d.xy[-1]))
            inner.update(d.node_ids[1:-1])
        drop = set()
        for node, items in ends.items():
            if node in inner:
                continue
            if len(items) == 1:
                drop.add(items[0][0])
            elif len(items) == 2 and all(net.ways[w].oneway for w, _ in items):
                (wa, va), (wb, vb) = items
                cos = float(va @ vb) / max(float(np.linalg.norm(va) * np.linalg.norm(vb)), 1e-12)
                if cos > math.cos(math.radians(HAIRPIN_DEG)):
                    drop |= {wa, wb}
        if not drop:
            g = nx.DiGraph()
            for d in net.ways:
                g.add_edges_from(zip(d.node_ids[:-1], d.node_ids[1:]))
                if not d.oneway:
                    g.add_edges_from(zip(d.node_ids[1:], d.node_ids[:-1]))
            if g.number_of_nodes() == 0:
                return
            keep = max(nx.strongly_connected_components(g), key=lambda c: (len(c), min(c)))
            drop = {w for w, d in enumerate(net.ways) if not set(d.node_ids) <= keep}
            if not drop:
                return
        net.ways = [d for w, d in enumerate(net.ways) if w not in drop]
        net.changed()


def _roadmap(net: _Net, seed: int) -> RoadMap:
    """Node and way ids renumbered 1, 2, ... in way order; widths from lanes."""
    ids: dict[int, int] = {}
    ways = []
    for w, d in enumerate(net.ways):
        nodes = np.array([ids.setdefault(n, len(ids) + 1) for n in d.node_ids], dtype=np.int64)
        ways.append(
            Way(
                id=w + 1,
                name=d.name,
                highway=HIGHWAY_OF_LANES[d.lanes],
                node_ids=nodes,
                xy=np.asarray(d.xy, dtype=np.float64).copy(),
                width_m=2.0 * net.half_m(d.lanes, d.oneway),
                width_rule="lanes",
                layer=d.layer,
                bridge=d.bridge,
                tunnel=False,
                oneway=d.oneway,
            )
        )
    return RoadMap(source=f"procedural:{seed}", origin_lat=0.0, origin_lon=0.0, ways=ways)


def generate_roadmap(seed: int, params: ProceduralParams = ProceduralParams()) -> RoadMap:
    """A generated road network: the same seed and params give the same map, bit for bit.

    Blocks are chained on open sockets, the sockets left open joined by connectors, and what still
    ends nowhere trimmed, so the directed road graph is strongly connected with no dead end.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ScenarioError(f"expected a whole number from 0, got {seed!r}", key="scenario.seed")
    rng = np.random.default_rng(int(seed))
    for _ in range(ATTEMPTS):  # the generator runs on: a second attempt is as reproducible as the first
        net = _Net(params, rng)
        _start(net)
        _grow(net)
        made = 0
        for strict in (True, False):  # first so that every island joins the rest, then as it may
            made = _join_sides(net, _join_pairs(net, made, strict), strict)
        _trim(net)
        if net.ways:
            return _roadmap(net, int(seed))
    raise ScenarioError(
        f"seed {seed} grew no closed road network in {ATTEMPTS} attempts; try another seed or another mix",
        key="scenario.seed",
    )


def build_procedural(
    seed: int, params: ProceduralParams = ProceduralParams(), name: str | None = None, *, length_m: float | None = None
) -> Scenario:
    """The 2.5D scenario of a generated map: an explored route (of about length_m, default the
    explorer's) and the auto spawn; metadata says how it was generated."""
    roadmap = generate_roadmap(seed, params)
    meta = {
        "kind": "procedural",
        "seed": int(seed),
        "params": params.as_dict(),
        "credits": CREDITS,
        "blocks": dict(sorted(_kinds_kept(roadmap).items())),
    }
    return build_city(
        roadmap,
        name=name or f"procedural-{seed}",
        route=("explore",) if length_m is None else ("explore", float(length_m)),
        spawn=("auto",),
        metadata=meta,
    )


def _kinds_kept(roadmap: RoadMap) -> dict:
    """{kind: blocks of that kind with a way left in the map}, from the way names."""
    blocks: dict[str, set] = {}
    for w in roadmap.ways:
        parts = w.name.split()
        if len(parts) >= 3 and parts[0] == "Block" and parts[2] in BLOCK_KINDS:
            blocks.setdefault(parts[2], set()).add(int(parts[1]))
    return {k: len(v) for k, v in blocks.items()}


# ---------------------------------------------------------------- scenario files

SPEC_KEYS = ("kind", "seed", "name", "description") + tuple(f.name for f in dataclasses.fields(ProceduralParams))


def parse_params(spec: dict, file: str | None = None) -> tuple[int, ProceduralParams]:
    """(seed, params) of a `kind: procedural` scenario block, every bad key a one-line ScenarioError
    naming it and what is allowed (unknown keys by name, with a did-you-mean)."""

    def fail(key, message):
        raise ScenarioError(message, file=file, key=key)

    if not isinstance(spec, dict):
        fail("scenario", f"expected a mapping with keys {', '.join(SPEC_KEYS)}")
    for k in spec:
        if k not in SPEC_KEYS:
            near = difflib.get_close_matches(str(k), SPEC_KEYS, n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            fail(f"scenario.{k}", f"unknown key{hint}; allowed: {', '.join(SPEC_KEYS)}")
    if spec.get("kind", "procedural") != "procedural":
        fail("scenario.kind", f"expected 'procedural', got {spec['kind']!r}")
    if "seed" not in spec:
        fail("scenario.seed", "is missing (required): a whole number from 0")
    seed = spec["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        fail("scenario.seed", f"expected a whole number from 0, got {seed!r}")
    kw = {k: v for k, v in spec.items() if k not in ("kind", "seed", "name", "description")}
    if "mix" in kw:
        if not isinstance(kw["mix"], dict):
            fail("scenario.mix", f"expected a mapping of block kind to weight, kinds: {', '.join(BLOCK_KINDS)}")
        kw["mix"] = tuple(kw["mix"].items())
    if isinstance(kw.get("lanes"), int) and not isinstance(kw["lanes"], bool):
        kw["lanes"] = (kw["lanes"], kw["lanes"])  # one lane count: every road has it
    for k in ("lanes", "curve_radius_m", "junction_angle_deg"):
        if isinstance(kw.get(k), list):
            kw[k] = tuple(kw[k])
    try:
        return seed, ProceduralParams(**kw)
    except ScenarioError as e:
        raise ScenarioError(e.message, file=file, key=e.key) from None


__all__ = [
    "ProceduralParams",
    "generate_roadmap",
    "build_procedural",
    "parse_params",
    "BLOCK_KINDS",
    "DEFAULT_MIX",
    "CREDITS",
]
