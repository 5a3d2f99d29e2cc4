"""The train x test matrix of a generalisation sweep: where each configuration's best driver can drive.

Each run of such a sweep leaves `eval.csv` (its best driver on every test scenario and spawn). A
run's score on a test scenario is its driver's mean route progress over the spawns; a cell is the
mean of that score over the configuration's seeds with a 95 % bootstrap CI. Reads record files only
(never Taichi); the caller passes the bootstrap so the analysis has one definition of it.
Part of the analysis package since the analysis split (formerly taichi_ads/generalisation.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from collections.abc import Callable

import numpy as np

from ..files import records


@dataclass
class Matrix:
    trained: list[str]  # configurations (rows), in the sweep's order
    tested: list[str]  # test scenarios (columns), in eval.csv's order
    scores: dict[tuple[str, str], list[float]]  # (configuration, scenario) -> per-seed mean progress [m]
    ci: Callable  # values -> (lo, hi)

    def cell(self, train: str, test: str) -> tuple[float, float, float, int]:
        """(mean, ci lo, ci hi, n seeds); NaNs where no run reached that cell."""
        v = self.scores.get((train, test), [])
        if not v:
            return float("nan"), float("nan"), float("nan"), 0
        lo, hi = self.ci(v) if len(v) > 1 else (float("nan"), float("nan"))
        return float(np.mean(v)), lo, hi, len(v)


def read_matrix(runs: list[tuple[str, Path]], order: list[str], ci: Callable) -> Matrix | None:
    """runs: (configuration, run directory); None when no run holds an eval.csv."""
    scores: dict[tuple[str, str], list[float]] = {}
    tested: list[str] = []
    for label, run_dir in runs:
        path = Path(run_dir) / "eval.csv"
        if not path.exists():
            continue
        rows = [r for r in records.read_eval(path) if r["driver"] == 0]
        for scen in dict.fromkeys(r["scenario"] for r in rows):
            if scen not in tested:
                tested.append(scen)
            p = [r["progress_m"] for r in rows if r["scenario"] == scen]
            scores.setdefault((label, scen), []).append(float(np.mean(p)))
    if not scores:
        return None
    trained = [c for c in order if any((c, t) in scores for t in tested)]
    return Matrix(trained, tested, scores, ci)


def table_rows(m: Matrix) -> list[dict]:
    out = []
    for train in m.trained:
        for test in m.tested:
            mean, lo, hi, n = m.cell(train, test)
            out.append(
                {
                    "trained_on": train,
                    "tested_on": test,
                    "seeds": n,
                    "mean_progress_m": mean,
                    "ci_low_m": lo,
                    "ci_high_m": hi,
                }
            )
    return out


def table_md(m: Matrix) -> str:
    head = "| trained on \\ tested on | " + " | ".join(m.tested) + " |"
    lines = [head, "| --- |" + " --- |" * len(m.tested)]
    for train in m.trained:
        cells = []
        for test in m.tested:
            mean, lo, hi, n = m.cell(train, test)
            if n == 0:
                cells.append("-")
            elif n == 1:
                cells.append(f"{mean:.0f}")
            else:
                cells.append(f"{mean:.0f} [{lo:.0f}, {hi:.0f}]")
        lines.append(f"| {train} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


LABEL_CHARS = 18  # a tick label longer than this wraps onto lines of about this width


def _wrapped(name: str) -> str:
    """Broken after underscores and spaces, never inside a word, so the whole name stays readable."""
    from .figures import wrap_label

    return "\n".join(wrap_label(part, LABEL_CHARS) for part in name.replace(" + ", " +\n").split("\n"))


def figure(m: Matrix, out: Path, save: Callable) -> Path:
    """A heatmap: configurations down, test scenarios across, mean progress written in each cell."""
    import matplotlib.pyplot as plt

    grid = np.array([[m.cell(a, b)[0] for b in m.tested] for a in m.trained])
    lines = max([_wrapped(t).count("\n") + 1 for t in m.trained] + [1])  # a row holds its wrapped label
    chars = max([len(line) for t in m.tested for line in _wrapped(t).split("\n")] + [1])
    column_in = max(1.5, 0.09 * chars + 0.2)  # a column as wide as its widest label line (10 pt: ~0.09 in a character)
    fig, ax = plt.subplots(
        figsize=(2.5 + column_in * len(m.tested), 1.6 + 0.55 * len(m.trained) * max(1.0, 0.6 * lines)), dpi=120
    )
    im = ax.imshow(grid, aspect="auto", cmap="viridis")
    ax.set_xticks(np.arange(len(m.tested)), [_wrapped(t) for t in m.tested])
    ax.set_yticks(np.arange(len(m.trained)), [_wrapped(t) for t in m.trained])
    ax.set_xlabel("tested on")
    ax.set_ylabel("trained on")
    ax.set_title("best driver's mean route progress [m], mean over seeds")
    hi = np.nanmax(grid) if np.isfinite(grid).any() else 1.0
    for (i, j), v in np.ndenumerate(grid):
        if np.isfinite(v):
            ax.text(j, i, f"{v:.0f}", ha="center", va="center", fontsize=8, color="black" if v > 0.6 * hi else "white")
    fig.colorbar(im, ax=ax, label="m")
    return save(fig, out)
