"""Generated maps (`scenario.procedural`): the same seed gives the same map; every map is strongly
connected with no dead end, crosses itself only on another level, keeps unjoined roads apart, leaves
junctions at 60-120 deg and bends within the curve radii; each block kind can be forced; the city
builder builds them (bridges up to the deck height); bad scenario blocks name their key."""

from functools import lru_cache

import networkx as nx
import numpy as np
import pytest
import shapely
from shapely.geometry import LineString

from taichi_ads.errors import ScenarioError
from taichi_ads.scenario.city import LAYER_HEIGHT_M, crossings_without_node
from taichi_ads.scenario.procedural import (
    BLOCK_KINDS,
    MARGIN_M,
    ProceduralParams,
    build_procedural,
    generate_roadmap,
    parse_params,
)
from taichi_ads.scenario.routing import WayIndex, directed, road_graph

SEEDS = range(30)
DEFAULT = ProceduralParams()


@lru_cache(maxsize=None)
def roadmap(seed: int, params: ProceduralParams = DEFAULT):
    return generate_roadmap(seed, params)


def forced(kind: str) -> ProceduralParams:
    return ProceduralParams(blocks=3, mix={kind: 1.0})


def circle_fit(xy: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(centre, radius [m], largest distance of a point from the circle [m]) by least squares (Kasa)."""
    a = np.column_stack([2 * xy, np.ones(len(xy))])
    sol = np.linalg.lstsq(a, (xy**2).sum(1), rcond=None)[0]
    c = sol[:2]
    r = float(np.sqrt(sol[2] + c @ c))
    return c, r, float(np.abs(np.linalg.norm(xy - c, axis=1) - r).max())


def angle_deg(u, v) -> float:
    cos = float(np.dot(u, v)) / float(np.linalg.norm(u) * np.linalg.norm(v))
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def test_same_seed_gives_the_same_map_and_another_seed_another():
    a, b = generate_roadmap(5, DEFAULT), generate_roadmap(5, DEFAULT)
    assert a.source == "procedural:5" and (a.origin_lat, a.origin_lon) == (0.0, 0.0)
    assert len(a.ways) == len(b.ways)
    for wa, wb in zip(a.ways, b.ways):
        assert (wa.id, wa.name, wa.highway, wa.width_m, wa.layer, wa.bridge, wa.oneway) == (
            wb.id,
            wb.name,
            wb.highway,
            wb.width_m,
            wb.layer,
            wb.bridge,
            wb.oneway,
        )
        assert np.array_equal(wa.node_ids, wb.node_ids) and np.array_equal(wa.xy, wb.xy)
    c = generate_roadmap(6, DEFAULT)
    assert len(c.ways) != len(a.ways) or any(not np.array_equal(x.xy, y.xy) for x, y in zip(a.ways, c.ways))


def test_ids_are_positive_unique_and_ways_carry_lane_widths():
    for seed in range(5):
        rm = roadmap(seed)
        ids = [w.id for w in rm.ways]
        assert min(ids) > 0 and len(set(ids)) == len(ids)
        for w in rm.ways:
            assert w.node_ids.min() > 0 and len(set(w.node_ids.tolist())) == len(w.node_ids)
            lanes = w.width_m / DEFAULT.lane_width_m / (1 if w.oneway else 2)
            assert lanes in (1, 2) and w.width_rule == "lanes"
            assert w.highway not in ("motorway", "trunk") and not w.highway.endswith("_link")
            assert (w.layer == 1) == w.bridge and not w.tunnel


@pytest.mark.slow
def test_directed_road_graph_is_strongly_connected_without_dead_ends():
    for seed in SEEDS:
        rm = roadmap(seed)
        g = road_graph(WayIndex(rm))
        assert nx.is_strongly_connected(directed(g)), f"seed {seed}"
        assert min(d for _, d in g.degree()) >= 2, f"seed {seed} has a dead end"


def test_ways_cross_without_a_node_only_on_another_level():
    bridges = 0
    for seed in SEEDS:
        rm = roadmap(seed)
        for a, b, _, _ in crossings_without_node(WayIndex(rm)):
            assert rm.ways[a].layer != rm.ways[b].layer, f"seed {seed}: {rm.ways[a].name} x {rm.ways[b].name}"
            bridges += 1
    assert bridges > 0  # the default mix builds bridges over roads


def test_roads_sharing_no_node_keep_a_margin_apart_on_one_level():
    for seed in SEEDS:
        rm = roadmap(seed)
        polys = np.array([LineString(w.xy).buffer(w.width_m / 2, cap_style="flat") for w in rm.ways])
        for a, b in zip(*shapely.STRtree(polys).query(polys, predicate="dwithin", distance=MARGIN_M - 0.01)):
            wa, wb = rm.ways[a], rm.ways[b]
            if a < b and wa.layer == wb.layer and not np.intersect1d(wa.node_ids, wb.node_ids).size:
                raise AssertionError(
                    f"seed {seed}: {wa.name} and {wb.name} are {polys[a].distance(polys[b]):.2f} m apart"
                )


def test_side_roads_leave_junctions_at_60_to_120_degrees():
    junctions = 0
    for seed in SEEDS:
        g = road_graph(WayIndex(roadmap(seed)))
        for node in g:
            if g.degree(node) < 3:
                continue
            xy = g.nodes[node]["xy"]
            out = [(g.nodes[m]["xy"] - xy, g.edges[node, m]["toward"] is not None) for m in g.neighbors(node)]
            pairs = [(angle_deg(out[i][0], out[j][0]), i, j) for i in range(len(out)) for j in range(i + 1, len(out))]
            # a divided road's carriageways part here: two one-way roads leaving close together
            if any(a < 45.0 and out[i][1] and out[j][1] for a, i, j in pairs):
                continue
            through, i, j = max(pairs)
            if through < 150.0:  # an arm was trimmed away: a fork, whose roads still part by 60 deg or more
                assert min(a for a, _, _ in pairs) >= 59.0, f"seed {seed}, node {node}"
                continue
            for k, (d, _) in enumerate(out):
                if k not in (i, j):
                    assert 59.0 <= angle_deg(d, out[i][0]) <= 121.0, f"seed {seed}, node {node}"
                    junctions += 1
    assert junctions > 30


def test_curves_bend_within_the_radius_range_with_points_every_2_m():
    lo, hi = DEFAULT.curve_radius_m
    curves = 0
    for seed in SEEDS:
        parts: dict[str, list] = {}
        for w in roadmap(seed).ways:
            if w.name.endswith((" curve", " curve (split)")):  # a connector may join a curve's side
                parts.setdefault(w.name, []).append(w.xy)
        for name, xys in parts.items():
            turn = 0.0
            for xy in xys:
                c, r, off = circle_fit(xy)
                assert lo - 1e-6 <= r <= hi + 1e-6 and off < 0.01, f"seed {seed}: {name} r={r:.2f} off={off:.3f}"
                assert np.linalg.norm(np.diff(xy, axis=0), axis=1).max() <= 2.0 + 1e-9
                turn += angle_deg(xy[0] - c, xy[-1] - c)
            # a split curve may have lost a part to trimming
            least = 0.0 if name.endswith("(split)") else 30.0 - 1e-6
            assert least <= turn <= 120.0 + 1e-6, f"seed {seed}: {name} turns {turn:.1f} deg"
            curves += 1
    assert curves > 10


def _has_kind(rm, kind: str) -> bool:
    """Does the map hold an intact block of this kind, checked from its geometry?"""
    blocks: dict[str, list] = {}
    for w in rm.ways:
        if f" {kind}" in w.name:
            blocks.setdefault(" ".join(w.name.split()[:2]), []).append(w)
    return any(_is_kind(rm, kind, ways) for ways in blocks.values())


def _cross2(u, v) -> float:
    return float(u[0] * v[1] - u[1] * v[0])


def _is_kind(rm, kind: str, ways: list) -> bool:
    at: dict[int, list] = {}
    for w in ways:
        for n in (w.node_ids[0], w.node_ids[-1]):
            at.setdefault(int(n), []).append(w)
    if kind == "straight":
        return any(len(w.xy) == 2 and 30.0 <= np.linalg.norm(w.xy[1] - w.xy[0]) <= 150.0 for w in ways)
    if kind == "curve":
        return any(len(w.xy) > 10 for w in ways)
    if kind in ("t_junction", "x_junction"):
        need = 3 if kind == "t_junction" else 4
        return any(len(v) == need and sum("side" in w.name for w in v) == need - 2 for v in at.values())
    if kind == "roundabout":
        ring = [w for w in ways if w.oneway]
        if not ring:
            return False
        c, r, off = circle_fit(np.vstack([w.xy for w in ring]))
        ccw = all(_cross2(w.xy[0] - c, w.xy[-1] - c) > 0 for w in ring)  # each way runs counter-clockwise
        g = nx.DiGraph([(int(a), int(b)) for w in ring for a, b in zip(w.node_ids[:-1], w.node_ids[1:])])
        return 15.0 <= r <= 30.0 and off < 0.01 and ccw and len(ring) in (3, 4) and nx.is_strongly_connected(g)
    if kind == "divided":
        one = [w for w in ways if w.oneway]
        if len(one) != 2:
            return False
        mid = one[0].xy[len(one[0].xy) // 2]
        return 6.0 <= LineString(one[1].xy).distance(shapely.Point(mid)) <= 10.0
    if kind == "bridge":
        index = WayIndex(rm)
        ids = {w.id for w in ways}
        deck = {i for i, w in enumerate(rm.ways) if w.id in ids and w.layer == 1 and w.bridge}
        for a, b, sa, sb in crossings_without_node(index):
            for w, s in ((a, sa), (b, sb)):
                if w in deck:  # crossed with no node, its ground joints 100 m or more away
                    return min(s, index.s_nodes[w][-1] - s) >= 100.0
        return False
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", BLOCK_KINDS)
def test_a_mix_of_one_kind_builds_that_kind(kind):
    found = [seed for seed in range(4) if _has_kind(roadmap(seed, forced(kind)), kind)]
    assert found, f"no intact {kind} on seeds 0-3"
    others = set(BLOCK_KINDS) - {kind}
    for seed in range(4):
        names = {w.name.split()[2] for w in roadmap(seed, forced(kind)).ways if w.name.startswith("Block ")}
        assert not names & others


def test_city_builder_builds_three_seeds_with_an_explored_route():
    for seed in (0, 1, 2):
        scn = build_procedural(seed, DEFAULT)
        assert len(scn.vertices) and len(scn.faces) and len(scn.walls)
        assert len(scn.route) >= 2 and scn.route_s[-1] > 200.0
        meta = scn.metadata
        assert meta["kind"] == "procedural" and meta["seed"] == seed and "no map data" in meta["credits"]
        assert meta["params"]["blocks"] == DEFAULT.blocks
        index = WayIndex(roadmap(seed))
        for p in scn.route[:, :2]:  # the route runs on the roads
            w, d, _ = index.nearest(p)
            assert d <= index.ways[w].width_m / 2 + 0.5


def test_a_bridge_map_rises_to_the_deck_height():
    params = forced("bridge")
    seed = next(s for s in range(4) if any(w.layer == 1 for w in roadmap(s, params).ways))
    scn = build_procedural(seed, params)
    z = scn.vertices[:, 2]
    assert abs(z.max() - LAYER_HEIGHT_M) < 0.3 and abs(z.min()) < 1e-6
    assert scn.metadata["levels"].get("1", 0) >= 1


def test_parse_params_reads_a_scenario_block():
    seed, params = parse_params(
        {
            "kind": "procedural",
            "seed": 3,
            "blocks": 10,
            "mix": {"curve": 2, "bridge": 1},
            "lanes": [1, 3],
            "curve_radius_m": [20, 80],
        },
        "maps.yaml",
    )
    assert seed == 3 and params.blocks == 10 and params.lanes == (1, 3) and params.curve_radius_m == (20.0, 80.0)
    assert dict(params.mix)["curve"] == 2.0 and dict(params.mix)["straight"] == 0.0
    assert parse_params({"seed": 0}, None)[1] == DEFAULT
    assert parse_params({"seed": 0, "lanes": 2}, None)[1].lanes == (2, 2)


@pytest.mark.parametrize(
    "spec, key, words",
    [
        ({"seed": 1, "blokcs": 4}, "scenario.blokcs", "did you mean 'blocks'"),
        ({"seed": 1, "blocks": 41}, "scenario.blocks", "(1-40)"),
        ({"seed": 1, "blocks": "8"}, "scenario.blocks", "expected an integer"),
        ({"seed": 1, "lanes": [1, 4]}, "scenario.lanes", "(1-3)"),
        ({"seed": 1, "lanes": [2, 1]}, "scenario.lanes", "exceeds the largest"),
        ({"seed": 1, "curve_radius_m": [5, 50]}, "scenario.curve_radius_m", "(10-200)"),
        ({"seed": 1, "junction_angle_deg": [45, 90]}, "scenario.junction_angle_deg", "(60-120)"),
        ({"seed": 1, "mix": {"ramp": 1}}, "scenario.mix.ramp", "allowed: straight"),
        ({"seed": 1, "mix": {"curve": 0}}, "scenario.mix", "above 0"),
        ({"seed": 1, "mix": {"curve": -1}}, "scenario.mix.curve", "out of range"),
        ({"seed": 1, "lane_width_m": 1.0}, "scenario.lane_width_m", "(2.5-5)"),
        ({"seed": -1}, "scenario.seed", "whole number"),
        ({"blocks": 3}, "scenario.seed", "required"),
        ({"kind": "osm", "seed": 1}, "scenario.kind", "'procedural'"),
    ],
)
def test_parse_params_names_the_bad_key(spec, key, words):
    with pytest.raises(ScenarioError) as e:
        parse_params(spec, "maps.yaml")
    assert e.value.key == key and e.value.file == "maps.yaml" and words in e.value.message
    assert "\n" not in e.value.line()
