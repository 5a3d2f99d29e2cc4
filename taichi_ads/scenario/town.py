"""Scenario files of kind `roads`: hand-written centre-lines (the built-in town) -> `Scenario`.

Owns the file format (documented in scenarios/town.yaml) and its checks: every bad input raises a
one-line `ScenarioError` naming the file, the key and what is allowed. Corners written as
[x, y, r] are rounded by r-metre arcs and `arc:` items are expanded here, so `mesh` only ever
sees polylines. Imports `errors` and `scenario.mesh`; no Taichi.
"""

from __future__ import annotations

import difflib
from pathlib import Path

import numpy as np
import yaml

from ..errors import ScenarioError
from .core import Scenario
from .mesh import Road, arc_points, build_scenario, fillet_corner, road_graph

TOP_KEYS = ("name", "kind", "credits", "description", "waypoint_spacing_m", "roads", "roads_from", "route", "spawn")
ROAD_KEYS = ("name", "width_m", "z_m", "points")
ARC_KEYS = ("center", "radius_m", "start_deg", "end_deg")
ROUTE_KEYS = ("roads", "points", "closed")
SPAWN_KEYS = ("x", "y", "heading_deg")
JOIN_TOL_M = 0.5  # route roads must meet end to start within this [m]


class _Where:
    """Carries the file name into every error so each check stays one line."""

    def __init__(self, file):
        self.file = str(file)

    def fail(self, key: str | None, message: str):
        raise ScenarioError(message, file=self.file, key=key)

    def keys(self, data, allowed, key: str, required=()):
        if not isinstance(data, dict):
            self.fail(key or None, f"must be a mapping with keys {', '.join(allowed)}")
        for k in data:
            if k not in allowed:
                near = difflib.get_close_matches(str(k), allowed, n=1)
                hint = f" (did you mean '{near[0]}'?)" if near else ""
                self.fail(f"{key}.{k}" if key else str(k), f"unknown key{hint}; allowed: {', '.join(allowed)}")
        for k in required:
            if k not in data:
                self.fail(f"{key}.{k}" if key else k, "is missing (required)")

    def number(self, value, key: str, lo: float | None = None, hi: float | None = None) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            self.fail(key, f"must be a number, got {value!r}")
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            self.fail(key, f"must be in [{lo}, {hi}], got {value!r}")
        return float(value)


# ------------------------------------------------------------------ roads


def _arc(item, where: _Where, key: str) -> np.ndarray:
    where.keys(item, ARC_KEYS, key, required=ARC_KEYS)
    c = item["center"]
    if not (isinstance(c, list) and len(c) == 2):
        where.fail(f"{key}.center", f"must be [x, y] in metres, got {c!r}")
    centre = [where.number(v, f"{key}.center") for v in c]
    r = where.number(item["radius_m"], f"{key}.radius_m", lo=0.5, hi=1e5)
    a0 = where.number(item["start_deg"], f"{key}.start_deg")
    a1 = where.number(item["end_deg"], f"{key}.end_deg")
    if a0 == a1:
        where.fail(f"{key}.end_deg", "must differ from start_deg")
    return arc_points(centre, r, a0, a1)


def expand_points(items, where: _Where, key: str) -> np.ndarray:
    """(n, 2) centre-line from [x, y], [x, y, fillet_r] and {arc: {...}} items."""
    if not isinstance(items, list) or len(items) < 2:
        where.fail(key, "must be a list of at least 2 items: [x, y], [x, y, fillet_radius_m] or {arc: ...}")
    anchors = []  # per item: ("pt", xy, r) or ("arc", points)
    for n, item in enumerate(items):
        k = f"{key}[{n}]"
        if isinstance(item, dict):
            where.keys(item, ("arc",), k, required=("arc",))
            anchors.append(("arc", _arc(item["arc"], where, f"{k}.arc"), 0.0))
        elif isinstance(item, list) and len(item) in (2, 3):
            xy = np.array([where.number(v, k) for v in item[:2]])
            r = where.number(item[2], k, lo=0.5, hi=1e5) if len(item) == 3 else 0.0
            if r and n in (0, len(items) - 1):
                where.fail(k, "an end point cannot be rounded; write [x, y]")
            anchors.append(("pt", xy, r))
        else:
            where.fail(k, f"must be [x, y], [x, y, fillet_radius_m] or {{arc: ...}}, got {item!r}")

    def end_of(a, first: bool):
        return a[1][0] if a[0] == "arc" and first else a[1][-1] if a[0] == "arc" else a[1]

    out, tangents = [], []  # tangents: (item index, tangent length) for the fit check
    for n, a in enumerate(anchors):
        if a[0] == "arc":
            out.append(a[1])
        elif a[2] > 0.0:
            prev_pt, next_pt = end_of(anchors[n - 1], False), end_of(anchors[n + 1], True)
            pts, t = fillet_corner(prev_pt, a[1], next_pt, a[2])
            out.append(pts)
            tangents.append((n, t))
        else:
            out.append(a[1][None, :])
    t_at = dict(tangents)
    for n in range(len(anchors) - 1):
        seg = np.linalg.norm(end_of(anchors[n + 1], True) - end_of(anchors[n], False))
        if seg < 1e-9:
            continue
        if t_at.get(n, 0.0) + t_at.get(n + 1, 0.0) > seg + 1e-6:
            where.fail(
                f"{key}[{n}]",
                f"the corner radii at items {n} and {n + 1} need "
                f"{t_at.get(n, 0.0) + t_at.get(n + 1, 0.0):.1f} m of straight but the "
                f"segment is {seg:.1f} m; use smaller radii",
            )
    pts = np.vstack(out)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
    return pts[keep]


