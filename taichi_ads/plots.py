"""Matplotlib figures drawn from record files only (history.csv, recordings/, read through RunDir).
Never imports Taichi."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
import numpy as np  # noqa: E402

from . import records  # noqa: E402
from .errors import ConfigError  # noqa: E402
from .rundir import RunDir  # noqa: E402

OSM_CREDIT = "© OpenStreetMap contributors"


def _save(fig, out: Path) -> None:
    """The figure as PNG, written atomically (a killed plot never leaves half an image)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    records.write_atomic(Path(out), buf.getvalue())


def _history(run_dir: Path) -> dict[str, np.ndarray]:
    run = RunDir(run_dir)
    rows = run.history()
    if not rows:
        raise ConfigError("has no generations yet", file=str(run.file("history.csv")))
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
    _save(fig, out)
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
    _save(fig, out)
    return out


REPLAY_MARGIN_M = 40.0  # the replay frames the route and the paths with this margin [m]


def replay_frame(scenario, paths: list[np.ndarray], extent: str) -> tuple[np.ndarray, np.ndarray]:
    """(lower-left, upper-right) corners [m] of what a replay shows: the route and the paths with a
    margin ("route"), or the whole map ("full")."""
    if extent == "full":
        b = scenario.bounds
        return np.array(b[:2]), np.array(b[2:])
    pts = np.vstack([scenario.route[:, :2], *[p[:, :2] for p in paths]])
    return pts.min(axis=0) - REPLAY_MARGIN_M, pts.max(axis=0) + REPLAY_MARGIN_M


def plot_replay(run_dir: Path, scenario, out: Path, generations: list[int] | None = None,
                extent: str = "route") -> Path:
    """The best recorded car's path of chosen generations drawn over the scenario's roads.

    extent "route" frames the route and the drawn paths (a city's extract is kilometres wider than
    its route); "full" the whole map."""
    run = RunDir(run_dir)
    have = run.recorded()
    if not generations and not have:
        run.recording(0)  # raises: says nothing was recorded
    chosen = generations or sorted({min(have), max(have), *have[:: max(1, len(have) // 4)]})
    paths = {}
    for g in chosen:
        rec = run.recording(g)
        paths[g] = rec.path(rec.best())
    lo, hi = replay_frame(scenario, list(paths.values()), extent)
    tall = float(np.clip((hi[1] - lo[1]) / max(hi[0] - lo[0], 1.0), 0.5, 2.0))  # the frame's shape
    fig, ax = plt.subplots(figsize=(8.0 / tall ** 0.5 + 2.6, 8.0 * tall ** 0.5), dpi=120)
    w = scenario.walls
    # one collection, not a line per wall: a city has 30,000 walls
    ax.add_collection(LineCollection(w[:, :4].reshape(-1, 2, 2), colors="0.25", linewidths=0.8))
    r = np.vstack([scenario.route, scenario.route[:1]]) if scenario.route_closed else scenario.route
    ax.plot(r[:, 0], r[:, 1], color="tab:blue", alpha=0.35, lw=3, label="route")  # a loop drawn closed
    cmap = plt.get_cmap("viridis")
    for n, (g, t) in enumerate(paths.items()):
        ax.plot(t[:, 0], t[:, 1], color=cmap(n / max(1, len(chosen) - 1)), lw=1.8, label=f"best of gen {g}")
        ax.plot(t[-1, 0], t[-1, 1], "x", color=cmap(n / max(1, len(chosen) - 1)))
    ax.set_aspect("equal")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"Best drivers: {Path(run_dir).name}")
    # beside the map: "best" placement searched every wall of a city (45 of 66 s, measured)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, borderaxespad=0.0)
    credit = scenario.metadata.get("credits")
    if credit:
        fig.text(0.01, 0.01, credit, fontsize=7, color="0.4")
    fig.tight_layout()
    _save(fig, out)
    return out


def plot_eval(eval_csv: Path, out: Path) -> Path:
    """Route progress per driver and scenario: one driver as bars per spawn, several as a heatmap
    of the mean over spawns (driver rank down, scenario across), values written in the cells."""
    try:
        rows = records.read_eval(Path(eval_csv))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"unreadable: {' '.join(str(exc).split())}", file=str(eval_csv)) from None
    if not rows:
        raise ConfigError("holds no rows", file=str(eval_csv))
    scen = list(dict.fromkeys(r["scenario"] for r in rows))
    drivers = sorted({r["driver"] for r in rows})
    spawns = sorted({r["spawn"] for r in rows})
    prog = np.full((len(drivers), len(scen), len(spawns)), np.nan)
    for r in rows:
        prog[drivers.index(r["driver"]), scen.index(r["scenario"]), spawns.index(r["spawn"])] = r["progress_m"]
    out = Path(out)
    if len(drivers) == 1:
        fig, ax = plt.subplots(figsize=(max(5.0, 1.2 * len(scen) * max(1, len(spawns)) ** 0.5 + 2), 4), dpi=120)
        width = 0.8 / len(spawns)
        for k in range(len(spawns)):
            x = np.arange(len(scen)) + (k - (len(spawns) - 1) / 2) * width
            ax.bar(x, prog[0, :, k], width * 0.95, label=f"spawn {spawns[k]}")
        ax.set_xticks(np.arange(len(scen)), scen)
        ax.set_ylabel("route progress [m]")
        ax.set_title("the best driver on each scenario and spawn")
        top = np.nanmax(prog)
        if np.isfinite(top) and top > 0:
            ax.set_ylim(top=1.2 * top)  # room for the legend above the bars
        if len(spawns) > 1:
            ax.legend(loc="upper right", fontsize=8, ncol=min(4, len(spawns)))
        ax.grid(axis="y", alpha=0.3)
    else:
        mean = np.nanmean(prog, axis=2)
        fig, ax = plt.subplots(figsize=(2.0 + 1.4 * len(scen), 1.5 + 0.35 * len(drivers)), dpi=120)
        im = ax.imshow(mean, aspect="auto", cmap="viridis")
        ax.set_xticks(np.arange(len(scen)), scen)
        ax.set_yticks(np.arange(len(drivers)), [str(d) for d in drivers])
        ax.set_ylabel("driver rank (0 = best)")
        ax.set_title(f"mean route progress over {len(spawns)} spawn(s) [m]")
        if len(drivers) * len(scen) <= 200:
            hi = np.nanmax(mean)
            for (d, c), v in np.ndenumerate(mean):
                ax.text(c, d, f"{v:.0f}", ha="center", va="center", fontsize=7,
                        color="black" if v > 0.6 * hi else "white")
        fig.colorbar(im, ax=ax, label="m")
    fig.tight_layout()
    _save(fig, out)
    return out
