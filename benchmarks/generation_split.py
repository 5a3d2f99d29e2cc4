"""Where a small run's generation time goes: simulation kernels, bulk reads, GA, files, recording, the rest.

    python benchmarks/generation_split.py [--runs 1 5] [--generations 60] [--scenario tampa]

Runs the thesis preset's TSim2 (20 cars, 2 x 3 network, tournament) for the given generations, alone
and as a batch of R seeds simulated together, timing each phase of the generation loop by wrapping
the functions that do it. Prints milliseconds per run-generation for each phase; generation 0 and 1
(kernel compiles) are left out. Needs the OSM extracts for a city (TAICHI_ADS_OSM_DIR), or
--scenario town.
"""

from __future__ import annotations

import argparse
import functools
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from taichi_ads import runtime

PHASES = {  # phase: (module path, owner, attribute)
    "simulation kernels": [("taichi_ads.sim.episodes", "EpisodeSet", "run")],
    "bulk reads of results": [("taichi_ads.sim.episodes", "EpisodeSet", "results")],
    "GA (rank, diversity, breed)": [
        ("taichi_ads.ga.population", "PopulationFields", "set_fitness"),
        ("taichi_ads.ga.population", "PopulationFields", "diversities"),
        ("taichi_ads.ga.population", "PopulationFields", "genomes_numpy"),
        ("taichi_ads.run.evolve", None, "breed"),
    ],
    "files (every record, written together)": [
        ("taichi_ads.files.records", None, "write_atomic"),
        ("taichi_ads.files.records", None, "save_best"),
        ("taichi_ads.run.reporters", "Recorder", "flush"),
    ],
    "recording the best car (poses read)": [("taichi_ads.run.reporters", "Recorder", "on_generation_end")],
}


def _wrap(spent: dict, phase: str, fn):
    @functools.wraps(fn)
    def timed(*args, **kwargs):
        if spent["_depth"]:  # a phase inside another (a checkpoint's write inside the recorder) counts once
            return fn(*args, **kwargs)
        spent["_depth"] += 1
        t = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[phase] += time.perf_counter() - t
            spent["_depth"] -= 1

    return timed


def instrument(spent: dict) -> None:
    import importlib

    for phase, targets in PHASES.items():
        for module, owner, name in targets:
            mod = importlib.import_module(module)
            holder = getattr(mod, owner) if owner else mod
            setattr(holder, name, _wrap(spent, phase, getattr(holder, name)))


def measure(runs: int, generations: int, scenario: str, layers: int = 2, neurons: int = 3) -> None:
    from taichi_ads import config
    from taichi_ads.files.rundir import RunDir
    from taichi_ads.run import evolve

    spent: dict = defaultdict(float)
    spent["_depth"] = 0
    instrument(spent)
    cfgs = [
        config.resolve(
            {
                "preset": "thesis",
                "scenario": scenario,
                "population": 20,
                "generations": generations,
                "seed": seed,
                "mutation_chance": 60,
                "mutation_rate": 2,
                "selection": "tournament",
                "network": {"hidden_layers": layers, "neurons_per_layer": neurons},
            }
        )
        for seed in range(runs)
    ]
    with tempfile.TemporaryDirectory() as tmp:
        jobs = []
        for k, cfg in enumerate(cfgs):
            d = Path(tmp) / f"r{k}"
            RunDir.create(d, cfg, f"r{k}")
            jobs.append(evolve.RunJob(cfg, f"r{k}", d))
        gen_start = {}

        class Clock(evolve.Reporter):  # the generation boundaries of the first run
            def on_generation_start(self, gen):
                if gen.index == 2:
                    gen_start["t"] = time.perf_counter()
                    for k in list(spent):
                        if k != "_depth":
                            spent[k] = 0.0

        jobs[0].reporters = (Clock(),)
        evolve.evolve_batch(jobs)
        total = time.perf_counter() - gen_start["t"]
        car_steps = sum(sum(r["car_steps"] for r in _history(j.out_dir)[2:]) for j in jobs)
    per = 1e3 / (runs * (generations - 2))
    print(
        f"\n{runs} run(s) of 20 cars, {layers} x {neurons} network, on {scenario}, generations 2-{generations - 1}: "
        f"{total * per:.2f} ms per run-generation, {car_steps / total / 1e6:.2f} M car-steps/s"
    )
    named = 0.0
    for phase in PHASES:
        named += spent[phase]
        print(f"  {phase:40s} {spent[phase] * per:8.2f} ms  {100 * spent[phase] / total:5.1f} %")
    rest = total - named
    print(f"  {'Python and the rest':40s} {rest * per:8.2f} ms  {100 * rest / total:5.1f} %")


def _history(run_dir):
    from taichi_ads.files import records

    return records.read_history(Path(run_dir) / "history.csv")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, nargs="+", default=[1, 5])
    ap.add_argument("--generations", type=int, default=60)
    ap.add_argument("--scenario", default="tampa")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--layers", type=int, default=2, help="hidden layers (TSim2: 2)")
    ap.add_argument("--neurons", type=int, default=3, help="neurons per hidden layer (TSim2: 3)")
    args = ap.parse_args()
    runtime.init("cpu", args.threads)
    print(f"{runtime.device_name()}, Taichi CPU backend, threads: {args.threads or 'all'}")
    for runs in args.runs:
        measure(runs, args.generations, args.scenario, args.layers, args.neurons)


if __name__ == "__main__":
    main()
