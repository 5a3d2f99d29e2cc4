"""A bare extract's route from the command line (issue 26, item 7): `--set route.length_m=M` and the
random routes of issue 21, without writing a scenario file."""

import json

import pytest

from taichi_ads import cli, config
from taichi_ads.files.rundir import RunDir
from taichi_ads.scenario.store import load_scenario

from ..conftest import osm_dir

SMALL = ["--set", "population=10", "--set", "generations=1", "--set", "episode.max_s=4", "--quiet"]


@pytest.mark.slow
def test_random_routes_on_a_bare_extract(tmp_path, capsys):
    extract = osm_dir() / "tampa_heights.osm"
    out = tmp_path / "r"
    assert (
        cli.main(
            [
                "run",
                "--out",
                str(out),
                "--set",
                f"scenario={extract}",
                "--set",
                "route.random.count=3",
                "--set",
                "route.random.length_m=300",
                "--set",
                "route.random.seed=2",
                *SMALL,
            ]
        )
        == 0
    ), capsys.readouterr().err
    ref = RunDir(out).config().scenarios[0]
    assert ref.startswith(config.OSM_PREFIX)
    assert json.loads(ref[len(config.OSM_PREFIX) :]) == {
        "source": str(extract.resolve()),
        "route": {"random": {"count": 3, "length_m": 300, "seed": 2}},
    }
    assert config.scenario_label(ref) == "tampa_heights"
    sc = load_scenario(ref)
    assert sc.n_routes == 3 and sc.metadata["routes"]["seed"] == 2
    assert all(270.0 <= length <= 300.0 for length in sc.metadata["routes"]["length_m"])  # starting 8 m in
    episodes = (out / "history_by_episode.csv").read_text().splitlines()
    assert sorted({line.split(",")[2] for line in episodes[1:]}) == ["0", "1", "2"]  # one episode per route
    assert cli.main(["run", "--resume", str(out), "--set", "generations=2", "--quiet"]) == 0  # its config re-reads


def test_an_explored_loop_of_a_given_length_and_the_refusals(tmp_path, capsys):
    extract = osm_dir() / "tampa_heights.osm"
    cfg, _ = config.load(None, [f"scenario={extract}", "route.length_m=800"])
    sc = load_scenario(cfg.scenarios[0])
    plain = load_scenario(str(extract))
    assert sc.route_length_m != plain.route_length_m and 400.0 < sc.route_length_m < 1600.0
    assert cli.main(["run", "--out", str(tmp_path / "t"), "--set", "route.length_m=800", *SMALL]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "extract path" in err and "scenario file sets its own" in err
    assert (
        cli.main(
            [
                "run",
                "--out",
                str(tmp_path / "b"),
                "--set",
                f"scenario={extract}",
                "--set",
                "route.random.count=0",
                *SMALL,
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "count" in err and "Traceback" not in err
