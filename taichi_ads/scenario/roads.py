"""Road data between reading a map and building its surface: projected ways with widths and levels.

The OSM reader (`osm.py`) produces a `RoadMap`; the city builder (`city.py`) turns it into a
`Scenario`. Plain dataclasses over NumPy arrays; no Taichi, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .speed_limits import class_limit_mps


@dataclass(frozen=True)
class Way:
    """One drivable OSM way, projected to the scenario's local metric frame."""

    id: int  # OSM way id
    name: str  # the `name` tag, else `ref`, else ""
    highway: str  # the `highway` class, e.g. "residential", "motorway_link"
    node_ids: np.ndarray  # (n,) i64 OSM node ids along the way
    xy: np.ndarray  # (n, 2) f64 projected node positions, east and north [m]
    width_m: float  # carriageway width [m]
    width_rule: str  # which rule gave the width: "width", "lanes", "class_default"
    layer: int  # the `layer` tag (bridge without a layer: 1, tunnel: -1), else 0
    bridge: bool
    tunnel: bool
    oneway: bool
    maxspeed_mps: float | None = None  # the `maxspeed` tag [m/s], None where it gives no number

    @property
    def speed_limit_mps(self) -> float:
        """`maxspeed`, else its class's default (`speed_limits.CLASS_LIMIT_KMH`) [m/s]."""
        return self.maxspeed_mps if self.maxspeed_mps is not None else class_limit_mps(self.highway)


@dataclass(frozen=True)
class Building:
    """A building footprint, for 3D exports only (cars ignore buildings)."""

    id: int
    xy: np.ndarray  # (n, 2) f64 outer ring [m]
    height_m: float  # `height`, else `building:levels` x 3 m, else a default
    height_rule: str


@dataclass(frozen=True)
class RoadMap:
    """Every drivable way of an extract, in a local transverse Mercator frame about `origin`."""

    source: str  # file the data came from
    origin_lat: float  # latitude of the frame's origin [deg]
    origin_lon: float  # longitude of the frame's origin [deg]
    ways: list[Way]
    buildings: list[Building] = field(default_factory=list)
    bounds_latlon: tuple[float, float, float, float] | None = None  # south, west, north, east [deg]
    # OSM turn restrictions (type=restriction): (kind, from way id, via node id, to way id), kind as
    # tagged (no_left_turn, only_straight_on, ...); random routes keep to them
    restrictions: list = field(default_factory=list)