def roads_from_spec(spec: dict, file) -> list[Road]:
    """The `roads` list of a parsed file as `Road`s (arcs and fillets expanded)."""
    where = _Where(file)
    items = spec.get("roads")
    if not isinstance(items, list) or not items:
        where.fail("roads", "must be a non-empty list of roads (name, width_m, points)")
    roads, names = [], set()
    for n, item in enumerate(items):
        key = f"roads[{n}]"
        where.keys(item, ROAD_KEYS, key, required=("name", "width_m", "points"))
        name = item["name"]
        if not isinstance(name, str) or not name or name in names:
            where.fail(f"{key}.name", f"must be a unique non-empty string, got {name!r}")
        names.add(name)
        width = where.number(item["width_m"], f"{key}.width_m", lo=2.0, hi=50.0)
        z = where.number(item.get("z_m", 0.0), f"{key}.z_m", lo=-1e4, hi=1e4)
        roads.append(Road(name, expand_points(item["points"], where, f"{key}.points"), width, z))
    return roads


# ------------------------------------------------------------------ route and spawns


def route_from_spec(spec: dict, roads: list[Road], file) -> tuple[np.ndarray, bool]:
    """The route polyline and whether it loops: road centre-lines chained end to start, or points."""
    where = _Where(file)
    route = spec.get("route")
    where.keys(route, ROUTE_KEYS, "route", required=("closed",))
    closed = route["closed"]
    if not isinstance(closed, bool):
        where.fail("route.closed", f"must be true or false, got {closed!r}")
    if ("roads" in route) == ("points" in route):
        where.fail("route", "needs exactly one of 'roads' (a list of road names) or 'points'")
    if "points" in route:
        return expand_points(route["points"], where, "route.points"), closed
    by_name = {r.name: r for r in roads}
    names = route["roads"]
    if not isinstance(names, list) or not names:
        where.fail("route.roads", "must be a non-empty list of road names")
    chain = None
    for n, name in enumerate(names):
        if name not in by_name:
            where.fail(f"route.roads[{n}]", f"no road named {name!r}; roads: {', '.join(by_name)}")
        pts = by_name[name].points
        if chain is None:
            nxt = by_name.get(names[1]).points if len(names) > 1 and names[1] in by_name else None
            if nxt is not None and min(np.linalg.norm(pts[0] - nxt[[0, -1]], axis=1)) < JOIN_TOL_M:
                pts = pts[::-1]
            chain = pts
            continue
        if np.linalg.norm(pts[0] - chain[-1]) < JOIN_TOL_M:
            chain = np.vstack([chain, pts[1:]])
        elif np.linalg.norm(pts[-1] - chain[-1]) < JOIN_TOL_M:
            chain = np.vstack([chain, pts[::-1][1:]])
        else:
            where.fail(
                f"route.roads[{n}]",
                f"road {name!r} does not start or end where "
                f"{names[n - 1]!r} ends ({chain[-1][0]:.1f}, {chain[-1][1]:.1f})",
            )
    if closed and np.linalg.norm(chain[-1] - chain[0]) > JOIN_TOL_M:
        where.fail("route.roads", "closed: true but the last road does not end where the first starts")
    return chain, closed


