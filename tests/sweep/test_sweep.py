"""Sweeps: expansion and names, validation before anything starts, executors, resume, failures."""

import csv
import shutil

import pytest
import yaml

from taichi_ads import config
from taichi_ads.run import evolve as evolve_mod
from taichi_ads.files import records
from taichi_ads.errors import ConfigError
from taichi_ads.files.rundir import RunDir
from taichi_ads.sweep.plan import load_sweep, point_name, run_sweep_command

from ..conftest import REPO

BASE = {"population": 20, "generations": 2, "episode": {"max_s": 6}, "record_best": False}


def write_sweep(tmp_path, data, name="sw.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def history(run_dir):
    with open(run_dir / "history.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for col in records.TIMING_COLUMNS:
            r.pop(col)
    return rows


def plain_run(tmp_path, name, overrides):
    """The same config as a sweep run would get, as a single run in this process."""
    cfg = config.resolve(BASE, overrides)
    out = tmp_path / "plain" / name
    RunDir.create(out, cfg, out.name)
    evolve_mod.evolve(cfg, name, out)
    return history(out)


def sweep(path, *sets, lines=None, **kw):
    kw.setdefault("workers", 1)
    out = [] if lines is None else lines
    return run_sweep_command(path, list(sets), print_fn=out.append, **kw)


# ---------------------------------------------------------------- expansion and names


def test_grid_times_runs_times_seeds_with_readable_names(tmp_path):
    path = write_sweep(
        tmp_path,
        {
            "base": BASE,
            "grid": {"network.hidden_layers": [1, 2], "selection": ["roulette", "elitist"]},
            "runs": [{"name": "small", "population": 10}, {"name": "wide", "network": {"neurons_per_layer": 12}}],
            "seeds": [3, 7],
        },
    )
    sw = load_sweep(path)
    assert len(sw.runs) == 2 * 4 * 2
    names = [r.name for r in sw.runs]
    assert names[:2] == ["small_hidden_layers-1_selection-roulette-s3", "small_hidden_layers-1_selection-roulette-s7"]
    assert "wide_hidden_layers-2_selection-elitist-s7" in names
    run = next(r for r in sw.runs if r.name == "wide_hidden_layers-2_selection-elitist-s7")
    assert run.overrides == {"network.neurons_per_layer": 12, "network.hidden_layers": 2, "selection": "elitist"}
    assert run.config.network.neurons_per_layer == 12 and run.config.seed == 7 and run.config.population == 20
    assert set(sw.swept) == {"population", "network.neurons_per_layer", "network.hidden_layers", "selection"}
    assert point_name({"network.hidden_layers": 2, "selection": "roulette"}) == "hidden_layers-2_selection-roulette"


def test_replicates_derive_seeds_from_the_base_seed(tmp_path):
    path = write_sweep(tmp_path, {"base": {**BASE, "seed": 40}, "runs": [{"name": "a"}], "replicates": 3})
    assert [(r.name, r.config.seed) for r in load_sweep(path).runs] == [("a-s40", 40), ("a-s41", 41), ("a-s42", 42)]


def test_set_overrides_sweep_keys_and_base_keys(tmp_path):
    (tmp_path / "cfg").mkdir()
    (tmp_path / "cfg" / "base.yaml").write_text(yaml.safe_dump(BASE))
    path = write_sweep(tmp_path, {"base": "cfg/base.yaml", "grid": {"selection": ["roulette"]}, "replicates": 5})
    sw = load_sweep(path, ["replicates=1", "base.generations=50", "grid.elites=[0,2]"])
    assert [r.name for r in sw.runs] == ["selection-roulette_elites-0-s0", "selection-roulette_elites-2-s0"]
    assert all(r.config.generations == 50 and r.config.population == 20 for r in sw.runs)
    assert sw.base.generations == 50
    assert [r.seed for r in load_sweep(path, ["seeds=[4, 9]"]).runs] == [4, 9]


def test_set_gives_or_changes_the_eval_block(tmp_path):
    """Issue 26, item 4: `--set eval.scenarios=[...]` (and eval.spawns) work from the command line."""
    path = write_sweep(tmp_path, {"base": BASE, "runs": [{"name": "a"}]})
    sw = load_sweep(path, ["eval.scenarios=[town_junctions]", "eval.spawns=2"])
    assert sw.eval == {"scenarios": ["town_junctions"], "spawns": 2}
    with_block = write_sweep(
        tmp_path, {"base": BASE, "runs": [{"name": "a"}], "eval": {"scenarios": ["town"], "spawns": 3}}, "with.yaml"
    )
    assert load_sweep(with_block, ["eval.scenarios=[town_junctions]"]).eval == {
        "scenarios": ["town_junctions"],
        "spawns": 3,
    }
    assert load_sweep(with_block, ["eval={scenarios: [town], spawns: 1}"]).eval == {"scenarios": ["town"], "spawns": 1}
    with pytest.raises(ConfigError, match="eval.spawn"):
        load_sweep(path, ["eval.scenarios=[town]", "eval.spawn=2"])
    with pytest.raises(ConfigError, match="eval.scenarios"):
        load_sweep(path, ["eval.scenarios=[no_such_place]"])


# ---------------------------------------------------------------- validation


def test_unknown_sweep_key_is_refused_with_a_hint(tmp_path):
    path = write_sweep(tmp_path, {"base": BASE, "grid": {"seed": [1]}, "replicate": 2})
    with pytest.raises(ConfigError, match="did you mean 'replicates'") as e:
        load_sweep(path)
    assert str(path) in e.value.line() and "replicate" in e.value.line()
    good = write_sweep(tmp_path, {"base": BASE, "runs": [{"name": "a"}]}, "good.yaml")
    with pytest.raises(ConfigError, match="did you mean 'base.generations'"):
        load_sweep(good, ["generations=5"])
    with pytest.raises(ConfigError, match="config keys go under base"):
        load_sweep(write_sweep(tmp_path, {"population": 5, "runs": [{"name": "a"}]}, "top.yaml"))


@pytest.mark.parametrize(
    "grid, key, text",
    [
        ({"network.hidden_layers": [1, 99]}, "grid.network.hidden_layers", "out of range"),
        ({"network.hiden_layers": [1]}, "grid.network.hiden_layers", "did you mean 'network.hidden_layers'"),
        ({"selection": ["tournament", "lottery"]}, "grid.selection", "lottery"),
    ],
)
def test_bad_grid_value_names_the_dotted_key(tmp_path, grid, key, text):
    path = write_sweep(tmp_path, {"base": BASE, "grid": grid})
    with pytest.raises(ConfigError) as e:
        load_sweep(path)
    line = e.value.line()
    assert str(path) in line and f"key '{key}'" in line and text in line and "\n" not in line


@pytest.mark.parametrize(
    "extra, key",
    [
        ({"grid": {"selection": []}}, "grid.selection"),
        ({"grid": {}}, "grid"),
        ({"runs": []}, "runs"),
        ({"runs": [{"name": "a"}], "seeds": []}, "seeds"),
        ({"runs": [{"name": "a"}], "replicates": 0}, "replicates"),
        ({}, "grid"),
    ],
)
def test_empty_product_is_refused_naming_the_key(tmp_path, extra, key):
    path = write_sweep(tmp_path, {"base": BASE, **extra})
    with pytest.raises(ConfigError) as e:
        load_sweep(path)
    assert e.value.file == str(path) and e.value.key == key


def test_duplicate_run_names_are_refused(tmp_path):
    path = write_sweep(tmp_path, {"base": BASE, "runs": [{"name": "a", "elites": 0}, {"name": "a", "elites": 2}]})
    with pytest.raises(ConfigError, match="duplicate run name 'a-s0'") as e:
        load_sweep(path)
    assert e.value.file == str(path)


def test_a_bad_combination_names_the_run(tmp_path):
    path = write_sweep(tmp_path, {"base": BASE, "runs": [{"name": "tiny", "population": 4, "elites": 4}]})
    with pytest.raises(ConfigError, match="run 'tiny-s0'.*must be less than population") as e:
        load_sweep(path)
    assert e.value.key == "elites"


def test_dry_run_lists_runs_and_starts_nothing(tmp_path, monkeypatch):
    path = write_sweep(tmp_path, {"base": BASE, "grid": {"selection": ["elitist", "roulette"]}, "replicates": 2})
    monkeypatch.setattr(evolve_mod, "evolve", lambda *a, **k: pytest.fail("a dry run started a run"))
    lines = []
    assert sweep(path, out=tmp_path / "out", dry_run=True, lines=lines) == 0
    assert len(lines) == 5 and "selection-roulette-s1" in lines[-1] and "new" in lines[-1]
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------- running, resuming, failing


@pytest.mark.slow
def test_local_pool_of_two_workers_gives_the_histories_of_plain_runs(tmp_path):
    path = write_sweep(tmp_path, {"base": BASE, "grid": {"selection": ["elitist", "roulette"]}})
    lines = []
    assert sweep(path, out=tmp_path / "out", workers=2, lines=lines) == 0
    for sel in ("elitist", "roulette"):
        run_dir = tmp_path / "out" / "runs" / f"selection-{sel}-s0"
        assert history(run_dir) == plain_run(tmp_path, sel, [f"selection={sel}"])
    assert sum("best" in line for line in lines) == 2 and "2/2 runs done, 0 failed" in lines[-2]
    assert "analysis in" in lines[-1]  # every sweep ends with its analysis
    analysis = (tmp_path / "out" / "analysis" / "runs.csv").read_text().splitlines()
    assert len(analysis) == 3 and "selection" in analysis[0]
    saved = yaml.safe_load((tmp_path / "out" / "sweep.yaml").read_text())
    assert [r["overrides"] for r in saved["runs"]] == [
        {"selection": "elitist", "seed": 0},
        {"selection": "roulette", "seed": 0},
    ]


@pytest.mark.slow
def test_rerun_skips_finished_runs_and_resumes_unfinished_ones(tmp_path, monkeypatch):
    path = write_sweep(tmp_path, {"base": BASE, "grid": {"selection": ["elitist", "roulette"]}})
    out = tmp_path / "out"
    assert sweep(path, "grid.selection=[elitist]", "base.generations=3", out=out) == 0
    assert sweep(path, "grid.selection=[roulette]", "base.generations=2", out=out) == 0  # unfinished for 3
    done_dir, part_dir = out / "runs" / "selection-elitist-s0", out / "runs" / "selection-roulette-s0"
    mtimes = {p: p.stat().st_mtime_ns for p in done_dir.iterdir()}
    calls = []
    real = evolve_mod.evolve_batch
    monkeypatch.setattr(
        evolve_mod, "evolve_batch", lambda jobs, **k: calls.extend((j.name, j.resume) for j in jobs) or real(jobs, **k)
    )
    assert sweep(path, "base.generations=3", out=out) == 0
    assert calls == [("selection-roulette", True)]
    assert {p: p.stat().st_mtime_ns for p in done_dir.iterdir()} == mtimes
    assert history(part_dir) == plain_run(tmp_path, "r3", ["selection=roulette", "generations=3"])
    calls.clear()
    assert sweep(path, "base.generations=3", out=out) == 0 and calls == []


@pytest.mark.slow
def test_changed_sweep_is_refused_and_force_restarts(tmp_path):
    path = write_sweep(tmp_path, {"base": BASE, "runs": [{"name": "a"}]})
    out = tmp_path / "out"
    assert sweep(path, out=out) == 0
    (out / "runs" / "a-s0" / "stale.txt").write_text("from the old run")
    with pytest.raises(ConfigError, match="run 'a-s0'.*mutation_rate") as e:
        sweep(path, "base.mutation_rate=7", out=out)
    assert "\n" not in e.value.line() and "--force" in e.value.line()
    assert sweep(path, "base.mutation_rate=7", out=out, force=True) == 0
    run_dir = out / "runs" / "a-s0"
    assert not (run_dir / "stale.txt").exists()
    assert config.load(run_dir / "config.yaml")[0].mutation_rate == 7.0
    assert len(history(run_dir)) == 2


def test_failing_run_is_reported_and_the_others_complete(tmp_path):
    doomed = tmp_path / "doomed.yaml"
    shutil.copy(REPO / "scenarios" / "town.yaml", doomed)
    path = write_sweep(tmp_path, {"base": BASE, "grid": {"scenario": [str(doomed), "town"]}})
    lines = []

    def print_fn(line):  # the scenario vanishes after validation, as the first run starts
        doomed.unlink(missing_ok=True)
        lines.append(line)

    out = tmp_path / "out"
    assert run_sweep_command(path, [], out=out, workers=1, print_fn=print_fn) == 1
    failed = [line for line in lines if "FAILED" in line]
    assert len(failed) == 1 and "scenario-doomed" in failed[0] and "doomed" in failed[0].split("FAILED")[1]
    assert (out / "runs" / "scenario-town-s0" / "summary.json").exists()
    assert "1/2 runs done, 1 failed" in lines[-2]


# ---------------------------------------------------------------- dask


@pytest.mark.slow
def test_dask_local_cluster_runs_and_resumes_a_sweep_written_by_the_client(tmp_path):
    pytest.importorskip("dask.distributed")
    path = write_sweep(tmp_path, {"base": BASE, "grid": {"selection": ["elitist", "roulette"]}})
    out = tmp_path / "out"
    assert sweep(path, out=out, executor="dask", workers=2) == 0
    assert sweep(path, "base.generations=3", out=out, executor="dask", workers=2) == 0  # resumes both
    for sel in ("elitist", "roulette"):
        run_dir = out / "runs" / f"selection-{sel}-s0"
        assert {"config.yaml", "history.csv", "checkpoint.npz", "best.npz", "summary.json", "name.txt"} <= {
            p.name for p in run_dir.iterdir()
        }
        assert history(run_dir) == plain_run(tmp_path, sel, [f"selection={sel}", "generations=3"])


def test_dask_executor_without_dask_says_how_to_install(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    path = write_sweep(tmp_path, {"base": BASE, "runs": [{"name": "a"}]})
    with pytest.raises(ConfigError, match=r"pip install 'taichi-ads\[distributed\]'"):
        sweep(path, out=tmp_path / "out", executor="dask")
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------- batched runs


@pytest.mark.slow
def test_a_batched_sweep_gives_the_histories_of_one_run_at_a_time(tmp_path):
    """Two selection methods x two network shapes x two seeds: auto batches them by shape (two
    batches of four), and every run's history equals the same run swept with --batch off."""
    path = write_sweep(
        tmp_path,
        {
            "base": {**BASE, "population": 6},
            "grid": {"selection": ["roulette", "elitist"], "network.hidden_layers": [1, 2]},
            "seeds": [1, 2],
        },
    )
    lines = []
    assert sweep(path, out=tmp_path / "batched", lines=lines) == 0
    assert "in 2 batches of up to 4 runs" in lines[0]
    assert sweep(path, out=tmp_path / "alone", batch="off") == 0
    names = sorted(p.name for p in (tmp_path / "alone" / "runs").iterdir())
    assert len(names) == 8
    for name in names:
        assert history(tmp_path / "batched" / "runs" / name) == history(tmp_path / "alone" / "runs" / name), name


def test_batch_sizes_follow_the_option_and_keep_unlike_runs_apart():
    from taichi_ads.sweep.plan import Task, make_batches, parse_batch

    tasks = [Task(f"r{k}", "x", k, {}, f"d{k}", False, batch_key="AB"[k % 2]) for k in range(10)]
    assert [len(b) for b in make_batches(tasks, parse_batch("off"), 2, {})] == [1] * 10
    assert [[t.name for t in b] for b in make_batches(tasks, parse_batch("3"), 2, {})] == [
        ["r0", "r2", "r4"],
        ["r6", "r8"],
        ["r1", "r3", "r5"],
        ["r7", "r9"],
    ]
    auto = make_batches(tasks, parse_batch("auto"), 2, {})
    assert [len(b) for b in auto] == [5, 5] and all(len({t.batch_key for t in b}) == 1 for b in auto)
    assert [len(b) for b in make_batches(tasks, None, 2, {"A": 30_000, "B": 30_000})] == [2, 2, 1, 2, 2, 1]
    shapes = [Task(f"r{k}", "x", k, {}, f"d{k}", False, batch_key="ABCD"[k // 5]) for k in range(20)]
    for workers, sizes in ((2, [5, 5, 5, 3, 2]), (3, [5, 5, 5, 2, 2, 1]), (4, [5, 5, 5, 5]), (1, [5, 5, 5, 5])):
        auto = make_batches(shapes, None, workers, {})  # the last batch spread over the workers when they queue
        assert [len(b) for b in auto] == sizes, workers
        assert [t.name for b in auto for t in b] == [t.name for t in shapes]
        assert all(len({t.batch_key for t in b}) == 1 for b in auto)
    assert [len(b) for b in make_batches(shapes, parse_batch("5"), 2, {})] == [5, 5, 5, 5]  # N: as asked
    for bad in ("0", "-2", "many"):
        with pytest.raises(ConfigError, match="--batch"):
            parse_batch(bad)


def test_a_scheduler_that_is_no_address_is_one_line_before_anything_is_written(tmp_path):
    """Issue 26, item 16: `--scheduler 'not a url'` gave a traceback (after writing sweep.yaml)."""
    pytest.importorskip("distributed")
    path = write_sweep(tmp_path, {"base": BASE, "runs": [{"name": "a"}]})
    with pytest.raises(ConfigError, match="not a dask scheduler address, expected tcp://HOST:PORT"):
        run_sweep_command(path, out=tmp_path / "out", executor="dask", scheduler="not a url")
    assert not (tmp_path / "out").exists()
