"""Laps in the records (issue 26, item 3): max_route_fraction per generation, laps and the first lap
in summary.json and on the console, and the lap script on one run as on a sweep."""

import json
import math
import subprocess
import sys

import pytest

from taichi_ads import cli
from taichi_ads.files import records
from taichi_ads.files.rundir import RunDir

from ..conftest import REPO


def test_route_summary_by_hand():
    rows = [
        {"generation": 0, "max_route_fraction": 0.4},
        {"generation": 1, "max_route_fraction": float("nan")},
        {"generation": 2, "max_route_fraction": 1.0},
        {"generation": 3, "max_route_fraction": 2.25},
    ]
    assert records.route_summary(rows) == {"max_route_fraction": 2.25, "laps": 2, "first_lap_generation": 2}
    assert records.route_summary([{"generation": 0}]) == {
        "max_route_fraction": 0.0,
        "laps": 0,
        "first_lap_generation": None,
    }


@pytest.mark.slow
def test_a_run_that_laps_says_so_in_history_summary_and_console(tmp_path, capsys):
    out = tmp_path / "laps"
    # the reference driver laps the town's 992 m loop at up to 95 % of its 50 km/h limit
    assert (
        cli.main(
            [
                "run",
                "--out",
                str(out),
                "--set",
                "policy=follower",
                "--set",
                "population=10",
                "--set",
                "generations=1",
                "--set",
                "episode.max_s=150",
                "--quiet",
            ]
        )
        == 0
    )
    err = capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    history = RunDir(out).history()
    lap_m = 992.0
    assert history[0]["max_route_fraction"] == pytest.approx(summary["max_route_fraction"])
    assert 1.0 <= summary["max_route_fraction"] <= 150 * 13.9 / lap_m
    assert summary["laps"] == math.floor(summary["max_route_fraction"]) and summary["first_lap_generation"] == 0
    assert f"{summary['laps']} whole lap(s) or route(s) in one episode, the first in generation 0" in err
    lines = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / "city_laps.py"), str(out)], capture_output=True, text=True, cwd=REPO
    )
    assert lines.returncode == 0, lines.stderr
    row = next(line for line in lines.stdout.splitlines() if line.startswith("laps "))
    assert row.split()[2] == "0"  # first lap in generation 0


@pytest.mark.slow
def test_an_open_route_driven_to_its_end_is_a_whole_route(tmp_path, capsys):
    out = tmp_path / "open"
    assert (
        cli.main(
            [
                "run",
                "--out",
                str(out),
                "--set",
                "policy=follower",
                "--set",
                "population=10",
                "--set",
                "generations=1",
                "--set",
                "scenario=procedural:7",
                "--set",
                "episode.max_s=80",
                "--quiet",
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["max_route_fraction"] == 1.0 and summary["laps"] == 1 and summary["first_lap_generation"] == 0
