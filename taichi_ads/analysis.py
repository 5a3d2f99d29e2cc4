"""Sweep analysis: runs.csv, the thesis-style table, figures and the hypothesis tests in report.md.

Everything is read from the run files a sweep leaves (config.yaml and history.csv through RunDir,
optionally DIR/sweep.yaml); nothing is re-simulated. Output is deterministic: bootstrap resamples
come from a seeded NumPy Generator and nothing time-dependent is written. Never imports Taichi;
uses matplotlib, scipy.stats, `rundir`, `records` and `config`.
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402
from scipy import stats  # noqa: E402

from . import config, generalisation, records  # noqa: E402
from .errors import ConfigError  # noqa: E402
from .rundir import RunDir  # noqa: E402

ALPHA = 0.05
BOOT_SEED = 0  # every bootstrap starts a fresh Generator from this seed, so outputs repeat
N_BOOT = 10_000
MIN_N_CORR = 5  # runs needed for a correlation test
MIN_GROUP = 3  # runs per selection method needed for the rank tests
CONFIGS_PER_FIGURE = 16

SELECTIONS = ("tournament", "elitist", "tournament_random", "roulette")
SELECTION_COLORS = {"tournament": "tab:blue", "elitist": "tab:red", "tournament_random": "tab:green",
                    "roulette": "tab:orange"}
# The thesis's numeric factors, in its table order.
THESIS_PARAMS = ("mutation_chance", "mutation_rate", "network.hidden_layers", "network.neurons_per_layer")
PARAM_LABELS = {
    "mutation_chance": "mutation possibility [%]",
    "mutation_rate": "mutation rate [%]",
    "network.hidden_layers": "hidden layers [count]",
    "network.neurons_per_layer": "neurons per layer [count]",
    "network_size": "network size [hidden neurons = layers x neurons]",
}
METRICS = ("final_max_fitness", "best_max_fitness", "final_median_fitness", "final_mean_fitness",
           "final_diversity", "final_distinct_progress", "best_generation", "car_steps", "wall_s")


# ---------------------------------------------------------------- loading

@dataclass
class Run:
    """One finished run: its configuration name, seed, resolved config and history columns."""

    name: str
    seed: int
    dir: Path
    cfg: config.RunConfig
    params: dict[str, Any]  # flattened resolved config, dotted keys
    history: dict[str, np.ndarray]

    def metrics(self) -> dict[str, float]:
        h = self.history
        best = int(np.argmax(h["max_fitness"]))  # first generation reaching the best
        return {
            "final_max_fitness": float(h["max_fitness"][-1]),
            "best_max_fitness": float(h["max_fitness"][best]),
            "final_median_fitness": float(h["median_fitness"][-1]),
            "final_mean_fitness": float(h["mean_fitness"][-1]),
            "final_diversity": float(h["diversity"][-1]),
            "final_distinct_progress": float(h["distinct_progress"][-1]),  # NaN for runs that predate it
            "best_generation": int(h["generation"][best]),
            "car_steps": int(h["car_steps"].sum()),
            "wall_s": float(h["wall_s"].sum()),
        }


@dataclass
class Sweep:
    """The complete runs of one sweep directory and what varies between them."""

    root: Path
    runs: list[Run]
    skipped: list[tuple[str, str]]  # (run directory relative to root, why)
    swept: list[str]  # dotted keys that the sweep set (overrides) or that differ between runs
    varying: list[str]  # swept keys with more than one value among the loaded runs
    order: list[str] = field(default_factory=list)  # configuration names in display order

    def configs(self) -> dict[str, list[Run]]:
        out: dict[str, list[Run]] = {n: [] for n in self.order}
        for r in self.runs:
            out.setdefault(r.name, []).append(r)
        return {n: sorted(rs, key=lambda r: r.seed) for n, rs in out.items() if rs}


def _natural(s: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", s)]


def _split_name(dirname: str) -> tuple[str, int | None]:
    m = re.fullmatch(r"(.+)-s(\d+)", dirname)
    return (m.group(1), int(m.group(2))) if m else (dirname, None)


def _listed_run(entry: dict) -> tuple[str, dict]:
    """One sweep.yaml entry as (run dir, meta). Its `name` is the configuration's, or the run's
    `<label>-s<seed>` with the configuration in `label`; `dir` defaults to runs/<configuration>-s<seed>."""
    name, seed = str(entry["name"]), int(entry["seed"])
    label = entry.get("label")
    if label is None:
        base, suffix_seed = _split_name(name)
        label = base if suffix_seed == seed else name
    rel = Path(str(entry.get("dir") or f"runs/{label}-s{seed}")).as_posix()
    return rel, {"name": str(label), "seed": seed, "overrides": entry.get("overrides") or {}}


def _read_run(d: Path) -> tuple[config.RunConfig, dict[str, np.ndarray]]:
    """Config and history of one run directory; ValueError with the reason when it is not complete."""
    try:
        run = RunDir(d)
        cfg, rows = run.config(), run.history()
    except ConfigError as exc:  # the reason names the file inside the run, not the whole path again
        where = Path(exc.file).name if exc.file and Path(exc.file) != d else None
        raise ValueError(ConfigError(exc.message, file=where, key=exc.key).line()) from None
    gens = [r.get("generation") for r in rows]
    if gens != list(range(len(rows))) or len(rows) != cfg.generations:
        raise ValueError(f"history.csv has {len(rows)} of {cfg.generations} generations")
    return cfg, {k: np.array([r[k] for r in rows]) for k in records.HISTORY_COLUMNS}


def load_sweep(sweep_dir: Path) -> Sweep:
    """Every complete run under DIR/runs/, named from DIR/sweep.yaml or from `<name>-s<seed>`."""
    root = Path(sweep_dir)
    listed: dict[str, dict] = {}  # run directory relative to root -> {"name": configuration, "seed", "overrides"}
    override_keys: list[str] = []
    if (root / "sweep.yaml").exists():
        data = yaml.safe_load((root / "sweep.yaml").read_text()) or {}
        override_keys += [str(k) for k in data.get("swept", []) or []]
        for entry in data.get("runs", []) or []:
            listed.update([_listed_run(entry)])
    dirs = sorted((p for p in (root / "runs").glob("*") if p.is_dir()), key=lambda p: _natural(p.name)) \
        if (root / "runs").is_dir() else []
    runs, skipped = [], []
    for d in dirs:
        rel = d.relative_to(root).as_posix()
        entry = listed.get(rel, {})
        try:
            cfg, history = _read_run(d)
        except ValueError as exc:
            skipped.append((rel, str(exc)))
            continue
        name, seed = _split_name(d.name)
        seed = int(entry.get("seed", seed if seed is not None else cfg.seed))
        for k in config.flatten(entry.get("overrides") or {}):
            if k not in override_keys:
                override_keys.append(k)
        runs.append(Run(str(entry.get("name", name)), seed, d, cfg, config.flatten(cfg.to_dict()), history))
    present = {d.relative_to(root).as_posix() for d in dirs}
    skipped += [(rel, "not started (listed in sweep.yaml)") for rel in listed if rel not in present]
    if not runs:
        what = f"; skipped {len(skipped)} incomplete run(s)" if skipped else ""
        hint = " (it looks like a single run; analyze takes a sweep directory)" \
            if (root / "history.csv").exists() else ""
        raise ConfigError(f"no complete runs under runs/<name>-s<seed>/{what}{hint}", file=str(root))
    keys = list(runs[0].params)
    varying = [k for k in keys if k != "seed" and len({repr(r.params[k]) for r in runs}) > 1]
    swept = [k for k in override_keys if k in runs[0].params and k != "seed"]
    swept += [k for k in varying if k not in swept]
    order = []
    for entry in listed.values():
        if entry.get("name") is not None and str(entry["name"]) not in order:
            order.append(str(entry["name"]))
    order += sorted({r.name for r in runs} - set(order), key=_natural)
    return Sweep(root, runs, skipped, swept, [k for k in swept if k in varying], order)


# ---------------------------------------------------------------- statistics

def bootstrap_ci(values, *, level: float = 0.95, n_boot: int = N_BOOT, seed: int = BOOT_SEED) -> tuple[float, float]:
    """Percentile bootstrap CI of the mean: `n_boot` resamples with replacement drawn as
    `default_rng(seed).integers(0, n, (n_boot, n))`, then the (1-level)/2 and (1+level)/2 percentiles."""
    v = np.asarray(values, dtype=np.float64)
    idx = np.random.default_rng(seed).integers(0, len(v), size=(n_boot, len(v)))
    lo, hi = np.percentile(v[idx].mean(axis=1), [50 * (1 - level), 50 * (1 + level)])
    return float(lo), float(hi)


def holm(pvalues) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values (step-down, monotone, capped at 1), in the input order."""
    p = np.asarray(pvalues, dtype=np.float64)
    m = len(p)
    order = np.argsort(p, kind="stable")
    adj = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * p[order]))
    out = np.empty(m)
    out[order] = adj
    return out


