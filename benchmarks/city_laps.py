"""When did each run of a sweep first drive a full lap? Learning curves over seeds, from run files only.

    python benchmarks/city_laps.py results/city-targets [--plot docs/city-learning.png]
    python benchmarks/city_laps.py results/city-<timestamp>        # one run

For every run under DIR/runs/ (or the run DIR itself): the route length of its (first) scenario, the first generation whose
best car from the scenario's own spawn (spawn 0) reached a route progress of at least one lap, that
best progress, and the run's wall time. Then, per scenario and configuration, the median and range
over seeds of that best spawn-0 progress at a few generations: the learning curve.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from taichi_ads.config import scenario_label
from taichi_ads.files.rundir import RunDir
from taichi_ads.scenario.store import load_scenario

CURVE_AT = (0, 10, 25, 50, 100, 150, 199)


def spawn0_progress(run: RunDir) -> np.ndarray:
    """Best spawn-0 route progress per generation [m] (the whole history with a single episode)."""
    if run.has("history_by_episode.csv"):
        with open(run.file("history_by_episode.csv"), newline="") as f:
            first = scenario_label(run.config().scenarios[0])
            rows = [r for r in csv.DictReader(f) if r["scenario"] == first and r["spawn"] == "0"]
        return np.array([float(r["max_progress_m"]) for r in rows])
    # one episode: the best car's fitness is its progress under the route formula
    return np.array([r["max_fitness"] for r in run.history()])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep_dir", type=Path, help="a sweep directory (its runs/) or one run directory")
    ap.add_argument("--plot", type=Path, help="write the learning curves as a PNG")
    args = ap.parse_args(argv)
    curves = defaultdict(list)  # (scenario, configuration) -> per-seed progress arrays
    lengths = {}
    if (args.sweep_dir / "runs").is_dir():
        dirs = sorted((args.sweep_dir / "runs").iterdir())
    elif (args.sweep_dir / "config.yaml").is_file():
        dirs = [args.sweep_dir]
    else:
        print(f"city_laps: {args.sweep_dir}: neither a sweep (no runs/) nor a run (no config.yaml)", file=sys.stderr)
        return 2
    print(f"{'run':44s} {'lap m':>6s} {'first lap':>9s} {'best m':>7s} {'wall s':>7s}")
    for d in dirs:
        if not (d / "summary.json").exists():
            continue
        run = RunDir(d)
        cfg = run.config()
        scen = cfg.scenarios[0]
        if scen not in lengths:
            lengths[scen] = load_scenario(scen).route_length_m
        p = spawn0_progress(run)
        lap = np.flatnonzero(p >= lengths[scen])
        wall = json.loads((d / "summary.json").read_text())["wall_s"]
        print(
            f"{d.name:44s} {lengths[scen]:6.0f} {str(lap[0]) if len(lap) else 'never':>9s} {p.max():7.0f} {wall:7.1f}"
        )
        label = d.name.rsplit("-s", 1)[0]
        curves[(scen, label)].append(p)
    print()
    print(f"{'configuration':44s} " + " ".join(f"{'gen ' + str(g):>17s}" for g in CURVE_AT))
    for (scen, label), ps in curves.items():
        n = min(len(p) for p in ps)
        m = np.stack([p[:n] for p in ps])
        cells = []
        for g in CURVE_AT:
            if g < n:
                col = m[:, g]
                cells.append(f"{np.median(col):5.0f} [{col.min():4.0f},{col.max():5.0f}]")
        print(f"{label:44s} " + " ".join(f"{c:>17s}" for c in cells))
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(8, 4.5), dpi=100)
        for n_line, ((scen, label), ps) in enumerate(curves.items()):
            n = min(len(p) for p in ps)
            m = np.stack([p[:n] for p in ps])
            g = np.arange(n)
            color = plt.get_cmap("tab10")(n_line % 10)
            ax.plot(g, np.median(m, axis=0), color=color, lw=2, label=f"{label} (median of {len(ps)} seeds)")
            ax.fill_between(g, m.min(axis=0), m.max(axis=0), color=color, alpha=0.2)
        for k, (scen, length) in enumerate(lengths.items()):
            ax.axhline(length, color="0.4", ls=":", lw=1)
            ax.text(1 + 45 * k, length, f" one lap of {scenario_label(scen)}", va="bottom", fontsize=8, color="0.3")
        ax.set_xlabel("generation")
        ax.set_ylabel("best route progress from spawn 0 [m]")
        ax.set_title("Learning a city route (band: range over seeds)")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
        fig.tight_layout()
        fig.savefig(args.plot)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
