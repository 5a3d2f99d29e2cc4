"""One writer per run directory, nothing the user made overwritten (issue 13, section 1), with real processes."""

import os
import signal
import subprocess
import sys
import time

import pytest

from taichi_ads import config
from taichi_ads.errors import ConfigError
from taichi_ads.files.rundir import LOCK_FILE, RunDir

from ..conftest import REPO

SLOW = ["--set", "population=20", "--set", "generations=100000", "--set", "episode.max_s=8", "--quiet"]


def start(*args):
    return subprocess.Popen(
        [sys.executable, "-m", "taichi_ads", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO
    )


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "taichi_ads", *args], capture_output=True, text=True, cwd=REPO, timeout=300
    )


def wait_for(path, timeout=120):
    t0 = time.time()
    while not path.exists():
        assert time.time() - t0 < timeout, f"{path} never appeared"
        time.sleep(0.2)


@pytest.mark.slow
def test_a_second_writer_is_refused_naming_the_first_and_a_killed_one_releases(tmp_path):
    out = tmp_path / "run"
    first = start("run", *SLOW, "--out", str(out))
    try:
        wait_for(out / "history.csv")
        second = run("run", "--set", "generations=2", "--quiet", "--out", str(out))
        assert second.returncode == 2 and f"(PID {first.pid})" in second.stderr, second.stderr
        resumed = run("run", "--resume", str(out), "--quiet")
        assert resumed.returncode == 2 and f"(PID {first.pid})" in resumed.stderr, resumed.stderr
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    # kill -9 released the lock: the run resumes (to its first checkpoint's generation and one more)
    done = RunDir(out).checkpoint().generation
    again = run("run", "--resume", str(out), "--set", f"generations={done + 1}", "--quiet")
    assert again.returncode == 0, again.stderr
    assert RunDir(out).checkpoint().generation == done + 1


@pytest.mark.slow
def test_a_second_sweep_into_the_same_directory_is_refused(tmp_path):
    sweep = tmp_path / "s.yaml"
    sweep.write_text(
        "name: lock\nbase: {population: 20, generations: 100000, episode: {max_s: 8}}\nruns:\n  - {name: a}\n"
    )
    out = tmp_path / "out"
    first = start("sweep", str(sweep), "--out", str(out), "--workers", "1")
    try:
        wait_for(out / "sweep.yaml")
        second = run("sweep", str(sweep), "--out", str(out), "--workers", "1")
        assert second.returncode == 2 and f"(PID {first.pid})" in second.stderr, second.stderr
    finally:
        first.send_signal(signal.SIGINT)  # Ctrl-C: the sweep checkpoints its run and stops
        first.wait(timeout=120)


def test_foreign_files_and_an_empty_out_are_refused(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "summary.json").write_text('{"mine": true}')  # a file of the user's, and no name.txt
    proc = run("run", "--set", "generations=1", "--out", str(mine))
    assert proc.returncode == 2 and "holds files taichi-ads did not write (summary.json)" in proc.stderr
    assert (mine / "summary.json").read_text() == '{"mine": true}'
    proc = run("run", "--out", "")
    assert proc.returncode == 2 and "--out: is empty" in proc.stderr


def test_a_start_killed_before_its_first_generation_may_start_again(tmp_path):
    cfg = config.resolve({"population": 4})
    d = tmp_path / "killed"
    RunDir.create(d, cfg, "x")
    RunDir(d).unlock()
    (d / ".config.yaml.abc123.tmp").write_text("half")  # a write killed midway
    RunDir.create(d, cfg, "x")  # only our own files there: fine, and the temp file is gone
    assert not (d / ".config.yaml.abc123.tmp").exists() and (d / LOCK_FILE).exists()


def test_a_users_own_name_and_config_are_not_taken_for_a_killed_start(tmp_path):
    """Issue 26, item 10: a folder holding the user's name.txt and config.yaml was written over, and a
    refused --out left a .lock behind."""
    d = tmp_path / "mine"
    d.mkdir()
    (d / "name.txt").write_text("my notes\n")
    (d / "config.yaml").write_text("my: config\n")
    with pytest.raises(ConfigError, match="did not write"):
        RunDir.create(d, config.resolve({"population": 4}), "x")
    assert (d / "name.txt").read_text() == "my notes\n" and (d / "config.yaml").read_text() == "my: config\n"
    assert sorted(p.name for p in d.iterdir()) == ["config.yaml", "name.txt"]  # no .lock left behind
    proc = run("run", "--set", "generations=1", "--quiet", "--out", str(d))
    assert proc.returncode == 2 and "did not write" in proc.stderr
    assert sorted(p.name for p in d.iterdir()) == ["config.yaml", "name.txt"]


def test_temp_files_of_killed_writes_go_from_recordings_and_analysis_too(tmp_path):
    """Issue 26, item 13: only the top level was cleaned."""
    from taichi_ads.files.rundir import lock_directory, unlock_directory

    d = tmp_path / "run"
    stale = [
        d / ".history.csv.a1.tmp",
        d / "recordings" / ".gen_000003.npz.b2.tmp",
        d / "analysis" / ".report.md.c3.tmp",
    ]
    for p in stale:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text("half")
    keep = d / "recordings" / "gen_000003.npz"
    keep.write_text("whole")
    lock_directory(d)
    try:
        assert not any(p.exists() for p in stale) and keep.exists()
    finally:
        unlock_directory(d)


def test_a_file_is_not_a_run_directory(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ConfigError, match="is a file"):
        RunDir.create(f, config.resolve({}), "x")


