"""How episodes end, as rates: the any-city benchmark's table (issue 21) from eval.csv rows.

Per (training set, test scenario): the share of episodes that completed their route (an open route's
end, or a loop's lap), that hit a wall (`collided`; a car cannot leave the road here without touching
a wall, so off-road is counted there), that stalled, that timed out and that turned against a one-way
street, the mean fraction of the route driven (capped at 1) and the share of the driving time over the
speed limit. A run's rates are over its episodes;
a cell is the mean over the training set's runs (seeds) with a 95 % t-interval. A cell where every
driver and the reference driver (`driver=follower`) get the same value is flagged as the map's, not
the drivers'. Reads record rows only (never Taichi).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from ..files import records

RATES = ("success", "crash", "stalled", "timeout", "wrong_way")
END_OF_RATE = {"crash": "collided", "stalled": "stalled", "timeout": "timed_out", "wrong_way": "wrong_way"}


def episode_rates(rows: list[dict]) -> dict[str, float]:
    """Each rate of RATES and the mean route fraction over some episodes."""
    n = max(len(rows), 1)
    out = {"success": sum(records.completed(r) for r in rows) / n}
    for rate, end in END_OF_RATE.items():
        out[rate] = sum(r["end"] == end for r in rows) / n
    out["route_fraction"] = float(np.mean([min(r["route_fraction"], 1.0) for r in rows])) if rows else float("nan")
    out["speeding"] = float(np.mean([r.get("speeding_share", float("nan")) for r in rows])) if rows else float("nan")
    return out


def mean_ci(values, lo_bound: float = 0.0, hi_bound: float = 1.0) -> tuple[float, float, float]:
    """(mean, lo, hi): a 95 % t-interval over the values, clipped to [lo_bound, hi_bound] (every measure
    here is a share; with few seeds the interval is wide); NaN bounds with one value."""
    v = np.asarray(values, np.float64)
    m = float(v.mean())
    if len(v) < 2:
        return m, float("nan"), float("nan")
    half = float(stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v)))
    return m, max(m - half, lo_bound), min(m + half, hi_bound)


@dataclass
class Cell:
    train: str
    test: str
    n_runs: int
    values: dict  # measure -> (mean, lo, hi) over the runs
    follower: dict  # measure -> the reference driver's value
    map_bound: bool  # every run and the follower got the same success rate: the map decides, not the drivers


def outcome_cells(runs: list[tuple[str, list[dict]]]) -> list[Cell]:
    """runs: (training set, that run's eval rows: its best driver and the follower). One Cell per
    (training set, test scenario), in first-seen order."""
    per: dict[tuple[str, str], list[dict]] = {}
    follower: dict[str, dict] = {}
    for train, rows in runs:
        for test in dict.fromkeys(r["scenario"] for r in rows):
            mine = [r for r in rows if r["scenario"] == test and r["driver"] == 0]
            theirs = [r for r in rows if r["scenario"] == test and r["driver"] == "follower"]
            if mine:
                per.setdefault((train, test), []).append(episode_rates(mine))
            if theirs and test not in follower:
                follower[test] = episode_rates(theirs)
    out = []
    for (train, test), rates in per.items():
        values = {k: mean_ci([r[k] for r in rates]) for k in (*RATES, "route_fraction", "speeding")}
        ref = follower.get(test, {})
        same = bool(ref) and all(r["success"] == ref["success"] for r in rates)
        out.append(Cell(train, test, len(rates), values, ref, same))
    return out


def markdown_table(cells: list[Cell]) -> str:
    """The table of the benchmark: rates in percent with their CIs, the follower's row per test city."""

    def pct(v):
        m, lo, hi = v
        return f"{100 * m:.0f}" + (f" ({100 * lo:.0f}-{100 * hi:.0f})" if np.isfinite(lo) else "")

    head = (
        "| trained on | tested on | runs | success % | crash % | stalled % | timeout % | wrong way % | "
        "route fraction | time over limit % | |\n|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for c in cells:
        frac = c.values["route_fraction"]
        flag = "the map's: every driver and the follower alike" if c.map_bound else ""
        lines.append(
            f"| {c.train} | {c.test} | {c.n_runs} | "
            + " | ".join(pct(c.values[k]) for k in RATES)
            + f" | {frac[0]:.2f}"
            + (f" ({frac[1]:.2f}-{frac[2]:.2f})" if np.isfinite(frac[1]) else "")
            + f" | {pct(c.values['speeding'])} | {flag} |"
        )
    for test in dict.fromkeys(c.test for c in cells):
        ref = next((c.follower for c in cells if c.test == test and c.follower), None)
        if ref:
            lines.append(
                f"| *follower (reference)* | {test} | - | "
                + " | ".join(f"{100 * ref[k]:.0f}" for k in RATES)
                + f" | {ref['route_fraction']:.2f} | {100 * ref['speeding']:.0f} | |"
            )
    return head + "\n".join(lines) + "\n"


__all__ = ["episode_rates", "outcome_cells", "markdown_table", "mean_ci", "RATES", "Cell"]
