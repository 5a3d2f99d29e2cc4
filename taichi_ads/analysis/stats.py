"""Rank tests on run tables, with the p-value method chosen for the design and the smallest p it can reach.

A sweep has few seeds, so asymptotic p-values (chi-square, normal) claim more than the data can say:
3 runs against 3 cannot give a two-sided rank test below p = 0.10, yet Kruskal-Wallis's chi-square
approximation says 0.0495 for that design. Every test here uses the exact permutation distribution
when it has at most EXACT_LIMIT arrangements, the asymptotic one when the groups are large enough
(MIN_ASYMPTOTIC runs each) and a seeded Monte Carlo permutation otherwise; ties are handled by all
three. `min_p_*` give the smallest two-sided p a design can reach whatever the data (no ties).
Imports NumPy and SciPy; never Taichi.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from .resample import BOOT_SEED

EXACT_LIMIT = 50_000  # at most this many arrangements: enumerate them all (about 0.6 s, measured)
MIN_ASYMPTOTIC = 5  # runs per group (Spearman: 2x this many runs) from which the asymptotic p is used
N_PERM = 9_999  # Monte Carlo resamples otherwise; the p-value cannot go below 1 / (N_PERM + 1)

METHOD_WORDS = {
    "exact": "exact permutation",
    "asymptotic": "asymptotic",
    "monte_carlo": f"Monte Carlo permutation ({N_PERM:,} resamples, seed {BOOT_SEED})",
}


@dataclass
class RankTest:
    """One test's numbers: statistic, two-sided p, how p was computed and the smallest p possible."""

    test: str  # "Mann-Whitney U", "Kruskal-Wallis H", "Spearman rho", "Kendall tau"
    statistic: float
    p: float
    method: str  # a METHOD_WORDS key
    p_min: float  # smallest p the design (group sizes) can reach, with this method
    n: int
    effect_name: str
    effect: float


def holm(pvalues) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values (step-down, monotone, capped at 1), in the input order."""
    p = np.asarray(pvalues, dtype=np.float64)
    m = len(p)
    order = np.argsort(p, kind="stable")
    adj = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * p[order]))
    out = np.empty(m)
    out[order] = adj
    return out


MIN_RESIDUAL_DF = 3  # a fit is made only with at least this many points more than its coefficients
FIT_DEGREES = ((1, "linear"), (2, "quadratic"))


def polynomial_fits(x, y) -> tuple[dict, list[str]]:
    """The linear and quadratic fits the points allow ({name: {"coef", "r2", "n", "values", "df"}}) and
    why the others were not made: a fit needs more distinct x values than its degree and at least
    MIN_RESIDUAL_DF residual degrees of freedom (through 3 or 4 points a quadratic explains anything)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    n, values = len(x), len(np.unique(x))
    fits, skipped = {}, []
    for deg, name in FIT_DEGREES:
        df = n - (deg + 1)
        if values <= deg:
            skipped.append(f"no {name} fit ({values} distinct value{'s' if values != 1 else ''})")
        elif df < MIN_RESIDUAL_DF:
            skipped.append(
                f"no {name} fit ({n} points leave {df} residual degrees of freedom; it needs {MIN_RESIDUAL_DF})"
            )
        else:
            coef, r2 = r_squared(x, y, deg)
            fits[name] = {"coef": coef.tolist(), "r2": r2, "n": n, "values": values, "df": df}
    return fits, skipped


def describe_fit(name: str, fit: dict) -> str:
    return f"{name} R^2 = {f3(fit['r2'])} ({fit['n']} points at {fit['values']} values, {fit['df']} residual df)"


def r_squared(x, y, degree: int) -> tuple[np.ndarray, float]:
    """Least-squares polynomial coefficients (highest power first) and R^2."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    coef = np.polyfit(x, y, degree)
    ss_res = float(((y - np.polyval(coef, x)) ** 2).sum())
    ss_tot = float(((y - y.mean()) ** 2).sum())
    return coef, (1.0 - ss_res / ss_tot) if ss_tot > 0 else float("nan")


# ---------------------------------------------------------------- the smallest reachable p


def arrangements(sizes) -> int:
    """Ways to split sum(sizes) distinct runs into groups of these sizes (the multinomial coefficient)."""
    out, left = 1, sum(sizes)
    for n in sizes:
        out *= math.comb(left, n)
        left -= n
    return out


def min_p_two_groups(n1: int, n2: int) -> float:
    """Two-sided Mann-Whitney: only the two complete separations reach the extreme, 2 / C(n1 + n2, n1)."""
    return min(1.0, 2.0 / math.comb(n1 + n2, n1))


def min_p_kruskal(sizes) -> float:
    """Kruskal-Wallis: the largest H comes from groups holding consecutive blocks of ranks; p_min is the
    share of labellings that do so in an H-maximising block order."""
    sizes = list(sizes)
    best, count = -1.0, 0
    for order in itertools.permutations(range(len(sizes))):
        start, total = 0, 0.0
        for g in order:
            n = sizes[g]
            total += (n * start + n * (n + 1) / 2) ** 2 / n  # rank sum of ranks start+1 .. start+n, squared / n
            start += n
        if total > best + 1e-9 * max(1.0, best):
            best, count = total, 1
        elif abs(total - best) <= 1e-9 * max(1.0, best):
            count += 1
    return min(1.0, count / arrangements(sizes))


def min_p_spearman(level_sizes) -> float:
    """Spearman of distinct outcomes against a factor whose levels repeat: the two orderings that follow the
    levels up or down (any order inside a level) reach |rho|'s maximum, 2 x prod(n_l!) / N!."""
    n = sum(level_sizes)
    return min(1.0, 2.0 * math.prod(math.factorial(k) for k in level_sizes) / math.factorial(n))


