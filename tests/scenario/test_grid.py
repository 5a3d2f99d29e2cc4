"""`scenario.core.build_grid` (NumPy) against a plain Python reading of the same rule: every cell of
an item's box, for a segment only the cells it crosses (Liang-Barsky), each cell's items in order."""

from __future__ import annotations

import numpy as np
import pytest

from taichi_ads.scenario import store
from taichi_ads.scenario.core import build_grid


def _segment_meets_box(x0, y0, x1, y1, bx0, by0, bx1, by1) -> bool:
    t0, t1 = 0.0, 1.0
    dx, dy = x1 - x0, y1 - y0
    for p, q in ((-dx, x0 - bx0), (dx, bx1 - x0), (-dy, y0 - by0), (dy, by1 - y0)):
        if p == 0.0:
            if q < 0.0:
                return False
        else:
            r = q / p
            if p < 0.0:
                t0 = max(t0, r)
            else:
                t1 = min(t1, r)
            if t0 > t1:
                return False
    return True


def reference_grid(bounds, cell_m, item_boxes, segments=None):
    """(origin, nx, ny, start, items) by a loop over items and cells."""
    pad = cell_m * 0.5
    ox, oy = bounds[0] - pad, bounds[1] - pad
    nx = max(1, int(np.ceil((bounds[2] + pad - ox) / cell_m)))
    ny = max(1, int(np.ceil((bounds[3] + pad - oy) / cell_m)))
    cells = [[] for _ in range(nx * ny)]
    for n, (bx0, by0, bx1, by1) in enumerate(np.asarray(item_boxes, dtype=np.float64)):
        ix0 = min(max(int(np.floor((bx0 - ox) / cell_m)), 0), nx - 1)
        ix1 = min(max(int(np.floor((bx1 - ox) / cell_m)), 0), nx - 1)
        iy0 = min(max(int(np.floor((by0 - oy) / cell_m)), 0), ny - 1)
        iy1 = min(max(int(np.floor((by1 - oy) / cell_m)), 0), ny - 1)
        for iy in range(iy0, iy1 + 1):
            for ix in range(ix0, ix1 + 1):
                if segments is not None and (ix1 > ix0 or iy1 > iy0):
                    cx0, cy0 = ox + ix * cell_m, oy + iy * cell_m
                    if not _segment_meets_box(*segments[n], cx0, cy0, cx0 + cell_m, cy0 + cell_m):
                        continue
                cells[iy * nx + ix].append(n)
    start = np.concatenate([[0], np.cumsum([len(c) for c in cells])])
    return (ox, oy), nx, ny, start, np.array([i for c in cells for i in c], dtype=np.int64)


def assert_same(grid, ref):
    origin, nx, ny, start, items = ref
    assert grid.origin == origin and (grid.nx, grid.ny) == (nx, ny)
    assert grid.start.dtype == np.int32 and grid.items.dtype == np.int32
    np.testing.assert_array_equal(grid.start, start)
    np.testing.assert_array_equal(grid.items, items)


def _boxes(seg):
    return np.stack(
        [
            np.minimum(seg[:, 0], seg[:, 2]),
            np.minimum(seg[:, 1], seg[:, 3]),
            np.maximum(seg[:, 0], seg[:, 2]),
            np.maximum(seg[:, 1], seg[:, 3]),
        ],
        axis=1,
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_segments_and_boxes_index_as_the_loop_does(seed):
    rng = np.random.default_rng(seed)
    a = rng.uniform(-50.0, 150.0, (300, 2))
    b = a + rng.normal(0.0, 25.0, (300, 2))
    b[:40, 0] = a[:40, 0]  # vertical, horizontal and zero-length segments, and ones on cell lines
    b[40:80, 1] = a[40:80, 1]
    b[80:90] = a[80:90]
    bounds = (-60.0, -60.0, 160.0, 170.0)  # some segments run past it: clamped to the edge cells
    lines_at = np.array(bounds[:2]) - 5.0  # the 10 m grid's origin: half a cell outside the bounds
    a[90:130] = lines_at + 10.0 * np.round((a[90:130] - lines_at) / 10.0)  # on cell corners
    b[90:110, 0] = a[90:110, 0]  # along a cell line
    b[110:130] = a[110:130] + rng.choice([-10.0, 10.0], (20, 2))  # corner to corner, diagonally
    seg = np.concatenate([a, b], axis=1)
    for cell_m in (10.0, 7.3):
        assert_same(
            build_grid(bounds, cell_m, _boxes(seg), segments=seg),
            reference_grid(bounds, cell_m, _boxes(seg), segments=seg),
        )
        boxes = _boxes(seg) + np.array([-3.0, -3.0, 3.0, 3.0])  # boxes alone (faces, way-piece bands)
        assert_same(build_grid(bounds, cell_m, boxes), reference_grid(bounds, cell_m, boxes))


def test_no_items_give_empty_cells():
    grid = build_grid((0.0, 0.0, 30.0, 20.0), 10.0, np.zeros((0, 4)), segments=np.zeros((0, 4)))
    assert_same(grid, reference_grid((0.0, 0.0, 30.0, 20.0), 10.0, np.zeros((0, 4)), segments=np.zeros((0, 4))))
    assert grid.start[-1] == 0


def _scenario_grids_match(sc):
    w = sc.walls
    assert_same(sc.wall_grid, reference_grid(sc.bounds, sc.cell_m, _boxes(w[:, :4]), segments=w[:, :4]))
    tri = sc.vertices[sc.faces][:, :, :2]
    assert_same(
        sc.surface_grid,
        reference_grid(sc.bounds, sc.cell_m, np.concatenate([tri.min(axis=1), tri.max(axis=1)], axis=1)),
    )
    p = np.asarray(sc.way_pieces, dtype=np.float64).reshape(-1, 8)
    r = p[:, 6:7]
    assert_same(sc.way_piece_grid, reference_grid(sc.bounds, sc.cell_m, _boxes(p[:, :4]) + np.hstack([-r, -r, r, r])))


def test_town_grids_equal_the_loop():
    _scenario_grids_match(store.load_scenario("town"))


@pytest.mark.shared
def test_city_grids_equal_the_loop(shared_osm_dir, monkeypatch):
    monkeypatch.setenv("TAICHI_ADS_OSM_DIR", str(shared_osm_dir))
    _scenario_grids_match(store.load_scenario("tampa"))  # one-way pieces, 30,000 walls