def r_squared(x, y, degree: int) -> tuple[np.ndarray, float]:
    """Least-squares polynomial coefficients (highest power first) and R^2."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    coef = np.polyfit(x, y, degree)
    ss_res = float(((y - np.polyval(coef, x)) ** 2).sum())
    ss_tot = float(((y - y.mean()) ** 2).sum())
    return coef, (1.0 - ss_res / ss_tot) if ss_tot > 0 else float("nan")


def _fmt_p(p: float) -> str:
    return "p < 0.0001" if p < 1e-4 else f"p = {p:.4f}"


def _p4(p: float) -> str:
    return "< 0.0001" if p < 1e-4 else f"{p:.4f}"


def _f3(x: float) -> str:
    """Three decimals without a '-0.000' from rounding noise."""
    return f"{round(x, 3) + 0.0:.3f}"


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
    res = stats.spearmanr(x, y)
    return {"rho": float(res.statistic), "p": float(res.pvalue), "n": len(x)}, ""


def _table_rows(sweep: Sweep) -> list[dict]:
    return [{"name": r.name, "seed": r.seed, **{k: r.params[k] for k in sweep.swept}, **r.metrics(),
             "run_dir": r.dir.relative_to(sweep.root).as_posix()} for r in sweep.runs]


def h1_network_size(rows: list[dict], size: np.ndarray) -> Finding:
    """H1: larger networks (hidden layers x neurons) reach higher max fitness."""
    title = "H1: network size and max fitness"
    y = np.array([r["best_max_fitness"] for r in rows])
    res, why = _spearman(size, y, "network size (hidden layers x neurons per layer)")
    if res is None:
        return Finding(title, f"The Spearman test of network size against max fitness could not be run: {why}.",
                       False)
    text = (f"Test: Spearman rank correlation between network size (hidden layers x neurons per layer) and the "
            f"best max fitness of each run; n = {res['n']} runs. rho = {_f3(res['rho'])}, {_fmt_p(res['p'])} "
            f"(effect size: rho itself). ")
    if len(np.unique(size)) >= 3:
        _, r2_lin = r_squared(size, y, 1)
        _, r2_q = r_squared(size, y, 2)
        res.update(r2_linear=r2_lin, r2_quadratic=r2_q)
        text += f"A linear fit explains R^2 = {_f3(r2_lin)} of the variance, a quadratic R^2 = {_f3(r2_q)}. "
    else:
        text += "The quadratic fit needs at least 3 distinct network sizes and was not made. "
    if res["p"] < ALPHA and res["rho"] > 0:
        text += (f"Verdict: evidence at alpha {ALPHA} that larger networks reach higher max fitness in this "
                 f"sweep (an association; other factors that vary with size are not controlled).")
    elif res["p"] < ALPHA:
        text += (f"Verdict: evidence at alpha {ALPHA} against H1: larger networks reached lower max fitness "
                 f"in this sweep.")
    else:
        text += (f"Verdict: no evidence at alpha {ALPHA} of a monotonic association between network size and "
                 f"max fitness; this does not show that there is none.")
    return Finding(title, text, True, res)


H2_OUTCOMES = (("final_mean_fitness", -1), ("final_diversity", +1), ("final_distinct_progress", +1))
H2_TESTS = tuple((factor, outcome, sign) for factor in ("mutation_chance", "mutation_rate")
                 for outcome, sign in H2_OUTCOMES)
OUTCOME_WORDS = {"final_mean_fitness": "final mean population fitness",
                 "final_diversity": "final genome diversity (exploration in weights)",
                 "final_distinct_progress": "final distinct route progress (exploration in behaviour)"}


def h2_mutation(rows: list[dict]) -> Finding:
    """H2: higher mutation explores more (diversity up) but lowers mean population fitness."""
    title = "H2: mutation, mean population fitness and exploration"
    results, lines, skipped = [], [], []
    for factor, outcome, sign in H2_TESTS:
        have = [r for r in rows if not np.isnan(r[outcome])]  # runs from before a measure existed lack it
        res, why = _spearman([r[factor] for r in have], [r[outcome] for r in have],
                             PARAM_LABELS[factor].split(" [")[0])
        if res is None:
            skipped.append(f"{factor} vs {OUTCOME_WORDS[outcome]}: {why}")
        else:
            results.append(dict(res, factor=factor, outcome=outcome, sign=sign))
    if results:
        for res, p_adj in zip(results, holm([r["p"] for r in results])):
            res["p_holm"] = float(p_adj)
    if not results:
        return Finding(title, "The Spearman tests of mutation chance and rate against the final mean population "
                              "fitness, genome diversity and distinct route progress could not be run: "
                              + "; ".join(skipped) + ".", False, {"tests": []})
    text = ("Test: Spearman rank correlation of each mutation parameter (chance, rate; percent) against the final "
            "generation's mean fitness and against two measures of exploration: its genome diversity (mean "
            "standard deviation of the weights) and its distinct route progress (how many different "
            f"{records.PROGRESS_BIN_M:g} m stretches of the route its cars ended in), one value per run; "
            f"p-values Holm-corrected over the {len(results)} test(s) that ran. H2 predicts rho < 0 for mean "
            "fitness and rho > 0 for both exploration measures. ")
    for res in results:
        word = f"{res['factor']} vs {OUTCOME_WORDS[res['outcome']]}"
        if res["p_holm"] < ALPHA:
            agrees = np.sign(res["rho"]) == res["sign"]
            verdict = "evidence for H2's direction" if agrees else "evidence against H2's direction"
        else:
            verdict = f"no evidence at alpha {ALPHA} of an association"
        lines.append(f"{word}: n = {res['n']}, rho = {_f3(res['rho'])} (effect size), {_fmt_p(res['p'])}, "
                     f"Holm-corrected {_fmt_p(res['p_holm'])}; {verdict}.")
    lines += [f"{s}; the test could not be run." for s in skipped]
    verdict = "Verdict: " + (
        "the data support H2 in every test that ran." if all(
            r["p_holm"] < ALPHA and np.sign(r["rho"]) == r["sign"] for r in results) else
        f"H2 is not supported as a whole at alpha {ALPHA}; see each test above for what the data do show.")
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
        return Finding(title, f"The Kruskal-Wallis test could not be run: fewer than 2 selection methods have at "
                              f"least {MIN_GROUP} runs.{note}", False)
    allv = np.concatenate(list(used.values()))
    if len(np.unique(allv)) < 2:
        return Finding(title, "The Kruskal-Wallis test could not be run: diversity is the same in every run.", False)
    n = len(allv)
    kw = stats.kruskal(*used.values())
    eps2 = float(kw.statistic / (n - 1))
    names = list(used)
    pairs = []
    for a_i in range(len(names)):
        for b_i in range(a_i + 1, len(names)):
            a, b = names[a_i], names[b_i]
            mw = stats.mannwhitneyu(used[a], used[b], alternative="two-sided")
            pairs.append({"a": a, "b": b, "U": float(mw.statistic), "p": float(mw.pvalue),
                          "rank_biserial": float(2 * mw.statistic / (len(used[a]) * len(used[b])) - 1)})
    for pr, p_adj in zip(pairs, holm([pr["p"] for pr in pairs])):
        pr["p_holm"] = float(p_adj)
    medians = ", ".join(f"{s} {np.median(g):.4g} (n = {len(g)})" for s, g in used.items())
    text = (f"Test: Kruskal-Wallis H test of final genome diversity across selection methods, n = {n} runs in "
            f"{len(used)} groups (medians: {medians}). H = {kw.statistic:.3f}, {_fmt_p(kw.pvalue)}, epsilon^2 = "
            f"{eps2:.3f}. Then pairwise two-sided Mann-Whitney U tests, Holm-corrected over {len(pairs)} pairs, "
            f"effect size the rank-biserial correlation (positive: the first method is more diverse).{note} ")
    sig = [pr for pr in pairs if pr["p_holm"] < ALPHA]
    if kw.pvalue < ALPHA:
        diffs = "; ".join(f"{pr['a']} {'more' if pr['rank_biserial'] > 0 else 'less'} diverse than {pr['b']} "
                          f"(Holm {_fmt_p(pr['p_holm'])}, r = {pr['rank_biserial']:.2f})" for pr in sig)
        text += (f"Verdict: evidence at alpha {ALPHA} that final diversity differs by selection method"
                 + (f": {diffs}." if sig else ", though no single pair differs after Holm correction."))
    else:
        text += (f"Verdict: no evidence at alpha {ALPHA} that final diversity differs by selection method; "
                 f"this does not show that the methods are equal.")
    values = {"H": float(kw.statistic), "p": float(kw.pvalue), "epsilon2": eps2, "n": n, "pairs": pairs}
    if "tournament_random" in used:
        text += " " + _h3_without_resets(used, values)
    return Finding(title, text, True, values)


def _h3_without_resets(used: dict[str, np.ndarray], values: dict) -> str:
    """tournament_random's diversity is partly injected: its reset cars are fresh uniform genomes."""
    text = ("Caveat: tournament_random replaces its worst cars with fresh random genomes every generation, so "
            "part of its diversity is put there by construction rather than kept by selection. ")
    rest = {s: g for s, g in used.items() if s != "tournament_random"}
    if len(rest) < 2 or len(np.unique(np.concatenate(list(rest.values())))) < 2:
        return text + "Too few other methods remain to repeat the test without it."
    kw = stats.kruskal(*rest.values())
    n = sum(len(g) for g in rest.values())
    values["without_tournament_random"] = {"H": float(kw.statistic), "p": float(kw.pvalue), "n": n}
    found = "still differs" if kw.pvalue < ALPHA else "no longer differs detectably"
    return (text + f"Without it, the Kruskal-Wallis test over {', '.join(rest)} (n = {n}) gives H = "
                   f"{kw.statistic:.3f}, {_fmt_p(kw.pvalue)}: diversity {found} among the other methods.")


