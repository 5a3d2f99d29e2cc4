"""A sweep leaves nothing running: kill -9 or SIGTERM of the sweep ends its workers within seconds,
and SIGTERM behaves as Ctrl-C does (checkpoints written, exit 130, the resume hint). Real processes."""

import os
import signal
import subprocess
import sys
import time

import pytest

from ..conftest import REPO

SWEEP = (
    "name: signals\nbase: {population: 20, generations: 100000, episode: {max_s: 8}}\n"
    "runs:\n  - {name: a}\n  - {name: b}\n  - {name: c}\n"
)


def workers_of(pid):
    out = subprocess.run(["pgrep", "-P", str(pid), "-f", "spawn_main"], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split()[2] != "Z"


def start_sweep(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(SWEEP)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "taichi_ads", "sweep", str(path), "--out", str(out), "--workers", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
    )
    t0 = time.time()
    while len(list(out.glob("runs/*/checkpoint.npz"))) < 2:  # both workers are evolving
        assert time.time() - t0 < 180 and proc.poll() is None, "the sweep never got going"
        time.sleep(0.5)
    workers = workers_of(proc.pid)
    assert len(workers) == 2
    return proc, out, workers


def gone_within(pids, seconds):
    t0 = time.time()
    while any(alive(p) for p in pids):
        if time.time() - t0 > seconds:
            return False
        time.sleep(0.2)
    return True


@pytest.mark.slow
def test_kill_9_of_a_sweep_ends_its_workers(tmp_path):
    proc, out, workers = start_sweep(tmp_path)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert gone_within(workers, 10), [p for p in workers if alive(p)]


@pytest.mark.slow
def test_sigterm_of_a_sweep_checkpoints_and_exits_130(tmp_path):
    proc, out, workers = start_sweep(tmp_path)
    before = {p: p.stat().st_mtime for p in out.glob("runs/*/checkpoint.npz")}
    proc.send_signal(signal.SIGTERM)
    said, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert f"--out {out} to continue" in said + err and "Traceback" not in err
    assert gone_within(workers, 10)
    after = {p: p.stat().st_mtime for p in out.glob("runs/*/checkpoint.npz")}
    assert set(before) <= set(after)


def busy_workers_of(pid, n, timeout=180):
    """The sweep's n worker processes once each has used a second of CPU (Taichi started, evolving)."""
    t0 = time.time()
    while time.time() - t0 < timeout:
        found = workers_of(pid)
        if len(found) >= n and all(_cpu_s(p) > 1.0 for p in found):
            return found
        time.sleep(0.5)
    raise AssertionError(f"the sweep never had {n} busy workers (found {workers_of(pid)})")


def _cpu_s(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.slow
def test_kill_9_of_a_dask_sweep_ends_its_local_cluster(tmp_path):
    """The dask executor's LocalCluster workers are the sweep's children too: they exit with it."""
    pytest.importorskip("dask.distributed")
    path = tmp_path / "s.yaml"
    path.write_text(SWEEP)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "taichi_ads",
            "sweep",
            str(path),
            "--out",
            str(tmp_path / "out"),
            "--workers",
            "2",
            "--executor",
            "dask",
            "--batch",
            "off",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=REPO,
    )
    try:
        workers = busy_workers_of(proc.pid, 2)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert gone_within(workers, 10), [p for p in workers if alive(p)]


def _spawned_workers(parents=None):
    """The processes running multiprocessing's spawn_main (whose parent is one of `parents`)."""
    out = subprocess.run(["pgrep", "-f", "spawn_main"], capture_output=True, text=True).stdout
    found = set()
    for p in map(int, out.split()):
        try:
            with open(f"/proc/{p}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except OSError:
            continue
        if parents is None or ppid in parents:
            found.add(p)
    return found


@pytest.mark.parametrize("attempt", range(3))
def test_kill_9_as_the_first_worker_appears_leaves_no_orphan(tmp_path, attempt):
    """Issue 26, item 8: a worker read its parent's PID at start-up, which after an early kill -9 was 1,
    so the orphans finished the queue into the sweep directory without its lock and then idled."""
    path = tmp_path / "s.yaml"
    path.write_text(SWEEP)
    before = _spawned_workers()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "taichi_ads",
            "sweep",
            str(path),
            "--out",
            str(tmp_path / "out"),
            "--workers",
            "2",
            "--batch",
            "off",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=REPO,
    )
    t0 = time.time()
    mine = set()
    while not mine:
        assert time.time() - t0 < 120 and proc.poll() is None, "no worker ever appeared"
        mine = set(workers_of(proc.pid))
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    time.sleep(1.0)  # a second worker may still have been starting
    orphans = (_spawned_workers({1, proc.pid}) - before) | mine  # reparented to init: ours (other tests' have a parent)
    assert gone_within(orphans, 15), [p for p in orphans if alive(p)]
