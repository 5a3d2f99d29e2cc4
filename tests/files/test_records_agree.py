"""Records agree or are refused (issue 13): history.csv against the checkpoint, damaged summaries in sweeps."""

import subprocess
import sys

import pytest

from taichi_ads import atomic
from taichi_ads import config
from taichi_ads.files.sweepdir import SweepDir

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
    _, out, _ = run_in_process(tmp_path / "sweep" / "runs", "r", SMALL)
    sweep = SweepDir(tmp_path / "sweep")
    assert sweep.run_paths() == [out] and sweep.plan() == {}
    assert sweep.run_status("r", cfg)[0] == "done"
    assert sweep.run_status("r", cfg, needs_eval=True) == ("resume", "evaluation still to do")
    assert sweep.run_status("r", config.resolve({}, SMALL + ["record.every=2"]))[0] == "done"  # records only
    assert sweep.run_status("r", config.resolve({}, SMALL + ["record_best=true"]))[0] == "done"
    assert sweep.run_status("r", config.resolve({}, SMALL + ["population=10"]))[0] == "changed"
    assert sweep.run_status("other", cfg) == ("new", "")
    truncate_history(out, 1)
    assert sweep.run_status("r", cfg) == ("resume", "its records disagree; the resume rebuilds them")
    atomic.write_atomic(out / "summary.json", "{not json")
    assert sweep.run_status("r", cfg)[0] == "resume"  # the checkpoint says how far it got