def spawns_from_spec(spec: dict, file) -> np.ndarray | None:
    """(n, 4) spawn poses from `spawn:`, or None for auto (the route start)."""
    where = _Where(file)
    spawn = spec.get("spawn", "auto")
    if spawn == "auto":
        return None
    items = spawn if isinstance(spawn, list) else [spawn]
    rows = []
    for n, item in enumerate(items):
        key = f"spawn[{n}]" if isinstance(spawn, list) else "spawn"
        where.keys(item, SPAWN_KEYS, key, required=SPAWN_KEYS)
        rows.append(
            [
                where.number(item["x"], f"{key}.x"),
                where.number(item["y"], f"{key}.y"),
                0.0,
                np.radians(where.number(item["heading_deg"], f"{key}.heading_deg")),
            ]
        )
    if not rows:
        where.fail("spawn", "must be 'auto', {x, y, heading_deg} or a non-empty list of them")
    return np.array(rows)


# ------------------------------------------------------------------ the whole file


def included_file(spec: dict, file) -> Path | None:
    """The file `roads_from` names (relative to this one): another route over the same roads."""
    ref = spec.get("roads_from")
    if ref is None:
        return None
    where = _Where(file)
    if not isinstance(ref, str) or not ref:
        where.fail("roads_from", f"must be the path of a kind 'roads' file, got {ref!r}")
    path = Path(file).parent / ref
    if not path.is_file():
        where.fail("roads_from", f"no such file {str(path)!r}")
    return path


def with_included_roads(spec: dict, file) -> dict:
    """The spec with `roads_from`'s roads (and credits) filled in; a file has one or the other."""
    path = included_file(spec, file)
    if path is None:
        return spec
    if "roads" in spec:
        _Where(file).fail("roads_from", "give either roads or roads_from, not both")
    other = read_spec(path)
    if "roads_from" in other:
        _Where(file).fail("roads_from", f"{path.name} takes its roads from another file itself; name that one")
    check_spec(other, path)
    return {"credits": other.get("credits", ""), **spec, "roads": other["roads"]}


def check_spec(spec, file) -> None:
    where = _Where(file)
    where.keys(spec, TOP_KEYS, "", required=("route",))
    if "roads" not in spec and "roads_from" not in spec:
        where.fail("roads", "is missing (required, or roads_from: another file's roads)")
    if spec.get("kind", "roads") != "roads":
        where.fail("kind", f"this builder reads kind 'roads', got {spec.get('kind')!r}")
    if "name" in spec and not (isinstance(spec["name"], str) and spec["name"]):
        where.fail("name", f"must be a non-empty string, got {spec['name']!r}")


def build_roads_scenario(spec: dict, file) -> Scenario:
    """Validate a parsed `kind: roads` file and build its `Scenario`."""
    where = _Where(file)
    check_spec(spec, file)
    spec = with_included_roads(spec, file)
    roads = roads_from_spec(spec, file)
    route, closed = route_from_spec(spec, roads, file)
    spacing = where.number(spec.get("waypoint_spacing_m", 10.0), "waypoint_spacing_m", lo=1.0, hi=200.0)
    spawns = spawns_from_spec(spec, file)
    graph = road_graph(roads)
    deg = graph.degree
    meta = {
        "kind": "roads",
        "source": Path(file).name,
        "credits": str(spec.get("credits", "")),
        "description": str(spec.get("description", "")),
        "n_roads": len(roads),
        "n_crossings": int((deg == 4).sum()),
        "n_t_junctions": int((deg == 3).sum()),
        "n_dead_ends": int((deg == 1).sum()),
    }
    heights = {r.z_m for r in roads}
    if len(heights) != 1:
        where.fail("roads", f"kind 'roads' builds one flat surface; all z_m must match, got {sorted(heights)}")
    return build_scenario(
        str(spec.get("name", Path(file).stem)),
        roads,
        route,
        closed=closed,
        spacing_m=spacing,
        spawns=spawns,
        metadata=meta,
    )


def read_spec(path) -> dict:
    """Parse a scenario file; unreadable files and bad YAML become one-line ScenarioErrors."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise ScenarioError(f"cannot read the scenario file ({e.strerror})", file=str(path)) from None
    except UnicodeDecodeError as e:
        raise ScenarioError(
            f"is not UTF-8 text (byte {e.start}): a scenario is a YAML file or an OSM extract "
            "named .osm, .osm.pbf, .osm.bz2 or .osm.gz",
            file=str(path),
        ) from None
    try:
        spec = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark else ""
        raise ScenarioError(f"is not valid YAML{at}", file=str(path)) from None
    if not isinstance(spec, dict):
        raise ScenarioError("must be a YAML mapping (name, kind, roads, route, ...)", file=str(path))
    return spec


def read_roads(path) -> list[Road]:
    """The roads of a `kind: roads` file, e.g. to build its `road_graph`."""
    spec = read_spec(path)
    check_spec(spec, path)
    return roads_from_spec(with_included_roads(spec, path), path)
