"""Finding, building and caching scenarios: a name or a path in, a `Scenario` out.

Built scenarios are cached as .npz in the user cache, keyed by the sha256 of the scenario file's
bytes and BUILD_VERSION, so an edited file or a changed builder rebuilds and nothing goes stale.
Imports `config`, `errors`, `atomic` (whole-file writes) and the scenario builders; no Taichi.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

from ..config import GENERATED_PREFIX, OSM_PREFIX, inline_spec
from ..errors import ScenarioError
from ..atomic import write_atomic
from . import cities
from .core import Scenario
from .paths import SCENARIO_DIR, cache_dir
from .town import build_roads_scenario, included_file, read_spec

BUILD_VERSION = "11"  # bump whenever a builder's output changes for the same file
BUILDERS = {
    "roads": build_roads_scenario,
    "osm": cities.build_osm_scenario,
    "procedural": lambda spec, file: build_procedural_file(spec, file),
}  # kind -> builder(spec, file)


def list_scenarios() -> list[str]:
    """Names of the shipped scenarios (scenarios/) and the fetched ones (the user cache)."""
    names = {p.stem for p in SCENARIO_DIR.glob("*.yaml")}
    names |= {p.stem for p in cache_dir().glob("*.yaml")} if cache_dir().is_dir() else set()
    return sorted(names)


def describe_scenarios() -> list[dict]:
    """Name, source and whether its data is present, for `scenario list`."""
    out = []
    for name in list_scenarios():
        path = resolve_scenario_path(name)
        spec = read_spec(path)
        if spec.get("kind", "roads") == "osm" and isinstance(spec.get("source"), str):
            found = cities.find_source(spec, path)
            out.append(
                {
                    "name": name,
                    "source": spec["source"],
                    "present": found is not None,
                    "where": str(found) if found else cities.looked_in(spec["source"], path),
                }
            )
        else:
            out.append({"name": name, "source": "built in", "present": True, "where": str(path)})
    return out


def check_unshadowed(name: str) -> None:
    """Refuse a new fetched scenario that a shipped one would hide (names resolve to scenarios/
    first) or whose NAME.osm would overwrite a shipped scenario's extract in the cache."""
    for path in sorted(SCENARIO_DIR.glob("*.yaml")):
        source = read_spec(path).get("source")
        if name == path.stem or (isinstance(source, str) and f"{name}.osm" == Path(source).name):
            what = "name" if name == path.stem else f"extract file {name}.osm"
            raise ScenarioError(
                f"{name!r} is taken: the shipped scenario {path.stem!r} uses that {what}; "
                f"choose another name (or `taichi-ads scenario fetch {path.stem}` for that city)",
                key="--name",
            )


def is_inline_osm(ref) -> bool:
    """An `osm:{json}` reference: an extract with a route of its own, given on the command line or
    inline in a config (config.osm_ref)."""
    return str(ref).startswith(OSM_PREFIX)


def inline_osm_spec(ref) -> dict:
    """The scenario-file spec of an `osm:{json}` reference, checked as a file's would be."""
    spec = inline_spec(ref, OSM_PREFIX)
    if spec is None or not isinstance(spec.get("source"), str):
        raise ScenarioError(f'expected osm:{{"source": FILE, "route": ...}}, got {str(ref)[:80]!r}', key="scenario")
    return {"kind": "osm", **spec}


def _inline_spec_file(spec: dict) -> Path:
    """Where an inline spec's errors point and its source is looked up from: the extract itself when it
    is found, else the current folder (its name then looked up as a scenario file's would be)."""
    found = cities.find_source(spec, Path.cwd() / "command-line")
    return found if found is not None else Path.cwd() / "command-line"


def resolve_scenario_path(ref) -> Path:
    """A bare name means scenarios/<name>.yaml, else <cache>/<name>.yaml; anything else is a path
    (an `osm:{json}` reference: its extract)."""
    if is_inline_osm(ref):
        spec = inline_osm_spec(ref)
        return cities._need_source(spec, _inline_spec_file(spec))
    ref = str(ref)
    if os.sep not in ref and "/" not in ref and not ref.endswith((".yaml", ".yml")):
        for folder in (SCENARIO_DIR, cache_dir()):
            if (folder / f"{ref}.yaml").is_file():
                return folder / f"{ref}.yaml"
    path = Path(ref).expanduser()
    if path.is_file():
        return path
    raise ScenarioError(
        f"no scenario named or at '{ref}'; available: {', '.join(list_scenarios()) or 'none'}", key="scenario"
    )


def cache_key(data: bytes) -> str:
    return hashlib.sha256(data + b"\0taichi-ads-build-" + BUILD_VERSION.encode()).hexdigest()


def build_scenario_file(path) -> Scenario:
    """Parse and build a scenario file, whatever its kind, with no cache.

    The metadata records the file's sha256 and BUILD_VERSION, so a record names what it ran on.
    """
    if cities.is_osm_path(path):
        return cities.build_bare_osm(path)
    spec = read_spec(path)
    kind = spec.get("kind", "roads")
    if kind not in BUILDERS:
        raise ScenarioError(f"unknown kind {kind!r}; allowed: {', '.join(BUILDERS)}", file=str(path), key="kind")
    scenario = BUILDERS[kind](spec, path)
    meta = {
        **scenario.metadata,
        "build_version": BUILD_VERSION,
        "file_sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest(),
    }
    return dataclasses.replace(scenario, metadata=meta)


