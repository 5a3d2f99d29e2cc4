"""The observation stage: the navigator's route inputs against a plain NumPy reading, on hand-made routes."""

import math

import numpy as np
import pytest
import taichi as ti

from taichi_ads import config
from taichi_ads.scenario.spawns import project_on_route
from taichi_ads.sim.observe import np_route_inputs
from taichi_ads.sim.rollout import Rollout

from .. import sim_helpers as H


@ti.data_oriented
class ObserveProbe:
    """Cars placed at given poses (projected onto the route from the spawn's segment), then observed."""

    def __init__(self, ro: Rollout, poses: np.ndarray, segments: np.ndarray):
        self.ro = ro
        n = len(poses)
        self.pose = ti.Vector.field(3, ti.f32, shape=n)  # (n,) x, y [m], heading [rad]
        self.seed_seg = ti.field(ti.i32, shape=n)  # (n,) a segment near the car, where the window search starts
        self.pose.from_numpy(poses.astype(np.float32))
        self.seed_seg.from_numpy(segments.astype(np.int32))
        self.out = ti.field(ti.f32, shape=(n, ro.policy.n_inputs))

    @ti.kernel
    def _run(self):
        ro = self.ro
        for i in self.pose:
            p = self.pose[i]
            ro.vehicles.place(i, p[0], p[1], 0.0, p[2])
            ro.fitness_fields.reset_car(ro.track, i, p[0], p[1], self.seed_seg[i])
            ro.fitness_fields.update(ro.track, i, p[0], p[1])
            ro.observer.observe(i, ro.track, ro.vehicles, ro.sensors, ro.fitness_fields, ro.policy)
            for k in range(ro.policy.n_inputs):
                self.out[i, k] = ro.policy.act_a[i, k]

    def run(self):
        self._run()
        return self.out.to_numpy(), self.ro.fitness_fields.s_now.to_numpy(), self.ro.fitness_fields.segment.to_numpy()


def _l_route(turn_left: bool):
    """An open path 100 m east, then 100 m north (left) or south (right): one 90-degree junction turn."""
    sc = H.tilted_plane(grade=0.0, length_m=300.0)
    y = 100.0 if turn_left else -100.0
    pts = [[x, 0.0, 0.0] for x in np.arange(0.0, 101.0, 10.0)] + [[100.0, yy, 0.0] for yy in np.linspace(0, y, 11)[1:]]
    import dataclasses

    return dataclasses.replace(sc, route=np.array(pts))


def _poses(sc, rng, n):
    """Car poses near the route: a route point, a lateral offset of up to 3 m, a heading error of up to 40 deg."""
    from taichi_ads.scenario.spawns import heading_at, point_at

    out, segs = [], []
    for s in rng.uniform(0.0, sc.route_length_m * (0.999 if sc.route_closed else 0.9), n):
        p, seg = point_at(sc, s)
        h = heading_at(sc, s)
        off = rng.uniform(-3.0, 3.0)
        out.append([p[0] - off * math.sin(h), p[1] + off * math.cos(h), h + math.radians(rng.uniform(-40, 40))])
        segs.append(seg)
    return np.array(out), np.array(segs)


@pytest.mark.parametrize("route", ["ring", "left", "right"])
@pytest.mark.slow
def test_route_inputs_match_the_numpy_reading(route):
    sc = {"ring": H.ring, "left": lambda: _l_route(True), "right": lambda: _l_route(False)}[route]()
    nav = {"kind": "route", "lookahead_m": [5.0, 20.0, 45.0], "offset_scale_m": 4.0}
    cfg = H.cfg(navigator=nav)
    assert cfg.n_inputs == cfg.sensors.count + 1 + 4
    poses, segs = _poses(sc, np.random.default_rng(7), 24)
    ro = Rollout(cfg, sc, len(poses))
    got, s_now, seg_now = ObserveProbe(ro, poses, segs).run()
    nav_in = got[:, cfg.sensors.count + 1 :]
    for i, (x, y, h) in enumerate(poses):
        k, s = project_on_route(sc, x, y)
        assert seg_now[i] == k and s_now[i] == pytest.approx(s, abs=1e-3)
        want = np_route_inputs(sc, x, y, h, s, k, nav["lookahead_m"], nav["offset_scale_m"])
        assert nav_in[i] == pytest.approx(want, abs=2e-5), i
    assert np.all(np.abs(nav_in) <= 1.0)


@pytest.mark.slow
def test_a_junction_turn_shows_in_the_far_bearing_first_and_with_its_sign():
    cfg = H.cfg(navigator={"kind": "route", "lookahead_m": [10.0, 70.0], "offset_scale_m": 0.0})
    assert cfg.n_inputs == cfg.sensors.count + 1 + 2
    for turn_left, sign in ((True, 1.0), (False, -1.0)):
        sc = _l_route(turn_left)
        poses = np.array([[50.0, 0.0, 0.0], [75.0, 0.0, 0.0]])  # heading east, 50 and 25 m before the turn
        ro = Rollout(cfg, sc, 2)
        got = ObserveProbe(ro, poses, np.array([5, 7])).run()[0][:, cfg.sensors.count + 1 :]
        assert got[0, 0] == pytest.approx(0.0, abs=1e-6)  # 10 m ahead is still straight
        # 70 m along the route from x = 50 is 20 m past the corner at (100, 0): (100, +-20)
        assert got[0, 1] == pytest.approx(sign * math.atan2(20.0, 50.0) / math.pi, abs=1e-5)
        assert sign * got[1, 1] > sign * got[0, 1] > 0.0  # nearer the turn, the far bearing swings further


def test_an_open_routes_lookahead_stops_at_its_end():
    sc = H.corridor(100.0)  # the route ends at x = 95
    cfg = H.cfg(navigator={"kind": "route", "lookahead_m": [50.0], "offset_scale_m": 0.0})
    ro = Rollout(cfg, sc, 1)
    got = ObserveProbe(ro, np.array([[80.0, 2.0, 0.0]]), np.array([5])).run()[0]
    assert got[0, -1] == pytest.approx(math.atan2(-2.0, 15.0) / math.pi, abs=1e-5)


def test_navigator_block_validates_and_old_booleans_still_read():
    assert config.resolve({"navigator": True}).navigator.kind == "turns"
    assert config.resolve({"navigator": False}).navigator.kind == "none"
    assert config.resolve({"navigator": True}).n_inputs == config.resolve({}).n_inputs + 3
    for bad, key in (
        ({"kind": "gps"}, "navigator.kind"),
        ({"lookahead_m": []}, "navigator.lookahead_m"),
        ({"lookahead_m": [0.5]}, "navigator.lookahead_m"),
        ({"offset_scale_m": -1}, "navigator.offset_scale_m"),
        ({"lookahead_m": list(range(1, 10))}, "navigator.lookahead_m"),
    ):
        with pytest.raises(config.ConfigError) as e:
            config.resolve({"navigator": bad})
        assert e.value.key == key
    assert config.load(config.CONFIG_DIR / "thesis.yaml")[0].navigator.kind == "none"  # the thesis's inputs
