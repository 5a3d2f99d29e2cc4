"""A level's area cleaned in tiles equals the area cleaned whole, within the simplify tolerance.

The whole-map cleaning is the reference (GEOS union, closing, opening and simplify on one piece);
the tiled one cuts street grids at tile edges that run through blocks, streets and junctions.
"""

from __future__ import annotations

import numpy as np
import shapely

from taichi_ads.scenario.level_area import buffer_ways, clean_area
from taichi_ads.scenario.mesh import SIMPLIFY_M, _polygons
from taichi_ads.scenario.osm import read_osm
from taichi_ads.scenario.routing import WayIndex
from tests.scenario.test_city import MapMaker


def holes(area) -> int:
    return sum(len(p.interiors) for p in _polygons(area))


def assert_same_area(tiled, whole, tile_m):
    assert tiled.is_valid and whole.is_valid
    assert len(_polygons(tiled)) == len(_polygons(whole)) and holes(tiled) == holes(whole)
    # each boundary lies within the simplify tolerance (plus rounding) of the other
    assert shapely.hausdorff_distance(tiled.boundary, whole.boundary) < 2 * SIMPLIFY_M
    # so the two differ by at most that strip along the boundary
    assert shapely.symmetric_difference(tiled, whole).area < 2 * SIMPLIFY_M * whole.boundary.length
    x0, y0, x1, y1 = whole.bounds
    assert max(x1 - x0, y1 - y0) > 2 * tile_m  # the tiled path really cut the map


def test_a_street_grid_cleaned_in_tiles_equals_it_cleaned_whole():
    """A 9 x 9 grid of streets 100 m apart at a slant, with diagonal avenues: the 170 m tiles cut
    streets lengthwise and across, at junctions and in blocks."""
    m = MapMaker()
    rot = np.array([[np.cos(0.3), -np.sin(0.3)], [np.sin(0.3), np.cos(0.3)]])
    for i in range(9):
        for j in range(8):
            m.way([rot @ (i * 100.0, j * 100.0), rot @ (i * 100.0, (j + 1) * 100.0)])
            m.way([rot @ (j * 100.0, i * 100.0), rot @ ((j + 1) * 100.0, i * 100.0)], width_m=12.0)
    for k in range(8):
        m.way([rot @ (k * 100.0, k * 100.0), rot @ ((k + 1) * 100.0, (k + 1) * 100.0)], width_m=6.0)
    index = WayIndex(m.roadmap())
    polys = buffer_ways(index, range(len(index.ways)))
    whole = clean_area(polys, tile_m=1e9)
    tiled = clean_area(polys, tile_m=170.0)
    assert holes(whole) == 8 * 8 + 8  # every block, and each diagonal block split in two
    assert_same_area(tiled, whole, 170.0)


def test_a_real_extract_cleaned_in_tiles_equals_it_cleaned_whole(shared_osm_dir):
    index = WayIndex(read_osm(shared_osm_dir / "austin_downtown.osm"))
    polys = buffer_ways(index, range(len(index.ways)))
    whole, tiled = clean_area(polys, tile_m=1e9), clean_area(polys, tile_m=400.0)
    assert holes(whole) > 50
    assert_same_area(tiled, whole, 400.0)
