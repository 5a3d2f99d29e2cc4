"""Shared fixtures: Taichi starts once on the CPU; tiny configs and the built-in town."""

import os
from pathlib import Path

import pytest

from taichi_ads import runtime

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu():
    threads = int(os.environ.get("TAICHI_ADS_TEST_THREADS", "2"))
    runtime.init("cpu", threads=threads)
    yield


def osm_dir() -> Path:
    """The shared OSM extracts: skip with a reason on a user's clone, fail in CI where they must exist."""
    path = Path(os.environ.get("TAICHI_ADS_OSM_DIR", REPO.parent / "shared" / "osm"))
    if not path.is_dir() or not any(path.glob("*.osm*")):
        reason = f"needs the OSM test extracts in {path} (set TAICHI_ADS_OSM_DIR)"
        if os.environ.get("TAICHI_ADS_REQUIRE_SHARED") == "1":
            pytest.fail(reason + "; TAICHI_ADS_REQUIRE_SHARED=1 says they must be there")
        pytest.skip(reason)
    return path


@pytest.fixture
def shared_osm_dir(monkeypatch) -> Path:
    """The extracts' folder, also as $TAICHI_ADS_OSM_DIR so that scenarios naming them find them."""
    path = osm_dir()
    monkeypatch.setenv("TAICHI_ADS_OSM_DIR", str(path))
    return path