# ---------------------------------------------------------------- tables

def _config_table(sweep: Sweep) -> list[dict]:
    """One row per configuration: mean (and bootstrap CI over seeds) of max and median fitness."""
    out = []
    for name, rs in sweep.configs().items():
        p = rs[0].params
        row = {"configuration": name, "seeds": len(rs)}
        for col, metric in (("max_fitness", "best_max_fitness"), ("median_fitness", "final_median_fitness")):
            v = np.array([r.metrics()[metric] for r in rs])
            lo, hi = bootstrap_ci(v) if len(v) > 1 else (None, None)
            row.update({f"{col}_mean": float(v.mean()), f"{col}_ci_lo": lo, f"{col}_ci_hi": hi})
        row.update({"mutation_possibility_pct": p["mutation_chance"], "mutation_rate_pct": p["mutation_rate"],
                    "layers": p["network.hidden_layers"], "neurons": p["network.neurons_per_layer"],
                    "selection": p["selection"], "random_fraction": p["random_fraction"]})
        for k in sweep.swept:
            if k not in THESIS_PARAMS and k != "selection":
                row[k] = p[k]
        out.append(row)
    return out


def _selection_label(sel: str, random_fraction: float) -> str:
    return {"tournament": "Tournament", "elitist": "Elitist", "roulette": "Roulette Wheel",
            "tournament_random": f"Tournament + {100 * random_fraction:g}% Random"}[sel]


