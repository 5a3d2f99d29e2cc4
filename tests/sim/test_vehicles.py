"""The vehicle integrator against answers worked out by hand (circle radius, ODE, terminal speed)."""

import math

import numpy as np
import pytest

from taichi_ads.sim.track import TrackFields
from taichi_ads.sim.vehicles import G_MPS2, VehicleFields

from .. import sim_helpers as H

FLAT = H.tilted_plane(0.0, length_m=2000.0)


def make(vehicle: dict, scenario=FLAT, n_steps=4000, **state):
    cfg = H.cfg(vehicle=vehicle)
    veh = VehicleFields(cfg, 1)
    veh.load_state_dict({k: np.array([v]) for k, v in state.items()})
    return cfg, OpenLoopCache.get(veh, scenario, n_steps)


class OpenLoopCache:
    tracks: dict = {}

    @classmethod
    def get(cls, veh, scenario, n_steps):
        key = id(scenario)
        if key not in cls.tracks:
            cls.tracks[key] = (scenario, TrackFields(scenario))
        return H.OpenLoop(veh, cls.tracks[key][1], n_steps)


def fit_circle(x, y):
    """Least-squares (Kasa) circle: returns the radius."""
    a = np.stack([x, y, np.ones_like(x)], 1)
    b = x * x + y * y
    c = np.linalg.lstsq(a, b, rcond=None)[0]
    return math.sqrt(c[2] + (c[0] / 2) ** 2 + (c[1] / 2) ** 2)


def test_kinematic_constant_steer_circle_radius_is_wheelbase_over_tan_delta():
    cfg, drv = make({"model": "kinematic", "drag_n_per_mps2": 0.0, "rolling_resistance": 0.0}, vx=4.0)
    log = drv.drive(steer=0.5, accel=0.0, dt=0.01, n=3000)
    delta = 0.5 * math.radians(cfg.vehicle.max_steer_deg)
    assert log["steer"][1] == pytest.approx(math.radians(cfg.vehicle.steer_rate_dps) * 0.01, rel=1e-5)
    assert log["steer"][-1] == pytest.approx(delta, rel=1e-6)
    r = fit_circle(log["x"][200:].astype(float), log["y"][200:].astype(float))
    assert r == pytest.approx(cfg.vehicle.wheelbase_m / math.tan(delta), rel=0.01)


@pytest.mark.parametrize("model", ["kinematic", "dynamic"])
def test_coasting_follows_the_drag_and_rolling_ode_and_stops_without_reversing(model):
    c, crr, m, v0, dt = 4.5, 0.05, 1500.0, 30.0, 0.02
    cfg, drv = make({"model": model, "drag_n_per_mps2": c, "rolling_resistance": crr, "mass_kg": m}, vx=v0)
    log = drv.drive(steer=0.0, accel=0.0, dt=dt, n=2000)
    a, b = crr * G_MPS2, c / m  # dv/dt = -a - b v^2
    k = math.sqrt(a * b)
    phi0 = math.atan(v0 * math.sqrt(b / a))
    t = np.arange(len(log["vx"])) * dt
    want = np.sqrt(a / b) * np.tan(np.clip(phi0 - k * t, 0.0, None))
    moving = want > 1.0
    np.testing.assert_allclose(log["vx"][moving], want[moving], rtol=0.01)
    t_stop = t[np.argmax(log["vx"] == 0.0)]
    assert t_stop == pytest.approx(phi0 / k, rel=0.01)
    assert log["vx"].min() == 0.0 and np.all(log["vx"][t >= t_stop] == 0.0)
    assert np.all(np.diff(log["x"]) >= 0.0)


def test_terminal_speed_balances_engine_force_with_resistance():
    f, c, crr, m = 2000.0, 2.0, 0.015, 500.0
    cfg, drv = make(
        {"model": "kinematic", "engine_force_n": f, "drag_n_per_mps2": c, "rolling_resistance": crr, "mass_kg": m}
    )
    log = drv.drive(steer=0.0, accel=1.0, dt=0.02, n=3000)
    v_t = math.sqrt((f - crr * m * G_MPS2) / c)
    assert log["vx"][-1] == pytest.approx(v_t, rel=0.01)
    assert log["vx"].max() <= v_t * 1.0001


