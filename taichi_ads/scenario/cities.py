"""Scenario files of kind `osm`, and bare OSM files used as scenarios: find the extract, read it, build it.

The extract is looked up beside the scenario file, then in $TAICHI_ADS_OSM_DIR, then in the user
cache (where `taichi-ads scenario fetch` puts downloads), or taken as an explicit path.
Imports `config`, `errors` and the scenario modules, the reader (`osm`) and the builder (`city`)
only when first needed; no Taichi.
"""

from __future__ import annotations

import difflib
import hashlib
import math
import os
from pathlib import Path

from ..config import OSM_SUFFIXES
from ..errors import ScenarioError
from .core import Scenario
from .paths import cache_dir

SPEC_KEYS = (
    "name",
    "kind",
    "source",
    "bbox",
    "spawn",
    "route",
    "waypoint_spacing_m",
    "credits",
    "description",
    "layer_height_m",
    "highway_classes",
)
ROUTE_KEYS = ("via", "length_m", "random")  # keys of a `route:` mapping
RANDOM_KEYS = ("count", "length_m", "seed")  # keys of `route.random`
CREDITS = "© OpenStreetMap contributors"


def is_osm_path(path: Path) -> bool:
    return str(path).lower().endswith(OSM_SUFFIXES)


def source_candidates(source: str, spec_file: Path) -> list[Path]:
    """Where an extract named `source` may be, in lookup order."""
    p = Path(source).expanduser()
    if p.is_absolute() or os.sep in source or "/" in source:
        return [p if p.is_absolute() else (Path(spec_file).parent / p)]
    out = [Path(spec_file).parent / source]
    if os.environ.get("TAICHI_ADS_OSM_DIR"):
        out.append(Path(os.environ["TAICHI_ADS_OSM_DIR"]) / source)
    out.append(cache_dir() / source)
    return out


OSM_DIR_ENV = "TAICHI_ADS_OSM_DIR"  # a folder of extracts the user already has


def looked_in(source: str, spec_file: Path) -> str:
    """Every place an extract named `source` is looked for, $TAICHI_ADS_OSM_DIR said even when unset."""
    p = Path(source).expanduser()
    if p.is_absolute() or os.sep in source or "/" in source:
        return str(source_candidates(source, spec_file)[0])
    env = os.environ.get(OSM_DIR_ENV)
    return (
        f"{Path(spec_file).parent} (beside the scenario file), "
        f"${OSM_DIR_ENV} ({env if env else 'not set'}), {cache_dir()} (the user cache)"
    )


def how_to_get(name: str) -> str:
    return (
        f"put the extract in one of them, point {OSM_DIR_ENV} at a folder that holds it "
        f"(export {OSM_DIR_ENV}=/path/to/extracts), or download it with `taichi-ads scenario fetch {name}`"
    )


def find_source(spec: dict, spec_file: Path) -> Path | None:
    """The extract a spec names, or None when it is nowhere to be found."""
    for p in source_candidates(str(spec["source"]), spec_file):
        if p.is_file():
            return p
    return None


def _need_source(spec: dict, spec_file: Path) -> Path:
    found = find_source(spec, spec_file)
    if found is None:
        name = spec.get("name") or Path(spec_file).stem
        raise ScenarioError(
            f"its extract {spec['source']!r} is not in {looked_in(str(spec['source']), spec_file)}; {how_to_get(name)}",
            file=str(spec_file),
            key="source",
        )
    return found


def source_digest(spec: dict, spec_file: Path) -> bytes:
    """The extract's sha256, part of the build cache key so a new download rebuilds."""
    return hashlib.sha256(_need_source(spec, spec_file).read_bytes()).digest()


def _latlon(item, spec_file: Path, key: str) -> tuple[float, float]:
    ok = (
        isinstance(item, (list, tuple))
        and len(item) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in item)
    )
    if not ok or not (-90 <= item[0] <= 90 and -180 <= item[1] <= 180):
        raise ScenarioError(f"expected [lat, lon] in degrees, got {item!r}", file=str(spec_file), key=key)
    return float(item[0]), float(item[1])


