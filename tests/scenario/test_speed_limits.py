"""Speed limits (issue 21): `maxspeed` and class defaults, the limit along a route, the observation
inputs, the time over the limit and the penalty, each against a hand reading."""

import dataclasses
import math

import numpy as np
import pytest
import shapely
import taichi as ti

from taichi_ads import config
from taichi_ads.errors import ConfigError
from taichi_ads.scenario.core import DEFAULT_LIMIT_MPS, Scenario
from taichi_ads.scenario.roads import Way
from taichi_ads.scenario.speed_limits import CLASS_LIMIT_KMH, parse_maxspeed, route_limits
from taichi_ads.sim.rollout import Rollout

from .. import sim_helpers as H


@pytest.mark.parametrize(
    "text, kmh",
    [
        ("30 mph", 30 * 1.609344),
        ("50", 50.0),
        ("50 km/h", 50.0),
        ("35mph", 35 * 1.609344),
        ("50;30", 50.0),
        ("walk", 7.0),
        ("DE:urban", 50.0),
        ("RU:living_street", 20.0),
        ("10 knots", 10 * 1.852),
        ("none", None),
        ("signals", None),
        ("unposted", None),
        ("0", None),
        ("fast", None),
        (None, None),
    ],
)
def test_maxspeed_values(text, kmh):
    got = parse_maxspeed(text)
    assert (got is None) if kmh is None else got == pytest.approx(kmh / 3.6, rel=1e-4)


def _way(i, xy, highway="residential", maxspeed=None):
    xy = np.asarray(xy, np.float64)
    return Way(
        id=i,
        name=f"w{i}",
        highway=highway,
        node_ids=np.arange(len(xy), dtype=np.int64) + 10 * i,
        xy=xy,
        width_m=8.0,
        width_rule="class_default",
        layer=0,
        bridge=False,
        tunnel=False,
        oneway=False,
        maxspeed_mps=maxspeed,
    )


def test_a_way_without_maxspeed_takes_its_class_default():
    assert _way(1, [[0, 0], [1, 0]], "primary").speed_limit_mps == pytest.approx(CLASS_LIMIT_KMH["primary"] / 3.6)
    assert _way(1, [[0, 0], [1, 0]], "track").speed_limit_mps == pytest.approx(DEFAULT_LIMIT_MPS)
    assert _way(1, [[0, 0], [1, 0]], "primary", maxspeed=11.0).speed_limit_mps == 11.0


class _Index:
    """The part of `routing.WayIndex` that route_limits reads."""

    def __init__(self, ways):
        self.ways = ways
        self.lines = [shapely.LineString(w.xy) for w in ways]
        self.tree = shapely.STRtree(self.lines)

    def nearest(self, xy):
        d = [ln.distance(shapely.Point(xy)) for ln in self.lines]
        return int(np.argmin(d)), min(d), 0.0


def test_route_limits_take_the_way_at_the_routes_height():
    # a street at z 0 along x; a bridge at z 6 over it from x 40 to 60; then a 30 km/h street on from x 100
    street = _way(0, [[0, 0], [100, 0]], maxspeed=50 / 3.6)
    bridge = _way(1, [[40, 0], [60, 0]], maxspeed=20 / 3.6)
    slow = _way(2, [[100, 0], [200, 0]], maxspeed=30 / 3.6)
    index = _Index([street, bridge, slow])
    z_of = lambda w, s: np.atleast_1d(np.full_like(np.asarray(s, float), 6.0 if w == 1 else 0.0))  # noqa: E731
    xs = np.arange(0.0, 201.0, 10.0)
    on_bridge = (xs > 40) & (xs < 60)
    route = np.stack([xs, np.zeros_like(xs), np.where(on_bridge, 6.0, 0.0)], 1)
    got = route_limits(index, z_of, route, closed=False) * 3.6
    mids = 0.5 * (xs[:-1] + xs[1:])
    mid_z = 0.5 * (route[:-1, 2] + route[1:, 2])
    want = np.where(mids > 100, 30.0, np.where(mid_z == 6.0, 20.0, 50.0))
    np.testing.assert_allclose(got, want)
    # the ground-level route under the bridge keeps the street's limit
    flat = route.copy()
    flat[:, 2] = 0.0
    np.testing.assert_allclose(route_limits(index, z_of, flat, closed=False)[mids < 100] * 3.6, 50.0)


