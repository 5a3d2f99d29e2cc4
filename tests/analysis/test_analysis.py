"""`taichi-ads analyze` on synthetic sweep directories whose answers are known by construction.

The main sweep crosses neurons {2, 4, 8} x mutation rate {2, 4} x selection {tournament, elitist,
roulette} x seeds {1, 2}. Max fitness is 10 x neurons plus a small seed/selection offset (H1 planted),
diversity depends on the selection method only (H3 planted), distinct route progress rises with the
mutation rate (H2's exploration planted) and neither fitness nor diversity depends on it (H2: no
effect). Every history peaks at generation 1, so best and final values differ.
"""

import csv
import itertools
import json

import numpy as np
import pytest
import yaml
from scipy import stats

from taichi_ads import analysis, config
from taichi_ads.errors import ConfigError
from taichi_ads.files import records

GEN_SHAPE = (0.5, 1.0, 0.9, 0.8)  # max fitness per generation as a fraction of the run's best
DIV_SHAPE = (1.3, 1.2, 1.1, 1.0)  # diversity per generation as a multiple of the final value
DIVERSITY = {"tournament": 0.1, "elitist": 0.5, "roulette": 0.3}
OFFSET = {"tournament": 0.0, "elitist": 0.3, "roulette": 0.6}


def best_fitness(neurons, seed, selection):
    return 10.0 * neurons + 1.5 * (seed - 1) + OFFSET[selection]


def final_diversity(seed, selection):
    return DIVERSITY[selection] + 0.01 * seed


def distinct_progress(rate, seed):
    return 3 * rate + seed


def write_run(root, name, seed, overrides, best, diversity, generations_written=4, distinct=None):
    """One run directory: resolved config.yaml, history.csv, summary.json; without `distinct`, a
    history written before the distinct_progress column existed."""
    d = root / "runs" / f"{name}-s{seed}"
    d.mkdir(parents=True)
    sets = [f"{k}={v}" for k, v in overrides.items()]
    cfg = config.resolve({"population": 4, "generations": 4, "seed": seed}, sets)
    (d / "config.yaml").write_text(config.dump(cfg))
    rows = []
    for g in range(generations_written):
        top = best * GEN_SHAPE[g]
        rows.append(
            {
                "generation": g,
                "max_fitness": top,
                "median_fitness": 0.3 * top,
                "mean_fitness": 0.5 * top,
                "min_fitness": 0.1 * top,
                "std_fitness": 0.2 * top,
                "alive_at_end": 2,
                "diversity": diversity * DIV_SHAPE[g],
                "sim_steps": 100 + g,
                "car_steps": 400 + g,
                "wall_s": 0.25,
            }
        )
        if distinct is not None:
            rows[-1]["distinct_progress"] = distinct + (generations_written - 1 - g)
    (d / "history.csv").write_text(records.history_csv(rows))
    (d / "summary.json").write_text(
        json.dumps({"config_name": name, "seed": seed, "generations_done": generations_written, "generations": 4})
    )
    return d


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    listing = []
    for neurons, rate, sel in itertools.product((2, 4, 8), (2, 4), ("tournament", "elitist", "roulette")):
        name = f"n{neurons}-r{rate}-{sel}"
        overrides = {"network.neurons_per_layer": neurons, "mutation_rate": rate, "selection": sel}
        for seed in (1, 2):
            write_run(
                root,
                name,
                seed,
                overrides,
                best_fitness(neurons, seed, sel),
                final_diversity(seed, sel),
                distinct=distinct_progress(rate, seed),
            )
            listing.append({"name": name, "seed": seed, "overrides": overrides, "dir": f"runs/{name}-s{seed}"})
    listing.append({"name": "broken", "seed": 1, "overrides": {}, "dir": "runs/broken-s1"})
    (root / "sweep.yaml").write_text(yaml.safe_dump({"runs": listing}, sort_keys=False))
    write_run(root, "broken", 1, {}, 50.0, 0.2, generations_written=2)  # listed and incomplete
    write_run(root, "stray", 1, {}, 50.0, 0.2)  # complete but not in sweep.yaml: someone else's
    out = analysis.analyze(root)
    return root, out


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_analyze_writes_into_sweep_analysis_folder(sweep):
    root, out = sweep
    assert out == root / "analysis"
    for name in ("runs.csv", "table.md", "table.csv", "report.md"):
        assert (out / name).stat().st_size > 0


