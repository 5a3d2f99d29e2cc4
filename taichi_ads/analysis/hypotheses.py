"""The thesis's three hypotheses, tested on a sweep's runs (its section 1.3):

H1: more neurons and layers give a higher max fitness; H2: more mutation explores more but lowers the
mean population fitness; H3: the selection methods keep different amounts of genome diversity.
Runs are the unit; rank tests with the p-value methods of `stats`. Never imports Taichi.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import methods
from ..files import records
from . import stats
from .load import SELECTIONS
from .stats import METHOD_WORDS, describe_fit, f3 as _f3, fmt_p as _fmt_p, holm, polynomial_fits

ALPHA = 0.05
MIN_N_CORR = 5  # runs needed for a correlation test
MIN_GROUP = 3  # runs per selection method needed for the rank tests
PARAM_LABELS = {
    "mutation_chance": "mutation possibility [%]",
    "mutation_rate": "mutation rate [%]",
    "network.hidden_layers": "hidden layers [count]",
    "network.neurons_per_layer": "neurons per layer [count]",
    "network_size": "network size [hidden neurons = layers x neurons]",
}


@dataclass
class Finding:
    """One hypothesis paragraph, with the numbers behind it for tests and tables."""

    title: str
    text: str
    ran: bool
    values: dict[str, Any] = field(default_factory=dict)


def _spearman(x, y, what: str, n_min: int = MIN_N_CORR) -> tuple[dict | None, str]:
    """Spearman rho and p, or None with the reason the test cannot run."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(np.unique(x)) < 2:
        return None, f"{what} does not vary"
    if len(x) < n_min:
        return None, f"n = {len(x)} runs, fewer than the {n_min} a rank correlation needs"
    if len(np.unique(y)) < 2:
        return None, "the outcome is the same in every run"
    res = stats.spearman(x, y)
    return {"rho": res.statistic, "p": res.p, "n": len(x), "method": res.method, "p_min": res.p_min}, ""


def h1_network_size(rows: list[dict], size: np.ndarray) -> Finding:
    """H1: larger networks (hidden layers x neurons) reach higher max fitness."""
    title = "H1: network size and max fitness"
    y = np.array([r["best_max_fitness"] for r in rows])
    res, why = _spearman(size, y, "network size (hidden layers x neurons per layer)")
    if res is None:
        return Finding(title, f"The Spearman test of network size against max fitness could not be run: {why}.", False)
    text = (
        f"Test: Spearman rank correlation between network size (hidden layers x neurons per layer) and the "
        f"best max fitness of each run; n = {res['n']} runs. rho = {_f3(res['rho'])}, {_fmt_p(res['p'])} "
        f"({METHOD_WORDS[res['method']]}; the smallest p this design can reach is {stats.p4(res['p_min'])}; "
        f"effect size: rho itself). "
    )
    fits, skipped = polynomial_fits(size, y)
    res.update({f"r2_{name}": f["r2"] for name, f in fits.items()})
    if fits:
        text += "Fits: " + "; ".join(describe_fit(name, f) for name, f in fits.items()) + ". "
    if skipped:
        text += "; ".join(skipped).capitalize() + ". "
    if res["p"] < ALPHA and res["rho"] > 0:
        text += (
            f"Verdict: evidence at alpha {ALPHA} that larger networks reach higher max fitness in this "
            f"sweep (an association; other factors that vary with size are not controlled)."
        )
    elif res["p"] < ALPHA:
        text += (
            f"Verdict: evidence at alpha {ALPHA} against H1: larger networks reached lower max fitness in this sweep."
        )
    else:
        text += (
            f"Verdict: no evidence at alpha {ALPHA} of a monotonic association between network size and "
            f"max fitness; this does not show that there is none."
        )
    return Finding(title, text, True, res)