def _csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if v is None else repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def _table_md(table: list[dict], extra: list[str]) -> str:
    def cell(row, col):
        m, lo, hi = row[f"{col}_mean"], row[f"{col}_ci_lo"], row[f"{col}_ci_hi"]
        return f"{m:.1f}" if lo is None else f"{m:.1f} [{lo:.1f}, {hi:.1f}]"

    head = ["Simulation", "Seeds", "Max fitness", "Median fitness", "Mutation possibility [%]",
            "Mutation rate [%]", "Layers", "Neurons per layer", "Selection", *extra]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in table:
        cells = [r["configuration"], r["seeds"], cell(r, "max_fitness"), cell(r, "median_fitness"),
                 f"{r['mutation_possibility_pct']:g}", f"{r['mutation_rate_pct']:g}", r["layers"], r["neurons"],
                 _selection_label(r["selection"], r["random_fraction"]), *(r[k] for k in extra)]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- figures

def _fitness_unit(sweep: Sweep) -> str:
    kinds = {r.cfg.fitness for r in sweep.runs}
    return {"route": "m of route progress", "seed": "thesis score"}.get(kinds.pop(), "?") if len(kinds) == 1 \
        else "fitness"


def _nanstack(arrays: list[np.ndarray]) -> np.ndarray:
    out = np.full((len(arrays), max(len(a) for a in arrays)), np.nan)
    for i, a in enumerate(arrays):
        out[i, :len(a)] = a
    return out


