"""The reference driver (`policy: follower`): its kernel against the NumPy reading of its control law,
and that it completes the built-in maps' routes without touching a wall."""

import dataclasses
import math

import numpy as np
import pytest
import taichi as ti

from taichi_ads.scenario.spawns import project_on_route
from taichi_ads.scenario.store import load_scenario
from taichi_ads.sim.follower import np_follower_command, np_follower_inputs
from taichi_ads.sim.rollout import Rollout
from taichi_ads.ends import END_NAMES

from .. import sim_helpers as H
from .test_observe import _l_route, _poses


@ti.data_oriented
class FollowerProbe:
    """Cars placed at given poses and speeds, projected onto the route, then asked for their commands."""

    def __init__(self, ro: Rollout, poses: np.ndarray, speeds: np.ndarray, segments: np.ndarray):
        self.ro = ro
        n = len(poses)
        self.pose = ti.Vector.field(4, ti.f32, shape=n)  # (n,) x, y [m], heading [rad], vx [m/s]
        self.seed_seg = ti.field(ti.i32, shape=n)  # (n,) where the projection's window search starts
        self.pose.from_numpy(np.column_stack([poses, speeds]).astype(np.float32))
        self.seed_seg.from_numpy(segments.astype(np.int32))
        self.out = ti.Vector.field(2, ti.f32, shape=n)  # (n,) steer, accelerate [-1, 1]

    @ti.kernel
    def _run(self):
        ro = self.ro
        for i in self.pose:
            p = self.pose[i]
            ro.vehicles.place(i, p[0], p[1], 0.0, p[2])
            ro.vehicles.vx[i] = p[3]
            ro.fitness_fields.reset_car(ro.track, i, p[0], p[1], self.seed_seg[i])
            ro.fitness_fields.update(ro.track, i, p[0], p[1])
            steer, accel = ro.follower.act(i, ro.track, ro.vehicles, ro.fitness_fields, ro.observer)
            self.out[i] = ti.Vector([steer, accel])

    def run(self):
        self._run()
        return self.out.to_numpy(), self.ro.fitness_fields.s_now.to_numpy()


@pytest.mark.parametrize("route", ["ring", "left", "right"])
def test_follower_commands_match_the_numpy_reading(route):
    sc = {"ring": H.ring, "left": lambda: _l_route(True), "right": lambda: _l_route(False)}[route]()
    cfg = H.cfg(policy="follower")
    rng = np.random.default_rng(11)
    limits = rng.uniform(3.0, 20.0, len(sc.route_segments[2]))  # some below the curve's speed, some above
    sc = dataclasses.replace(sc, route_limits=(limits,))
    poses, segs = _poses(sc, rng, 24)
    speeds = rng.uniform(0.0, 15.0, len(poses))
    got, s_now = FollowerProbe(Rollout(cfg, sc, len(poses)), poses, speeds, segs).run()
    front = cfg.vehicle.cg_to_front_m
    saturated = 0
    for i, ((x, y, h), vx) in enumerate(zip(poses, speeds)):
        seg, s = project_on_route(sc, x, y)
        assert s_now[i] == pytest.approx(s, abs=1e-3)
        err, off, points = np_follower_inputs(sc, x, y, h, s, front)
        want = np_follower_command(err, off, points, vx, math.radians(cfg.vehicle.max_steer_deg), limits[seg])
        assert got[i] == pytest.approx(want, abs=2e-4), i
        saturated += abs(want[0]) == 1.0
    assert saturated < len(poses)  # the comparison reaches the unclipped law, not only full lock


def test_follower_law_by_hand():
    # on the line, heading along it: no steer; offset 1 m to the left at 0 m/s: steer right
    straight = [(0.0, 10.0)] * 3
    assert np_follower_command(0.0, 0.0, straight, 5.0, 0.6)[0] == 0.0
    steer, _ = np_follower_command(0.0, 0.2, straight, 0.0, 0.6)
    assert steer == pytest.approx(-math.atan2(1.5 * 0.2, 1.0) / 0.6)
    assert np_follower_command(0.0, 1.0, straight, 0.0, 0.6)[0] == -1.0  # past full lock: clipped
    # a straight road ahead: full speed target; a bend of radius 10 m ahead: sqrt(2 * 10) m/s
    assert np_follower_command(0.0, 0.0, straight, 13.9, 0.6)[1] == pytest.approx(0.0, abs=1e-6)
    bend = [(math.asin(c / 20.0), c) for c in (8.0, 16.0)]  # chord c to a circle of radius 10 m: sin a = c / 2R
    _, accel = np_follower_command(0.0, 0.0, bend, 0.0, 0.6)
    assert accel == 1.0
    _, accel = np_follower_command(0.0, 0.0, bend, math.sqrt(20.0) + 0.5, 0.6)
    assert accel == pytest.approx(-0.5, abs=1e-4)
    # a 10 m/s limit on the straight: it aims at 9.5 m/s, so at 9.0 m/s it presses 0.5
    assert np_follower_command(0.0, 0.0, straight, 9.0, 0.6, limit_mps=10.0)[1] == pytest.approx(0.5)


@pytest.mark.parametrize("name", ["town", "town_junctions"])
@pytest.mark.slow
def test_follower_laps_the_built_in_routes_without_a_collision(name):
    from taichi_ads.run.evaluate import evaluate
    from taichi_ads.sim.policy import genome_size

    cfg = H.cfg(policy="follower", episode={"max_s": 150.0})
    sc = load_scenario(name)
    rows = evaluate(cfg, np.zeros((1, genome_size(cfg.layer_sizes)), np.float32), [name], 4)
    for r in rows:
        assert r["collisions"] == 0 and r["end"] == "timed_out", r
        assert r["progress_m"] > sc.route_length_m  # a lap and more from every spawn
    assert set(END_NAMES) >= {r["end"] for r in rows}


HAIRPIN = """
name: hairpin
kind: roads
roads:
  - name: Out
    width_m: 8
    points: [[0, 0], [120, 0]]
  - name: Back
    width_m: 8
    points: [[120, 0], [20, 14]]
route:
  roads: [Out, Back]
  closed: false
spawn: auto
"""


@pytest.mark.slow
def test_scenario_check_command_exits_by_what_it_finds(tmp_path, capsys):
    from taichi_ads import cli

    out = tmp_path / "town-check.png"
    assert cli.main(["scenario", "check", "town", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "drivable: 1 of 1 route" in text and "follower   completes it" in text
    assert out.stat().st_size > 10_000
    hairpin = tmp_path / "hairpin.yaml"
    hairpin.write_text(HAIRPIN)
    assert cli.main(["scenario", "check", str(hairpin), "--out", str(tmp_path / "h.png")]) == 1
    text = capsys.readouterr().out
    assert "turn: " in text and "FAIL" in text and "drivable: 0 of 1 route" in text
    assert (tmp_path / "h.png").is_file()
    assert cli.main(["scenario", "check", "no-such-place"]) == 2
    assert cli.main(["scenario", "check", "town", "--out", str(tmp_path / "x.jpg")]) == 2
    assert not (tmp_path / "x.jpg").exists()
