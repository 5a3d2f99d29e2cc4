"""A level's drivable area: its ways buffered, unioned and cleaned, in tiles where the map is large.

GEOS's union, buffer and topology-preserving simplify grow faster than linearly on one polygon
with thousands of holes (a city's street grid): 2,974 km of road took 40 s here, 7 s in tiles.
The cleaning (a closing and an opening by `CLEAN_M`, a simplify by `SIMPLIFY_M`) only looks a few
centimetres around each point, so a level wider than `AREA_TILE_M` is cleaned tile by tile, each
tile with a margin of `TILE_MARGIN_M` of its neighbours' roads, clipped to the tile and the tiles
unioned. A level that fits in one tile is cleaned whole, exactly as before. Tiles run on threads:
shapely releases the GIL inside GEOS. Imports numpy, shapely and `scenario.{mesh, routing}`.
"""

from __future__ import annotations

import os
from collections import Counter
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import shapely

from .mesh import CLEAN_M, MIN_HOLE_M2, SIMPLIFY_M, oriented_without_small_holes
from .routing import WayIndex

AREA_TILE_M = 5000.0  # levels wider or taller than this are cleaned in square tiles this size [m]
TILE_MARGIN_M = 1.0  # each tile sees its neighbours' roads this far past its edge (cleaning reaches 0.2 m) [m]


def buffer_ways(index: WayIndex, ways) -> list:
    """Each way buffered by half its width with flat caps, plus a disc at each end it shares with
    another way, so ways meeting at an angle join round (mesh.buffer_road assumes one polyline
    per road, so its flat caps would leave a notch at every OSM way joint)."""
    ways = list(ways)
    if not ways:
        return []
    node_count = Counter(int(n) for w in index.ways for n in np.unique(w.node_ids))
    half = np.array([0.5 * index.ways[w].width_m for w in ways])
    lines = np.array([index.lines[w] for w in ways], dtype=object)
    polys = list(shapely.buffer(lines, half, cap_style="flat", join_style="round", quad_segs=8))
    for w, r in zip(ways, half):
        way = index.ways[w]
        for k in (0, len(way.node_ids) - 1):
            if node_count[int(way.node_ids[k])] > 1:
                polys.append(shapely.buffer(shapely.points(way.xy[k]), r, quad_segs=8))
    return polys


def _cleaned(polys, clean_m: float, simplify_m: float):
    """Union, close (seal notches) and open (trim slivers) by clean_m, simplify."""
    g = shapely.union_all(polys)
    g = g.buffer(clean_m, join_style="mitre").buffer(-clean_m, join_style="mitre")
    g = g.buffer(-clean_m, join_style="mitre").buffer(clean_m, join_style="mitre")
    return g.simplify(simplify_m, preserve_topology=True)


def _cleaned_in_tiles(polys: np.ndarray, clean_m: float, simplify_m: float, tile_m: float):
    """`_cleaned` per square tile of tile_m (from the lower-left corner of the footprints), each on
    its footprints clipped to the tile plus TILE_MARGIN_M, clipped to the tile; the tiles unioned."""
    x0, y0, x1, y1 = shapely.total_bounds(polys)
    nx, ny = max(1, int(np.ceil((x1 - x0) / tile_m))), max(1, int(np.ceil((y1 - y0) / tile_m)))
    tiles = [(x0 + i * tile_m, y0 + j * tile_m) for j in range(ny) for i in range(nx)]
    tree = shapely.STRtree(polys)

    def tile(corner):
        tx, ty = corner
        near = shapely.box(
            tx - TILE_MARGIN_M, ty - TILE_MARGIN_M, tx + tile_m + TILE_MARGIN_M, ty + tile_m + TILE_MARGIN_M
        )
        idx = tree.query(near, predicate="intersects")
        if len(idx) == 0:
            return None
        g = _cleaned(shapely.intersection(polys[np.sort(idx)], near), clean_m, simplify_m)
        return shapely.intersection(g, shapely.box(tx, ty, tx + tile_m, ty + tile_m))

    threads = max(1, min(len(tiles), len(os.sched_getaffinity(0))))
    with ThreadPoolExecutor(threads) as pool:
        pieces = [g for g in pool.map(tile, tiles) if g is not None and not g.is_empty]
    return shapely.union_all(pieces)


def clean_area(
    polys,
    clean_m: float = CLEAN_M,
    simplify_m: float = SIMPLIFY_M,
    min_hole_m2: float = MIN_HOLE_M2,
    tile_m: float = AREA_TILE_M,
):
    """mesh.drivable_area on ready-made footprints: union, close (seal notches) and open (trim
    slivers) by clean_m, simplify, drop tiny holes, orient rings with the road on the left."""
    polys = np.asarray(polys, dtype=object)
    x0, y0, x1, y1 = shapely.total_bounds(polys)
    if max(x1 - x0, y1 - y0) > tile_m:
        g = _cleaned_in_tiles(polys, clean_m, simplify_m, tile_m)
    else:
        g = _cleaned(polys, clean_m, simplify_m)
    return oriented_without_small_holes(g, min_hole_m2)


__all__ = ["AREA_TILE_M", "buffer_ways", "clean_area"]