def test_runs_csv_has_one_row_per_complete_run_with_swept_columns(sweep):
    root, out = sweep
    rows = read_csv(out / "runs.csv")
    assert len(rows) == 36
    assert list(rows[0]) == [
        "name",
        "seed",
        "network.neurons_per_layer",
        "mutation_rate",
        "selection",
        *analysis.METRICS,
        "best_stop_route_m",
        "run_dir",
    ]
    row = next(r for r in rows if r["name"] == "n4-r2-elitist" and r["seed"] == "2")
    best = best_fitness(4, 2, "elitist")
    assert float(row["best_max_fitness"]) == pytest.approx(best)
    assert float(row["final_max_fitness"]) == pytest.approx(0.8 * best)
    assert float(row["final_median_fitness"]) == pytest.approx(0.3 * 0.8 * best)
    assert float(row["final_mean_fitness"]) == pytest.approx(0.5 * 0.8 * best)
    assert float(row["final_diversity"]) == pytest.approx(final_diversity(2, "elitist"))
    assert int(row["best_generation"]) == 1
    assert int(row["car_steps"]) == 400 * 4 + 6
    assert float(row["wall_s"]) == pytest.approx(1.0)
    assert row["network.neurons_per_layer"] == "4" and row["selection"] == "elitist"
    assert row["best_stop_route_m"] == ""  # no recordings: where the best car stopped is not known


def test_incomplete_run_is_skipped_and_listed(sweep):
    root, out = sweep
    assert not any(r["name"] == "broken" for r in read_csv(out / "runs.csv"))
    report = (out / "report.md").read_text()
    assert "`runs/broken-s1`: history.csv has 2 of 4 generations" in report
    assert not any(r["name"] == "stray" for r in read_csv(out / "runs.csv"))
    assert "`runs/stray-s1`: not in sweep.yaml: present and ignored" in report


def test_table_mean_and_bootstrap_ci_match_direct_computation(sweep):
    root, out = sweep
    table = read_csv(out / "table.csv")
    assert len(table) == 18
    row = next(r for r in table if r["configuration"] == "n8-r4-roulette")
    v = np.array([best_fitness(8, s, "roulette") for s in (1, 2)])
    idx = np.random.default_rng(analysis.BOOT_SEED).integers(0, 2, size=(analysis.N_BOOT, 2))
    lo, hi = np.percentile(v[idx].mean(axis=1), [2.5, 97.5])
    assert float(row["max_fitness_mean"]) == pytest.approx(v.mean())
    assert float(row["max_fitness_ci_lo"]) == pytest.approx(lo)
    assert float(row["max_fitness_ci_hi"]) == pytest.approx(hi)
    assert lo <= v.mean() <= hi
    assert row["seeds"] == "2" and row["neurons"] == "8" and row["mutation_rate_pct"] == "4.0"
    md = (out / "table.md").read_text()
    assert "| n8-r4-roulette | 2 | " in md and f"[{lo:.1f}, {hi:.1f}]" in md and "Roulette Wheel" in md


def test_bootstrap_ci_brackets_the_mean_and_repeats():
    v = np.array([3.0, 7.0, 4.0, 10.0, 6.0])
    lo, hi = analysis.bootstrap_ci(v)
    assert lo < v.mean() < hi
    assert analysis.bootstrap_ci(v) == (lo, hi)


def test_holm_matches_hand_computation():
    p = [0.01, 0.04, 0.03, 0.5]
    # sorted 0.01, 0.03, 0.04, 0.5 times 4, 3, 2, 1 -> 0.04, 0.09, 0.08 -> running max 0.09, 0.5
    assert analysis.holm(p) == pytest.approx([0.04, 0.09, 0.09, 0.5])


