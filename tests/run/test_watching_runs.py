"""A finished run can be watched (issue 26, item 1): recommended configs record, the closing hint names
only commands that work on the run, and a resume may switch recording on."""

from pathlib import Path

import pytest

from taichi_ads import cli, config
from taichi_ads.files.rundir import RunDir

REPO = Path(__file__).resolve().parents[2]
SMALL = ["--set", "population=8", "--set", "episode.max_s=4", "--quiet"]


def test_the_recommended_configs_record():
    for name in ("city.yaml", "any_city.yaml", "default.yaml"):
        cfg, _ = config.load(REPO / "configs" / name)
        assert cfg.record_best and (cfg.record.every > 0 or cfg.record.generations), name


@pytest.mark.slow
def test_a_run_that_recorded_nothing_says_so_and_a_resume_can_switch_recording_on(tmp_path, capsys):
    out = tmp_path / "quiet"
    assert cli.main(["run", "--out", str(out), "--set", "generations=2", "--set", "record_best=false", *SMALL]) == 0
    hint = capsys.readouterr().err.splitlines()[-1]
    assert "taichi-ads plot" in hint and "replay" not in hint.split("(")[0] and "nothing to replay" in hint
    assert cli.main(["replay", str(out)]) == 2
    assert "--resume" in capsys.readouterr().err  # the refusal says how to record from now on

    assert (
        cli.main(
            [
                "run",
                "--resume",
                str(out),
                "--set",
                "generations=4",
                "--set",
                "record_best=true",
                "--set",
                "record.every=1",
                "--quiet",
            ]
        )
        == 0
    )
    hint = capsys.readouterr().err.splitlines()[-1]
    assert f"taichi-ads replay {out}" in hint
    assert RunDir(out).recorded() == [2, 3]  # from the resume on
    assert cli.main(["replay", str(out), "--out", str(tmp_path / "g3.png")]) == 0
    assert (tmp_path / "g3.png").stat().st_size > 0
    # and back off again: recording never changes the results, so the checkpoint still belongs
    assert (
        cli.main(["run", "--resume", str(out), "--set", "generations=5", "--set", "record_best=false", "--quiet"]) == 0
    )
    assert len(RunDir(out).history()) == 5


@pytest.mark.slow
def test_a_resume_still_refuses_a_change_of_results(tmp_path, capsys):
    out = tmp_path / "r"
    assert cli.main(["run", "--out", str(out), "--set", "generations=1", *SMALL]) == 0
    capsys.readouterr()
    assert cli.main(["run", "--resume", str(out), "--set", "mutation_rate=3"]) == 2
    err = capsys.readouterr().err
    assert "accepts only generations=, checkpoint_every=, record.* and record_best=" in err
