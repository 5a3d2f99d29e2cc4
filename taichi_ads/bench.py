"""`taichi-ads bench`: simulator speed in car-steps per second, without the GA.

Cars drive random networks and keep driving (collisions counted, never freezing), so every
population size simulates exactly `steps` steps per car. Speed targets live here, not in tests.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np
import taichi as ti

from .config import RunConfig
from .ga.population import PopulationFields
from .scenario.core import Scenario
from .sim.policy import genome_size
from .sim.rollout import Rollout


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info(threads: int | None, arch: str) -> dict:
    return {"cpu": _cpu_name(), "cores": os.cpu_count(),
            "threads": threads or os.cpu_count(), "arch": arch, "python": platform.python_version(),
            "taichi": ".".join(map(str, ti.__version__)), "platform": platform.platform()}


def bench_population(cfg: RunConfig, scenario: Scenario, n_cars: int, steps: int, repeats: int = 3) -> dict:
    """Best of `repeats` timed runs after one warm-up (compile) run."""
    pop = PopulationFields(n_cars, genome_size(cfg.layer_sizes))
    pop.init_random(cfg.seed, cfg.network.init_range)
    sim = Rollout(cfg, scenario, n_cars)
    sim.reset()
    sim.run(pop.current, keep_driving=True, max_steps=min(steps, 50))  # compile
    best = np.inf
    collisions = 0
    for _ in range(repeats):
        sim.reset()
        ti.sync()
        t0 = time.perf_counter()
        stats = sim.run(pop.current, keep_driving=True, max_steps=steps)
        ti.sync()
        best = min(best, time.perf_counter() - t0)
        collisions = stats["collisions"]
    return {"population": n_cars, "car_steps_per_s": n_cars * steps / best, "steps": steps,
            "seconds": best, "rays": cfg.sensors.count, "layers": list(cfg.layer_sizes),
            "collisions": int(collisions), "scenario": scenario.name}


def run_bench(cfg: RunConfig, scenario: Scenario, populations: list[int], steps: int,
              threads: int | None, arch: str) -> dict:
    results = []
    for n in populations:
        r = bench_population(cfg, scenario, n, steps)
        r["threads"] = threads or os.cpu_count()
        results.append(r)
    return {"results": results, "machine": machine_info(threads, arch)}


def format_table(report: dict) -> str:
    m = report["machine"]
    lines = [f"taichi-ads bench on {m['cpu']} ({m['cores']} cores, {m['threads']} threads, {m['arch']}), "
             f"Taichi {m['taichi']}",
             f"{'population':>10} {'steps':>6} {'rays':>4} {'seconds':>8} {'car-steps/s':>14} {'collisions':>10}"]
    for r in report["results"]:
        lines.append(f"{r['population']:>10} {r['steps']:>6} {r['rays']:>4} {r['seconds']:>8.3f} "
                     f"{r['car_steps_per_s']:>14,.0f} {r['collisions']:>10}")
    return "\n".join(lines)
