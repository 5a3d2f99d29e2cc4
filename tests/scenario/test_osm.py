"""The OSM reader: real extracts read with their documented counts, tag rules on tiny hand-made
extracts, projection against pyproj's geodesic, Overpass JSON against XML, and every bad input."""

from __future__ import annotations

import bz2
import collections
import functools
import gzip
import json
import lzma
import xml.etree.ElementTree as ET
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import osmium
import pyproj
import pytest

from taichi_ads.errors import ScenarioError
from taichi_ads.scenario import osm
from taichi_ads.scenario.osm import parse_length_m, project, read_osm, unproject

# Drivable ways per shared file, from SOURCES.md. The reader finds exactly these numbers: none of
# the files has area=yes highways or ways with missing nodes (which the reader would drop or split
# into several runs), so every drivable way of the documented table becomes one `Way`.
SHARED_DRIVABLE = {
    "tampa_heights.osm": 258,
    "tampa_ybor_arterials.osm.gz": 401,
    "san_diego_utc.osm": 565,
    "austin_downtown.osm": 274,
    "greenville_downtown.osm": 654,
}


@functools.lru_cache(maxsize=None)
def read_cached(path: str):
    return read_osm(path)


def shared_file(shared_osm_dir: Path, name: str) -> Path:
    path = shared_osm_dir / name
    if not path.is_file():
        pytest.fail(f"{path} is listed in SOURCES.md but missing")
    return path


# --- tiny synthetic extracts ------------------------------------------------------------------

LAT0, LON0 = 27.96, -82.46


def grid_nodes(n: int = 12) -> dict[int, tuple[float, float]]:
    """Node k at about 110 m steps east of (LAT0, LON0), alternating north by 50 m."""
    return {k: (LAT0 + 0.00045 * (k % 2), LON0 + 0.00113 * k) for k in range(1, n + 1)}


def osm_xml(nodes: dict, ways: list[tuple[int, list[int], dict]], bounds=None) -> str:
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6" generator="test">']
    if bounds:
        s, w, n, e = bounds
        lines.append(f'  <bounds minlat="{s}" minlon="{w}" maxlat="{n}" maxlon="{e}"/>')
    for nid, (lat, lon) in nodes.items():
        lines.append(f'  <node id="{nid}" version="1" lat="{lat:.7f}" lon="{lon:.7f}"/>')
    for wid, refs, tags in ways:
        lines.append(f'  <way id="{wid}" version="1">')
        lines += [f'    <nd ref="{r}"/>' for r in refs]
        lines += [f"    <tag k={quoteattr(k)} v={quoteattr(v)}/>" for k, v in tags.items()]
        lines.append("  </way>")
    lines.append("</osm>")
    return "\n".join(lines) + "\n"


def overpass_json(nodes: dict, ways: list, geometry: bool = False) -> str:
    """The same extract as Overpass writes it: `out;` (node elements) or `out geom;` (geometry)."""
    elements = (
        []
        if geometry
        else [
            {"type": "node", "id": nid, "lat": round(lat, 7), "lon": round(lon, 7)} for nid, (lat, lon) in nodes.items()
        ]
    )
    for wid, refs, tags in ways:
        el = {"type": "way", "id": wid, "nodes": refs, "tags": tags}
        if geometry:
            el["geometry"] = [{"lat": round(nodes[r][0], 7), "lon": round(nodes[r][1], 7)} for r in refs]
        elements.append(el)
    return json.dumps({"version": 0.6, "generator": "test", "elements": elements})


def write_pbf(source: Path, pbf: Path) -> Path:
    """A PBF copy of an XML extract's nodes and ways (in tmp_path only, never in the repository)."""
    writer = osmium.SimpleWriter(str(pbf))
    for obj in osmium.FileProcessor(str(source), osmium.osm.NODE | osmium.osm.WAY):
        writer.add_node(obj) if obj.is_node() else writer.add_way(obj)
    writer.close()
    return pbf


