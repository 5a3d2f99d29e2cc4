"""A full disk (issue 26, item 14): one line naming the file and "No space left on device", exit 2,
and the records as they were before the failed write, so the resume is the uninterrupted run."""

import csv
import errno
import os

import pytest

from taichi_ads import atomic, cli

SMALL = ["--set", "population=20", "--set", "episode.max_s=6", "--set", "checkpoint_every=1", "--quiet"]


def history(run_dir):
    with open(run_dir / "history.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]


@pytest.mark.slow
def test_a_full_disk_is_one_line_and_the_resume_is_the_uninterrupted_run(tmp_path, monkeypatch, capsys):
    whole = tmp_path / "whole"
    assert cli.main(["run", "--out", str(whole), "--set", "generations=6", *SMALL]) == 0
    capsys.readouterr()

    calls = {"n": 0}
    real_fsync = os.fsync

    def fsync_until_full(fd):
        calls["n"] += 1
        if calls["n"] > 12:  # the disk fills a few generations in
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_fsync(fd)

    part = tmp_path / "part"
    monkeypatch.setattr(atomic.os, "fsync", fsync_until_full)
    rc = cli.main(["run", "--out", str(part), "--set", "generations=6", *SMALL])
    monkeypatch.setattr(atomic.os, "fsync", real_fsync)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err[-1].startswith(f"taichi-ads: error: {part}") and "No space left on device" in err[-1]
    assert "Traceback" not in "\n".join(err) and not list(part.rglob("*.tmp"))
    assert 0 < len(history(part)) < 6  # what was written before the disk filled, consistently
    assert cli.main(["run", "--resume", str(part), "--quiet"]) == 0
    assert history(part) == history(whole)
