"""`SensorFields`: each car's distance rays against the walls.

Rays start `origin_ahead_m` ahead of the car centre at height z + `height_m` and fan evenly from
-spread/2 (right) to +spread/2 (left) around the heading; one ray points straight ahead. Ray
directions are fixed offsets, kept in a small field, rotated by the heading each step. Imports only `config`;
the geometry comes from a `TrackFields` passed in.
"""

import math

import numpy as np
import taichi as ti

from ..config import RunConfig


def ray_offsets_rad(count: int, spread_deg: float) -> list[float]:
    """Ray angles relative to the heading, right to left (ccw positive)."""
    if count == 1:
        return [0.0]
    half = math.radians(spread_deg) / 2.0
    return [-half + k * 2.0 * half / (count - 1) for k in range(count)]


@ti.data_oriented
class SensorFields:
    """Hit distances per car and ray."""

    def __init__(self, cfg: RunConfig, n_cars: int, upload: bool = True):
        s = cfg.sensors
        self.n_cars = n_cars
        self.n_rays = s.count
        self.length_m = float(s.length_m)
        self.origin_ahead_m = float(s.origin_ahead_m)
        self.height_m = float(s.height_m)
        offs = ray_offsets_rad(s.count, s.spread_deg)
        self.ray_dir = ti.Vector.field(2, ti.f32, shape=self.n_rays)  # (n_rays,) cos, sin of each ray's offset
        self.distances = ti.field(ti.f32, shape=(n_cars, self.n_rays))  # (n_cars, n_rays) f32 hit distance [m]
        self._ray_dir = np.array([[math.cos(a), math.sin(a)] for a in offs], np.float32)
        if upload:  # else the owner calls upload() once all its fields exist (see TrackFields)
            self.upload()

    def upload(self) -> None:
        self.ray_dir.from_numpy(self._ray_dir)

    def state_dict(self) -> dict[str, np.ndarray]:
        return {"distances": self.distances.to_numpy()}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        self.distances.from_numpy(np.asarray(state["distances"], np.float32))

    @ti.func
    def cast(self, i, track: ti.template(), x, y, z, heading):
        """Fill distances[i, :] for a car at (x, y, z) facing `heading`."""
        ch, sh = ti.cos(heading), ti.sin(heading)
        ox, oy = x + self.origin_ahead_m * ch, y + self.origin_ahead_m * sh
        zr = z + self.height_m
        for k in range(self.n_rays):  # a loop, not unrolled: one ray cast to compile, not n_rays
            rc, rs = self.ray_dir[k][0], self.ray_dir[k][1]
            dx = ch * rc - sh * rs
            dy = sh * rc + ch * rs
            self.distances[i, k] = track.ray_distance(ox, oy, dx, dy, self.length_m, zr)
