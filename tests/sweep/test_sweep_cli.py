"""Sweeps end to end through the `taichi-ads` command: the built-in town, a kill and a resume, and
a dask scheduler and worker started as separate processes, the way the README tells users."""

import csv
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from ..conftest import REPO

BASE = {"population": 20, "generations": 3, "episode": {"max_s": 6}, "record_best": False}
BIN = Path(sys.executable).parent


def cli(*args, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "taichi_ads", *args], capture_output=True, text=True, cwd=REPO, timeout=timeout
    )


def histories(out: Path) -> dict:
    result = {}
    for run in sorted((out / "runs").iterdir()):
        with open(run / "history.csv", newline="") as f:
            rows = [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]
        result[run.name] = rows
    return result


def write(tmp_path, data, name="sweep.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.slow
def test_two_configurations_times_two_seeds_end_to_end(tmp_path):
    sweep = write(tmp_path, {"base": BASE, "grid": {"selection": ["elitist", "roulette"]}, "replicates": 2})
    out = tmp_path / "out"
    proc = cli("sweep", str(sweep), "--out", str(out), "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    runs = histories(out)
    assert sorted(runs) == [
        "selection-elitist-s0",
        "selection-elitist-s1",
        "selection-roulette-s0",
        "selection-roulette-s1",
    ]
    assert all(len(rows) == 3 for rows in runs.values())
    report = (out / "analysis" / "report.md").read_text()
    for h in ("H1", "H2", "H3"):
        assert h in report
    table = (out / "analysis" / "table.md").read_text()
    assert "Elitist" in table and "Roulette" in table


@pytest.mark.slow
def test_a_killed_sweep_finishes_the_rest_and_redoes_nothing(tmp_path):
    # 30 generations: the second batch must still run when the interrupt lands (6 took about 0.3 s)
    sweep = write(
        tmp_path,
        {
            "base": {**BASE, "generations": 30},
            "grid": {"selection": ["elitist", "roulette", "tournament", "tournament_random"]},
        },
    )
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "taichi_ads",
            "sweep",
            str(sweep),
            "--out",
            str(out),
            "--workers",
            "1",
            "--batch",
            "2",
        ],  # two batches: the first finishes, then the kill
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 300
    while time.time() < deadline and not list((out / "runs").glob("*/summary.json")):
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=120)
    finished = {
        p.parent.name: p.stat().st_mtime_ns
        for p in (out / "runs").glob("*/summary.json")
        if yaml.safe_load(p.read_text())["generations_done"] == 30
    }
    assert 1 <= len(finished) < 4
    again = cli("sweep", str(sweep), "--out", str(out), "--workers", "1")
    assert again.returncode == 0, again.stderr
    after = {p.parent.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*/summary.json")}
    assert len(after) == 4
    assert all(after[name] == mtime for name, mtime in finished.items())  # finished runs were not redone


@pytest.mark.slow
def test_a_run_with_a_corrupt_config_is_reported_and_the_others_go_on(tmp_path):
    """Issue 26, item 16: one damaged runs/X/config.yaml stopped the whole sweep."""
    sweep = write(tmp_path, {"base": BASE, "grid": {"selection": ["elitist", "roulette"]}})
    out = tmp_path / "out"
    assert cli("sweep", str(sweep), "--out", str(out), "--workers", "1").returncode == 0
    (out / "runs" / "selection-roulette-s0" / "config.yaml").write_text("population: [unclosed\n")
    again = cli("sweep", str(sweep), "--out", str(out), "--workers", "1", "--set", "base.generations=4")
    assert again.returncode == 1, again.stderr
    said = again.stdout + again.stderr
    assert "run 'selection-roulette-s0' left alone" in said and "config.yaml" in said
    assert "1 failed (1 unreadable)" in said and "Traceback" not in said
    assert len(histories_of(out / "runs" / "selection-elitist-s0")) == 4  # the other run went on


def histories_of(run: Path) -> list:
    with open(run / "history.csv", newline="") as f:
        return list(csv.DictReader(f))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_dask_scheduler_and_worker_started_from_the_command_line(tmp_path):
    pytest.importorskip("distributed", reason="the [distributed] extra (in [dev]) is not installed")
    sweep = write(tmp_path, {"base": BASE, "grid": {"selection": ["elitist", "roulette"]}})
    local = tmp_path / "local"
    assert cli("sweep", str(sweep), "--out", str(local), "--workers", "2").returncode == 0
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs = [
        subprocess.Popen(
            [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            cwd=tmp_path,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        procs.append(
            subprocess.Popen(
                [str(BIN / "dask"), "worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard"],
                cwd=tmp_path,
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        from distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        remote = tmp_path / "remote"
        proc = cli("sweep", str(sweep), "--out", str(remote), "--executor", "dask", "--scheduler", address)
        assert proc.returncode == 0, proc.stderr
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
    assert histories(remote) == histories(local)


@pytest.mark.slow
def test_analysis_takes_only_the_sweep_files_runs_and_a_running_sweep_refuses_a_run_inside(tmp_path):
    """Issue 26, item 9: after a grid value was dropped the report analysed the old runs too, and a
    `run --out SWEEP/runs/x` made meanwhile landed in runs.csv."""
    sweep = write(tmp_path, {"base": BASE, "grid": {"selection": ["elitist", "roulette"]}})
    out = tmp_path / "out"
    assert cli("sweep", str(sweep), "--out", str(out), "--workers", "1").returncode == 0
    narrower = write(tmp_path, {"base": BASE, "grid": {"selection": ["elitist"]}}, "narrower.yaml")
    again = cli("sweep", str(narrower), "--out", str(out), "--workers", "1")
    assert again.returncode == 0, again.stderr
    with open(out / "analysis" / "runs.csv", newline="") as f:
        names = [r["run_dir"] for r in csv.DictReader(f)]
    assert names == ["runs/selection-elitist-s0"]
    report = (out / "analysis" / "report.md").read_text()
    assert "selection-roulette-s0" in report and "not in sweep.yaml" in report  # said, not analysed
    # a running sweep holds its directory: a hand-made run inside it is refused
    slow = write(tmp_path, {"base": {**BASE, "generations": 100000}, "runs": [{"name": "long"}]}, "slow.yaml")
    proc = subprocess.Popen(
        [sys.executable, "-m", "taichi_ads", "sweep", str(slow), "--out", str(tmp_path / "busy"), "--workers", "1"],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.time() + 120
        while not (tmp_path / "busy" / "sweep.yaml").exists():
            assert time.time() < deadline and proc.poll() is None
            time.sleep(0.1)
        inside = cli("run", "--set", "generations=1", "--quiet", "--out", str(tmp_path / "busy" / "runs" / "mine"))
        assert inside.returncode == 2 and f"(PID {proc.pid})" in inside.stderr, inside.stderr
        assert not (tmp_path / "busy" / "runs" / "mine").exists()
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=120)
