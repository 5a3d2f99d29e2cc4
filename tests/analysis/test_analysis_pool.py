"""Pooling sweeps into one analysis (the scenario a factor), the thesis's numbers beside a thesis suite,
and `taichi-ads analyze` / `sweep --dry-run` through the command line."""

import csv
import subprocess
import sys

import pytest
import yaml
from scipy import stats as sps

from taichi_ads.analysis import analyze, reference
from taichi_ads.errors import ConfigError

from ..conftest import REPO
from .test_analysis import write_run

# Tampa's four runs (configs/thesis/tampa.yaml) with made-up results of this project.
OURS = {"TSim1": (891.9, 739.4), "TSim2": (731.2, 398.7), "TSim3": (412.5, 3.3), "TSim4": (721.0, 271.8)}
THESIS = {"TSim1": (114, 27), "TSim2": (269, 26), "TSim3": (187, 14), "TSim4": (50, 28)}


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def thesis_sweep(root, scenario="tampa", names=OURS, seeds=(0, 1)):
    listing = []
    for i, name in enumerate(names):
        for seed in seeds:
            over = {"scenario": scenario, "mutation_chance": 50 + 10 * (i % 2)}
            write_run(root, name, seed, over, OURS[name][0] + seed, 0.1 + 0.01 * i, distinct=seed)
            listing.append({"name": f"{name}-s{seed}", "label": name, "seed": seed, "overrides": over})
    (root / "sweep.yaml").write_text(
        yaml.safe_dump({"name": f"thesis-{scenario}", "swept": ["mutation_chance"], "runs": listing}, sort_keys=False)
    )
    return root


def test_thesis_suite_table_has_the_thesis_columns(tmp_path):
    out = analyze(thesis_sweep(tmp_path))
    table = {r["configuration"]: r for r in read_csv(out / "table.csv")}
    for name, (mx, med) in THESIS.items():
        assert float(table[name]["thesis_max_fitness"]) == mx and float(table[name]["thesis_median_fitness"]) == med
    md = (out / "table.md").read_text()
    assert "| Thesis max | Thesis median |" in md and "| 114 | 27 |" in md


def test_kendall_tau_per_city_equals_scipys_on_the_means(tmp_path):
    out = analyze(thesis_sweep(tmp_path))
    report = (out / "report.md").read_text()
    section = report.split("## Beside the thesis")[1].split("## Hypotheses")[0]
    ours = [OURS[n][0] + 0.5 for n in OURS]  # mean over seeds 0 and 1 of best + seed
    ref = sps.kendalltau(ours, [THESIS[n][0] for n in OURS])
    assert f"Kendall's tau = {ref.statistic + 0.0:.3f}, p = {ref.pvalue:.4f}" in section
    assert "**tampa** (Table 3; 4 configurations, 2 seeds each)" in section
    assert "the thesis TSim2 > TSim3 > TSim1 > TSim4" in section
    assert "no ranking can give p below 0.0833" in section
    assert "Absolute values are not comparable" in section
    assert '"max" is the best car over all generations of a run and "median" the final generation\'s' in section


def test_a_sweep_without_thesis_names_has_no_thesis_columns(tmp_path):
    write_run(tmp_path, "mine", 1, {}, 10.0, 0.1)
    out = analyze(tmp_path)
    assert "thesis_max_fitness" not in read_csv(out / "table.csv")[0]
    assert "## Beside the thesis" not in (out / "report.md").read_text()


def test_pooled_analysis_of_two_sweeps_has_a_scenario_column(tmp_path):
    a = thesis_sweep(tmp_path / "tampa", "tampa")
    b = thesis_sweep(tmp_path / "sd", "san_diego", names={"TSim1": None, "TSim2": None})
    with pytest.raises(ConfigError, match="--out"):
        analyze([a, b])
    out = analyze([a, b], out=tmp_path / "pooled")
    assert out == tmp_path / "pooled"
    rows = read_csv(out / "runs.csv")
    assert list(rows[0])[:4] == ["name", "seed", "sweep", "scenario"] and len(rows) == 12
    assert {r["scenario"] for r in rows} == {"tampa", "san_diego"}
    assert {r["run_dir"].split("/")[0] for r in rows} == {"tampa", "sd"}
    # a configuration name both sweeps use stays two configurations
    names = {r["configuration"] for r in read_csv(out / "table.csv")}
    assert {"thesis-tampa/TSim1", "thesis-san_diego/TSim1", "TSim3"} <= names
    report = (out / "report.md").read_text()
    assert report.startswith("# thesis-tampa + thesis-san_diego\n")
    assert "| `scenario` | best max fitness |" in report  # the city is a factor of the pooled tests
    assert not (a / "analysis" / "runs.csv").exists()  # --out, not inside the first sweep