def write(tmp_path: Path, name: str, text: str | bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return path


def read_ways(tmp_path: Path, ways: list, **kw) -> dict[int, osm.Way]:
    path = write(tmp_path, "tiny.osm", osm_xml(grid_nodes(), ways))
    return {w.id: w for w in read_osm(path, **kw).ways}


# --- the shared real extracts -----------------------------------------------------------------


def test_every_shared_file_reads_with_documented_counts(shared_osm_dir):
    files = sorted(p for p in shared_osm_dir.iterdir() if ".osm" in p.name)
    assert {p.name for p in files} == set(SHARED_DRIVABLE), "SOURCES.md and the folder disagree"
    for path in files:
        road_map = read_cached(str(path))
        assert len(road_map.ways) == SHARED_DRIVABLE[path.name], path.name
        s, w, n, e = road_map.bounds_latlon
        assert s < road_map.origin_lat < n and w < road_map.origin_lon < e
        for way in road_map.ways:
            assert way.xy.shape == (len(way.node_ids), 2) and len(way.node_ids) >= 2
            assert np.isfinite(way.xy).all() and np.abs(way.xy).max() < 10_000.0  # a city [m]
            assert 2.0 <= way.width_m <= 40.0
            assert way.width_rule in ("width", "lanes", "class_default")
            assert way.highway in osm.DRIVABLE_CLASSES


def test_tampa_heights_classes_and_tags_match_sources(shared_osm_dir):
    road_map = read_cached(str(shared_file(shared_osm_dir, "tampa_heights.osm")))
    classes = collections.Counter(w.highway for w in road_map.ways)
    assert classes == {
        "residential": 136,
        "service": 99,
        "tertiary": 9,
        "primary": 7,
        "secondary": 6,
        "motorway_link": 1,
    }
    assert sum(w.width_rule == "lanes" for w in road_map.ways) == 24  # "lanes 24"
    assert sum(bool(w.name) for w in road_map.ways) >= 160  # "name 160" (ref fills a few more)
    assert (27.9649, -82.4730, 27.9786, -82.4539) == pytest.approx(road_map.bounds_latlon)
    assert len(road_map.buildings) > 2000 and all(len(b.xy) >= 3 for b in road_map.buildings)
    assert {"North Tampa Street", "North Highland Avenue"} <= {w.name for w in road_map.ways}


def test_gzip_extract_reads_with_lanes_bridge_and_layer(shared_osm_dir):
    road_map = read_cached(str(shared_file(shared_osm_dir, "tampa_ybor_arterials.osm.gz")))
    assert sum(w.width_rule == "lanes" for w in road_map.ways) == 375  # "lanes 375"
    assert sum(w.bridge for w in road_map.ways) == 1
    assert sum(w.layer == 1 for w in road_map.ways) == 1


def test_austin_bridges_sit_on_layer_one(shared_osm_dir):
    road_map = read_cached(str(shared_file(shared_osm_dir, "austin_downtown.osm")))
    bridges = [w for w in road_map.ways if w.bridge]
    assert len(bridges) == 13 and all(w.layer == 1 for w in bridges)
    assert sum(w.highway == "motorway" for w in road_map.ways) == 5
    assert all(w.oneway for w in road_map.ways if w.highway == "motorway")


def test_compressed_and_pbf_copies_read_the_same_ways(shared_osm_dir, tmp_path):
    source = shared_file(shared_osm_dir, "san_diego_utc.osm")
    plain = read_cached(str(source))
    data = source.read_bytes()
    copies = [
        write(tmp_path, "utc.osm.bz2", bz2.compress(data)),
        write(tmp_path, "utc.osm.xz", lzma.compress(data)),
        write(tmp_path, "utc.osm.gz", gzip.compress(data)),
    ]
    pbf = write_pbf(source, tmp_path / "utc.osm.pbf")  # PBF drops the <bounds>: same frame below
    for path in copies + [pbf]:
        other = read_osm(path, origin=(plain.origin_lat, plain.origin_lon))
        assert [w.id for w in other.ways] == [w.id for w in plain.ways], path.name
        for a, b in zip(plain.ways, other.ways):
            np.testing.assert_array_equal(a.node_ids, b.node_ids)
            np.testing.assert_allclose(a.xy, b.xy, atol=1e-6)
            assert (a.width_m, a.oneway, a.name) == (b.width_m, b.oneway, b.name)


# --- width, layer and direction rules ---------------------------------------------------------


@pytest.mark.parametrize(
    "text, metres",
    [
        ("7.5", 7.5),
        ("7.5 m", 7.5),
        ("7.5m", 7.5),
        ("7,5", 7.5),
        ("12 metres", 12.0),
        ("24'", 24 * 0.3048),
        ("24 ft", 24 * 0.3048),
        ("7'6\"", 7.5 * 0.3048),
        ("40'", 40 * 0.3048),
    ],
)
def test_length_tags_parse_metres_and_feet(text, metres):
    assert parse_length_m(text) == pytest.approx(metres)


@pytest.mark.parametrize("text", [None, "", "wide", "3;4", "0", "-2", "7.5 km", "1e9"])
def test_unreadable_lengths_fall_through(text):
    assert parse_length_m(text) is None


WIDTH_CASES = [  # (tags, width [m], rule)
    ({"highway": "residential", "width": "7.5"}, 7.5, "width"),
    ({"highway": "residential", "width": "7.5 m", "lanes": "4"}, 7.5, "width"),
    ({"highway": "residential", "width": "24'"}, 24 * 0.3048, "width"),
    ({"highway": "primary", "width": "wide", "lanes": "2"}, 7.0, "lanes"),
    ({"highway": "primary", "lanes": "2", "oneway": "yes"}, 7.0, "lanes"),
    ({"highway": "primary", "lanes": "4"}, 14.0, "lanes"),
    ({"highway": "secondary", "lanes:forward": "2", "lanes:backward": "1"}, 10.5, "lanes"),
    ({"highway": "secondary", "lanes:forward": "2", "oneway": "yes"}, 7.0, "lanes"),
    ({"highway": "secondary", "lanes:forward": "2"}, 10.0, "class_default"),  # half the road
    ({"highway": "residential"}, 7.0, "class_default"),
    ({"highway": "residential", "oneway": "yes"}, 4.5, "class_default"),
    ({"highway": "service"}, 4.0, "class_default"),
    ({"highway": "motorway"}, 10.5, "class_default"),  # one-way implied
    ({"highway": "motorway", "oneway": "no"}, 21.0, "class_default"),
    ({"highway": "motorway_link"}, 5.0, "class_default"),
]


def test_width_rules_and_recorded_rule(tmp_path):
    cases = [(100 + k, [1, 2], tags) for k, (tags, *_) in enumerate(WIDTH_CASES)]
    ways = read_ways(tmp_path, cases)
    for k, (tags, width, rule) in enumerate(WIDTH_CASES):
        way = ways[100 + k]
        assert (way.width_m, way.width_rule) == (pytest.approx(width), rule), tags


LAYER_CASES = [  # (tags, layer, bridge, tunnel)
    ({}, 0, False, False),
    ({"bridge": "yes"}, 1, True, False),
    ({"bridge": "viaduct"}, 1, True, False),
    ({"bridge": "no"}, 0, False, False),
    ({"tunnel": "yes"}, -1, False, True),
    ({"bridge": "yes", "layer": "2"}, 2, True, False),
    ({"tunnel": "yes", "layer": "deep"}, -1, False, True),
    ({"layer": "-1"}, -1, False, False),
]


def test_layer_from_layer_bridge_and_tunnel_tags(tmp_path):
    cases = [(200 + k, [1, 2], {"highway": "tertiary", **tags}) for k, (tags, *_) in enumerate(LAYER_CASES)]
    ways = read_ways(tmp_path, cases)
    for k, (tags, layer, bridge, tunnel) in enumerate(LAYER_CASES):
        way = ways[200 + k]
        assert (way.layer, way.bridge, way.tunnel) == (layer, bridge, tunnel), tags


def test_oneway_values_and_reversal(tmp_path):
    cases = {"yes": True, "true": True, "1": True, "-1": True, "no": False, "reversible": False}
    ways = read_ways(
        tmp_path,
        [(300 + k, [1, 2, 3], {"highway": "residential", "oneway": v}) for k, v in enumerate(cases)]
        + [(399, [1, 2, 3], {"highway": "primary", "junction": "roundabout"})],
    )
    for k, (value, oneway) in enumerate(cases.items()):
        assert ways[300 + k].oneway == oneway, value
    assert ways[399].oneway
    forward, backward = ways[300], ways[303]
    np.testing.assert_array_equal(backward.node_ids, [3, 2, 1])
    np.testing.assert_array_equal(backward.xy, forward.xy[::-1])


def test_only_drivable_linear_ways_with_two_nodes_are_kept(tmp_path):
    ways = read_ways(
        tmp_path,
        [
            (1, [1, 2], {"highway": "residential", "name": "Kept Street"}),
            (2, [1, 2], {"highway": "footway"}),
            (3, [1, 2, 3, 1], {"highway": "service", "area": "yes"}),
            (4, [1, 999], {"highway": "residential"}),  # one node present
            (5, [1, 2, 998, 3, 4], {"highway": "tertiary"}),  # a gap: two runs, no chord across it
            (6, [4, 5], {"highway": "trunk", "ref": "US 41"}),
        ],
    )
    assert sorted(ways) == [1, 5, 6]
    assert (ways[1].name, ways[6].name) == ("Kept Street", "US 41")
    road_map = read_osm(tmp_path / "tiny.osm")
    runs = [w.node_ids.tolist() for w in road_map.ways if w.id == 5]
    assert runs == [[1, 2], [3, 4]]


def test_classes_are_configurable(tmp_path):
    extract = [
        (1, [1, 2], {"highway": "residential"}),
        (2, [2, 3], {"highway": "footway"}),
        (3, [3, 4], {"highway": "primary"}),
    ]
    assert sorted(read_ways(tmp_path, extract, classes={"residential"})) == [1]
    with_footways = osm.DRIVABLE_CLASSES | {"footway"}
    assert sorted(read_ways(tmp_path, extract, classes=with_footways)) == [1, 2, 3]


def test_building_heights_and_their_rule(tmp_path):
    ring = [1, 2, 4, 3, 1]
    cases = [
        ({"building": "yes", "height": "12"}, 12.0, "height"),
        ({"building": "yes", "height": "12 m"}, 12.0, "height"),
        ({"building": "office", "height": "40'"}, 40 * 0.3048, "height"),
        ({"building": "yes", "building:levels": "3"}, 9.0, "levels"),
        ({"building": "yes", "height": "tall", "building:levels": "2"}, 6.0, "levels"),
        ({"building": "house"}, 6.0, "default"),
    ]
    path = write(
        tmp_path,
        "b.osm",
        osm_xml(
            grid_nodes(),
            [(1, [1, 2], {"highway": "service"})]
            + [(500 + k, ring, t) for k, (t, *_) in enumerate(cases)]
            + [(599, ring, {"building": "no"})],
        ),
    )
    buildings = {b.id: b for b in read_osm(path).buildings}
    assert sorted(buildings) == [500 + k for k in range(len(cases))]
    for k, (tags, height, rule) in enumerate(cases):
        b = buildings[500 + k]
        assert (b.height_m, b.height_rule) == (pytest.approx(height), rule), tags
        assert b.xy.shape == (4, 2)  # the ring without its closing repeat


def test_bbox_keeps_ways_with_a_node_inside_and_clips_nothing(tmp_path):
    nodes = grid_nodes()
    inside, edge, outside = [1, 2], [3, 4, 5, 6], [9, 10]  # the bbox covers nodes 1..4
    path = write(
        tmp_path,
        "crop.osm",
        osm_xml(
            nodes,
            [
                (1, inside, {"highway": "residential"}),
                (2, edge, {"highway": "residential"}),
                (3, outside, {"highway": "residential"}),
            ],
        ),
    )
    bbox = (LAT0 - 0.001, LON0 + 0.0005, LAT0 + 0.001, LON0 + 0.0045)
    road_map = read_osm(path, bbox=bbox)
    assert [w.id for w in road_map.ways] == [1, 2]
    assert road_map.ways[1].node_ids.tolist() == edge
    assert road_map.bounds_latlon == bbox
    assert (road_map.origin_lat, road_map.origin_lon) == pytest.approx(
        ((bbox[0] + bbox[2]) / 2, (bbox[1] + bbox[3]) / 2)
    )
    far = (LAT0 + 0.01, LON0, LAT0 + 0.02, LON0 + 0.01)
    with pytest.raises(ScenarioError, match="no drivable ways.*inside bbox") as err:
        read_osm(path, bbox=far)
    assert str(path) in err.value.line()


# --- projection -------------------------------------------------------------------------------


def tampa_node_latlon(path: Path) -> dict[int, tuple[float, float]]:
    """Node coordinates straight from the XML, independent of pyosmium."""
    return {
        int(el.get("id")): (float(el.get("lat")), float(el.get("lon")))
        for _, el in ET.iterparse(path)
        if el.tag == "node"
    }


def test_projected_distances_match_the_geodesic(shared_osm_dir):
    path = shared_file(shared_osm_dir, "tampa_heights.osm")
    road_map = read_cached(str(path))
    latlon = tampa_node_latlon(path)
    xy = {int(n): p for w in road_map.ways for n, p in zip(w.node_ids, w.xy)}
    ids = np.array(sorted(xy))
    lat, lon = np.array([latlon[i] for i in ids]).T
    geod = pyproj.Geod(ellps="WGS84")
    pairs = 0
    for a in ids[:: max(1, len(ids) // 10)]:  # ten anchors spread over the extract
        la, lo = latlon[a]
        _, _, dist = geod.inv(np.full(len(ids), lo), np.full(len(ids), la), lon, lat)
        far = np.flatnonzero((dist > 1000.0) & (dist < 2000.0))
        if len(far) == 0:
            continue
        b = ids[far[np.argmax(dist[far])]]
        planar = np.linalg.norm(xy[a] - xy[b])
        geodesic = dist[far].max()
        assert abs(planar - geodesic) / geodesic < 1e-3, (a, b, planar, geodesic)
        pairs += 1
    assert pairs >= 5


def test_unproject_inverts_project(shared_osm_dir):
    path = shared_file(shared_osm_dir, "tampa_heights.osm")
    road_map = read_cached(str(path))
    lat, lon = np.array(list(tampa_node_latlon(path).values())).T
    x, y = project(lat, lon, road_map.origin_lat, road_map.origin_lon)
    lat2, lon2 = unproject(x, y, road_map.origin_lat, road_map.origin_lon)
    assert np.abs(lat2 - lat).max() < 1e-7 and np.abs(lon2 - lon).max() < 1e-7
    origin = (road_map.origin_lat, road_map.origin_lon)
    x0, y0 = project(*origin, *origin)
    assert abs(float(x0)) < 1e-6 and abs(float(y0)) < 1e-6
    xe, yn = project(origin[0] + 0.01, origin[1] + 0.01, *origin)
    assert xe > 900 and yn > 1000  # east is +x, north is +y


# --- Overpass JSON ----------------------------------------------------------------------------


def test_overpass_json_gives_the_same_ways_as_xml(tmp_path):
    nodes = grid_nodes()
    ways = [
        (11, [1, 2, 3], {"highway": "primary", "name": "Main St", "lanes": "4"}),
        (12, [3, 4, 5], {"highway": "residential", "oneway": "-1", "bridge": "yes"}),
        (13, [5, 6], {"highway": "footway"}),
        (14, [6, 7, 8], {"highway": "motorway_link", "width": "18'"}),
    ]
    from_xml = read_osm(write(tmp_path, "x.osm", osm_xml(nodes, ways)))
    for name, text in [
        ("nodes.json", overpass_json(nodes, ways)),
        ("geom.json", overpass_json(nodes, ways, geometry=True)),
    ]:
        from_json = read_osm(write(tmp_path, name, text))
        assert from_json.origin_lat == from_xml.origin_lat
        assert from_json.origin_lon == from_xml.origin_lon
        assert [w.id for w in from_json.ways] == [w.id for w in from_xml.ways] == [11, 12, 14]
        for a, b in zip(from_xml.ways, from_json.ways):
            np.testing.assert_array_equal(a.node_ids, b.node_ids)
            np.testing.assert_allclose(a.xy, b.xy, atol=1e-6)
            assert (a.name, a.highway, a.width_m, a.width_rule, a.layer, a.bridge, a.oneway) == (
                b.name,
                b.highway,
                b.width_m,
                b.width_rule,
                b.layer,
                b.bridge,
                b.oneway,
            )


# --- bad input --------------------------------------------------------------------------------


def assert_names_file(path: Path, match: str, **kw) -> None:
    with pytest.raises(ScenarioError, match=match) as err:
        read_osm(path, **kw)
    line = err.value.line()
    assert str(path) in line and "\n" not in line, line


def test_missing_file_and_unsupported_type(tmp_path):
    assert_names_file(tmp_path / "nowhere.osm", "file not found")
    assert_names_file(write(tmp_path, "city.txt", "hello"), "unsupported file type")
    assert_names_file(write(tmp_path, "city.osm.pbf.gz", b"x"), "unsupported file type")
    assert_names_file(write(tmp_path, "city", b"x"), "unsupported file type")


def test_truncated_real_files(shared_osm_dir, tmp_path):
    xml = shared_file(shared_osm_dir, "tampa_heights.osm").read_bytes()
    assert_names_file(write(tmp_path, "cut.osm", xml[: len(xml) // 2]), "truncated or malformed OSM XML")
    gz = shared_file(shared_osm_dir, "tampa_ybor_arterials.osm.gz").read_bytes()
    assert_names_file(write(tmp_path, "cut.osm.gz", gz[: len(gz) // 2]), "truncated or malformed")
    xz = lzma.compress(xml[:200_000])
    assert_names_file(write(tmp_path, "cut.osm.xz", xz[: len(xz) // 2]), "truncated or malformed xz")
    utc = shared_file(shared_osm_dir, "san_diego_utc.osm")
    pbf = write_pbf(utc, tmp_path / "whole.osm.pbf").read_bytes()
    assert_names_file(write(tmp_path, "cut.osm.pbf", pbf[: len(pbf) // 2]), "truncated or malformed OSM PBF")


def test_garbage_and_malformed_osm(tmp_path):
    garbage = bytes(np.random.default_rng(3).integers(0, 256, 4096, dtype=np.uint8))
    assert_names_file(write(tmp_path, "noise.osm", garbage), "truncated or malformed OSM XML")
    assert_names_file(write(tmp_path, "noise.osm.pbf", garbage), "truncated or malformed OSM PBF")
    assert_names_file(write(tmp_path, "noise.osm.bz2", garbage), "truncated or malformed")
    assert_names_file(write(tmp_path, "empty.osm", b""), "truncated or malformed OSM XML")
    bad_coord = osm_xml(grid_nodes(), [(1, [1, 2], {"highway": "residential"})]).replace(
        f'lat="{LAT0:.7f}"', 'lat="north"', 1
    )
    assert_names_file(write(tmp_path, "coord.osm", bad_coord), "truncated or malformed OSM XML")


def test_malformed_overpass_json(tmp_path):
    good = overpass_json(grid_nodes(), [(1, [1, 2], {"highway": "residential"})])
    assert_names_file(write(tmp_path, "cut.json", good[: len(good) // 2]), "malformed Overpass JSON")
    assert_names_file(write(tmp_path, "list.json", "[1, 2]"), "no 'elements' list")
    assert_names_file(
        write(
            tmp_path,
            "bad.json",
            json.dumps({"elements": [{"type": "way", "id": 1, "nodes": ["a"], "tags": {"highway": "primary"}}]}),
        ),
        "element 0",
    )
    assert_names_file(
        write(
            tmp_path,
            "remark.json",
            json.dumps({"elements": [], "remark": 'runtime error: Query timed out in "query" at line 3'}),
        ),
        "Overpass reported an error",
    )


def test_no_drivable_ways(tmp_path):
    footways = osm_xml(grid_nodes(), [(1, [1, 2], {"highway": "footway"})])
    assert_names_file(write(tmp_path, "paths.osm", footways), "no drivable ways")
    no_nodes = osm_xml({}, [(1, [1, 2], {"highway": "primary"})])  # an Overpass `out;` without `>;`
    assert_names_file(write(tmp_path, "bare.osm", no_nodes), "1 ways lack their nodes")
    assert_names_file(write(tmp_path, "empty.json", '{"elements": []}'), "no drivable ways")


def test_bad_bbox_origin_and_classes_name_the_key(tmp_path):
    path = write(tmp_path, "ok.osm", osm_xml(grid_nodes(), [(1, [1, 2], {"highway": "primary"})]))
    for kw, key in [
        ({"bbox": (28.0, -82.0, 27.0, -81.0)}, "bbox"),
        ({"bbox": (1, 2)}, "bbox"),
        ({"origin": (95.0, 0.0)}, "origin"),
        ({"classes": []}, "classes"),
    ]:
        with pytest.raises(ScenarioError) as err:
            read_osm(path, **kw)
        assert err.value.key == key and str(path) in err.value.line()


def test_a_node_off_the_globe_is_named_as_such(tmp_path):
    nodes = dict(grid_nodes())
    first = next(iter(nodes))
    nodes[first] = (95.0, nodes[first][1])  # latitude 95: not a missing node, a wrong one
    way = [(1, list(nodes)[:2], {"highway": "primary"})]
    assert_names_file(write(tmp_path, "north.osm", osm_xml(nodes, way)), rf"node {first} lies off the globe \(lat 95,")
    elements = [
        {"type": "node", "id": 7, "lat": 10.0, "lon": 200.0},
        {"type": "node", "id": 8, "lat": 10.0, "lon": 10.001},
        {"type": "way", "id": 1, "nodes": [7, 8], "tags": {"highway": "primary"}},
    ]
    assert_names_file(
        write(tmp_path, "east.json", json.dumps({"elements": elements})),
        r"node 7 lies off the globe \(lat 10, lon 200\)",
    )


def test_duplicate_ways_are_dropped_with_a_warning_and_conflicts_named(tmp_path, capsys):
    nodes = grid_nodes()
    tags = {"highway": "primary"}
    twice = osm_xml(nodes, [(1, [1, 2, 3], tags), (1, [1, 2, 3], tags), (2, [1, 2, 3], tags), (3, [3, 4], tags)])
    ways = read_osm(write(tmp_path, "twice.osm", twice)).ways
    assert sorted({w.id for w in ways}) == [1, 3]  # way 1's copy and way 2 (the same road) left out
    assert "2 duplicate way(s) left out (exact copies)" in capsys.readouterr().err
    clash = osm_xml(nodes, [(1, [1, 2, 3], tags), (1, [1, 2, 4], tags)])
    assert_names_file(write(tmp_path, "clash.osm", clash), "way 1 appears twice with different nodes or tags")


def test_copies_drawn_over_other_nodes_at_the_same_positions_are_dropped(tmp_path, capsys):
    """A way copied 40 times with new way and node ids (an editor's paste): one road is left, so the
    walls are built once and the crossing search does not meet 40 x 40 overlapping pairs."""
    nodes = dict(grid_nodes())
    tags = {"highway": "primary"}
    ways = [(1, [1, 2, 3], tags), (2, [3, 4], tags)]
    for k in range(40):
        ids = [10_000 + 10 * k + j for j in range(3)]
        nodes.update({new: nodes[old] for new, old in zip(ids, [1, 2, 3])})
        ways.append((100 + k, ids, tags))
    ways.append((999, [10_000, 10_001], {"highway": "secondary"}))  # the same place, other tags: a road of its own
    got = read_osm(write(tmp_path, "pasted.osm", osm_xml(nodes, ways))).ways
    assert sorted(w.id for w in got) == [1, 2, 999]
    assert "40 duplicate way(s) left out (exact copies)" in capsys.readouterr().err


def test_duplicate_nodes_are_dropped_with_a_warning_and_conflicts_named(tmp_path, capsys):
    nodes = grid_nodes()
    tags = {"highway": "primary"}
    text = osm_xml(nodes, [(1, [1, 2, 3, 4], tags)])
    lat, lon = nodes[2]
    copy = f'  <node id="2" version="1" lat="{lat:.7f}" lon="{lon:.7f}"/>\n'
    twice = text.replace("  <way ", copy + "  <way ", 1)
    way = read_osm(write(tmp_path, "twice.osm", twice)).ways[0]
    assert way.node_ids.tolist() == [1, 2, 3, 4]
    assert "1 duplicate node(s) left out (exact copies)" in capsys.readouterr().err
    moved = text.replace("  <way ", copy.replace(f'lat="{lat:.7f}"', f'lat="{lat + 0.001:.7f}"') + "  <way ", 1)
    assert_names_file(write(tmp_path, "moved.osm", moved), "node 2 appears twice with different positions")
    elements = [{"type": "node", "id": k, "lat": a, "lon": b} for k, (a, b) in nodes.items()]
    elements += [
        {"type": "node", "id": 2, "lat": lat, "lon": lon},
        {"type": "way", "id": 1, "nodes": [1, 2, 3], "tags": tags},
    ]
    assert len(read_osm(write(tmp_path, "twice.json", json.dumps({"elements": elements}))).ways) == 1
    assert "1 duplicate node(s) left out" in capsys.readouterr().err
    elements[-2] = {"type": "node", "id": 2, "lat": lat, "lon": lon, "tags": {"highway": "traffic_signals"}}
    assert_names_file(
        write(tmp_path, "tagged.json", json.dumps({"elements": elements})), "node 2 appears twice with different tags"
    )
