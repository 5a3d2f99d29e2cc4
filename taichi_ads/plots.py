"""Matplotlib figures drawn from record files only (history.csv, trajectories/). Never imports Taichi."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import records  # noqa: E402
from .errors import ConfigError  # noqa: E402

OSM_CREDIT = "© OpenStreetMap contributors"


def _history(run_dir: Path) -> dict[str, np.ndarray]:
    path = Path(run_dir) / "history.csv"
    if not path.exists():
        raise ConfigError("no history.csv: not a run directory, or the run has not finished a generation",
                          file=str(run_dir))
    rows = records.read_history(path)
    if not rows:
        raise ConfigError("history.csv has no generations yet", file=str(path))
    return {k: np.array([r[k] for r in rows]) for k in records.HISTORY_COLUMNS}


def plot_fitness(run_dir: Path, out: Path | None = None) -> Path:
    """Max, median and mean fitness per generation."""
    h = _history(run_dir)
    out = Path(out or Path(run_dir) / "fitness.png")
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=120)
    g = h["generation"]
    ax.plot(g, h["max_fitness"], label="max", color="tab:red", lw=2)
    ax.plot(g, h["median_fitness"], label="median", color="tab:blue")
    ax.plot(g, h["mean_fitness"], label="mean", color="tab:green", ls="--")
    ax.fill_between(g, h["min_fitness"], h["max_fitness"], color="grey", alpha=0.15, label="min to max")
    ax.set_xlabel("generation")
    ax.set_ylabel("fitness [m of route progress]")
    ax.set_title(f"Fitness per generation: {Path(run_dir).name}")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


def plot_diversity(run_dir: Path, out: Path | None = None) -> Path:
    """Mean over genes of the population's standard deviation, per generation."""
    h = _history(run_dir)
    out = Path(out or Path(run_dir) / "diversity.png")
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=120)
    ax.plot(h["generation"], h["diversity"], color="tab:purple", lw=2)
    ax.set_xlabel("generation")
    ax.set_ylabel("genome diversity [mean std of weights]")
    ax.set_title(f"Population diversity: {Path(run_dir).name}")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


def plot_replay(run_dir: Path, scenario, out: Path, generations: list[int] | None = None) -> Path:
    """The best car's path of chosen generations drawn over the scenario's roads."""
    trajs = records.load_trajectories(run_dir)
    if not trajs:
        raise ConfigError("no trajectories recorded (record_best was false?)", file=str(run_dir))
    chosen = generations or sorted({min(trajs), max(trajs), *sorted(trajs)[:: max(1, len(trajs) // 4)]})
    missing = [g for g in chosen if g not in trajs]
    if missing:
        raise ConfigError(f"generation {missing[0]} was not recorded; recorded: {min(trajs)}-{max(trajs)}",
                          file=str(run_dir))
    fig, ax = plt.subplots(figsize=(8, 8), dpi=120)
    w = scenario.walls
    ax.plot(np.stack([w[:, 0], w[:, 2]]), np.stack([w[:, 1], w[:, 3]]), color="0.25", lw=0.8)
    ax.plot(scenario.route[:, 0], scenario.route[:, 1], color="0.7", lw=1, ls=":", label="route")
    cmap = plt.get_cmap("viridis")
    for n, g in enumerate(chosen):
        t = trajs[g]
        ax.plot(t[:, 0], t[:, 1], color=cmap(n / max(1, len(chosen) - 1)), lw=1.8, label=f"best of gen {g}")
        ax.plot(t[-1, 0], t[-1, 1], "x", color=cmap(n / max(1, len(chosen) - 1)))
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"Best drivers: {Path(run_dir).name}")
    ax.legend(loc="best", fontsize=8)
    credit = scenario.metadata.get("credits")
    if credit:
        fig.text(0.01, 0.01, credit, fontsize=7, color="0.4")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out
