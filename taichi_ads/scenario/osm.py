"""Reading OpenStreetMap extracts into a `RoadMap`: drivable ways with widths, levels and one-way flags,
building footprints, all projected to a local transverse Mercator frame.

OSM XML (plain, gzip, bzip2, xz) and PBF go through pyosmium; Overpass JSON through a small parser of
its `elements` list. Every problem with the input becomes one `ScenarioError` naming the file, never a
pyosmium traceback. Imports `errors`, `scenario.roads` and `scenario.speed_limits` of the package only;
no Taichi.
"""

from __future__ import annotations

import bz2
import functools
import gzip
import json
import lzma
import math
import re
import sys
import zlib
from array import array
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import osmium
import pyproj

from taichi_ads.errors import ScenarioError
from taichi_ads.scenario.roads import Building, RoadMap, Way
from taichi_ads.scenario.speed_limits import parse_maxspeed

DRIVABLE_CLASSES = frozenset(
    {
        "motorway",
        "trunk",
        "primary",
        "secondary",
        "tertiary",
        "unclassified",
        "residential",
        "living_street",
        "service",
        "motorway_link",
        "trunk_link",
        "primary_link",
        "secondary_link",
        "tertiary_link",
    }
)

LANE_WIDTH_M = 3.5  # width of one lane when a way has a lanes count [m]

# Carriageway width by highway class when a way has neither `width` nor lanes:
# (two-way, one-way) [m]. Motorway: 2 x 3 lanes x 3.5 m, one carriageway 3 x 3.5 m.
CLASS_WIDTH_M: dict[str, tuple[float, float]] = {
    "motorway": (21.0, 10.5),
    "trunk": (14.0, 7.0),
    "primary": (12.0, 7.0),
    "secondary": (10.0, 7.0),
    "tertiary": (8.0, 5.0),
    "unclassified": (6.0, 4.0),
    "residential": (7.0, 4.5),
    "living_street": (5.0, 4.0),
    "service": (4.0, 4.0),
    "motorway_link": (5.0, 5.0),
    "trunk_link": (5.0, 5.0),
    "primary_link": (5.0, 5.0),
    "secondary_link": (5.0, 5.0),
    "tertiary_link": (5.0, 5.0),
}
OTHER_CLASS = "unclassified"  # the width of classes a scenario adds beyond the table ("track")

LEVEL_HEIGHT_M = 3.0  # building height per `building:levels` [m]
DEFAULT_BUILDING_HEIGHT_M = 6.0  # building with neither `height` nor levels [m]

SUFFIXES = (".osm", ".osm.gz", ".osm.bz2", ".osm.xz", ".osm.pbf", ".json")
_COMPRESSIONS = (".gz", ".bz2", ".xz")
_FORMATS = {".osm": "xml", ".xml": "xml", ".pbf": "pbf", ".json": "json"}
_NO = ("no", "false", "0")

# A raw way: (id, tags, node ids, lat, lon), missing nodes as NaN coordinates.
_RawWay = tuple[int, dict, np.ndarray, np.ndarray, np.ndarray]


# --- projection -------------------------------------------------------------------------------


@functools.lru_cache(maxsize=32)
def _transformer(origin_lat: float, origin_lon: float) -> pyproj.Transformer:
    tmerc = pyproj.CRS.from_proj4(
        f"+proj=tmerc +lat_0={origin_lat!r} +lon_0={origin_lon!r} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
    )
    return pyproj.Transformer.from_crs("EPSG:4326", tmerc, always_xy=True)


def project(lat, lon, origin_lat: float, origin_lon: float) -> tuple[np.ndarray, np.ndarray]:
    """Degrees to east, north metres in the transverse Mercator frame about the origin (WGS84)."""
    x, y = _transformer(float(origin_lat), float(origin_lon)).transform(
        np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)
    )
    return np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)


