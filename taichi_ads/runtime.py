"""The one place that starts Taichi: backend and CPU thread cap; which device it runs on."""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import platform

import taichi as ti

from .errors import ConfigError

_started: dict | None = None
# Taichi's offline cache of compiled kernels holds 100 MB by default. Over many runs (sweeps over
# network shapes and cities, the test suite, new versions) it fills, and its LRU cleaning throws away
# kernels that a later run compiles again: the development machine's cache sat at the cap. A cold
# kernel costs seconds (the 2-core suite: 722 s of tests with every kernel cached, 1,088 s from an
# empty cache). TI_OFFLINE_CACHE_MAX_SIZE_OF_FILES still sets it.
OFFLINE_CACHE_BYTES = 1 << 30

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
    kwargs = dict(
        arch=getattr(ti, ARCHES[arch]),
        default_fp=ti.f32,
        default_ip=ti.i32,
        random_seed=0,
        debug=debug,
        log_level=ti.ERROR,
        offline_cache=True,
    )
    if not os.environ.get("TI_OFFLINE_CACHE_MAX_SIZE_OF_FILES"):
        kwargs["offline_cache_max_size_of_files"] = OFFLINE_CACHE_BYTES
    if threads is not None:
        if threads < 1:
            raise ConfigError(f"--threads {threads}: must be at least 1")
        kwargs["cpu_max_num_threads"] = threads
    with contextlib.redirect_stdout(io.StringIO()):  # Taichi prints its arch banner
        ti.init(**kwargs)
    _attach_cheap_source_positions()
    if arch != "cpu" and ti.lang.impl.current_cfg().arch == ti.cpu:
        raise ConfigError(f"--arch {arch}: Taichi has no {arch} device here; use --arch cpu")
    _started = want
    return _started


def kept(store: dict, key, make, limit: int):
    """store[key], made by make() on first use; once `limit` are held the oldest leaves. For the fields a
    process keeps: Taichi never frees a field and compiles every kernel afresh for new fields (about 2 s
    warm, 6 s with a cold cache), so a later batch or evaluation of the same simulation reuses them."""
    if key not in store:
        if len(store) >= limit:
            store.pop(next(iter(store)))
        store[key] = make()
    return store[key]


def on_cpu() -> bool:
    """True when Taichi runs on the CPU: CPU-only tuning (the rollout's car spacing) keys on this."""
    return ti.lang.impl.current_cfg().arch == ti.cpu


def cpu_name() -> str:
    """The CPU's model name (Linux /proc/cpuinfo, else what `platform` knows)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def cuda_device_name(ordinal: int = 0) -> str | None:
    """The CUDA device's name from the driver (libcuda), the device Taichi's CUDA backend uses
    (the first visible one); None where there is no driver or device."""
    try:
        lib = ctypes.CDLL("libcuda.so.1")
    except OSError:
        return None
    dev, buf = ctypes.c_int(), ctypes.create_string_buffer(256)
    if lib.cuInit(0) != 0 or lib.cuDeviceGet(ctypes.byref(dev), ordinal) != 0:
        return None
    if lib.cuDeviceGetName(buf, len(buf), dev) != 0:
        return None
    return buf.value.decode(errors="replace")


def device_name() -> str:
    """What Taichi runs on, for reports: the CPU's model or the CUDA device's name."""
    if on_cpu():
        return cpu_name()
    arch = ti.lang.impl.current_cfg().arch.name
    return (cuda_device_name() if arch == "cuda" else None) or f"a {arch} device"


def _attach_cheap_source_positions() -> None:
    """Compile faster: Taichi 1.7 formats a source excerpt with a caret line (textwrap) for every
    AST node of every kernel it compiles, only to keep it for an error message, and that formatting
    took about a third of a kernel's compile time here (a known upstream cost, fixed the same way in
    the Quadrants fork). Each node now carries just 'File "...", line N, in fn:'; a compile error
    still names its file, line and function. The kernels compiled are the same."""
    from taichi.lang.ast import ast_transformer_utils as atu

    ctx = getattr(atu, "ASTTransformerContext", None)
    if ctx is None or not hasattr(ctx, "get_pos_info") or getattr(ctx, "_cheap_positions", False):
        return

    def position_header(self, node):
        return f'File "{self.file}", line {node.lineno + self.lineno_offset}, in {self.func.func.__name__}:\n'

    ctx.get_pos_info = position_header
    ctx._cheap_positions = True
