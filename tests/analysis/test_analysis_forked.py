"""The analysis' second core (`analysis.forked`): the same result, files and report with or without it."""

from __future__ import annotations

import os

import pytest

from taichi_ads import analysis
from taichi_ads.analysis import forked

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="no os.fork on this platform: the part runs here")


def test_a_forked_part_runs_in_a_child_and_returns_its_value(monkeypatch):
    monkeypatch.setattr(forked, "can_fork", lambda: True)
    here = os.getpid()
    part = forked.Forked(lambda: (os.getpid(), [1.5, "two"]))
    pid, value = part.result()
    assert pid != here and value == [1.5, "two"]


def test_a_failing_child_leaves_the_work_to_this_process(monkeypatch):
    monkeypatch.setattr(forked, "can_fork", lambda: True)
    here = os.getpid()

    def only_here():
        if os.getpid() != here:
            raise RuntimeError("the child fails")
        return "done here"

    assert forked.Forked(only_here).result() == "done here"
    with pytest.raises(ValueError, match="raised here"):  # an error of the part itself surfaces here
        forked.Forked(lambda: (_ for _ in ()).throw(ValueError("raised here"))).result()


def test_a_child_that_hangs_is_ended_and_its_part_done_here(monkeypatch):
    monkeypatch.setattr(forked, "can_fork", lambda: True)
    monkeypatch.setattr(forked, "CHILD_TIMEOUT_S", 1.0)
    import time

    here = os.getpid()

    def hangs_in_the_child():
        while os.getpid() != here:
            time.sleep(1)
        return "done here"

    part = forked.Forked(hangs_in_the_child)
    pid = part.pid
    assert part.result() == "done here"
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, 0)  # ended and reaped


def test_without_fork_the_part_runs_here(monkeypatch):
    monkeypatch.setattr(forked, "can_fork", lambda: False)
    assert forked.Forked(os.getpid).result() == os.getpid()


def test_close_ends_a_child_whose_result_is_not_wanted(monkeypatch):
    monkeypatch.setattr(forked, "can_fork", lambda: True)
    import time

    part = forked.Forked(lambda: time.sleep(60))
    pid = part.pid
    part.close()
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, 0)  # already reaped: no child left behind


def test_the_analysis_is_byte_identical_with_and_without_the_second_core(tmp_path, monkeypatch):
    from .test_analysis import write_run

    root = tmp_path / "sweep"
    for rate in (2, 4):
        for seed in (1, 2, 3):
            write_run(
                root,
                f"r{rate}",
                seed,
                {"mutation_rate": rate, "selection": "tournament"},
                100.0 + 10 * rate + seed,
                0.1 * seed,
                distinct=3 + rate,
            )
    files = {}
    for fork in (True, False):
        monkeypatch.setattr(forked, "can_fork", lambda fork=fork: fork)
        out = analysis.analyze(root, out=tmp_path / f"fork-{fork}")
        files[fork] = {p.name: p.read_bytes() for p in out.iterdir()}
    assert any(name.endswith(".png") for name in files[True]) and "report.md" in files[True]
    assert files[True] == files[False]
