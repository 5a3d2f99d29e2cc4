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
