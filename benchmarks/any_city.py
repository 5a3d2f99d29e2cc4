"""The any-city benchmark (issue 21): drivers trained on N maps, tested on cities they never saw.

    python benchmarks/any_city.py RUN_DIR [RUN_DIR ...] [--out DIR] [--spawns 2] [--plot FILE.png]
                                  [--driver final|best]

Each run's driver (--driver final, the default: the best of its last generation; best: best.npz,
the best-ever genome by training fitness), and the reference driver (`policy: follower`) on the run's own car, drives the
test set: 20 random routes of 500 m on each of Austin downtown and Greenville downtown
(benchmarks/any_city/*_test.yaml, read from $TAICHI_ADS_OSM_DIR; never trained on), 2 spawns per
route. Runs are grouped by what they trained on (their scenarios, or a sweep's configuration label);
the table gives per (training set, test city) the success, crash, stalled, timeout and wrong-way
rates and the mean fraction of the route driven, each the mean over the group's runs (seeds) with a
95 % t-interval, and flags cells the map decides. Writes RUN_DIR/eval_any_city.csv per run
(eval_any_city_best.csv for --driver best), and
DIR/any_city.md, DIR/any_city.csv and, with --plot, success against the number of training maps.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np
from taichi_ads import atomic
from taichi_ads.files import records

HERE = Path(__file__).resolve().parent
TEST_SET = [HERE / "any_city" / "austin_test.yaml", HERE / "any_city" / "greenville_test.yaml"]


# a run's drivers (`eval --drivers`): the best of the last generation the checkpoint holds, or best.npz,
# the best-ever genome by training fitness. Under route sampling a generation's fitness is capped by the
# routes it drew, so the best-ever genome is the one with the luckiest draw, not the best driver: on the
# test set the last generation's best did better in 6 runs of 6 (benchmarks/README.md).
DRIVERS = {"best": "best", "final": "top:1"}


def training_label(cfg) -> str:
    from taichi_ads.config import scenario_label

    return " + ".join(scenario_label(s) for s in cfg.scenarios)


def n_training_maps(cfg) -> int:
    """Generated maps count one each (a pool its size); a city counts as one map."""
    import json

    n = 0
    for ref in cfg.scenarios:
        if ref.startswith("procedural:") and not ref[len("procedural:") :].isdigit():
            n += int(json.loads(ref[len("procedural:") :]).get("pool", 1))
        else:
            n += 1
    return n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=Path("results/any_city"))
    ap.add_argument("--spawns", type=int, default=2)
    ap.add_argument("--plot", type=Path, default=None)
    ap.add_argument(
        "--driver",
        choices=tuple(DRIVERS),
        default="final",
        help="which of each run's drivers drives the test set: final (default), the best of its last "
        "generation; best, best.npz",
    )
    args = ap.parse_args(argv)

    from taichi_ads import runtime
    from taichi_ads.analysis.outcomes import markdown_table, outcome_cells
    from taichi_ads.files.rundir import RunDir
    from taichi_ads.run import evaluate

    runtime.init("cpu")
    tests = [str(p) for p in TEST_SET]
    groups, maps = [], {}
    follower_rows = None
    for run_dir in args.runs:
        run = RunDir(run_dir)
        cfg = run.config()
        t0 = time.perf_counter()
        rows = evaluate.evaluate(cfg, evaluate.saved_drivers(run, DRIVERS[args.driver]), tests, args.spawns)
        if follower_rows is None:  # the reference driver on the first run's car: the same for every run here
            follower_rows = evaluate.evaluate(
                evaluate.follower_config(cfg), evaluate.saved_drivers(run, "follower"), tests, args.spawns
            )
        rows = rows + follower_rows
        records.write_eval(
            Path(run_dir) / f"eval_any_city{'' if args.driver == 'final' else '_' + args.driver}.csv", rows
        )
        label = training_label(cfg) + ("" if args.driver == "final" else f" ({args.driver}.npz)")
        maps[label] = n_training_maps(cfg)
        groups.append((label, rows))
        print(f"{run_dir}: trained on {label}; evaluated in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        print(evaluate.summary_table(rows), end="", file=sys.stderr)

    cells = outcome_cells(groups)
    args.out.mkdir(parents=True, exist_ok=True)
    table = markdown_table(cells)
    atomic.write_atomic(args.out / "any_city.md", table)
    with open(args.out / "any_city.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "trained_on",
                "training_maps",
                "tested_on",
                "runs",
                "measure",
                "mean",
                "ci_lo",
                "ci_hi",
                "follower",
                "map_bound",
            ]
        )
        for c in cells:
            for k, (m, lo, hi) in c.values.items():
                w.writerow([c.train, maps[c.train], c.test, c.n_runs, k, m, lo, hi, c.follower.get(k, ""), c.map_bound])
    print(table)
    if args.plot:
        plot(cells, maps, args.plot, args.driver)
        print(f"wrote {args.plot}")
    return 0


def plot(cells, maps: dict, out: Path, driver: str = "final") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5.6), dpi=110)
    for n, test in enumerate(dict.fromkeys(c.test for c in cells)):
        colour = f"C{n}"
        # training sets with a city besides generated maps: a marker apart from the generated-only line
        for c in cells:
            if c.test == test and not all(part.startswith("procedural-") for part in c.train.split(" + ")):
                m, lo, hi = (100 * v for v in c.values["success"])
                err = None if not np.isfinite(lo) else [[m - lo], [hi - m]]
                ax.errorbar(
                    [maps[c.train]],
                    [m],
                    yerr=err,
                    fmt="*",
                    ms=12,
                    color=colour,
                    capsize=4,
                    label=f"{len(c.train.split(' + ')) - 1} cities' routes + generated maps, on {test}",
                )
        mine = sorted(
            (maps[c.train], i, c)
            for i, c in enumerate(cells)
            if c.test == test and all(part.startswith("procedural-") for part in c.train.split(" + "))
        )
        mine = [(m, c) for m, _, c in mine]
        x = [m for m, _ in mine]
        y = [100 * c.values["success"][0] for _, c in mine]
        lo = [100 * c.values["success"][1] for _, c in mine]
        hi = [100 * c.values["success"][2] for _, c in mine]
        ax.plot(x, y, "o-", color=colour, label=f"generated maps only, on {test}")
        if all(np.isfinite(lo)):
            ax.fill_between(x, lo, hi, color=colour, alpha=0.2)
        ref = next((c.follower for c in cells if c.test == test and c.follower), None)
        if ref:
            ax.axhline(
                100 * ref["success"] - 0.8 * n,
                color=colour,
                ls="--",
                lw=1,
                label=f"follower (reference) on {test}: {100 * ref['success']:.0f} %",
            )
    ax.set_xscale("log")
    ax.set_xlabel("maps trained on (a city counts as one)")
    ax.set_ylabel("routes completed [%]")
    ax.set_ylim(-2, 102)
    who = "each run's last-generation best" if driver == "final" else "each run's best.npz"
    ax.set_title(f"{who} on cities never seen: routes completed (95 % CI over seeds)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    fig.text(0.01, 0.01, "test cities: © OpenStreetMap contributors", fontsize=7, color="0.4")
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(out)


if __name__ == "__main__":
    sys.exit(main())
