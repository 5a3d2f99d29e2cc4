"""Finding, building and caching scenarios: a name or a path in, a `Scenario` out.

Built scenarios are cached as .npz in the user cache, keyed by the sha256 of the scenario file's
bytes and BUILD_VERSION, so an edited file or a changed builder rebuilds and nothing goes stale.
Imports `errors` and the scenario builders; no Taichi.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import tempfile
from pathlib import Path

from ..errors import ScenarioError
from .core import Scenario
from .town import build_roads_scenario, read_spec

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "scenarios"
BUILD_VERSION = "1"  # bump whenever a builder's output changes for the same file
BUILDERS = {"roads": build_roads_scenario}  # kind -> builder(spec, file) -> Scenario


def list_scenarios() -> list[str]:
    """Names of the scenarios shipped in scenarios/."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def resolve_scenario_path(ref) -> Path:
    """A bare name means scenarios/<name>.yaml; anything else is a path to a scenario file."""
    ref = str(ref)
    named = SCENARIO_DIR / f"{ref}.yaml"
    if os.sep not in ref and "/" not in ref and not ref.endswith((".yaml", ".yml")) and named.is_file():
        return named
    path = Path(ref).expanduser()
    if path.is_file():
        return path
    raise ScenarioError(f"no scenario named or at '{ref}'; available: {', '.join(list_scenarios()) or 'none'}",
                        key="scenario")


def cache_dir() -> Path:
    """$TAICHI_ADS_CACHE, else $XDG_CACHE_HOME/taichi-ads, else ~/.cache/taichi-ads."""
    if os.environ.get("TAICHI_ADS_CACHE"):
        return Path(os.environ["TAICHI_ADS_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "taichi-ads"


def cache_key(data: bytes) -> str:
    return hashlib.sha256(data + b"\0taichi-ads-build-" + BUILD_VERSION.encode()).hexdigest()


def build_scenario_file(path) -> Scenario:
    """Parse and build a scenario file, whatever its kind, with no cache.

    The metadata records the file's sha256 and BUILD_VERSION, so a record names what it ran on.
    """
    spec = read_spec(path)
    kind = spec.get("kind", "roads")
    if kind not in BUILDERS:
        raise ScenarioError(f"unknown kind {kind!r}; allowed: {', '.join(BUILDERS)}", file=str(path), key="kind")
    scenario = BUILDERS[kind](spec, path)
    meta = {**scenario.metadata, "build_version": BUILD_VERSION,
            "file_sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest()}
    return dataclasses.replace(scenario, metadata=meta)


def _write_atomic(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_scenario(ref, use_cache: bool = True) -> Scenario:
    """The `Scenario` for a name or path, from the cache when the file is unchanged.

    A cache entry that cannot be read is rebuilt; a cache that cannot be written is skipped.
    """
    path = resolve_scenario_path(ref)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise ScenarioError(f"cannot read the scenario file ({e.strerror})", file=str(path)) from None
    entry = cache_dir() / f"scenario-{path.stem}-{cache_key(data)[:32]}.npz"
    if use_cache and entry.is_file():
        try:
            return Scenario.from_npz_bytes(entry.read_bytes())
        except Exception:  # corrupt or from an incompatible build: rebuild below
            pass
    scenario = build_scenario_file(path)
    if use_cache:
        try:
            _write_atomic(entry, scenario.to_npz_bytes())
        except OSError:
            pass
    return scenario