def _mean_band(arrays: list[np.ndarray]):
    """Per-generation mean over runs and a 95 % t-interval where at least 2 runs reach that generation."""
    m = _nanstack(arrays)
    n = (~np.isnan(m)).sum(axis=0)
    mean = np.nanmean(m, axis=0)
    sd = np.nanstd(m, axis=0, ddof=1) if m.shape[0] > 1 else np.full(m.shape[1], np.nan)
    half = np.where(n > 1, stats.t.ppf(0.975, np.maximum(n - 1, 1)) * sd / np.sqrt(np.maximum(n, 1)), np.nan)
    return np.arange(m.shape[1]), mean, mean - half, mean + half


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)
    return path


def fig_fitness_curves(sweep: Sweep, out: Path) -> list[Path]:
    """Small multiples, 16 configurations per figure: max and median per generation, mean over seeds."""
    unit = _fitness_unit(sweep)
    items = list(sweep.configs().items())
    paths = []
    for page in range(0, len(items), CONFIGS_PER_FIGURE):
        chunk = items[page:page + CONFIGS_PER_FIGURE]
        ncol = min(4, len(chunk))
        nrow = -(-len(chunk) // ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 2.8 * nrow + 0.6), dpi=110, squeeze=False)
        for ax, (name, rs) in zip(axes.flat, chunk):
            for col, color, label in (("max_fitness", "tab:red", "max"), ("median_fitness", "tab:blue", "median")):
                g, mean, lo, hi = _mean_band([r.history[col] for r in rs])
                ax.plot(g, mean, color=color, lw=1.5, label=f"{label} (mean of {len(rs)} seeds)")
                if len(rs) > 1:
                    ax.fill_between(g, lo, hi, color=color, alpha=0.2, label=f"{label} 95 % CI")
            ax.set_title(name[:40], fontsize=9)
            ax.set_xlabel("generation")
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
            ax.set_ylabel(f"fitness [{unit}]", fontsize=8)
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[len(chunk):]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=7, loc="upper left")
        suffix = "" if page == 0 else f"_{page // CONFIGS_PER_FIGURE + 1}"
        fig.suptitle("Fitness per generation by configuration (band: 95 % CI over seeds)")
        paths.append(_save(fig, out / f"fitness_curves{suffix}.png"))
    return paths