def test_h1_planted_network_size_effect_is_detected(sweep):
    root, out = sweep
    s = analysis.load_sweep(root)
    data = [{**r.params, **r.metrics()} for r in s.runs]
    size = np.array([r.params["network.hidden_layers"] * r.params["network.neurons_per_layer"] for r in s.runs])
    finding = analysis.h1_network_size(data, size)
    ref = stats.spearmanr(size, [d["best_max_fitness"] for d in data])
    assert finding.ran and finding.values["n"] == 36
    assert finding.values["rho"] == pytest.approx(ref.statistic) and finding.values["rho"] > 0.9
    assert finding.values["p"] < 1e-6
    coef = np.polyfit(size, [d["best_max_fitness"] for d in data], 2)
    y = np.array([d["best_max_fitness"] for d in data])
    r2 = 1 - ((y - np.polyval(coef, size)) ** 2).sum() / ((y - y.mean()) ** 2).sum()
    assert finding.values["r2_quadratic"] == pytest.approx(r2)
    report = (out / "report.md").read_text()
    assert "evidence at alpha 0.05 that larger networks reach higher max fitness" in report


def test_h2_no_effect_of_mutation_rate_says_no_evidence(sweep):
    root, out = sweep
    report = (out / "report.md").read_text()
    h2 = report.split("### H2")[1].split("### H3")[0]
    assert "mutation_rate vs final mean population fitness: n = 36, rho = 0.000" in h2
    assert "mutation_rate vs final genome diversity (exploration in weights): n = 36, rho = 0.000" in h2
    assert h2.count("no evidence at alpha 0.05 of an association") == 2
    assert (
        "mutation_chance vs final mean population fitness: mutation possibility does not vary; "
        "the test could not be run" in h2
    )
    assert "H2 is not supported" in h2


def test_h2_planted_exploration_effect_is_significant_after_holm(sweep):
    root, out = sweep
    data = [{**r.params, **r.metrics()} for r in analysis.load_sweep(root).runs]
    tests = {(t["factor"], t["outcome"]): t for t in analysis.h2_mutation(data).values["tests"]}
    assert len(tests) == 3  # mutation chance does not vary: its three tests cannot run
    rates = [d["mutation_rate"] for d in data]
    assert [d["final_distinct_progress"] for d in data] == [
        distinct_progress(d["mutation_rate"], d["seed"]) for d in data
    ]
    ref = stats.spearmanr(rates, [d["final_distinct_progress"] for d in data])
    t = tests[("mutation_rate", "final_distinct_progress")]
    assert t["rho"] == pytest.approx(ref.statistic) and t["rho"] > 0.8
    assert t["p_holm"] == pytest.approx(min(1.0, 3 * ref.pvalue)) and t["p_holm"] < 1e-4  # the smallest of 3
    h2 = (out / "report.md").read_text().split("### H2")[1].split("### H3")[0]
    assert "mutation_rate vs final distinct route progress (exploration in behaviour): n = 36" in h2
    assert "evidence for H2's direction" in h2


def test_h2_leaves_out_runs_recorded_before_distinct_progress(tmp_path):
    for i, chance in enumerate((10, 20, 30, 40, 50, 60, 70)):
        write_run(
            tmp_path,
            f"c{chance}",
            1,
            {"mutation_chance": chance},
            20.0 + i,
            0.1 * (i + 1),
            distinct=(i if i < 5 else None),
        )
    data = [{**r.params, **r.metrics()} for r in analysis.load_sweep(tmp_path).runs]
    assert sum(np.isnan(d["final_distinct_progress"]) for d in data) == 2
    tests = {t["outcome"]: t for t in analysis.h2_mutation(data).values["tests"]}
    assert tests["final_diversity"]["n"] == 7
    assert tests["final_distinct_progress"]["n"] == 5 and tests["final_distinct_progress"]["rho"] == pytest.approx(1)