def unproject(x, y, origin_lat: float, origin_lon: float) -> tuple[np.ndarray, np.ndarray]:
    """East, north metres about the origin back to (lat, lon) degrees: the inverse of `project`."""
    lon, lat = _transformer(float(origin_lat), float(origin_lon)).transform(
        np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64), direction="INVERSE"
    )
    return np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)


# --- tag rules --------------------------------------------------------------------------------

_METRES = re.compile(r"^(\d+(?:[.,]\d+)?|[.,]\d+)\s*(?:m|metres?|meters?)?$")
_FEET = re.compile(
    r"^(?:(\d+(?:\.\d+)?)\s*(?:'|ft|feet|foot))?"
    r"\s*(?:(\d+(?:\.\d+)?)\s*(?:\"|in|inch|inches))?$"
)


def parse_length_m(text: str | None) -> float | None:
    """A length tag in metres ("7.5", "7.5 m", "7,5") or feet and inches ("24'", "7'6\\"", "24 ft").

    None when absent, unreadable, or not a plausible length (0, 1000] m, so the next rule applies.
    """
    if text is None:
        return None
    s = text.strip().lower()
    value = None
    if m := _METRES.match(s):
        value = float(m.group(1).replace(",", "."))
    elif (m := _FEET.match(s)) and (m.group(1) or m.group(2)):
        value = float(m.group(1) or 0.0) * 0.3048 + float(m.group(2) or 0.0) * 0.0254
    if value is None or not (0.0 < value <= 1000.0):
        return None
    return value


def _count(text: str | None) -> int | None:
    """A positive lane or level count, else None ("2;3" and the like are not one number)."""
    if text is None:
        return None
    try:
        n = float(text.strip())
    except ValueError:
        return None
    return int(math.ceil(n)) if 0 < n <= 50 else None


def way_oneway(tags: dict, highway: str) -> tuple[bool, bool]:
    """(one-way, reversed): yes/true/1 and -1/reverse; motorways and roundabouts imply one-way."""
    value = tags.get("oneway", "").strip().lower()
    if value in ("yes", "true", "1"):
        return True, False
    if value in ("-1", "reverse"):
        return True, True
    if value in _NO:
        return False, False
    implied = highway == "motorway" or tags.get("junction") in ("roundabout", "circular")
    return implied, False


def way_width(tags: dict, highway: str, oneway: bool) -> tuple[float, str]:
    """(width [m], rule): the `width` tag, else lanes x 3.5 m, else the class default."""
    width = parse_length_m(tags.get("width"))
    if width is not None:
        return width, "width"
    lanes = _count(tags.get("lanes"))  # the total of both directions on a two-way road
    if lanes is None:
        fwd, bwd = _count(tags.get("lanes:forward")), _count(tags.get("lanes:backward"))
        both = _count(tags.get("lanes:both_ways")) or 0  # a shared centre turn lane
        if fwd is not None and bwd is not None:
            lanes = fwd + bwd + both
        elif oneway and (fwd or bwd):
            lanes = (fwd or bwd) + both
    if lanes is not None:
        return lanes * LANE_WIDTH_M, "lanes"
    two_way, one_way = CLASS_WIDTH_M.get(highway, CLASS_WIDTH_M[OTHER_CLASS])
    return (one_way if oneway else two_way), "class_default"


def way_layer(tags: dict) -> tuple[int, bool, bool]:
    """(layer, bridge, tunnel): `layer` if an integer, else 1 on a bridge, -1 in a tunnel, or 0."""
    bridge = tags.get("bridge", "no").strip().lower() not in _NO
    tunnel = tags.get("tunnel", "no").strip().lower() not in _NO
    try:
        layer = int(tags.get("layer", "").strip())
    except ValueError:
        layer = 1 if bridge else -1 if tunnel else 0
    return layer, bridge, tunnel