def fig_diversity(sweep: Sweep, out: Path) -> Path:
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
    for sel in SELECTIONS:
        rs = [r for r in sweep.runs if r.cfg.selection == sel]
        if not rs:
            continue
        g, mean, lo, hi = _mean_band([r.history["diversity"] for r in rs])
        ax.plot(g, mean, color=SELECTION_COLORS[sel], lw=2, label=f"{sel} (mean of {len(rs)} runs)")
        if len(rs) > 1:
            ax.fill_between(g, lo, hi, color=SELECTION_COLORS[sel], alpha=0.2)
    ax.set_xlabel("generation")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("genome diversity [mean std of weights]")
    ax.set_title("Population diversity per generation by selection method (band: 95 % CI)")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, out / "diversity_by_selection.png")


def correlation_matrices(rows: list[dict], params: list[str]):
    """(labels, Pearson, Spearman) over max fitness, median fitness and the varying numeric parameters."""
    cols = {"max fitness": [r["best_max_fitness"] for r in rows],
            "median fitness": [r["final_median_fitness"] for r in rows]}
    cols.update({PARAM_LABELS.get(k, k).split(" [")[0]: [r[k] for r in rows] for k in params})
    data = np.array(list(cols.values()), dtype=float)
    k = len(data)
    pear, spear = np.full((k, k), np.nan), np.full((k, k), np.nan)
    ok = [len(np.unique(v)) > 1 for v in data]
    for i in range(k):
        for j in range(k):
            if ok[i] and ok[j]:
                pear[i, j] = stats.pearsonr(data[i], data[j]).statistic
                spear[i, j] = stats.spearmanr(data[i], data[j]).statistic
    return list(cols), pear, spear


def fig_correlation(labels, pear, spear, n: int, out: Path) -> Path:
    k = len(labels)
    fig, axes = plt.subplots(1, 2, figsize=(5 + 1.6 * k, 1.2 + 0.9 * k), dpi=110)
    for ax, mat, name in ((axes[0], pear, "Pearson r"), (axes[1], spear, "Spearman rho")):
        im = ax.imshow(np.nan_to_num(mat), cmap="coolwarm", vmin=-1, vmax=1)
        for i in range(k):
            for j in range(k):
                label = "n/a" if np.isnan(mat[i, j]) else f"{round(mat[i, j], 2) + 0.0:.2f}"
                ax.text(j, i, label, ha="center", va="center", fontsize=8)
        ax.set_xticks(range(k), labels, rotation=40, ha="right", fontsize=8)
        ax.set_yticks(range(k), labels, fontsize=8)
        ax.set_title(f"{name} (n = {n} runs)")
        fig.colorbar(im, ax=ax, fraction=0.046, label="correlation [-1 to 1]")
    fig.suptitle("Correlation of fitness and the varied parameters")
    return _save(fig, out / "correlation.png")


def fig_regression(rows: list[dict], key: str, unit: str, out: Path) -> tuple[Path, dict]:
    """Max fitness against one parameter, with linear and (given 3+ distinct values) quadratic fits."""
    x = np.array([r[key] for r in rows], float)
    y = np.array([r["best_max_fitness"] for r in rows], float)
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    ax.scatter(x, y, color="k", s=18, alpha=0.7, label=f"runs (n = {len(x)})")
    xs = np.linspace(x.min(), x.max(), 200)
    fits = {}
    for deg, color, name in ((1, "tab:blue", "linear"), (2, "tab:red", "quadratic")):
        if len(np.unique(x)) > deg:
            coef, r2 = r_squared(x, y, deg)
            fits[name] = {"coef": coef.tolist(), "r2": r2}
            ax.plot(xs, np.polyval(coef, xs), color=color, label=f"{name} fit, R^2 = {_f3(r2)}")
    ax.set_xlabel(PARAM_LABELS.get(key, key))
    ax.set_ylabel(f"max fitness [{unit}]")
    ax.set_title(f"Max fitness vs {PARAM_LABELS.get(key, key).split(' [')[0]}")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, out / f"regression_{key.split('.')[-1]}.png"), fits