def test_h3_selection_diversity_with_holm_corrected_pairs(sweep):
    root, out = sweep
    s = analysis.load_sweep(root)
    data = [{**r.params, **r.metrics()} for r in s.runs]
    finding = analysis.h3_selection_diversity(data)
    groups = {
        sel: [d["final_diversity"] for d in data if d["selection"] == sel]
        for sel in ("tournament", "elitist", "roulette")
    }
    kw = stats.kruskal(*groups.values())
    assert finding.values["H"] == pytest.approx(kw.statistic) and finding.values["p"] < 0.001
    assert finding.values["epsilon2"] == pytest.approx(kw.statistic / 35)
    pairs = [("tournament", "elitist"), ("tournament", "roulette"), ("elitist", "roulette")]
    raw = [stats.mannwhitneyu(groups[a], groups[b], alternative="two-sided").pvalue for a, b in pairs]
    order = np.argsort(raw)
    hand = np.empty(3)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (3 - rank) * raw[i]))
        hand[i] = running
    got = finding.values["pairs"]
    assert [(p["a"], p["b"]) for p in got] == pairs
    assert [p["p_holm"] for p in got] == pytest.approx(hand)
    assert got[0]["rank_biserial"] == pytest.approx(-1.0)  # every tournament run less diverse than elitist
    report = (out / "report.md").read_text()
    assert "evidence at alpha 0.05 that final diversity differs by selection method" in report
    assert "tournament less diverse than elitist" in report


def test_correlation_matrix_is_factors_against_outcomes_matching_numpy(sweep):
    root, out = sweep
    runs = read_csv(out / "runs.csv")
    neurons = np.array([float(r["network.neurons_per_layer"]) for r in runs])
    best = np.array([float(r["best_max_fitness"]) for r in runs])
    pear = {r["factor"]: r for r in read_csv(out / "correlation_pearson.csv")}
    spear = {r["factor"]: r for r in read_csv(out / "correlation_spearman.csv")}
    assert float(pear["network.neurons_per_layer"]["best max fitness"]) == pytest.approx(
        np.corrcoef(neurons, best)[0, 1]
    )
    assert float(spear["network.neurons_per_layer"]["best max fitness"]) == pytest.approx(
        stats.spearmanr(neurons, best).statistic
    )
    # factors only down, outcomes only across: no factor-factor cell (the design's, not a finding)
    assert set(pear) == {"network.neurons_per_layer", "mutation_rate"}  # 3-level selection has no order
    assert list(read_csv(out / "correlation_pearson.csv")[0])[1:] == [
        "best max fitness",
        "final median fitness",
        "final mean fitness",
        "final diversity",
    ]
    assert "network.hidden_layers" not in pear  # constant parameters are left out
    _, r2 = analysis.r_squared(neurons, best, 1)
    lin = np.polyfit(neurons, best, 1)
    ref = 1 - ((best - np.polyval(lin, neurons)) ** 2).sum() / ((best - best.mean()) ** 2).sum()
    assert r2 == pytest.approx(ref)
    assert f"Max fitness vs `network.neurons_per_layer`: linear R^2 = {ref:.3f}" in (out / "report.md").read_text()


def test_figures_are_nontrivial_pngs_linked_from_report(sweep):
    import matplotlib.image as mpimg

    root, out = sweep
    report = (out / "report.md").read_text()
    names = [
        "fitness_curves.png",
        "fitness_curves_2.png",
        "diversity_by_selection.png",
        "correlation.png",
        "regression_neurons_per_layer.png",
        "regression_mutation_rate.png",
        "boxplots_selection.png",
        "boxplots_network_neurons_per_layer.png",
        "boxplots_mutation_rate.png",
        "exploration_by_mutation.png",
    ]
    for name in names:
        path = out / name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        img = mpimg.imread(path)
        assert img.shape[0] > 200 and img.shape[1] > 300 and img.std() > 0.01
        assert f"]({name})" in report
    assert not (out / "regression_hidden_layers.png").exists()
    assert "`network.hidden_layers`" in report.split("Not varied in this sweep")[1].splitlines()[0]


@pytest.mark.slow
def test_analysis_repeats_byte_for_byte(sweep):
    root, out = sweep
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    analysis.analyze(root)
    after = {p.name: p.read_bytes() for p in out.iterdir()}
    assert before == after