def check_spec(spec: dict, spec_file: Path) -> None:
    for key in spec:
        if key not in SPEC_KEYS:
            hint = difflib.get_close_matches(str(key), SPEC_KEYS, n=1)
            tip = f"; did you mean '{hint[0]}'?" if hint else ""
            raise ScenarioError(
                f"unknown key{tip} (allowed: {', '.join(SPEC_KEYS)})", file=str(spec_file), key=str(key)
            )
    if not isinstance(spec.get("source"), str) or not spec["source"]:
        raise ScenarioError("expected the extract's file name or path", file=str(spec_file), key="source")
    route_option(spec.get("route", "explore"), spec_file, lambda latlon: latlon)  # fail before reading


def spec_bbox(spec: dict, spec_file: Path) -> tuple[float, float, float, float] | None:
    """The crop box, [south, west, north, east] or {south, west, north, east}, in degrees."""
    bbox = spec.get("bbox")
    if bbox is None:
        return None
    if isinstance(bbox, dict) and set(bbox) == {"south", "west", "north", "east"}:
        bbox = [bbox["south"], bbox["west"], bbox["north"], bbox["east"]]
    ok = (
        isinstance(bbox, list)
        and len(bbox) == 4
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in bbox)
    )
    if not ok or not (bbox[0] < bbox[2] and bbox[1] < bbox[3]):
        raise ScenarioError(
            "expected [south, west, north, east] in degrees, south < north, west < east",
            file=str(spec_file),
            key="bbox",
        )
    return tuple(float(v) for v in bbox)


def route_option(route, spec_file: Path, to_xy) -> tuple:
    """`route:` as build_city's argument: explore, {length_m: M} (an explored loop of about M
    metres) or {via: [[lat, lon], ...]}; anything else is a ScenarioError naming the key."""
    from .explore import EXPLORE_LENGTH_RANGE_M

    if route == "explore":
        return ("explore",)
    if isinstance(route, dict):
        for key in route:
            if key not in ROUTE_KEYS:
                raise ScenarioError(
                    f"unknown key (allowed: {', '.join(ROUTE_KEYS)})", file=str(spec_file), key=f"route.{key}"
                )
        if "random" in route:
            return random_option(route, spec_file)
        if "length_m" in route:
            lo, hi = EXPLORE_LENGTH_RANGE_M
            value = route["length_m"]
            if "via" in route:
                raise ScenarioError(
                    "sets the length of an explored route; a via route's length follows its via points",
                    file=str(spec_file),
                    key="route.length_m",
                )
            if (
                not isinstance(value, (int, float))
                or isinstance(value, bool)
                or not math.isfinite(value)
                or not lo <= value <= hi
            ):
                raise ScenarioError(
                    f"expected the explored loop's length in metres, from {lo:.0f} to {hi:.0f}, got {value!r}",
                    file=str(spec_file),
                    key="route.length_m",
                )
            return ("explore", float(value))
        if isinstance(route.get("via"), list) and len(route["via"]) >= 2:
            pts = [_latlon(v, spec_file, f"route.via[{n}]") for n, v in enumerate(route["via"])]
            return ("via", [to_xy(p) for p in pts])
    raise ScenarioError(
        "expected explore, {length_m: M} (an explored loop of about M metres), "
        "{via: [[lat, lon], ...]} with at least 2 points or {random: {count: N, length_m: L, seed: S}}",
        file=str(spec_file),
        key="route",
    )


def random_option(route: dict, spec_file) -> tuple:
    """`route: {random: {count: N, length_m: L, seed: S}}` as build_city's ("random", N, L, S)."""
    from .random_routes import RANDOM_COUNT_RANGE, RANDOM_LENGTH_RANGE_M

    if len(route) > 1:
        raise ScenarioError("random routes take no other route keys", file=str(spec_file), key="route")
    r = route["random"]
    if not isinstance(r, dict):
        raise ScenarioError("expected {count: N, length_m: L, seed: S}", file=str(spec_file), key="route.random")
    for key in r:
        if key not in RANDOM_KEYS:
            raise ScenarioError(
                f"unknown key (allowed: {', '.join(RANDOM_KEYS)})", file=str(spec_file), key=f"route.random.{key}"
            )

    def number(key, default, lo, hi, whole):
        v = r.get(key, default)
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and lo <= v <= hi
        if not ok or (whole and v != int(v)):
            kind = "a whole number" if whole else "a number"
            raise ScenarioError(
                f"expected {kind} from {lo:g} to {hi:g}, got {v!r}", file=str(spec_file), key=f"route.random.{key}"
            )
        return int(v) if whole else float(v)

    return (
        "random",
        number("count", 10, *RANDOM_COUNT_RANGE, True),
        number("length_m", 500.0, *RANDOM_LENGTH_RANGE_M, False),
        number("seed", 0, 0, 2**31 - 1, True),
    )


