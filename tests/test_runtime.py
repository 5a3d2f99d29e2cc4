"""The one place that starts Taichi: its offline cache is large enough to keep the kernels of many shapes."""

import os
import subprocess
import sys

import taichi as ti

from taichi_ads import runtime

from .conftest import REPO


def test_the_offline_cache_keeps_a_gigabyte_of_kernels_unless_the_user_says_otherwise():
    if not os.environ.get("TI_OFFLINE_CACHE_MAX_SIZE_OF_FILES"):
        assert ti.lang.impl.current_cfg().offline_cache_max_size_of_files == runtime.OFFLINE_CACHE_BYTES
    code = (
        "from taichi_ads import runtime; import taichi as ti; runtime.init('cpu', 1); "
        "print(ti.lang.impl.current_cfg().offline_cache_max_size_of_files)"
    )
    env = {**os.environ, "TI_OFFLINE_CACHE_MAX_SIZE_OF_FILES": "12345678"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "12345678"