H2_OUTCOMES = (("final_mean_fitness", -1), ("final_diversity", +1), ("final_distinct_progress", +1))
H2_TESTS = tuple(
    (factor, outcome, sign) for factor in ("mutation_chance", "mutation_rate") for outcome, sign in H2_OUTCOMES
)
OUTCOME_WORDS = {
    "final_mean_fitness": "final mean population fitness",
    "final_diversity": "final genome diversity (exploration in weights)",
    "final_distinct_progress": "final distinct route progress (exploration in behaviour)",
}


def h2_mutation(rows: list[dict]) -> Finding:
    """H2: higher mutation explores more (diversity up) but lowers mean population fitness."""
    title = "H2: mutation, mean population fitness and exploration"
    results, lines, skipped = [], [], []
    for factor, outcome, sign in H2_TESTS:
        have = [r for r in rows if not np.isnan(r[outcome])]  # runs from before a measure existed lack it
        res, why = _spearman([r[factor] for r in have], [r[outcome] for r in have], PARAM_LABELS[factor].split(" [")[0])
        if res is None:
            skipped.append(f"{factor} vs {OUTCOME_WORDS[outcome]}: {why}")
        else:
            results.append(dict(res, factor=factor, outcome=outcome, sign=sign))
    if results:
        for res, p_adj in zip(results, holm([r["p"] for r in results])):
            res["p_holm"] = float(p_adj)
    if not results:
        return Finding(
            title,
            "The Spearman tests of mutation chance and rate against the final mean population "
            "fitness, genome diversity and distinct route progress could not be run: " + "; ".join(skipped) + ".",
            False,
            {"tests": []},
        )
    text = (
        "Test: Spearman rank correlation of each mutation parameter (chance, rate; percent) against the final "
        "generation's mean fitness and against two measures of exploration: its genome diversity (mean "
        "standard deviation of the weights) and its distinct route progress (how many different "
        f"{records.PROGRESS_BIN_M:g} m stretches of the route its cars ended in), one value per run; "
        f"p-values Holm-corrected over the {len(results)} test(s) that ran. H2 predicts rho < 0 for mean "
        "fitness and rho > 0 for both exploration measures. "
    )
    for res in results:
        word = f"{res['factor']} vs {OUTCOME_WORDS[res['outcome']]}"
        if res["p_holm"] < ALPHA:
            agrees = np.sign(res["rho"]) == res["sign"]
            verdict = "evidence for H2's direction" if agrees else "evidence against H2's direction"
        else:
            verdict = f"no evidence at alpha {ALPHA} of an association"
        lines.append(
            f"{word}: n = {res['n']}, rho = {_f3(res['rho'])} (effect size), {_fmt_p(res['p'])}, "
            f"Holm-corrected {_fmt_p(res['p_holm'])}; {verdict}."
        )
    lines += [f"{s}; the test could not be run." for s in skipped]
    verdict = "Verdict: " + (
        "the data support H2 in every test that ran."
        if all(r["p_holm"] < ALPHA and np.sign(r["rho"]) == r["sign"] for r in results)
        else f"H2 is not supported as a whole at alpha {ALPHA}; see each test above for what the data do show."
    )
    return Finding(title, text + " ".join(lines) + " " + verdict, True, {"tests": results})