def building_height(tags: dict) -> tuple[float, str]:
    """(height [m], rule): `height`, else `building:levels` x 3 m, else 6 m."""
    height = parse_length_m(tags.get("height"))
    if height is not None:
        return height, "height"
    levels = _count(tags.get("building:levels"))
    if levels is not None:
        return levels * LEVEL_HEIGHT_M, "levels"
    return DEFAULT_BUILDING_HEIGHT_M, "default"


# --- reading files ----------------------------------------------------------------------------


def _file_kind(path: Path) -> tuple[str, str]:
    """(format, compression) from the name, e.g. ("xml", ".gz"); ScenarioError when unsupported."""
    suffixes = [s.lower() for s in path.suffixes]
    comp = suffixes.pop() if suffixes and suffixes[-1] in _COMPRESSIONS else ""
    fmt = _FORMATS.get(suffixes[-1] if suffixes else "")
    if fmt is None or (fmt == "pbf" and comp):
        raise ScenarioError(
            f"unsupported file type '{''.join(path.suffixes) or path.name}': expected one of " + ", ".join(SUFFIXES),
            file=str(path),
        )
    return fmt, comp


def _decompressed(path: Path, comp: str) -> bytes:
    data = path.read_bytes()
    try:
        if comp == ".gz":
            return gzip.decompress(data)
        if comp == ".bz2":
            return bz2.decompress(data)
        if comp == ".xz":
            return lzma.decompress(data)
    except (OSError, EOFError, ValueError, lzma.LZMAError, zlib.error) as e:
        message = f"truncated or malformed {comp[1:]} data: {e}"
        raise ScenarioError(message, file=str(path)) from None
    return data


def _wanted(tags, classes: frozenset) -> bool:
    return tags.get("highway") in classes or tags.get("building", "no") != "no"


def _without_duplicate_ways(raw: list, path: Path) -> list:
    """The ways once each: an exact copy (the same id twice, or another id with the same nodes, or
    with nodes of other ids at the very same positions, and the same tags) is dropped with a
    one-line warning, since overlapping copies would build walls twice and make the crossing search
    quadratic in the copies; one id with two different contents is an error naming it."""
    by_id: dict[int, tuple] = {}
    seen: set = set()
    out, copies = [], 0
    for way in raw:
        way_id, tags, refs, lat, lon = way
        content = (tuple(refs.tolist()), tuple(sorted(tags.items())))
        if way_id in by_id:
            if by_id[way_id] != content:
                raise ScenarioError(
                    f"way {way_id} appears twice with different nodes or tags; an extract holds each way once",
                    file=str(path),
                )
            copies += 1
            continue
        by_id[way_id] = content
        drawn = (np.asarray(lat).tobytes(), np.asarray(lon).tobytes(), content[1])  # where it lies, not its nodes
        if content in seen or (not np.isnan(lat).any() and drawn in seen):
            copies += 1
            continue
        seen.add(content)
        seen.add(drawn)
        out.append(way)
    if copies:
        print(f"taichi-ads: warning: {path}: {copies} duplicate way(s) left out (exact copies)", file=sys.stderr)
    return out


