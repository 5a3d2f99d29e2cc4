"""Tiny hand-made Scenarios for the simulator tests, and an open-loop driver kernel.

Built straight from NumPy arrays so the sim tests never depend on the scenario builders.
"""

import numpy as np
import taichi as ti

from taichi_ads import config
from taichi_ads.scenario.core import Scenario


def rect_faces(x0, y0, x1, y1, z=lambda x, y: 0.0, start=0):
    """Two triangles covering an axis-aligned rectangle; z(x, y) gives vertex heights."""
    v = np.array([[x0, y0, z(x0, y0)], [x1, y0, z(x1, y0)], [x1, y1, z(x1, y1)], [x0, y1, z(x0, y1)]])
    f = np.array([[0, 1, 2], [0, 2, 3]]) + start
    return v, f


def corridor(length_m=100.0, half_width_m=4.0, end_wall=True, wall_z=(-1.0, 3.0)) -> Scenario:
    """A straight road along +x from x = -10 to `length_m`, walls at y = +-half_width, an end wall."""
    w = half_width_m
    walls = [[-10.0, -w, length_m, -w], [-10.0, w, length_m, w], [-10.0, -w, -10.0, w]]
    if end_wall:
        walls.append([length_m, -w, length_m, w])
    walls = np.array([s + list(wall_z) for s in walls])
    v, f = rect_faces(-10.0, -w, length_m, w)
    route = np.array([[x, 0.0, 0.0] for x in np.linspace(0.0, length_m - 5.0, 8)])
    return Scenario("corridor", walls, v, f.astype(np.int32), route, False, np.array([[0.0, 0.0, 0.0, 0.0]]))


def ring(half_m=45.0, half_width_m=5.0) -> Scenario:
    """A square ring road centred on the origin, driven counter-clockwise from (0, -half)."""
    o, i = half_m + half_width_m, half_m - half_width_m

    def square(h):
        c = [(-h, -h), (h, -h), (h, h), (-h, h)]
        return [[*c[k], *c[(k + 1) % 4], -1.0, 3.0] for k in range(4)]

    walls = np.array(square(o) + square(i))
    outer = [(-o, -o), (o, -o), (o, o), (-o, o)]
    inner = [(-i, -i), (i, -i), (i, i), (-i, i)]
    verts = np.array([[*p, 0.0] for p in outer + inner])
    faces = []
    for k in range(4):
        a, b = k, (k + 1) % 4
        faces += [[a, b, 4 + b], [a, 4 + b, 4 + a]]
    route = np.array(
        [[-half_m, -half_m, 0], [half_m, -half_m, 0], [half_m, half_m, 0], [-half_m, half_m, 0]], dtype=float
    )
    return Scenario("ring", walls, verts, np.array(faces, np.int32), route, True, np.array([[0.0, -half_m, 0.0, 0.0]]))


def tilted_plane(grade=0.05, length_m=600.0) -> Scenario:
    """A wall-less plane z = grade * x; the route runs up the slope along +x."""
    v, f = rect_faces(-20.0, -50.0, length_m, 50.0, z=lambda x, y: grade * x)
    route = np.array([[0.0, 0.0, 0.0], [length_m - 50.0, 0.0, grade * (length_m - 50.0)]])
    return Scenario("tilted", np.zeros((0, 6)), v, f.astype(np.int32), route, False, np.array([[0.0, 0.0, 0.0, 0.0]]))


def cfg(**over):
    """A resolved config from nested overrides, e.g. cfg(vehicle={"model": "kinematic"})."""
    base = {"population": 8}
    base.update(over)
    return config.resolve(base)


@ti.data_oriented
class OpenLoop:
    """Drives car 0 of a VehicleFields with constant commands over a track, logging every step."""

    COLS = ("x", "y", "z", "heading", "vx", "vy", "yaw_rate", "steer")

    def __init__(self, vehicles, track, max_steps: int):
        self.v = vehicles
        self.track = track
        self.log = ti.field(ti.f32, shape=(max_steps + 1, len(self.COLS)))  # (T + 1, 8) state per step

    @ti.func
    def _write(self, t):
        v = self.v
        vals = ti.static([v.x, v.y, v.z, v.heading, v.vx, v.vy, v.yaw_rate, v.steer])
        for c in ti.static(range(len(vals))):
            self.log[t, c] = vals[c][0]

    @ti.kernel
    def _drive(self, steer: ti.f32, accel: ti.f32, dt: ti.f32, n: ti.i32):
        for _ in range(1):
            self._write(0)
            for t in range(n):
                v = self.v
                v.integrate(0, steer, accel, dt, v.grade_sin(0))
                z, gx, gy = self.track.surface_height_and_grad(v.x[0], v.y[0], v.z[0])
                v.z[0], v.slope_x[0], v.slope_y[0] = z, gx, gy
                self._write(t + 1)

    def drive(self, steer: float, accel: float, dt: float, n: int) -> dict[str, np.ndarray]:
        self._drive(steer, accel, dt, n)
        log = self.log.to_numpy()[: n + 1]
        return {c: log[:, k] for k, c in enumerate(self.COLS)}