def test_limits_persist_and_follow_the_route_they_belong_to():
    sc = H.ring()
    two = dataclasses.replace(
        sc,
        more_routes=((sc.route[::-1].copy(), True, sc.spawns[0]),),
        route_limits=(np.array([5.0, 6.0, 7.0, 8.0]), np.array([9.0, 10.0, 11.0, 12.0])),
    )
    back = Scenario.from_npz_bytes(two.to_npz_bytes())
    np.testing.assert_array_equal(back.limits_of(1), [9.0, 10.0, 11.0, 12.0])
    np.testing.assert_array_equal(back.with_route(1).limits_of(0), [9.0, 10.0, 11.0, 12.0])
    assert back.digest == two.digest != dataclasses.replace(two, route_limits=()).digest
    np.testing.assert_array_equal(sc.limits_of(0), [DEFAULT_LIMIT_MPS] * 4)  # no limits of its own
    with pytest.raises(ValueError, match="segments"):
        dataclasses.replace(sc, route_limits=(np.ones(3),))


def test_speed_limit_keys_are_checked_and_leave_older_configs_unchanged():
    old = H.cfg(navigator={"kind": "route"})
    assert H.cfg(navigator={"kind": "route", "speed_limit": True}).n_inputs == old.n_inputs + 2
    assert H.cfg(navigator={"kind": "route", "speed_limit": False}).digest() == old.digest()
    assert H.cfg(rules={"speeding": "ignore"}).digest() == H.cfg().digest()
    assert H.cfg(rules={"speeding": "penalty"}).digest() != H.cfg().digest()
    with pytest.raises(ConfigError, match="speeding"):
        config.resolve({"rules": {"speeding": "fine"}})


@ti.data_oriented
class SpeedProbe:
    """Cars held at given poses and speeds, scored `n_steps` times, then observed."""

    def __init__(self, ro: Rollout, poses: np.ndarray, speeds: np.ndarray, segments: np.ndarray):
        self.ro = ro
        n = len(poses)
        self.pose = ti.Vector.field(3, ti.f32, shape=n)  # (n,) x, y [m], heading [rad]
        self.speed = ti.field(ti.f32, shape=n)  # (n,) forward speed [m/s]
        self.seed_seg = ti.field(ti.i32, shape=n)  # (n,) the segment under the car
        self.pose.from_numpy(poses.astype(np.float32))
        self.speed.from_numpy(speeds.astype(np.float32))
        self.seed_seg.from_numpy(segments.astype(np.int32))
        self.out = ti.field(ti.f32, shape=(n, ro.policy.n_inputs))

    @ti.kernel
    def _run(self, n_steps: ti.i32, dt: ti.f32):
        ro = self.ro
        for i in self.pose:
            p = self.pose[i]
            ro.vehicles.place(i, p[0], p[1], 0.0, p[2])
            ro.vehicles.vx[i] = self.speed[i]
            ro.fitness_fields.reset_car(ro.track, i, p[0], p[1], self.seed_seg[i])
            for _ in range(n_steps):
                ro.fitness_fields.update(ro.track, i, p[0], p[1])
                ro.fitness_fields.score_speed(ro.track, i, ro.vehicles.vx[i], dt)
            ro.observer.observe(i, ro.track, ro.vehicles, ro.sensors, ro.fitness_fields, ro.policy)
            for k in range(ro.policy.n_inputs):
                self.out[i, k] = ro.policy.act_a[i, k]

    def run(self, n_steps: int, dt: float):
        self._run(n_steps, dt)
        f = self.ro.fitness_fields
        return self.out.to_numpy(), f.over_steps.to_numpy(), f.fitness.to_numpy()


