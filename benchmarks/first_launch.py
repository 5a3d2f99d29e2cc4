"""What a batch compiles: the first launch of each Taichi kernel instance a batch of runs uses.

    python benchmarks/first_launch.py [--runs 1 3] [--scenario town] [--generations 3]

For each R in --runs, in this one process, drives a batch of R town runs (20 cars, the default
network) for a few generations and prints how long the first launch of each kernel instance took:
a compile, or a load from Taichi's offline cache. Every later launch of an instance is only a
launch. Point TI_OFFLINE_CACHE_FILE_PATH at an empty folder to see a first time; run the script
again with that folder to see what the cache saves. Wraps Taichi's Kernel.launch_kernel (1.7).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from taichi_ads import runtime


def instrument(first: list) -> None:
    """Record (seconds, kernel name) of each kernel instance's first launch into `first`."""
    import taichi.lang.kernel_impl as kernel_impl

    launch = kernel_impl.Kernel.launch_kernel
    seen: set[int] = set()

    def timed(self, t_kernel, *args):
        if id(t_kernel) in seen:
            return launch(self, t_kernel, *args)
        seen.add(id(t_kernel))
        t = time.perf_counter()
        try:
            return launch(self, t_kernel, *args)
        finally:
            first.append((time.perf_counter() - t, self.func.__qualname__))

    kernel_impl.Kernel.launch_kernel = timed


def measure(first: list, runs: int, scenario: str, generations: int, top: int) -> None:
    from taichi_ads import config
    from taichi_ads.files.rundir import RunDir
    from taichi_ads.run import evolve

    first.clear()
    with tempfile.TemporaryDirectory() as tmp:
        jobs = []
        for k in range(runs):
            cfg = config.resolve({"scenario": scenario, "population": 20, "generations": generations, "seed": k + 1})
            RunDir.create(Path(tmp) / f"r{k}", cfg, f"r{k}")
            jobs.append(evolve.RunJob(cfg, f"r{k}", Path(tmp) / f"r{k}"))
        t = time.perf_counter()
        evolve.evolve_batch(jobs)
        wall = time.perf_counter() - t
    by_name: dict[str, list] = defaultdict(lambda: [0, 0.0])
    for seconds, name in first:
        by_name[name][0] += 1
        by_name[name][1] += seconds
    print(
        f"\na batch of {runs} run(s) on {scenario}, {generations} generations: {wall:.2f} s, of which first launches "
        f"{sum(s for s, _ in first):.2f} s over {len(first)} kernel instances"
    )
    for name, (count, seconds) in sorted(by_name.items(), key=lambda kv: -kv[1][1])[:top]:
        print(f"  {seconds:6.2f} s  {count:3d} x {name}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, nargs="+", default=[1, 3])
    ap.add_argument("--scenario", default="town")
    ap.add_argument("--generations", type=int, default=3)
    ap.add_argument("--top", type=int, default=8, help="kernels listed, the slowest first")
    args = ap.parse_args()
    runtime.init("cpu", 1)
    first: list = []
    instrument(first)
    print(f"{runtime.device_name()}, Taichi CPU backend, one thread")
    for runs in args.runs:
        measure(first, runs, args.scenario, args.generations, args.top)


if __name__ == "__main__":
    main()
