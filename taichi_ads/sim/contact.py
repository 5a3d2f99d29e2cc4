"""`ContactFields`: each car's wall contact, tested at the ray height, and the contacts it began.

A contact begins when a car that touched no wall in the last step touches one now; the count is the
`collisions` of bench and eval. Imports nothing of `sim/` but the fields it is handed.
"""

import taichi as ti

from ..config import RunConfig


@ti.data_oriented
class ContactFields:
    """Per car: walls touched this step, and contacts begun."""

    def __init__(self, cfg: RunConfig, n_cars: int):
        self.z_above_road_m = float(cfg.sensors.height_m)  # walls are tested at the ray height
        self.collisions = ti.field(ti.i32, shape=n_cars)  # (n_cars,) wall contacts begun [-]
        self.touching = ti.field(ti.i32, shape=n_cars)  # (n_cars,) 1 while in contact with a wall

    @ti.func
    def reset_car(self, i):
        self.collisions[i], self.touching[i] = 0, 0

    @ti.func
    def collide(self, i, track: ti.template(), v: ti.template(), px, py, ph, hold_back):
        """Whether car i's footprint overlaps a wall now; counts a contact begun. hold_back (bench's
        keep-driving mode): the wall puts the car back at its last pose (px, py, ph), stopped."""
        hit = track.rect_hits_wall(v.x[i], v.y[i], v.heading[i], v.half_len, v.half_wid, v.z[i] + self.z_above_road_m)
        if hit and self.touching[i] == 0:
            self.collisions[i] += 1
        self.touching[i] = ti.cast(hit, ti.i32)
        if hit and hold_back != 0:
            v.x[i], v.y[i], v.heading[i] = px, py, ph
            v.vx[i], v.vy[i], v.yaw_rate[i] = 0.0, 0.0, 0.0
        return hit