@pytest.mark.parametrize("speeding", ["ignore", "penalty"])
@pytest.mark.slow
def test_time_over_the_limit_penalty_and_inputs_by_hand(speeding):
    sc = H.ring()
    limits = np.array([8.0, 12.0, 16.0, 20.0])  # one per side of the ring
    sc = dataclasses.replace(sc, route_limits=(limits,))
    cfg = H.cfg(navigator={"kind": "route", "speed_limit": True}, rules={"speeding": speeding, "speeding_penalty": 3.0})
    half = 45.0
    side_mid = [(0.0, -half, 0.0), (half, 0.0, math.pi / 2), (0.0, half, math.pi), (-half, 0.0, -math.pi / 2)]
    poses, speeds, segs = [], [], []
    for side, pose in enumerate(side_mid):
        for vx in (limits[side] - 2.0, limits[side] + 4.0):
            poses.append(pose)
            speeds.append(vx)
            segs.append(side)
    poses, speeds, segs = np.array(poses), np.array(speeds), np.array(segs)
    n_steps, dt = 10, 0.02
    inputs, over, fitness = SpeedProbe(Rollout(cfg, sc, len(poses)), poses, speeds, segs).run(n_steps, dt)
    limit = limits[segs]
    np.testing.assert_array_equal(over, np.where(speeds > limit, n_steps, 0))
    excess = np.maximum(speeds - limit, 0.0) * dt * n_steps
    want = -3.0 * excess if speeding == "penalty" else np.zeros(len(poses))
    np.testing.assert_allclose(fitness, want, atol=1e-4)  # the car stands still: no progress
    at = cfg.n_inputs - 2
    np.testing.assert_allclose(inputs[:, at], limit / 30.0, rtol=1e-6)
    np.testing.assert_allclose(inputs[:, at + 1], (speeds - limit) / 30.0, atol=1e-6)


@pytest.mark.slow
def test_a_drive_counts_its_time_over_the_limit_as_its_logged_speeds_say():
    """A car flooring it down a straight 5 m/s road: the steps over the limit and the penalty equal a
    reading of the speeds it logged, step by step; the rule changes the fitness, not the drive."""
    from ..sim.test_rollout import constant_genomes, to_field

    sc = H.tilted_plane(grade=0.0)
    sc = dataclasses.replace(sc, route_limits=(np.array([5.0]),))
    got = {}
    for speeding in ("ignore", "penalty"):
        cfg = H.cfg(episode={"max_s": 6.0}, rules={"speeding": speeding, "speeding_penalty": 2.0})
        ro = Rollout(cfg, sc, 2, record=True)
        ro.run(to_field(constant_genomes(cfg, 2, steer=0.0, accel=0.8)), record=True)
        got[speeding] = (ro.episodes(), ro.recorded_poses([0])[0])
    (ign, poses), (pen, _) = got["ignore"], got["penalty"]
    steps = int(ign["steps"][0, 0])
    vx = poses[1 : steps + 1, 4]  # the speed after each step, as the score saw it
    assert 0 < ign["over_steps"][0, 0] == int((vx > np.float32(5.0)).sum()) < steps
    assert pen["over_steps"][0, 0] == ign["over_steps"][0, 0] and pen["progress_m"][0, 0] == ign["progress_m"][0, 0]
    excess = float(np.sum(np.maximum(vx.astype(np.float64) - 5.0, 0.0)) * 0.02)
    assert ign["fitness"][0, 0] == ign["progress_m"][0, 0]
    assert pen["fitness"][0, 0] == pytest.approx(ign["progress_m"][0, 0] - 2.0 * excess, abs=1e-2)
