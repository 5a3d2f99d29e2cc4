"""Plateaus: runs sharing a best max fitness, or whose best cars stopped at one place, are flagged with
where that is along the route. Synthetic run directories on the built-in town with hand-made recordings
whose stop positions are known by construction."""

import csv

import numpy as np
import pytest

from taichi_ads.analysis import analyze, plateaus
from taichi_ads.analysis.places import route_places
from taichi_ads.files import recordings
from taichi_ads.scenario.spawns import point_at
from taichi_ads.scenario.store import load_scenario

from .test_analysis import write_run


def test_clusters_flag_values_within_5_cm_and_not_farther():
    assert plateaus.clusters([618.03, 400.0, 618.05, 618.07, 618.5], 0.05) == [[0, 2, 3]]
    assert plateaus.clusters([100.0, 100.06], 0.05) == []
    # a chain of small steps does not join values further apart than the tolerance
    assert plateaus.clusters([0.0, 0.04, 0.08, 0.12], 0.05) == [[0, 1], [2, 3]]
    assert plateaus.clusters([1.0, float("nan"), 1.0], 0.05) == [[0, 2]]


def record_stop(run_dir, generation, s_end, fitness, heading_flip=False, off_m=0.0):
    """A one-car recording of `generation` starting at town's spawn and ending on the route at s_end."""
    sc = load_scenario("town")
    start = sc.spawns[0]
    end, k = point_at(sc, s_end)
    a, vec, _ = sc.route_segments
    normal = np.array([-vec[k, 1], vec[k, 0]]) / np.hypot(vec[k, 0], vec[k, 1])
    xy = end[:2] + off_m * normal
    heading = start[3] + (np.pi if heading_flip else 0.0)
    poses = np.array([[[start[0], start[1], 0.0, heading, 0.0], [xy[0], xy[1], 0.0, heading, 0.0]]], np.float32)
    rec = recordings.Recording(
        generation=generation,
        dt_s=0.02,
        genome=np.zeros(1, np.int32),
        rank=np.zeros(1, np.int32),
        fitness=np.array([fitness], np.float32),
        end=np.array([1], np.int8),
        steps=np.array([1], np.int32),
        poses=poses,
    )
    rec.save(run_dir)


BEST = {
    ("elitist", 1): 618.02,
    ("elitist", 2): 618.04,
    ("elitist", 3): 618.03,
    ("tournament", 1): 618.03,
    ("tournament", 2): 500.0,
    ("tournament", 3): 560.0,
}
STOP = {
    ("elitist", 1): 612.0,
    ("elitist", 2): 612.4,
    ("elitist", 3): 611.8,
    ("tournament", 1): 612.2,
    ("tournament", 2): 300.0,
    ("tournament", 3): 420.0,
}


@pytest.fixture(scope="module")
def stuck(tmp_path_factory):
    root = tmp_path_factory.mktemp("stuck")
    for (sel, seed), best in BEST.items():
        d = write_run(root, sel, seed, {"selection": sel}, best, 0.1 * seed, distinct=seed)
        record_stop(d, 1, STOP[(sel, seed)], best)  # generation 1 is every synthetic run's best
    return root, analyze(root)


def test_shared_max_is_flagged_with_its_runs_and_place(stuck):
    root, out = stuck
    report = (out / "report.md").read_text()
    sc = load_scenario("town")
    where = route_places(sc, "town").describe(float(np.median([612.0, 612.4, 611.8, 612.2])))
    line = next(ln for ln in report.splitlines() if "share a best max fitness" in ln)
    assert "4 of 6 runs share a best max fitness of 618.03" in line and "spread 0.020" in line
    assert "elitist s1, elitist s2, elitist s3, tournament s1" in line
    assert "Every seed of `elitist` is in this group" in line
    assert where.split(";")[0] in line and "on North Street" in line  # 612 m of town's ring is North Street
    assert "tournament s2" not in line  # 500 and 560 are not on it


def test_table_marks_configurations_with_seeds_on_the_plateau(stuck):
    root, out = stuck
    md = (out / "table.md").read_text()
    assert "618.0 [618.0, 618.0] † 3/3" in md  # a zero-width CI, now marked as the wall it is
    row = next(ln for ln in md.splitlines() if ln.startswith("| tournament |"))
    assert "† 1/3" in row


def test_runs_csv_gives_where_each_best_car_stopped(stuck):
    root, out = stuck
    with open(out / "runs.csv", newline="") as f:
        rows = {(r["name"], int(r["seed"])): float(r["best_stop_route_m"]) for r in csv.DictReader(f)}
    for key, s in STOP.items():
        assert rows[key] == pytest.approx(s, abs=0.05)  # recordings are quantised to 1 cm


def test_stop_figure_is_drawn(stuck):
    import matplotlib.image as mpimg

    root, out = stuck
    img = mpimg.imread(out / "route_stops_town.png")
    assert img.shape[0] > 300 and img.std() > 0.01
    assert "](route_stops_town.png)" in (out / "report.md").read_text()


def test_no_plateau_when_values_differ_by_more_than_the_tolerance(tmp_path):
    for seed, best in ((1, 100.0), (2, 100.06), (3, 200.0)):
        d = write_run(tmp_path, "a", seed, {}, best, 0.1, distinct=1)
        record_stop(d, 1, 100.0 * seed, best)
    report = (analyze(tmp_path) / "report.md").read_text()
    assert "None found: no two runs share a best max fitness and no two best cars stopped at the same place" in report
    assert "†" not in (tmp_path / "analysis" / "table.md").read_text()


def test_runs_stopping_together_with_different_max_are_flagged_and_leaving_the_route_is_said(tmp_path):
    for seed, best in ((1, 300.0), (2, 340.0)):
        d = write_run(tmp_path, "a", seed, {}, best, 0.1, distinct=1)
        record_stop(d, 1, 450.0 + seed, best, off_m=30.0)
    report = (analyze(tmp_path) / "report.md").read_text()
    line = next(ln for ln in report.splitlines() if "2 of 2 runs" in ln)
    assert "the best car left the route at the same place" in line
    assert "ended 30 to 30 m off the route" in line


def test_a_scenario_changed_since_the_run_gives_no_positions(tmp_path):
    d = write_run(tmp_path, "a", 1, {}, 100.0, 0.1, distinct=1)
    record_stop(d, 1, 100.0, 100.0, heading_flip=True)  # the car started the other way round
    report = (analyze(tmp_path) / "report.md").read_text()
    assert "scenario `town` has changed since the run" in report
    assert not (tmp_path / "analysis" / "route_stops_town.png").exists()


def test_town_route_junctions_carry_the_road_names():
    sc = load_scenario("town")
    places = route_places(sc, "town")
    names = [n for _, n in places.junctions]
    assert "Church Street / Main Street" in names and "North Street / Station Road" in names
    assert all(0.0 <= s <= sc.route_length_m for s, _ in places.junctions)
    s, name = places.junctions[1]
    assert f"nearest route junction {name} at {s:.0f} m (here)" in places.describe(s)
    assert "road names from town.yaml" == places.names
