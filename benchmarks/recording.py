"""What recording costs: run time with and without it, and the size of a thesis run's recordings.

    python benchmarks/recording.py [--repeats 3]

1. The default run (configs/default.yaml, 50 generations, 100 cars) with recording off, with the
   issue's `record: {every: 10, cars: top:20}`, and with every car of every generation; the median
   wall time of the generations (summary.json's wall_s) over --repeats runs each.
2. The thesis run (configs/thesis.yaml, 300 generations, 20 cars) with its default recording (the
   best car of every generation): the recordings' total size on disk.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

from taichi_ads import config, runtime


def run(path: Path, sets: list[str], out: Path) -> float:
    from taichi_ads.files.rundir import RunDir
    from taichi_ads.run.evolve import evolve

    cfg, name = config.load(path, sets)
    RunDir.create(out, cfg, name)
    return evolve(cfg, name, out)["wall_s"]


def folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.glob("*.npz"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    runtime.init("cpu")
    cases = {
        "off": ["record.every=0"],
        "top:20 every 10th": ["record.every=10", "record.cars=top:20"],
        "all cars, every generation": ["record.every=1", "record.cars=all"],
    }
    with tempfile.TemporaryDirectory() as tmp:
        run(config.DEFAULT_CONFIG, cases["off"], Path(tmp) / "warm")  # compile once
        walls = {k: [] for k in cases}
        for rep in range(args.repeats):
            for k, sets in cases.items():  # interleaved, so drift in machine load hits each case alike
                walls[k].append(run(config.DEFAULT_CONFIG, sets, Path(tmp) / f"{len(walls[k])}-{rep}-{hash(k)}"))
        base = statistics.median(walls["off"])
        print("default run (50 generations, 100 cars): median wall time of the generations")
        for k, w in walls.items():
            m = statistics.median(w)
            print(f"  {k:28s} {m:6.2f} s  {100 * (m / base - 1):+5.1f} %  (runs: {', '.join(f'{x:.2f}' for x in w)})")
        out = Path(tmp) / "thesis"
        wall = run(config.CONFIG_DIR / "thesis.yaml", [], out)
        rec = out / "recordings"
        n = len(list(rec.glob("*.npz")))
        size = folder_bytes(rec)
        print(
            f"thesis run (300 generations, 20 cars, best car recorded each generation, {wall:.1f} s): "
            f"{n} recordings, {size / 1e6:.2f} MB ({size / n / 1e3:.1f} kB each)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