def test_reference_file_errors_name_the_file_and_key(tmp_path):
    bad = tmp_path / "ref.yaml"
    bad.write_text("runs:\n  TSim1: {scenario: tampa, table: T3, max_fitness: high, median_fitness: 2}\n")
    with pytest.raises(ConfigError) as exc:
        reference.load_reference(bad)
    assert exc.value.key == "runs.TSim1.max_fitness" and str(bad) in exc.value.line()
    bad.write_text("runs:\n  TSim1: {scenario: tampa, table: T3, max_fitness: 1}\n")
    with pytest.raises(ConfigError, match="is missing") as exc:
        reference.load_reference(bad)
    assert exc.value.key == "runs.TSim1.median_fitness"


def test_shipped_reference_holds_the_thesis_tables():
    ref = reference.load_reference()
    assert len(ref) == 16 and {r.table for r in ref.values()} == {"Table 1", "Table 2", "Table 3"}
    assert (ref["PSim1"].max_fitness, ref["PSim1"].median_fitness) == (179, 33)
    assert (ref["SDSim4"].max_fitness, ref["SDSim4"].median_fitness) == (131, 5)
    assert (ref["TSim2"].max_fitness, ref["TSim2"].median_fitness) == (269, 26)
    for city in ("pasadena", "san_diego", "tampa"):  # the names the thesis sweep files give their runs
        names = [r["name"] for r in yaml.safe_load((REPO / "configs" / "thesis" / f"{city}.yaml").read_text())["runs"]]
        assert names == [n for n, r in ref.items() if r.scenario == city]


def cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "taichi_ads", *args], capture_output=True, text=True, cwd=REPO, timeout=300
    )


@pytest.mark.slow
def test_cli_pooling_without_out_is_one_line_and_exit_2(tmp_path):
    a = thesis_sweep(tmp_path / "a")
    b = thesis_sweep(tmp_path / "b", names={"TSim1": None})
    proc = cli("analyze", str(a), str(b))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "--out" in proc.stderr
    proc = cli("analyze", str(a), str(b), "--out", str(tmp_path / "both"))
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "both" / "report.md").exists()


def test_analyze_out_never_writes_over_a_users_folder_or_the_current_one(tmp_path):
    """Issue 26, item 10: --out "" wrote 11 files into the current directory and --out DIR replaced a
    user's own report.md."""
    write_run(tmp_path / "sw", "mine", 1, {}, 10.0, 0.1)
    a = tmp_path / "sw"
    mine = tmp_path / "notes"
    mine.mkdir()
    (mine / "report.md").write_text("my own report")
    with pytest.raises(ConfigError, match="did not write"):
        analyze(a, out=mine)
    assert (mine / "report.md").read_text() == "my own report" and sorted(p.name for p in mine.iterdir()) == [
        "report.md"
    ]
    out = analyze(a, out=tmp_path / "fresh")
    assert analyze(a, out=out) == out  # an analysis folder is ours to rewrite
    proc = cli("analyze", str(a), "--out", "")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "--out" in proc.stderr


def test_cli_bad_reference_is_one_line_and_exit_2(tmp_path):
    a = thesis_sweep(tmp_path / "a")
    (tmp_path / "ref.yaml").write_text("runs: [1, 2]\n")
    proc = cli("analyze", str(a), "--reference", str(tmp_path / "ref.yaml"))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "ref.yaml" in proc.stderr


def test_dry_run_prints_the_resolved_base_and_each_runs_differences(tmp_path):
    sweep = tmp_path / "s.yaml"
    sweep.write_text(
        yaml.safe_dump(
            {
                "name": "dry",
                "base": {"population": 20, "generations": 3},
                "grid": {"selection": ["elitist", "tournament"]},
            }
        )
    )
    proc = cli("sweep", str(sweep), "--dry-run", "--out", str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    text = proc.stderr + proc.stdout
    base = yaml.safe_load(text.split("base's keys and base.* --set):\n")[1].split("\n  runs:")[0])
    assert base["population"] == 20 and base["generations"] == 3
    assert base["mutation"] == "gaussian"  # the code defaults, which configs/default.yaml writes out
    line = next(ln for ln in text.splitlines() if "selection-elitist-s0" in ln)
    assert f"selection: {base['selection']!r} -> 'elitist'" in line or (
        base["selection"] == "elitist" and "(same as the base)" in line
    )
    assert not (tmp_path / "o").exists()