def test_single_seed_sweep_has_no_cis_and_says_tests_cannot_run(tmp_path):
    write_run(tmp_path, "small", 3, {"network.neurons_per_layer": 2}, 20.0, 0.1)
    write_run(tmp_path, "large", 3, {"network.neurons_per_layer": 8, "selection": "tournament"}, 80.0, 0.4)
    out = analysis.analyze(tmp_path)
    rows = read_csv(out / "runs.csv")
    assert [(r["name"], r["seed"]) for r in rows] == [("large", "3"), ("small", "3")]
    assert list(rows[0])[2:4] == ["selection", "network.neurons_per_layer"]  # derived: values that differ
    table = read_csv(out / "table.csv")
    assert all(r["max_fitness_ci_lo"] == "" and r["median_fitness_ci_hi"] == "" for r in table)
    assert "[" not in (out / "table.md").read_text().split("\n", 2)[2]
    report = (out / "report.md").read_text()
    assert "network size against max fitness could not be run: n = 2 runs" in report
    assert "The Kruskal-Wallis test could not be run: fewer than 2 selection methods have at least 3 runs" in report
    assert "The correlation matrix needs at least 3 runs" in report


def test_empty_dir_raises_config_error_naming_it(tmp_path):
    with pytest.raises(ConfigError, match=str(tmp_path)) as exc:
        analysis.analyze(tmp_path)
    assert "\n" not in exc.value.line()


def test_dir_with_only_incomplete_runs_raises(tmp_path):
    write_run(tmp_path, "a", 1, {}, 10.0, 0.1, generations_written=1)
    with pytest.raises(ConfigError, match="skipped 1 incomplete"):
        analysis.analyze(tmp_path)


def test_sweep_yaml_with_run_labels_names_configurations_in_listed_order(tmp_path):
    """The sweep command's own sweep.yaml: run names `<label>-s<seed>`, the label, a top-level `swept`."""
    listing = []
    for label, chance in (("zeta", 30), ("alpha", 70)):
        for seed in (1, 2, 3):
            listing.append(
                {
                    "name": f"{label}-s{seed}",
                    "label": label,
                    "seed": seed,
                    "overrides": {"mutation_chance": chance, "seed": seed},
                }
            )
            if (label, seed) != ("alpha", 3):
                write_run(tmp_path, label, seed, {"mutation_chance": chance}, 10.0 * seed, 0.1 * seed)
    (tmp_path / "sweep.yaml").write_text(
        yaml.safe_dump({"name": "t", "swept": ["mutation_chance"], "runs": listing}, sort_keys=False)
    )
    out = analysis.analyze(tmp_path)
    rows = read_csv(out / "runs.csv")
    assert list(rows[0])[:3] == ["name", "seed", "mutation_chance"]
    assert sorted({r["name"] for r in rows}) == ["alpha", "zeta"] and len(rows) == 5
    assert [r["configuration"] for r in read_csv(out / "table.csv")] == ["zeta", "alpha"]
    assert "`runs/alpha-s3`: not started (listed in sweep.yaml)" in (out / "report.md").read_text()


def test_h3_flags_tournament_random_and_repeats_the_test_without_it():
    # Only tournament_random differs: the full test finds it, the test without it must not.
    rng = np.random.default_rng(4)
    data = [
        {"selection": sel, "final_diversity": float(base + rng.normal(0, 0.01))}
        for sel, base in (("tournament", 0.2), ("elitist", 0.2), ("roulette", 0.2), ("tournament_random", 0.9))
        for _ in range(5)
    ]
    finding = analysis.h3_selection_diversity(data)
    assert finding.values["p"] < 0.01
    rest = [[d["final_diversity"] for d in data if d["selection"] == s] for s in ("tournament", "elitist", "roulette")]
    ref = stats.kruskal(*rest)
    assert finding.values["without_tournament_random"] == pytest.approx({"H": ref.statistic, "p": ref.pvalue, "n": 15})
    assert "fresh random genomes every generation" in finding.text
    assert ("no longer differs detectably" in finding.text) == (ref.pvalue >= 0.05)


def test_h3_without_tournament_random_has_no_caveat(sweep):
    root, out = sweep
    h3 = (out / "report.md").read_text().split("### H3")[1]
    assert "tournament_random" not in h3