class _NodeLog:
    """Every node's id, position and a digest of its tags, kept in flat arrays (8 bytes a field) so
    that a node id given twice can be told apart: an exact copy is left out with a one-line warning,
    one id at two positions (or with two sets of tags) is an error naming it. Without this check the
    last copy silently won."""

    def __init__(self):
        self.ids, self.a, self.b, self.tags = (array("q") for _ in range(4))

    def add(self, node_id: int, a: int, b: int, tags) -> None:
        """a, b: the position as two integers (libosmium's fixed-point x, y, or the float's bits)."""
        self.ids.append(node_id)
        self.a.append(a)
        self.b.append(b)
        self.tags.append(hash(tuple(sorted(tags))) if tags else 0)

    def check(self, path: Path, describe) -> None:
        """describe(row) -> text of one copy, for the error."""
        ids = np.frombuffer(self.ids, dtype=np.int64)
        if len(ids) < 2:
            return
        order = np.argsort(ids, kind="stable")
        same = ids[order][1:] == ids[order][:-1]
        if not same.any():
            return
        rows = np.stack([np.frombuffer(v, dtype=np.int64) for v in (self.a, self.b, self.tags)], 1)
        first, second = order[:-1][same], order[1:][same]  # consecutive copies of one id
        clash = np.flatnonzero((rows[first] != rows[second]).any(axis=1))
        if len(clash):
            i, j = int(first[clash[0]]), int(second[clash[0]])
            what = "positions" if (rows[i, :2] != rows[j, :2]).any() else "tags"
            raise ScenarioError(
                f"node {int(ids[i])} appears twice with different {what} ({describe(i)} and "
                f"{describe(j)}); an extract holds each node once",
                file=str(path),
            )
        print(
            f"taichi-ads: warning: {path}: {int(same.sum())} duplicate node(s) left out (exact copies)", file=sys.stderr
        )


_NO_COORDINATE = 2**31 - 1  # libosmium's x of a location never set (a node missing from the file)


def _off_the_globe(node_id: int, lat: float, lon: float, where) -> None:
    raise ScenarioError(
        f"node {node_id} lies off the globe (lat {lat:.7g}, lon {lon:.7g}); latitudes run "
        "from -90 to 90 degrees, longitudes from -180 to 180",
        file=str(where),
    )


def _read_osmium(path: Path, fmt: str, comp: str, classes: frozenset):
    """Ways worth keeping and the header's bounds, from XML or PBF through pyosmium."""
    label = "OSM PBF" if fmt == "pbf" else "OSM XML"
    ways: list[_RawWay] = []
    nodes = _NodeLog()
    try:
        if comp == ".xz":  # libosmium reads gzip and bzip2 itself, not xz
            source = osmium.io.FileBuffer(_decompressed(path, comp), "osm")
        else:
            source = osmium.io.File(str(path), "pbf" if fmt == "pbf" else "osm" + comp)
        fp = osmium.FileProcessor(source, osmium.osm.NODE | osmium.osm.WAY | osmium.osm.RELATION).with_locations()
        box = fp.header.box()
        bounds = (
            (box.bottom_left.lat, box.bottom_left.lon, box.top_right.lat, box.top_right.lon) if box.valid() else None
        )
        restrictions: list[tuple] = []
        for obj in fp:
            if obj.is_node():  # nodes feed the location cache, and the duplicate check
                loc = obj.location
                nodes.add(obj.id, loc.x, loc.y, [(t.k, t.v) for t in obj.tags])
                continue
            if obj.is_relation():
                found = turn_restriction(dict(obj.tags), [(m.type, m.ref, m.role) for m in obj.members])
                if found:
                    restrictions.append(found)
                continue
            if not _wanted(obj.tags, classes):
                continue
            n = len(obj.nodes)
            refs = np.empty(n, dtype=np.int64)
            lat = np.full(n, np.nan)
            lon = np.full(n, np.nan)
            for i, node in enumerate(obj.nodes):
                refs[i] = node.ref
                loc = node.location
                if loc.valid():
                    lat[i], lon[i] = loc.lat, loc.lon
                elif loc.x != _NO_COORDINATE:  # the node is there, but off the globe
                    _off_the_globe(node.ref, loc.lat_without_check(), loc.lon_without_check(), path)
            ways.append((obj.id, dict(obj.tags), refs, lat, lon))
    except (RuntimeError, ValueError, osmium.InvalidLocationError) as e:
        raise ScenarioError(f"truncated or malformed {label}: {e}", file=str(path)) from None
    nodes.check(path, lambda k: f"lat {nodes.b[k] / 1e7:.7f}, lon {nodes.a[k] / 1e7:.7f}")
    return ways, bounds, restrictions


