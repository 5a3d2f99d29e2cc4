"""Sweep analysis and every figure, one module per concern:

| module | owns |
| --- | --- |
| `load` | reading sweep directories (one, or several pooled) into `Sweep` / `Run` |
| `resample` | the percentile bootstrap of table cells and curve bands (NumPy only) |
| `stats` | rank tests with exact / asymptotic / Monte Carlo p-values, Holm, the smallest reachable p |
| `effects` | every swept factor against every outcome; the factor-outcome correlation matrix |
| `hypotheses` | the thesis's H1-H3 |
| `plateaus`, `places` | runs stuck on one value or place; junctions, turns and street names along a route |
| `reference` | the thesis's reported numbers and Kendall's tau against them |
| `tables` | runs.csv, table.md / table.csv |
| `figures` | every PNG: one run's (`taichi-ads plot`, `replay`, `eval --plot`) and a sweep's |
| `plots` | one run's figures under the names the CLI and `view.animate` import (from `figures`) |
| `generalisation` | the train x test matrix of a sweep with an `eval` block |
| `report` | `analyze`: the files and report.md |
| `forked` | a part of `analyze` drawn in a forked child on a second core meanwhile |

Names are imported on first use, so `taichi_ads.analysis.figures` (the replay command's) does not load
SciPy. Nothing here imports Taichi.
"""

from __future__ import annotations

import importlib

_WHERE = {
    "analyze": "report",
    "load_sweep": "load",
    "load_sweeps": "load",
    "Run": "load",
    "Sweep": "load",
    "METRICS": "load",
    "bootstrap_ci": "resample",
    "bootstrap_band": "resample",
    "BOOT_SEED": "resample",
    "N_BOOT": "resample",
    "holm": "stats",
    "r_squared": "stats",
    "Finding": "hypotheses",
    "h1_network_size": "hypotheses",
    "h2_mutation": "hypotheses",
    "h3_selection_diversity": "hypotheses",
    "PARAM_LABELS": "hypotheses",
    "SELECTIONS": "hypotheses",
    "factor_tests": "effects",
    "THESIS_PARAMS": "tables",
}

__all__ = sorted(_WHERE)


_MODULES = (
    "effects",
    "figures",
    "forked",
    "generalisation",
    "hypotheses",
    "load",
    "places",
    "plateaus",
    "reference",
    "report",
    "resample",
    "stats",
    "tables",
)


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    if name in _MODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