def check_route_fits(scenario: Scenario, car_length_m: float, where=None) -> None:
    """A route shorter than one car cannot be driven along (the car starts past its end): a
    ScenarioError naming the scenario, the route's length and the car's."""
    if scenario.route_length_m < car_length_m:
        raise ScenarioError(
            f"scenario '{scenario.name}': its route is {scenario.route_length_m:.2f} m long, "
            f"shorter than the car (vehicle.length_m {car_length_m:g} m); a route holds at "
            "least one car length",
            file=None if where is None else str(where),
            key="route",
        )


def _cached_map(use_cache: bool):
    """generated.build_one through the cache: each generated map is built once per machine."""
    from .generated import build_one, map_key

    def load(seed, params, route, name):
        entry = cache_dir() / f"procedural-{map_key(seed, params, route)}-{cache_key(b'')[:8]}.npz"
        return _through_cache(entry, lambda: build_one(seed, params, route, name), use_cache)

    return load


def load_generated(ref: str, use_cache: bool = True) -> Scenario:
    """The scenario of a `procedural:...` reference (one map or a pool of them), its maps cached."""
    from .generated import build_generated, parse_ref

    spec = parse_ref(ref)
    sc = build_generated(spec, None, load_map=_cached_map(use_cache))
    return dataclasses.replace(sc, metadata={**sc.metadata, "build_version": BUILD_VERSION, "ref": str(ref)})


def build_procedural_file(spec: dict, file) -> Scenario:
    """Builder for `kind: procedural` scenario files (registered in BUILDERS)."""
    from .generated import build_generated

    return build_generated(spec, str(file), name=str(spec.get("name") or Path(file).stem), load_map=_cached_map(True))


def is_generated(ref) -> bool:
    return str(ref).startswith(GENERATED_PREFIX)


def check_scenario_ref(ref) -> None:
    """A ScenarioError unless ref names a scenario: a file, a name, or a valid generated map (not built)."""
    if is_generated(ref):
        from .generated import map_spec, parse_ref

        map_spec(parse_ref(ref))
    else:
        resolve_scenario_path(ref)


def load_scenario(ref, use_cache: bool = True, car_length_m: float | None = None) -> Scenario:
    """The `Scenario` for a name or path, from the cache when the file is unchanged.

    A cache entry that cannot be read is rebuilt; a cache that cannot be written is skipped.
    car_length_m: the run's car length [m] (`vehicle.length_m`); given, a route shorter than it is
    a ScenarioError (`check_route_fits`).
    """
    scenario = load_generated(ref, use_cache) if is_generated(ref) else _load_scenario(ref, use_cache)
    if car_length_m is not None:
        check_route_fits(scenario, float(car_length_m), None if is_generated(ref) else resolve_scenario_path(ref))
    return scenario


def _load_inline_osm(ref, use_cache: bool) -> Scenario:
    spec = inline_osm_spec(ref)
    source = resolve_scenario_path(ref)
    data = hashlib.sha256(source.read_bytes()).digest() + json.dumps(spec, sort_keys=True).encode()
    entry = cache_dir() / f"scenario-{source.name.split('.')[0]}-inline-{cache_key(data)[:32]}.npz"

    def build() -> Scenario:
        sc = cities.build_osm_scenario({**spec, "name": spec.get("name") or source.name.split(".")[0]}, source)
        return dataclasses.replace(sc, metadata={**sc.metadata, "build_version": BUILD_VERSION, "ref": str(ref)})

    return _through_cache(entry, build, use_cache)


def _load_scenario(ref, use_cache: bool) -> Scenario:
    if is_inline_osm(ref):
        return _load_inline_osm(ref, use_cache)
    path = resolve_scenario_path(ref)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise ScenarioError(f"cannot read the scenario file ({e.strerror})", file=str(path)) from None
    if cities.is_osm_path(path):
        data = hashlib.sha256(data).digest()
    else:
        spec = read_spec(path)
        if spec.get("kind") == "osm" and isinstance(spec.get("source"), str):
            data += cities.source_digest(spec, path)  # a new download of the extract rebuilds
        elif spec.get("kind", "roads") == "roads" and included_file(spec, path) is not None:
            data += included_file(spec, path).read_bytes()  # the roads file it takes its roads from
    entry = cache_dir() / f"scenario-{path.stem}-{cache_key(data)[:32]}.npz"
    return _through_cache(entry, lambda: build_scenario_file(path), use_cache)


def _through_cache(entry: Path, build, use_cache: bool) -> Scenario:
    """The scenario cached at entry, else build() (then cached): an entry that cannot be read is rebuilt,
    a cache that cannot be written is skipped."""
    if use_cache and entry.is_file():
        try:
            return Scenario.from_npz_bytes(entry.read_bytes())
        except Exception:  # corrupt or from an incompatible build: rebuild below
            pass
    scenario = build()
    if use_cache:
        try:
            write_atomic(entry, scenario.to_npz_bytes())
        except OSError:
            pass
    return scenario