def _read_overpass_json(path: Path, comp: str, classes: frozenset):
    """Ways worth keeping from Overpass JSON: `elements`, nodes with lat/lon, ways with `nodes`
    and, from `out geom`, `geometry`."""
    where = str(path)
    try:
        doc = json.loads(_decompressed(path, comp))
    except ValueError as e:  # JSONDecodeError and UnicodeDecodeError
        raise ScenarioError(f"truncated or malformed Overpass JSON: {e}", file=where) from None
    elements = doc.get("elements") if isinstance(doc, dict) else None
    if not isinstance(elements, list):
        raise ScenarioError("malformed Overpass JSON: no 'elements' list", file=where)
    remark = doc.get("remark")
    if isinstance(remark, str) and "error" in remark.lower():  # e.g. a timeout: the data is partial
        raise ScenarioError(f"Overpass reported an error, the extract is incomplete: {remark}", file=where)
    coords: dict[int, tuple[float, float]] = {}
    nodes = _NodeLog()
    way_elements, restrictions = [], []
    for k, el in enumerate(elements):
        try:
            kind = el.get("type")
            if kind == "node" and "lat" in el:
                coords[int(el["id"])] = (float(el["lat"]), float(el["lon"]))
                bits = np.array(coords[int(el["id"])]).view(np.int64)
                nodes.add(
                    int(el["id"]),
                    int(bits[1]),
                    int(bits[0]),
                    [(str(a), str(b)) for a, b in (el.get("tags") or {}).items()],
                )
                if not (-90.0 <= coords[int(el["id"])][0] <= 90.0 and -180.0 <= coords[int(el["id"])][1] <= 180.0):
                    _off_the_globe(int(el["id"]), *coords[int(el["id"])], where)
            elif kind == "way":
                way_elements.append((k, el))
            elif kind == "relation":
                members = [
                    (
                        {"node": "n", "way": "w", "relation": "r"}.get(m.get("type"), "?"),
                        int(m["ref"]),
                        str(m.get("role", "")),
                    )
                    for m in el.get("members") or []
                ]
                found = turn_restriction({str(a): str(b) for a, b in (el.get("tags") or {}).items()}, members)
                if found:
                    restrictions.append(found)
        except (AttributeError, KeyError, TypeError, ValueError) as e:
            message = f"malformed Overpass JSON: element {k}: {e!r}"
            raise ScenarioError(message, file=where) from None
    as_float = lambda v: float(np.int64(v).view(np.float64))  # noqa: E731
    nodes.check(path, lambda k: f"lat {as_float(nodes.b[k]):.7f}, lon {as_float(nodes.a[k]):.7f}")
    ways: list[_RawWay] = []
    for k, el in way_elements:
        try:
            tags = el.get("tags") or {}
            if not _wanted(tags, classes):
                continue
            refs = np.asarray([int(r) for r in el["nodes"]], dtype=np.int64)
            lat = np.full(len(refs), np.nan)
            lon = np.full(len(refs), np.nan)
            geometry = el.get("geometry")
            if geometry is not None and len(geometry) != len(refs):
                raise ValueError(f"{len(geometry)} geometry points for {len(refs)} nodes")
            for i, ref in enumerate(refs.tolist()):
                point = geometry[i] if geometry is not None else None
                if point:
                    lat[i], lon[i] = float(point["lat"]), float(point["lon"])
                elif ref in coords:
                    lat[i], lon[i] = coords[ref]
            ways.append((int(el["id"]), {str(a): str(b) for a, b in tags.items()}, refs, lat, lon))
        except (AttributeError, KeyError, TypeError, ValueError) as e:
            message = f"malformed Overpass JSON: element {k} (a way): {e!r}"
            raise ScenarioError(message, file=where) from None
    return ways, None, restrictions


# --- the road map -----------------------------------------------------------------------------


