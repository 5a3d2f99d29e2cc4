"""The one place that starts Taichi: backend and CPU thread cap."""

from __future__ import annotations

import contextlib
import io


import taichi as ti

from .errors import ConfigError

_started: dict | None = None

ARCHES = {"cpu": "cpu", "cuda": "cuda", "vulkan": "vulkan"}


def init(arch: str = "cpu", threads: int | None = None, debug: bool = False) -> dict:
    """Start Taichi once per process; a second call with other settings is an error."""
    global _started
    want = {"arch": arch, "threads": threads}
    if _started is not None:
        if _started != want and not (threads is None and _started["arch"] == arch):
            raise RuntimeError(f"Taichi already started with {_started}, asked for {want}")
        return _started
    if arch not in ARCHES:
        raise ConfigError(f"unknown --arch {arch!r}; allowed: cpu, cuda, vulkan")
    kwargs = dict(arch=getattr(ti, ARCHES[arch]), default_fp=ti.f32, default_ip=ti.i32,
                  random_seed=0, debug=debug, log_level=ti.ERROR, offline_cache=True)
    if threads is not None:
        if threads < 1:
            raise ConfigError(f"--threads {threads}: must be at least 1")
        kwargs["cpu_max_num_threads"] = threads
    with contextlib.redirect_stdout(io.StringIO()):  # Taichi prints its arch banner
        ti.init(**kwargs)
    if arch != "cpu" and ti.lang.impl.current_cfg().arch == ti.cpu:
        raise ConfigError(f"--arch {arch}: Taichi has no {arch} device here; use --arch cpu")
    _started = want
    return _started