def h3_selection_diversity(rows: list[dict]) -> Finding:
    """H3: some selection methods keep more genome diversity than others."""
    title = "H3: diversity by selection method"
    groups = {s: np.array([r["final_diversity"] for r in rows if r["selection"] == s]) for s in SELECTIONS}
    groups = {s: g for s, g in groups.items() if len(g)}
    small = [f"{s} (n = {len(g)})" for s, g in groups.items() if len(g) < MIN_GROUP]
    used = {s: g for s, g in groups.items() if len(g) >= MIN_GROUP}
    note = f" Left out for having fewer than {MIN_GROUP} runs: {', '.join(small)}." if small else ""
    if len(groups) < 2:
        return Finding(title, "The Kruskal-Wallis test could not be run: the selection method does not vary.", False)
    if len(used) < 2:
        return Finding(
            title,
            f"The Kruskal-Wallis test could not be run: fewer than 2 selection methods have at "
            f"least {MIN_GROUP} runs.{note}",
            False,
        )
    allv = np.concatenate(list(used.values()))
    if len(np.unique(allv)) < 2:
        return Finding(title, "The Kruskal-Wallis test could not be run: diversity is the same in every run.", False)
    n = len(allv)
    kw = stats.kruskal(list(used.values()))
    eps2 = kw.effect
    names = list(used)
    pairs = []
    for a_i in range(len(names)):
        for b_i in range(a_i + 1, len(names)):
            a, b = names[a_i], names[b_i]
            mw = stats.mann_whitney(used[a], used[b])
            pairs.append({"a": a, "b": b, "U": mw.statistic, "p": mw.p, "rank_biserial": mw.effect, "p_min": mw.p_min})
    for pr, p_adj in zip(pairs, holm([pr["p"] for pr in pairs])):
        pr["p_holm"] = float(p_adj)
    medians = ", ".join(f"{s} {np.median(g):.4g} (n = {len(g)})" for s, g in used.items())
    text = (
        f"Test: Kruskal-Wallis H test of final genome diversity across selection methods, n = {n} runs in "
        f"{len(used)} groups (medians: {medians}). H = {kw.statistic:.3f}, {_fmt_p(kw.p)} "
        f"({METHOD_WORDS[kw.method]}; the smallest p this design can reach is {stats.p4(kw.p_min)}), "
        f"epsilon^2 = {eps2:.3f}. Then pairwise two-sided Mann-Whitney U tests, Holm-corrected over "
        f"{len(pairs)} pairs, "
        f"effect size the rank-biserial correlation (positive: the first method is more diverse).{note} "
    )
    sig = [pr for pr in pairs if pr["p_holm"] < ALPHA]
    if kw.p < ALPHA:
        diffs = "; ".join(
            f"{pr['a']} {'more' if pr['rank_biserial'] > 0 else 'less'} diverse than {pr['b']} "
            f"(Holm {_fmt_p(pr['p_holm'])}, r = {pr['rank_biserial']:.2f})"
            for pr in sig
        )
        text += f"Verdict: evidence at alpha {ALPHA} that final diversity differs by selection method" + (
            f": {diffs}." if sig else ", though no single pair differs after Holm correction."
        )
    else:
        text += (
            f"Verdict: no evidence at alpha {ALPHA} that final diversity differs by selection method; "
            f"this does not show that the methods are equal."
        )
    values = {
        "H": kw.statistic,
        "p": kw.p,
        "method": kw.method,
        "p_min": kw.p_min,
        "epsilon2": eps2,
        "n": n,
        "pairs": pairs,
    }
    if any(methods.SELECTIONS[s].resets_worst for s in used):
        text += " " + _h3_without_resets(used, values)
    return Finding(title, text, True, values)


def _h3_without_resets(used: dict[str, np.ndarray], values: dict) -> str:
    """tournament_random's diversity is partly injected: its reset cars are fresh uniform genomes."""
    text = (
        "Caveat: tournament_random replaces its worst cars with fresh random genomes every generation, so "
        "part of its diversity is put there by construction rather than kept by selection. "
    )
    rest = {s: g for s, g in used.items() if not methods.SELECTIONS[s].resets_worst}
    if len(rest) < 2 or len(np.unique(np.concatenate(list(rest.values())))) < 2:
        return text + "Too few other methods remain to repeat the test without it."
    kw = stats.kruskal(list(rest.values()))
    n = sum(len(g) for g in rest.values())
    values["without_tournament_random"] = {"H": kw.statistic, "p": kw.p, "n": n}
    found = "still differs" if kw.p < ALPHA else "no longer differs detectably"
    return (
        text + f"Without it, the Kruskal-Wallis test over {', '.join(rest)} (n = {n}) gives H = "
        f"{kw.statistic:.3f}, {_fmt_p(kw.p)} ({METHOD_WORDS[kw.method]}): diversity {found} among the "
        "other methods."
    )