def turn_restriction(tags: dict, members: list[tuple[str, int, str]]) -> tuple | None:
    """(kind, from way id, via node id, to way id) of a `type=restriction` relation (kind e.g.
    no_left_turn, only_straight_on; `restriction:motorcar` counts too), or None: not one, or one whose
    via is a way (not read)."""
    if tags.get("type") != "restriction":
        return None
    kind = tags.get("restriction") or tags.get("restriction:motorcar")
    if not kind or not (kind.startswith("no_") or kind.startswith("only_")):
        return None
    role = {r: [(kind_, ref) for kind_, ref, rr in members if rr == r] for r in ("from", "via", "to")}
    if len(role["from"]) != 1 or len(role["via"]) != 1 or len(role["to"]) != 1:
        return None
    (fk, f), (vk, v), (tk, to) = role["from"][0], role["via"][0], role["to"][0]
    if not (fk == "w" and vk == "n" and tk == "w"):
        return None
    return (kind, int(f), int(v), int(to))


def _present_runs(valid: np.ndarray) -> list[slice]:
    """Maximal runs of nodes present in the file, at least 2 long: a way leaving a cropped extract
    and coming back must not get a straight chord across the part that is missing."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], valid.astype(np.int8), [0]))))
    return [slice(a, b) for a, b in zip(edges[::2], edges[1::2]) if b - a >= 2]


def _check_box(bbox, path: Path) -> tuple[float, float, float, float] | None:
    if bbox is None:
        return None
    try:
        s, w, n, e = (float(v) for v in bbox)
    except (TypeError, ValueError):
        raise ScenarioError(
            f"bbox must be (south, west, north, east) degrees, got {bbox!r}", file=str(path), key="bbox"
        ) from None
    if not (-90 <= s < n <= 90 and -180 <= w < e <= 180):
        raise ScenarioError(
            f"bbox (south, west, north, east) = {bbox!r} is empty or off the globe", file=str(path), key="bbox"
        )
    return s, w, n, e


def _check_origin(origin, path: Path) -> tuple[float, float] | None:
    if origin is None:
        return None
    try:
        lat, lon = (float(v) for v in origin)
    except (TypeError, ValueError):
        raise ScenarioError(
            f"origin must be (lat, lon) degrees, got {origin!r}", file=str(path), key="origin"
        ) from None
    if not (-90 < lat < 90 and -180 <= lon <= 180):
        raise ScenarioError(f"origin {origin!r} is off the globe", file=str(path), key="origin")
    return lat, lon


def _inside(lat: np.ndarray, lon: np.ndarray, bbox) -> bool:
    s, w, n, e = bbox
    return bool(np.any((lat >= s) & (lat <= n) & (lon >= w) & (lon <= e)))


def read_osm(path, classes: Iterable[str] = DRIVABLE_CLASSES, bbox=None, origin=None) -> RoadMap:
    """Read an OSM extract into a `RoadMap`.

    path: .osm, .osm.gz, .osm.bz2, .osm.xz, .osm.pbf or Overpass .json.
    classes: the `highway` values kept for driving.
    bbox: (south, west, north, east) [deg]; keeps ways with any node inside and clips nothing.
    origin: (lat, lon) [deg] of the local frame; default the centre of bbox, else of the file's
        bounds, else of the kept ways' nodes.
    """
    path = Path(path)
    if isinstance(classes, str):
        classes = [classes]
    classes = frozenset(classes)
    if not classes or not all(isinstance(c, str) for c in classes):
        raise ScenarioError(
            f"classes must be highway names, got {sorted(map(repr, classes))}", file=str(path), key="classes"
        )
    bbox = _check_box(bbox, path)
    origin = _check_origin(origin, path)
    fmt, comp = _file_kind(path)
    if not path.is_file():
        raise ScenarioError("file not found" if not path.exists() else "not a file", file=str(path))
    try:
        path.open("rb").close()
    except OSError as e:
        raise ScenarioError(f"cannot read the file: {e.strerror}", file=str(path)) from None
    if fmt == "json":
        raw, file_bounds, restrictions = _read_overpass_json(path, comp, classes)
    else:
        raw, file_bounds, restrictions = _read_osmium(path, fmt, comp, classes)

    raw = _without_duplicate_ways(raw, path)
    roads, houses, n_incomplete = [], [], 0
    for way_id, tags, refs, lat, lon in raw:
        valid = ~np.isnan(lat)
        highway = tags.get("highway")
        if highway in classes:
            if tags.get("area", "no") == "yes":  # a square or a car park drawn as a polygon
                continue
            runs = _present_runs(valid)
            n_incomplete += not runs
            roads += [(way_id, tags, refs[r], lat[r], lon[r]) for r in runs]
        elif valid.all() and len(refs) - (refs[0] == refs[-1]) >= 3:  # a whole footprint ring
            ring = slice(0, len(refs) - 1) if refs[0] == refs[-1] else slice(None)
            houses.append((way_id, tags, refs[ring], lat[ring], lon[ring]))
    if bbox is not None:
        roads = [r for r in roads if _inside(r[3], r[4], bbox)]
        houses = [h for h in houses if _inside(h[3], h[4], bbox)]
    if not roads:
        where = f"inside bbox {bbox}" if bbox else "in the file"
        note = f"; {n_incomplete} ways lack their nodes" if n_incomplete else ""
        kept = "" if classes == DRIVABLE_CLASSES else f" (classes {', '.join(sorted(classes))})"
        raise ScenarioError(f"no drivable ways{kept} {where}{note}", file=str(path))

    if bbox is not None:
        bounds = bbox
    elif file_bounds is not None:
        bounds = file_bounds
    else:
        lat_all = np.concatenate([r[3] for r in roads])
        lon_all = np.concatenate([r[4] for r in roads])
        bounds = (lat_all.min(), lon_all.min(), lat_all.max(), lon_all.max())
    bounds = tuple(float(v) for v in bounds)
    if origin is None:
        origin = ((bounds[0] + bounds[2]) / 2.0, (bounds[1] + bounds[3]) / 2.0)

    # One projection call for every node, then split back per way.
    items = roads + houses
    x, y = project(np.concatenate([it[3] for it in items]), np.concatenate([it[4] for it in items]), *origin)
    xy_all = np.stack([x, y], axis=1)
    splits = np.cumsum([len(it[2]) for it in items])[:-1]
    xys = np.split(xy_all, splits)

    ways = []
    for (way_id, tags, refs, _, _), xy in zip(roads, xys[: len(roads)]):
        highway = tags["highway"]
        oneway, backwards = way_oneway(tags, highway)
        if backwards:
            refs, xy = refs[::-1], xy[::-1]
        width, rule = way_width(tags, highway, oneway)
        layer, bridge, tunnel = way_layer(tags)
        ways.append(
            Way(
                id=int(way_id),
                name=tags.get("name") or tags.get("ref") or "",
                highway=highway,
                node_ids=np.ascontiguousarray(refs),
                xy=np.ascontiguousarray(xy),
                width_m=float(width),
                width_rule=rule,
                layer=layer,
                bridge=bridge,
                tunnel=tunnel,
                oneway=oneway,
                maxspeed_mps=parse_maxspeed(tags.get("maxspeed")),
            )
        )
    buildings = []
    for (way_id, tags, _, _, _), xy in zip(houses, xys[len(roads) :]):
        height, rule = building_height(tags)
        buildings.append(
            Building(id=int(way_id), xy=np.ascontiguousarray(xy), height_m=float(height), height_rule=rule)
        )
    return RoadMap(
        source=str(path),
        origin_lat=float(origin[0]),
        origin_lon=float(origin[1]),
        ways=ways,
        buildings=buildings,
        bounds_latlon=bounds,
        restrictions=restrictions,
    )