def test_lateral_acceleration_never_exceeds_mu_g_in_a_hard_steer():
    mu = 0.9
    cfg, drv = make(
        {"model": "dynamic", "drag_n_per_mps2": 0.0, "rolling_resistance": 0.0, "mu": mu, "steer_rate_dps": 1000.0},
        vx=25.0,
    )
    dt = 0.01
    log = drv.drive(steer=1.0, accel=0.0, dt=dt, n=600)
    assert all(np.all(np.isfinite(v)) for v in log.values())
    h, vx, vy = (log[k].astype(float) for k in ("heading", "vx", "vy"))
    vel = np.stack([vx * np.cos(h) - vy * np.sin(h), vx * np.sin(h) + vy * np.cos(h)], 1)
    acc = np.diff(vel, axis=0) / dt
    mid = 0.5 * (vel[1:] + vel[:-1])
    lat = np.abs(acc[:, 0] * mid[:, 1] - acc[:, 1] * mid[:, 0]) / np.linalg.norm(mid, axis=1)
    assert lat.max() <= mu * G_MPS2 * 1.01
    assert lat.max() >= 0.8 * mu * G_MPS2  # the tyres really did saturate


@pytest.mark.parametrize("model", ["kinematic", "dynamic"])
def test_coasting_up_a_five_percent_grade_decelerates_by_g_sin_grade(model):
    grade = 0.05
    cfg, drv = make(
        {"model": model, "drag_n_per_mps2": 0.0, "rolling_resistance": 0.0},
        scenario=H.tilted_plane(grade),
        vx=20.0,
        slope_x=grade,
    )
    dt, n = 0.02, 150
    log = drv.drive(steer=0.0, accel=0.0, dt=dt, n=n)
    decel = (log["vx"][0] - log["vx"][-1]) / (n * dt)
    assert decel == pytest.approx(G_MPS2 * math.sin(math.atan(grade)), rel=0.01)
    assert log["z"][-1] == pytest.approx(grade * log["x"][-1], abs=1e-3)


def test_dynamic_model_at_rest_with_no_throttle_stays_at_rest():
    cfg, drv = make({"model": "dynamic"}, x=5.0, y=-3.0, heading=0.3)
    log = drv.drive(steer=1.0, accel=0.0, dt=0.02, n=500)
    for k in ("vx", "vy", "yaw_rate"):
        assert np.all(log[k] == 0.0), k
    assert np.all(log["x"] == np.float32(5.0)) and np.all(log["y"] == np.float32(-3.0))
    assert np.all(log["heading"] == np.float32(0.3))


def test_negative_accelerate_brakes_while_moving_then_reverses_to_the_cap():
    m, fb, fe, vrev, dt = 1500.0, 12000.0, 6000.0, 3.0, 0.01
    cfg, drv = make(
        {
            "model": "kinematic",
            "drag_n_per_mps2": 0.0,
            "rolling_resistance": 0.0,
            "mass_kg": m,
            "brake_force_n": fb,
            "engine_force_n": fe,
            "reverse_speed_mps": vrev,
        },
        vx=10.0,
    )
    log = drv.drive(steer=0.0, accel=-1.0, dt=dt, n=800)
    vx = log["vx"]
    assert (vx[0] - vx[1]) / dt == pytest.approx(fb / m, rel=1e-3)  # brake force, not the engine
    assert vx.min() >= -vrev - 1e-6
    assert vx[-1] == pytest.approx(-vrev)
    backward = np.flatnonzero(vx < 0.0)
    assert len(backward) and (vx[backward[0]] - vx[backward[0] - 1]) / dt >= -fe / m * 1.001


def test_negative_accelerate_from_rest_reverses_with_engine_force():
    m, fe = 1500.0, 6000.0
    cfg, drv = make(
        {"model": "dynamic", "drag_n_per_mps2": 0.0, "rolling_resistance": 0.0, "mass_kg": m, "engine_force_n": fe}
    )
    log = drv.drive(steer=0.0, accel=-0.5, dt=0.01, n=300)
    assert (log["vx"][1] - log["vx"][0]) / 0.01 == pytest.approx(-0.5 * fe / m, rel=1e-4)
    assert log["x"][-1] < 0.0 and log["vx"][-1] == pytest.approx(-cfg.vehicle.reverse_speed_mps)