def min_p_kendall(n: int) -> float:
    """Kendall's tau between two rankings of n items: only identical or reversed orders reach |tau| = 1."""
    return min(1.0, 2.0 / math.factorial(n))


def _method(count: int, smallest_group: int) -> str:
    if smallest_group < 2:
        raise ValueError("every group needs at least 2 values for a permutation test")
    if count <= EXACT_LIMIT:
        return "exact"
    return "asymptotic" if smallest_group >= MIN_ASYMPTOTIC else "monte_carlo"


def _floor(method: str, two_sided: bool = True) -> float:
    return (2.0 if two_sided else 1.0) / (N_PERM + 1) if method == "monte_carlo" else 0.0


def _perm(method: str) -> stats.PermutationMethod:
    n = np.inf if method == "exact" else N_PERM
    return stats.PermutationMethod(n_resamples=n, rng=np.random.default_rng(BOOT_SEED))


# ---------------------------------------------------------------- tests


def mann_whitney(a, b) -> RankTest:
    """Two-sided Mann-Whitney U of a against b; effect size the rank-biserial r = 2U / (n1 n2) - 1
    (positive: a tends to be larger)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    method = _method(math.comb(len(a) + len(b), len(a)), min(len(a), len(b)))
    res = stats.mannwhitneyu(
        a, b, alternative="two-sided", method="asymptotic" if method == "asymptotic" else _perm(method)
    )
    u = float(res.statistic)
    return RankTest(
        "Mann-Whitney U",
        u,
        float(res.pvalue),
        method,
        max(min_p_two_groups(len(a), len(b)), _floor(method)),
        len(a) + len(b),
        "rank-biserial r",
        2.0 * u / (len(a) * len(b)) - 1.0,
    )


def _rank_sums_statistic(*samples, axis=-1):
    return sum(np.sum(s, axis=axis) ** 2 / s.shape[axis] for s in samples)


def kruskal(groups) -> RankTest:
    """Kruskal-Wallis H across groups; effect size epsilon^2 = H / (n - 1). The permutation p uses the
    sum over groups of (rank sum)^2 / size, which orders arrangements as H does."""
    groups = [np.asarray(g, float) for g in groups]
    sizes = [len(g) for g in groups]
    n = sum(sizes)
    h = float(stats.kruskal(*groups).statistic)
    method = _method(arrangements(sizes), min(sizes))
    if method == "asymptotic":
        p = float(stats.kruskal(*groups).pvalue)
    else:
        ranks = stats.rankdata(np.concatenate(groups))
        split = np.split(ranks, np.cumsum(sizes)[:-1])
        res = stats.permutation_test(
            split,
            _rank_sums_statistic,
            permutation_type="independent",
            vectorized=True,
            n_resamples=np.inf if method == "exact" else N_PERM,
            alternative="greater",
            rng=np.random.default_rng(BOOT_SEED),
        )
        p = float(res.pvalue)
    return RankTest(
        "Kruskal-Wallis H", h, p, method, max(min_p_kruskal(sizes), _floor(method, False)), n, "epsilon^2", h / (n - 1)
    )


def _rho(x, y, axis=-1):
    x = np.broadcast_to(x, np.shape(y))
    xc = x - x.mean(axis=axis, keepdims=True)
    yc = y - y.mean(axis=axis, keepdims=True)
    return (xc * yc).sum(axis=axis) / np.sqrt((xc**2).sum(axis=axis) * (yc**2).sum(axis=axis))


def spearman(x, y) -> RankTest:
    """Spearman rho; the permutation p pairs the outcomes' ranks with the factor's every way."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = len(x)
    method = _method(math.factorial(n), max(2, n // 2))  # the asymptotic p from 10 runs
    rho = float(stats.spearmanr(x, y).statistic)
    if method == "asymptotic":
        p = float(stats.spearmanr(x, y).pvalue)
    else:
        rx = stats.rankdata(x)
        # one sample: SciPy permutes it n! ways; given both samples it would permute both, (n!)^2 ways
        res = stats.permutation_test(
            (stats.rankdata(y),),
            lambda ry, axis=-1: _rho(rx, ry, axis),
            permutation_type="pairings",
            vectorized=True,
            batch=10_000,
            n_resamples=np.inf if method == "exact" else N_PERM,
            alternative="two-sided",
            rng=np.random.default_rng(BOOT_SEED),
        )
        p = float(min(1.0, res.pvalue))
    levels = np.unique(x, return_counts=True)[1]
    return RankTest("Spearman rho", rho, p, method, max(min_p_spearman(levels), _floor(method)), n, "rho", rho)


def kendall(x, y) -> RankTest:
    """Kendall's tau-b with SciPy's p (exact for small untied rankings, else asymptotic)."""
    res = stats.kendalltau(x, y)
    n = len(x)
    method = "exact" if n <= 50 and len(set(x)) == n and len(set(y)) == n else "asymptotic"
    return RankTest(
        "Kendall tau", float(res.statistic), float(res.pvalue), method, min_p_kendall(n), n, "tau", float(res.statistic)
    )


def fmt_p(p: float) -> str:
    return "p < 0.0001" if p < 1e-4 else f"p = {p:.4f}"


def p4(p: float) -> str:
    return "< 0.0001" if p < 1e-4 else f"{p:.4f}"


def f3(x: float) -> str:
    """Three decimals without a '-0.000' from rounding noise."""
    return f"{round(x, 3) + 0.0:.3f}"
