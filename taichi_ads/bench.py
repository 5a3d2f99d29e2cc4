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
from .sim.episodes import EpisodeSet
from .sim.policy import genome_size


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


def bench_population(cfg: RunConfig, scenarios: list[Scenario], n_genomes: int, steps: int, spawns: int = 1,
                     repeats: int = 3) -> dict:
    """Best of `repeats` timed runs after one warm-up (compile) run. Each genome drives every
    (scenario, spawn) episode, so the cars are n_genomes x scenarios x spawns."""
    if n_genomes < 2:
        raise ValueError("bench needs a population of at least 2")
    pop = PopulationFields(n_genomes, genome_size(cfg.layer_sizes))
    pop.init_random(cfg.seed, cfg.network.init_range)
    sim = EpisodeSet(cfg, [(sc.name, sc) for sc in scenarios], n_genomes, spawns)
    sim.run(pop.current, keep_driving=True, max_steps=min(steps, 50))  # compile
    best = np.inf
    collisions = 0
    for _ in range(repeats):
        ti.sync()
        t0 = time.perf_counter()
        collisions = sim.run(pop.current, keep_driving=True, max_steps=steps)["collisions"]
        ti.sync()
        best = min(best, time.perf_counter() - t0)
    return {"population": n_genomes, "episodes": sim.n_episodes, "cars": sim.n_cars,
            "car_steps_per_s": sim.n_cars * steps / best, "steps": steps,
            "seconds": best, "rays": cfg.sensors.count, "layers": list(cfg.layer_sizes),
            "collisions": int(collisions), "scenario": "+".join(sc.name for sc in scenarios)}


def run_bench(cfg: RunConfig, scenarios: list[Scenario], populations: list[int], steps: int,
              threads: int | None, arch: str, spawns: int = 1) -> dict:
    results = []
    for n in populations:
        r = bench_population(cfg, scenarios, n, steps, spawns)
        r["threads"] = threads or os.cpu_count()
        results.append(r)
    return {"results": results, "machine": machine_info(threads, arch)}


def format_table(report: dict) -> str:
    m = report["machine"]
    lines = [f"taichi-ads bench on {m['cpu']} ({m['cores']} cores, {m['threads']} threads, {m['arch']}), "
             f"Taichi {m['taichi']}",
             f"{'population':>10} {'episodes':>8} {'cars':>7} {'steps':>6} {'rays':>4} {'seconds':>8} "
             f"{'car-steps/s':>14} {'collisions':>10}"]
    for r in report["results"]:
        lines.append(f"{r['population']:>10} {r['episodes']:>8} {r['cars']:>7} {r['steps']:>6} {r['rays']:>4} "
                     f"{r['seconds']:>8.3f} {r['car_steps_per_s']:>14,.0f} {r['collisions']:>10}")
    return "\n".join(lines)