def fig_boxplots(rows: list[dict], unit: str, out: Path) -> Path:
    sels = [s for s in SELECTIONS if any(r["selection"] == s for r in rows)]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), dpi=110)
    for ax, metric, ylabel in ((axes[0], "best_max_fitness", f"max fitness [{unit}]"),
                               (axes[1], "final_diversity", "final genome diversity [mean std of weights]")):
        data = [[r[metric] for r in rows if r["selection"] == s] for s in sels]
        box = ax.boxplot(data, patch_artist=True, medianprops={"color": "black"})
        for patch, s in zip(box["boxes"], sels):
            patch.set_facecolor(SELECTION_COLORS[s])
            patch.set_alpha(0.5)
        ax.set_xticks(range(1, len(sels) + 1), [f"{s}\n(n = {len(d)})" for s, d in zip(sels, data)], fontsize=8)
        ax.set_xlabel("selection method")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, axis="y")
    axes[0].set_title("Max fitness by selection method")
    axes[1].set_title("Final diversity by selection method")
    return _save(fig, out / "boxplots_by_selection.png")


def fig_exploration(rows: list[dict], factors: list[str], out: Path) -> Path:
    """H2's exploration measures against each varied mutation parameter, one dot per run."""
    outcomes = (("final_diversity", "final genome diversity [mean std of weights]"),
                ("final_distinct_progress", f"final distinct route progress [{records.PROGRESS_BIN_M:g} m stretches]"))
    fig, axes = plt.subplots(len(outcomes), len(factors), figsize=(max(7.0, 5.5 * len(factors)), 7.5), dpi=110,
                             squeeze=False)
    for col, factor in enumerate(factors):
        for row, (metric, ylabel) in enumerate(outcomes):
            ax = axes[row][col]
            for s in SELECTIONS:
                pts = [(r[factor], r[metric]) for r in rows if r["selection"] == s and not np.isnan(r[metric])]
                if pts:
                    x, y = np.array(pts).T
                    ax.scatter(x, y, s=16, alpha=0.7, color=SELECTION_COLORS[s], label=f"{s} (n = {len(x)})")
            ax.set_xlabel(PARAM_LABELS[factor])
            ax.set_ylabel(ylabel, fontsize=9)
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle("Exploration against mutation (H2):\ngenome diversity and distinct route progress per run")
    return _save(fig, out / "exploration_by_mutation.png")


# ---------------------------------------------------------------- the command

def analyze(sweep_dir: Path) -> Path:
    """Write DIR/analysis/ (runs.csv, table.md/.csv, figures, report.md) and return it."""
    sweep = load_sweep(Path(sweep_dir))
    out = sweep.root / "analysis"
    out.mkdir(parents=True, exist_ok=True)
    for stale in [*out.glob("*.png"), *out.glob("correlation_*.csv")]:  # figures that may not apply any more
        stale.unlink()
    rows = _table_rows(sweep)
    records.write_atomic(out / "runs.csv", _csv(rows))
    data = [{**r.params, **r.metrics()} for r in sweep.runs]  # every parameter, for the statistics
    table = _config_table(sweep)
    extra = [k for k in table[0] if k not in ("configuration", "seeds", "mutation_possibility_pct",
                                                "mutation_rate_pct", "layers", "neurons", "selection",
                                                "random_fraction") and not k.startswith(("max_", "median_"))]
    records.write_atomic(out / "table.csv", _csv(table))
    table_md = _table_md(table, extra)
    records.write_atomic(out / "table.md", table_md)

    unit = _fitness_unit(sweep)
    numeric = [k for k in sweep.varying if isinstance(sweep.runs[0].params[k], (int, float))
               and not isinstance(sweep.runs[0].params[k], bool)]
    constant = [k for k in THESIS_PARAMS + ("selection",) if k not in sweep.varying]
    figures: list[tuple[str, Path]] = [("Fitness curves", p) for p in fig_fitness_curves(sweep, out)]
    figures.append(("Diversity by selection method", fig_diversity(sweep, out)))
    notes = []
    if len(data) >= 3:
        labels, pear, spear = correlation_matrices(data, numeric)
        figures.append(("Correlation matrix", fig_correlation(labels, pear, spear, len(data), out)))
        for name, mat in (("pearson", pear), ("spearman", spear)):
            records.write_atomic(out / f"correlation_{name}.csv", _csv(
                [{"variable": a, **{b: (None if np.isnan(v) else float(v)) for b, v in zip(labels, line)}}
                 for a, line in zip(labels, mat)]))
    else:
        notes.append(f"The correlation matrix needs at least 3 runs; there are {len(rows)}.")
    fits = {}
    for key in THESIS_PARAMS:
        if key in sweep.varying:
            path, fits[key] = fig_regression(data, key, unit, out)
            figures.append((f"Max fitness vs {PARAM_LABELS[key].split(' [')[0]}", path))
    figures.append(("Box plots by selection method", fig_boxplots(data, unit, out)))
    mutation = [k for k in ("mutation_chance", "mutation_rate") if k in sweep.varying]
    if mutation:
        figures.append(("Exploration against mutation", fig_exploration(data, mutation, out)))

    size = np.array([r.params["network.hidden_layers"] * r.params["network.neurons_per_layer"]
                     for r in sweep.runs], float)
    findings = [h1_network_size(data, size), h2_mutation(data), h3_selection_diversity(data)]
    transfer = _generalisation(sweep, out)
    report = _report(sweep, rows, table_md, figures, fits, findings, constant, notes, transfer)
    records.write_atomic(out / "report.md", report)
    return out


