"""`taichi-ads bench` explains itself: the scenario it drove, its collisions column and where the
command's wall time went, in parts that add up to no more than the wall. No timing asserts."""

import json
import os
import subprocess
import sys

import pytest

from taichi_ads.run.bench import WALL_PARTS, format_table

from ..conftest import REPO

# the keys `bench --json` gave before it explained itself: other tools read them
RESULT_KEYS = {
    "population",
    "episodes",
    "cars",
    "car_steps_per_s",
    "steps",
    "seconds",
    "rays",
    "layers",
    "collisions",
    "scenario",
    "threads",
}
MACHINE_KEYS = {"cpu", "cores", "threads", "arch", "python", "taichi", "platform"}


@pytest.fixture(scope="module")
def report():
    """One `bench --json` in its own process (so its start-up counts), two populations, few steps."""
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "taichi_ads",
            "bench",
            "--population",
            "2",
            "3",
            "--steps",
            "20",
            "--threads",
            "1",
            "--json",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "ENABLE_TAICHI_HEADER_PRINT": "0"},
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_json_keeps_every_key_it_had(report):
    assert set(report) >= {"results", "machine"}
    assert MACHINE_KEYS <= set(report["machine"])
    assert [r["population"] for r in report["results"]] == [2, 3]
    for r in report["results"]:
        assert RESULT_KEYS <= set(r)
        assert r["scenario"] == "town" and r["steps"] == 20


def test_json_names_the_scenario_and_the_keep_driving_mode(report):
    (s,) = report["scenarios"]
    assert s["ref"] == "town" and s["name"] == "town" and s["spawns"] == 1
    assert s["walls"] > 0 and s["route_m"] > 0
    assert report["mode"] == "keep_driving"
    assert "keep_driving" in report["collisions_note"] and "wall contacts" in report["collisions_note"]
    assert report["machine"]["device"]  # what Taichi ran on: here the CPU's model


def test_wall_parts_add_up_to_no_more_than_the_wall(report):
    w = report["wall"]
    assert w["from"] == "process start"  # its own process: Python's start-up is counted
    parts = [w[key] for key, _ in WALL_PARTS]
    assert all(p >= 0 for p in parts)
    timed = sum(w[key] for key, _ in WALL_PARTS if key != "other_s")
    assert timed <= w["wall_s"] + 1e-9
    assert sum(parts) == pytest.approx(w["wall_s"], rel=1e-9, abs=1e-9)
    assert w["measured_s"] == pytest.approx(sum(r["seconds"] for r in report["results"]))
    assert w["startup_s"] > 0 and w["taichi_start_s"] > 0 and w["compile_s"] > 0


def test_per_population_times_account_for_their_runs(report):
    for r in report["results"]:
        assert r["repeats"] >= 1 and r["warmup_steps"] == 20
        assert r["timed_s"] >= r["seconds"] * r["repeats"] - 1e-9  # best of the repeats
        assert 0 <= r["compile_s"] <= r["warmup_s"]
        assert r["setup_s"] > 0


def test_table_prints_the_scenario_the_collisions_note_and_the_wall(report):
    text = format_table(report)
    lines = text.splitlines()
    assert any(line.startswith("scenario town") and "wall segments" in line for line in lines)
    assert any(line.startswith("collisions:") and "keep_driving" in line for line in lines)
    (wall,) = [line for line in lines if line.startswith("wall ")]
    assert "measured" in wall and "compile" in wall and "set-up" in wall and "start-up" in wall
    assert f"{report['wall']['wall_s']:.2f} s" in wall


def test_table_of_an_old_report_still_prints():
    """A report without the new keys (an older --json saved by a tool) formats as before."""
    old = {
        "machine": {"cpu": "x", "cores": 2, "threads": 2, "arch": "cpu", "taichi": "1.7.4"},
        "results": [
            {
                "population": 2,
                "episodes": 1,
                "cars": 2,
                "steps": 20,
                "rays": 5,
                "seconds": 0.1,
                "car_steps_per_s": 400.0,
                "collisions": 0,
            }
        ],
    }
    assert len(format_table(old).splitlines()) == 3
