"""How much memory a run needs, from its config alone, checked before anything is allocated.

A config can ask for far more than a machine has (the documented maxima together need terabytes);
Taichi then dies in a traceback mid-allocation. The estimate counts the big arrays: per car slot
the vehicle, sensor, fitness and activation fields and its copy of the genome; per genome the GA's
two buffers and, when recording, the pose log of every step; the scenario's geometry twice (NumPy
and its Taichi copy); and a fixed allowance for Taichi's own runtime. It is an estimate to refuse
what cannot fit, not an accounting. No Taichi.
"""

from __future__ import annotations

from .config import RunConfig
from .errors import ConfigError

TAICHI_BASE_BYTES = 400e6  # the runtime, compiled kernels and their scratch, measured ~300 MB [B]
CAR_SCALARS = 64  # f32/i32 fields per car slot: vehicle state, fitness and stall window, counters
POSE_BYTES = 5 * 4  # x, y, z, heading, speed as f32 per logged step
SCENARIO_BYTES_PER_WALL = 2 * (6 * 8 + 4 * 4 + 8)  # NumPy and field copies plus grid entries, roughly


def estimate(cfg: RunConfig, n_walls: int = 0, n_faces: int = 0, n_episodes: int | None = None) -> dict[str, float]:
    """Bytes by part for a run of `cfg` on scenarios with n_walls walls and n_faces triangles in all and
    n_episodes per genome (default cfg.n_episodes: one route per scenario)."""
    sizes = cfg.layer_sizes
    n_weights = sum((a + 1) * b for a, b in zip(sizes[:-1], sizes[1:]))
    cars = cfg.population * (cfg.n_episodes if n_episodes is None else n_episodes)
    width = max(sizes)
    parts = {
        "cars": cars * 4.0 * (CAR_SCALARS + cfg.sensors.count + 2 * width + n_weights),
        "population": cfg.population * 4.0 * n_weights * 3,  # two GA buffers and the evaluated copy
        "recording": cfg.population * (cfg.max_steps + 1.0) * POSE_BYTES if cfg.records_poses else 0.0,
        "scenario": n_walls * SCENARIO_BYTES_PER_WALL + n_faces * 64.0,
        "taichi": TAICHI_BASE_BYTES,
    }
    parts["total"] = sum(parts.values())
    return parts


def available_bytes() -> float | None:
    """MemAvailable from /proc/meminfo (None where there is none)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        return None
    return None


def _gb(b: float) -> str:
    return f"{b / 1e9:.1f} GB" if b >= 1e8 else f"{b / 1e6:.0f} MB"


def check(cfg: RunConfig, scenarios=(), available: float | None = None) -> dict[str, float]:
    """Raise a one-line ConfigError when the run cannot fit in the available memory; else the estimate."""
    episodes = sum(s.n_routes for s in scenarios) * cfg.episode.spawns if scenarios else None
    parts = estimate(cfg, sum(len(s.walls) for s in scenarios), sum(len(s.faces) for s in scenarios), episodes)
    free = available_bytes() if available is None else available
    if free is not None and parts["total"] > free:
        big = max((k for k in parts if k not in ("total",)), key=parts.get)
        hint = {"recording": "record fewer generations or cars (record.every: 0 turns recording off)",
                "cars": "fewer cars: population x scenarios x routes x episode.spawns",
                "population": "a smaller population or network",
                "scenario": "a smaller map", "taichi": "more memory"}[big]
        raise ConfigError(f"needs about {_gb(parts['total'])} of memory ({big}: {_gb(parts[big])}) but "
                          f"{_gb(free)} is available; {hint}")
    return parts