def test_an_interrupt_wrapped_by_python_mid_import_still_exits_130(monkeypatch, capsys):
    """A signal landing in a class body's __set_name__ surfaces as RuntimeError (the CI failure of stop 15)."""
    from taichi_ads import cli, interrupts

    def import_hit_by_sigterm(args):
        class Descriptor:
            def __set_name__(self, owner, name):
                interrupts.on_signal(signal.SIGTERM, None)

        class RunState:  # noqa: F841 - defining it is the point
            history = Descriptor()

    monkeypatch.setitem(cli.COMMANDS, "keys", import_hit_by_sigterm)
    monkeypatch.setattr(interrupts, "SEEN", [])
    assert cli.main(["keys"]) == 130
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("after_s", [0.4, 1.0, 2.0])
def test_an_interrupt_at_any_moment_of_the_start_exits_130(tmp_path, sig, after_s):
    """Ctrl-C or SIGTERM while Taichi and the libraries import (which swallowed it before) or just after."""
    proc = start("run", *SLOW, "--out", str(tmp_path / "r"))
    time.sleep(after_s)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err


@pytest.mark.slow
def test_resume_before_the_first_checkpoint_says_start_again(tmp_path):
    d = tmp_path / "early"
    RunDir.create(d, config.resolve({"population": 4}), "x")
    RunDir(d).unlock()
    proc = run("run", "--resume", str(d))
    assert proc.returncode == 2 and "start it again with: taichi-ads run" in proc.stderr
    again = run("run", str(d / "config.yaml"), "--set", "generations=1", "--quiet", "--out", str(d))
    assert again.returncode == 0, again.stderr


@pytest.mark.slow
def test_paths_that_cannot_be_written_are_one_line_and_exit_2(tmp_path):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    cases = [
        (["run", "--set", "generations=1", "--out", str(blocker / "run")], "cannot write here: Not a directory"),
        (["run", "--set", "generations=1", "--out", str(tmp_path / ("x" * 300))], "File name too long"),
        (["scenario", "build", str(blocker)], "afile"),  # a text file that is no scenario
    ]
    (tmp_path / "bin.dat").write_bytes(bytes(range(256)) * 8)
    cases.append((["scenario", "build", str(tmp_path / "bin.dat")], "is not UTF-8 text (byte 128)"))
    for args, says in cases:
        proc = run(*args)
        assert proc.returncode == 2 and says in proc.stderr and proc.stderr.count("\n") == 1, (args, proc.stderr)


def test_an_interrupt_caught_inside_a_string_exec_still_exits_130_under_python_m(tmp_path):
    """A KeyboardInterrupt leaving a string exec (how dataclasses build methods mid-import) made
    `python -m taichi_ads` die by SIGINT (-2) after printing "interrupted" (the CI failure of stop 27)."""
    (tmp_path / "exec_hit.py").write_text(
        "from taichi_ads import cli\n"
        "def hit(args):\n"
        "    exec('raise KeyboardInterrupt', {})\n"
        "cli.COMMANDS['keys'] = hit\n"
        "raise SystemExit(cli.main(['keys']))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-m", "exec_hit"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"},
    )
    assert proc.returncode == 130, (proc.returncode, proc.stderr[-2000:])
    assert "interrupted" in proc.stderr


@pytest.mark.parametrize("swallowed", [False, True])
def test_an_interrupt_while_the_command_line_imports_is_one_line_and_130(monkeypatch, capsys, swallowed):
    """Issue 26, item 16: SIGINT in the first tenth of a second landed while `cli` imported and printed
    Python's traceback. A real SIGINT is sent from inside the import of taichi_ads.cli; a library may
    also swallow it there."""
    import importlib.abc
    from taichi_ads import cli, entry, interrupts

    class SignalDuringImport(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name != "taichi_ads.cli":
                return None
            try:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.01)  # the handler runs here, in the import
            except KeyboardInterrupt:
                if not swallowed:
                    raise
            return None  # then import it as usual

    monkeypatch.delitem(sys.modules, "taichi_ads.cli")
    monkeypatch.setattr(sys, "meta_path", [SignalDuringImport(), *sys.meta_path])
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        assert entry.main() == 130
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        sys.modules["taichi_ads.cli"] = cli
        interrupts.SEEN.clear()
    err = capsys.readouterr().err
    assert err.strip() == "taichi-ads: interrupted"


@pytest.mark.slow
def test_eval_plot_replay_and_analyze_refuse_a_directory_a_run_is_writing(tmp_path):
    """Issue 26, item 11: they wrote into a directory a running run or sweep holds."""
    out = tmp_path / "busy"
    first = start("run", *SLOW, "--out", str(out))
    try:
        wait_for(out / "history.csv")
        for command in (["eval", str(out)], ["plot", str(out)], ["replay", str(out)], ["analyze", str(out)]):
            proc = run(*command)
            assert proc.returncode == 2 and f"(PID {first.pid})" in proc.stderr, (command, proc.stderr)
        elsewhere = run("eval", str(out), "--out", str(tmp_path / "e.csv"))
        assert elsewhere.returncode == 0, elsewhere.stderr  # reading a running run is fine; writing beside it is not
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=120)
    assert not (out / "eval.csv").exists() and not (out / "analysis").exists()


def test_no_command_takes_an_empty_out_for_the_current_directory(tmp_path, monkeypatch, capsys):
    """Issue 26, item 10: `scenario show --out ""` wrote a hidden .png into the current directory."""
    from taichi_ads import cli

    monkeypatch.chdir(tmp_path)
    for command in (
        ["scenario", "show", "town", "--out", ""],
        ["scenario", "check", "town", "--out", ""],
        ["analyze", str(tmp_path), "--out", ""],
        ["run", "--out", ""],
    ):
        assert cli.main(command) == 2, command
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--out" in err, (command, err)
    assert list(tmp_path.iterdir()) == []