def _generalisation(sweep: Sweep, out: Path) -> list[str]:
    """The train x test matrix when the runs hold eval.csv (a sweep with an `eval` block): report lines."""
    try:
        m = generalisation.read_matrix([(r.name, r.dir) for r in sweep.runs], sweep.order, bootstrap_ci)
    except ValueError as exc:
        return ["## Generalisation", "", f"Not computed: an eval.csv is unreadable ({exc}).", ""]
    if m is None:
        return []
    records.write_atomic(out / "generalisation.csv", _csv(generalisation.table_rows(m)))
    fig = generalisation.figure(m, out / "generalisation.png", _save)
    return ["## Generalisation: trained on x tested on", "",
            "Each run's best driver (best.npz) drove every test scenario from evenly spread spawns; a cell "
            "is its mean route progress in metres over the spawns, averaged over seeds, with a 95 % "
            f"percentile bootstrap CI where there are several seeds ({N_BOOT} resamples). "
            "Per cell values: `generalisation.csv`.", "",
            generalisation.table_md(m), f"![Generalisation]({fig.name})", ""]


def _report(sweep, rows, table_md, figures, fits, findings, constant, notes, transfer=()) -> str:
    n_cfg = len(sweep.configs())
    seeds = sorted({len(rs) for rs in sweep.configs().values()})
    lines = [f"# Sweep analysis: {sweep.root.name}", "",
             f"{len(rows)} complete runs in {n_cfg} configurations ({'/'.join(map(str, seeds))} seeds each). "
             f"Max fitness is the best car over all generations of a run; median, mean and diversity are the "
             f"final generation's. Table cells give the mean over seeds and, where there are several, a 95 % "
             f"percentile bootstrap CI of the mean ({N_BOOT} resamples, NumPy Generator seed {BOOT_SEED}).", ""]
    if sweep.skipped:
        lines += ["Skipped run directories (incomplete history or unusable files):", ""]
        lines += [f"- `{rel}`: {why}" for rel, why in sweep.skipped] + [""]
    lines += [f"Swept parameters: {', '.join(f'`{k}`' for k in sweep.swept) or 'none'}."]
    if constant:
        lines += [f"Not varied in this sweep, so left out of the correlations, fits and tests that need them: "
                  f"{', '.join(f'`{k}`' for k in constant)}."]
    lines += notes + ["", "## Results by configuration", "", table_md, "Per-run values: `runs.csv`.", "",
                      "## Figures", ""]
    for title, path in figures:
        lines += [f"![{title}]({path.name})", ""]
    for key, f in fits.items():
        parts = [f"{name} R^2 = {_f3(v['r2'])}" for name, v in f.items()]
        lines += [f"- Max fitness vs `{key}`: {', '.join(parts) or 'no fit (one value)'}."]
    lines += ["", "## Hypotheses", "",
              f"Runs are the unit of analysis (n = number of runs); alpha = {ALPHA}. The factors were set by "
              f"the sweep design, so an association is evidence about this sweep's configurations, not a "
              f"general law.", ""]
    for f in findings:
        lines += [f"### {f.title}", "", f.text, ""]
        if f.title.startswith("H3") and f.ran:
            lines += ["| pair | U | p | Holm p | rank-biserial r |", "| --- | --- | --- | --- | --- |"]
            lines += [f"| {p['a']} vs {p['b']} | {p['U']:g} | {_p4(p['p'])} | {_p4(p['p_holm'])} | "
                      f"{p['rank_biserial']:.3f} |" for p in f.values["pairs"]] + [""]
    lines += list(transfer)
    return "\n".join(lines).rstrip() + "\n"
