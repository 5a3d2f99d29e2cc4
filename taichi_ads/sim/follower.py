"""`Follower`: the reference driver, a path-tracking steering and speed controller (`policy: follower`).

It drives the same car, physics and sensors as a genome, reading only the route, so every eval table and
benchmark has a row that says what the map allows: a route the follower cannot complete is the map's
fault, not the drivers'.

Steering (Stanley's law, which tracks the route line itself where pure pursuit would cut a corner
by metres): at the route point P a front-axle length ahead of the car's projection, with route
heading theta, the wheel angle is (theta - heading) - atan(STANLEY_GAIN * e / (v + SOFT_SPEED_MPS)),
e the front axle's offset from P across the route (left positive), sent as a fraction of full lock.
Speed: the circle through the car, tangent to its heading, through the route point d metres ahead
(d in SPEED_LOOKAHEAD_M) has radius c / (2 |sin a|) for chord c and bearing a; the target speed is
sqrt(LATERAL_ACCEL_MPS2 * the smallest such radius), within [MIN_SPEED_MPS, MAX_SPEED_MPS], and at most
LIMIT_SHARE of the speed limit on the car's stretch of route (a reference driver keeps the law); the
pedal is SPEED_GAIN * (target - v), clipped to [-1, 1]. `np_follower_command` is the plain NumPy reading.
Imports `config` and `scenario.spawns`; route points come from the `Observer`.
"""

import math

import taichi as ti

from ..config import RunConfig

STANLEY_GAIN = 1.5  # steer per metre of cross-track offset, at SOFT_SPEED_MPS [rad / m]
SOFT_SPEED_MPS = 1.0  # keeps the cross-track term finite at standstill [m/s]
TANGENT_SPAN_M = 1.0  # the route heading is taken over +-this around P [m]
SPEED_LOOKAHEAD_M = (8.0, 16.0, 30.0)  # route points whose curvature sets the target speed [m ahead]
LATERAL_ACCEL_MPS2 = 2.0  # comfortable lateral acceleration in the bends [m/s^2]
MIN_SPEED_MPS = 2.5  # target speed bounds [m/s]
MAX_SPEED_MPS = 13.9  # 50 km/h
SPEED_GAIN = 1.0  # pedal per m/s of speed error [1 / (m/s)]
LIMIT_SHARE = 0.95  # the follower aims at most at this share of the speed limit [-]
_TINY = 1e-6


def np_follower_command(
    heading_error: float, offset_m: float, speed_points, vx: float, max_steer_rad: float, limit_mps: float = math.inf
) -> tuple[float, float]:
    """(steer, accelerate) in [-1, 1] from the route heading minus the car's [rad], the front axle's
    offset from the route (left positive) [m], the (bearing [rad], chord [m]) of each speed point, the
    forward speed and the speed limit [m/s]: the control law in NumPy."""
    delta = heading_error - math.atan2(STANLEY_GAIN * offset_m, vx + SOFT_SPEED_MPS)
    steer = min(max(delta / max_steer_rad, -1.0), 1.0)
    radius = math.inf
    for bearing, chord in speed_points:
        radius = min(radius, chord / (2.0 * abs(math.sin(bearing)) + _TINY))
    target = min(max(math.sqrt(LATERAL_ACCEL_MPS2 * radius), MIN_SPEED_MPS), MAX_SPEED_MPS, LIMIT_SHARE * limit_mps)
    return steer, min(max(SPEED_GAIN * (target - vx), -1.0), 1.0)


@ti.data_oriented
class Follower:
    """The reference driver's constants, baked into the kernels at construction."""

    def __init__(self, cfg: RunConfig):
        self.front_m = float(cfg.vehicle.cg_to_front_m)
        self.max_steer = math.radians(cfg.vehicle.max_steer_deg)

    @ti.func
    def _wrap(self, b):
        return b - 2.0 * math.pi * ti.floor((b + math.pi) / (2.0 * math.pi))

    @ti.func
    def act(self, i, tr: ti.template(), v: ti.template(), fit: ti.template(), observer: ti.template()):
        """(steer, accelerate) of car i in [-1, 1], from its pose and its projection on the route."""
        x, y, h, vx = v.x[i], v.y[i], v.heading[i], v.vx[i]
        seg, s, r = fit.segment[i], fit.s_now[i], fit.route[i]
        ax, ay = observer._route_point(tr, r, seg, s + self.front_m - TANGENT_SPAN_M)
        bx, by = observer._route_point(tr, r, seg, s + self.front_m + TANGENT_SPAN_M)
        tx, ty = bx - ax, by - ay
        tn = ti.max(ti.sqrt(tx * tx + ty * ty), _TINY)
        tx, ty = tx / tn, ty / tn
        fx, fy = x + self.front_m * ti.cos(h), y + self.front_m * ti.sin(h)
        offset = tx * (fy - 0.5 * (ay + by)) - ty * (fx - 0.5 * (ax + bx))
        delta = self._wrap(ti.atan2(ty, tx) - h) - ti.atan2(STANLEY_GAIN * offset, vx + SOFT_SPEED_MPS)
        steer = ti.min(ti.max(delta / self.max_steer, -1.0), 1.0)
        radius = ti.f32(1e30)
        for n in ti.static(range(len(SPEED_LOOKAHEAD_M))):
            px, py = observer._route_point(tr, r, seg, s + SPEED_LOOKAHEAD_M[n])
            chord = ti.sqrt((px - x) ** 2 + (py - y) ** 2)
            b = self._wrap(ti.atan2(py - y, px - x) - h)
            radius = ti.min(radius, chord / (2.0 * ti.abs(ti.sin(b)) + _TINY))
        target = ti.min(
            ti.max(ti.sqrt(LATERAL_ACCEL_MPS2 * radius), MIN_SPEED_MPS),
            MAX_SPEED_MPS,
            LIMIT_SHARE * tr.limit_of(r, seg),
        )
        accel = ti.min(ti.max(SPEED_GAIN * (target - vx), -1.0), 1.0)
        return steer, accel


def np_follower_inputs(sc, x: float, y: float, heading: float, s: float, front_m: float):
    """The follower's readings of the route for a car at (x, y, heading) projecting to arc length s:
    (route heading minus the car's [rad], front-axle offset [m], [(bearing [rad], chord [m])] per speed point)."""
    from ..scenario.spawns import point_at

    def wrap(b):
        return (b + math.pi) % (2.0 * math.pi) - math.pi

    a, _ = point_at(sc, s + front_m - TANGENT_SPAN_M)
    b, _ = point_at(sc, s + front_m + TANGENT_SPAN_M)
    t = (b[:2] - a[:2]) / max(math.hypot(*(b[:2] - a[:2])), _TINY)
    f = (x + front_m * math.cos(heading), y + front_m * math.sin(heading))
    mid = 0.5 * (a[:2] + b[:2])
    offset = t[0] * (f[1] - mid[1]) - t[1] * (f[0] - mid[0])
    points = []
    for d in SPEED_LOOKAHEAD_M:
        p, _ = point_at(sc, s + d)
        points.append((wrap(math.atan2(p[1] - y, p[0] - x) - heading), math.hypot(p[0] - x, p[1] - y)))
    return wrap(math.atan2(t[1], t[0]) - heading), offset, points


__all__ = ["Follower", "np_follower_command", "np_follower_inputs"]