def build_osm_scenario(spec: dict, spec_file) -> Scenario:
    """Builder for `kind: osm` scenario files (registered in store.BUILDERS)."""
    from .city import build_city  # the OSM stack loads only when a city is built
    from .osm import project, read_osm

    spec_file = Path(spec_file)
    check_spec(spec, spec_file)
    source = _need_source(spec, spec_file)
    bbox = spec_bbox(spec, spec_file)
    classes = spec.get("highway_classes")
    if classes is not None and not (isinstance(classes, list) and classes and all(isinstance(c, str) for c in classes)):
        raise ScenarioError(
            "expected a list of OSM highway classes, e.g. [primary, secondary, residential]",
            file=str(spec_file),
            key="highway_classes",
        )
    roadmap = read_osm(source, bbox=bbox, **({"classes": classes} if classes else {}))
    origin = (roadmap.origin_lat, roadmap.origin_lon)

    def to_xy(latlon):
        x, y = project(latlon[0], latlon[1], *origin)
        return float(x), float(y)

    spawn = spec.get("spawn", "auto")
    if spawn == "auto":
        spawn_arg = ("auto",)
    elif isinstance(spawn, dict) and {"lat", "lon", "heading_deg"} <= set(spawn):
        x, y = to_xy(_latlon([spawn["lat"], spawn["lon"]], spec_file, "spawn"))
        spawn_arg = (x, y, math.radians(float(spawn["heading_deg"])))
    else:
        raise ScenarioError("expected auto or {lat, lon, heading_deg}", file=str(spec_file), key="spawn")

    route_arg = route_option(spec.get("route", "explore"), spec_file, to_xy)
    name = str(spec.get("name") or spec_file.stem)
    meta = {
        "kind": "osm",
        "source": str(source),
        "credits": spec.get("credits") or CREDITS,
        "bbox": list(bbox) if bbox else None,
        "description": spec.get("description", ""),
    }
    try:
        scenario = build_city(
            roadmap,
            name=name,
            route=route_arg,
            spawn=spawn_arg,
            spacing_m=float(spec.get("waypoint_spacing_m", 10.0)),
            layer_height_m=float(spec.get("layer_height_m", 6.0)),
            metadata=meta,
        )
    except ScenarioError as exc:
        # route and spawn come from the scenario file: name it, not the extract
        from_file = exc.key in ("route", "spawn") or str(exc.key).startswith("route.")
        file = str(spec_file) if from_file or not exc.file else exc.file
        raise ScenarioError(exc.message, file=file, key=exc.key) from None
    return scenario


def build_bare_osm(path: Path) -> Scenario:
    """A bare OSM file as a scenario: auto spawn, an explored route."""
    return build_osm_scenario(
        {"name": Path(path).name.split(".")[0], "kind": "osm", "source": str(Path(path).resolve())}, Path(path)
    )


def drawing_ways(spec: dict, spec_file: Path) -> list:
    """[(xy, width_m, highway, level)] of an OSM scenario's ways, for `scenario show`."""
    from .city import way_levels
    from .osm import read_osm
    from .routing import WayIndex

    source = Path(spec_file) if is_osm_path(Path(spec_file)) else _need_source(spec, Path(spec_file))
    roadmap = read_osm(source, bbox=None if is_osm_path(Path(spec_file)) else spec_bbox(spec, Path(spec_file)))
    levels = way_levels(WayIndex(roadmap))
    return [(w.xy, w.width_m, w.highway, int(lv)) for w, lv in zip(roadmap.ways, levels.level)]
