"""Records agree or are refused (issue 13): history.csv against the checkpoint, damaged summaries in sweeps."""

import subprocess
import sys

import pytest

from taichi_ads import atomic
from taichi_ads import config
from taichi_ads.sweep.plan import SweepRun, run_status

from ..conftest import REPO
from ..run.test_evolve import history_without_timing, run_in_process

SMALL = ["population=12", "generations=3", "episode.max_s=6", "record_best=false"]


def cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "taichi_ads", *args], capture_output=True, text=True, cwd=REPO, timeout=300
    )


def truncate_history(run_dir, keep_rows):
    lines = (run_dir / "history.csv").read_text().splitlines(keepends=True)
    (run_dir / "history.csv").write_text("".join(lines[: 1 + keep_rows]))


@pytest.mark.slow
def test_plot_refuses_a_history_that_disagrees_with_the_checkpoint(tmp_path):
    _, out, _ = run_in_process(tmp_path, "short", SMALL)
    truncate_history(out, 2)
    proc = cli("plot", str(out))
    assert proc.returncode == 2 and "history.csv: holds 2 generations, checkpoint.npz 3" in proc.stderr
    assert proc.stderr.count("\n") == 1


@pytest.mark.slow
def test_resume_rebuilds_the_history_from_the_checkpoint(tmp_path):
    _, full, _ = run_in_process(tmp_path, "full", SMALL[:1] + ["generations=5"] + SMALL[2:])
    _, part, _ = run_in_process(tmp_path, "part", SMALL)
    truncate_history(part, 1)  # killed between writing the checkpoint and the history (or damaged)
    proc = cli("run", "--resume", str(part), "--set", "generations=5", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert history_without_timing(part) == history_without_timing(full)


def test_a_sweep_resumes_a_done_run_whose_records_disagree_and_survives_a_damaged_summary(tmp_path):
    cfg = config.resolve({}, SMALL)
    _, out, _ = run_in_process(tmp_path, "r", SMALL)
    run = SweepRun(name="r", label="r", seed=cfg.seed, overrides={}, config=cfg)
    assert run_status(run, out)[0] == "done"
    truncate_history(out, 1)
    assert run_status(run, out) == ("resume", "its records disagree; the resume rebuilds them")
    atomic.write_atomic(out / "summary.json", "{not json")
    assert run_status(run, out)[0] == "resume"  # the checkpoint says how far it got
