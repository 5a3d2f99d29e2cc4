"""The percentile bootstrap of a mean, for table cells and for the bands of the per-generation curves.

One definition for both, so a band and a table cell over the same values agree. A percentile
bootstrap only averages values that occurred, so its interval never leaves the range of the data
(a band cannot dip below zero fitness or above the best run). NumPy only: figures import it
without SciPy.
"""

from __future__ import annotations

import warnings

import numpy as np

BOOT_SEED = 0  # every bootstrap starts a fresh Generator from this seed, so outputs repeat
N_BOOT = 10_000
LEVEL = 0.95


def _indices(n: int, n_boot: int, seed: int) -> np.ndarray:
    """(n_boot, n) resample indices: `default_rng(seed).integers(0, n, (n_boot, n))`."""
    return np.random.default_rng(seed).integers(0, n, size=(n_boot, n))


def bootstrap_ci(values, *, level: float = LEVEL, n_boot: int = N_BOOT, seed: int = BOOT_SEED) -> tuple[float, float]:
    """Percentile bootstrap CI of the mean: `n_boot` resamples with replacement drawn as
    `default_rng(seed).integers(0, n, (n_boot, n))`, then the (1-level)/2 and (1+level)/2 percentiles."""
    v = np.asarray(values, dtype=np.float64)
    idx = _indices(len(v), n_boot, seed)
    lo, hi = np.percentile(v[idx].mean(axis=1), [50 * (1 - level), 50 * (1 + level)])
    return float(lo), float(hi)


def bootstrap_band(
    runs: np.ndarray, *, level: float = LEVEL, n_boot: int = N_BOOT, seed: int = BOOT_SEED
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per column (generation) of `runs` (n_runs, n_gen): the mean and the same percentile bootstrap CI
    as `bootstrap_ci`, the resampled runs shared by every column. NaN cells (a run shorter than the
    others) are left out of a resample's mean; the band is NaN with fewer than 2 runs."""
    m = np.asarray(runs, dtype=np.float64)
    mean = np.nanmean(m, axis=0) if m.size else np.zeros(0)
    if m.shape[0] < 2:
        nan = np.full(m.shape[1], np.nan)
        return mean, nan, nan.copy()
    idx = _indices(m.shape[0], n_boot, seed)
    q = [50 * (1 - level), 50 * (1 + level)]
    if not np.isnan(m).any():  # the same values as the NaN-aware path below, several times faster
        lo, hi = np.percentile(m[idx].mean(axis=1), q, axis=0)
    else:
        with warnings.catch_warnings():  # an all-NaN resample gives NaN, which is right
            warnings.simplefilter("ignore", RuntimeWarning)
            means = np.nanmean(m[idx], axis=1)  # (n_boot, n_gen)
            lo, hi = np.nanpercentile(means, q, axis=0)
    few = (~np.isnan(m)).sum(axis=0) < 2
    lo[few] = np.nan
    hi[few] = np.nan
    return mean, lo, hi
