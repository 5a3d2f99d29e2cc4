"""The any-city benchmark's rates (analysis/outcomes.py) on hand-made eval rows."""

import math

import numpy as np
import pytest

from taichi_ads.analysis.outcomes import episode_rates, markdown_table, mean_ci, outcome_cells


def _row(driver, scenario, end, fraction):
    return {
        "driver": driver,
        "scenario": scenario,
        "route": 0,
        "spawn": 0,
        "end": end,
        "route_fraction": fraction,
        "progress_m": 500.0 * fraction,
    }


def test_rates_count_each_end_and_cap_the_route_fraction():
    rows = [
        _row(0, "a", "route_end", 1.0),
        _row(0, "a", "collided", 0.2),
        _row(0, "a", "timed_out", 1.3),
        _row(0, "a", "stalled", 0.5),
    ]
    r = episode_rates(rows)
    assert r["success"] == 0.5  # the route's end, and a loop's lap (fraction >= 1) with a timeout
    assert (r["crash"], r["stalled"], r["timeout"], r["wrong_way"]) == (0.25, 0.25, 0.25, 0.0)
    assert r["route_fraction"] == pytest.approx((1.0 + 0.2 + 1.0 + 0.5) / 4)


def test_cells_average_over_runs_with_a_t_interval_and_flag_the_maps_cells():
    runs = []
    for seed, wins in enumerate((2, 2, 3)):
        rows = [_row(0, "city", "route_end" if k < wins else "collided", 1.0 if k < wins else 0.1) for k in range(4)]
        rows += [_row(0, "wall", "collided", 0.0)]
        rows += [_row("follower", "city", "route_end", 1.0)] * 4 + [_row("follower", "wall", "collided", 0.0)]
        runs.append(("maps-10", rows))
    cells = {c.test: c for c in outcome_cells(runs)}
    city = cells["city"]
    m, lo, hi = city.values["success"]
    assert city.n_runs == 3 and m == pytest.approx(7 / 12)
    assert (lo, hi) == pytest.approx(mean_ci([0.5, 0.5, 0.75])[1:])
    assert mean_ci([0.0, 1.0])[1:] == (0.0, 1.0)  # two seeds far apart: the interval is clipped to a share
    assert hi - m == pytest.approx(4.302653 * np.std([0.5, 0.5, 0.75], ddof=1) / math.sqrt(3), rel=1e-5)  # t(0.975, 2)
    assert not city.map_bound and city.follower["success"] == 1.0
    assert cells["wall"].map_bound  # every driver and the follower: 0 %
    text = markdown_table(list(cells.values()))
    assert "| maps-10 | city | 3 | 58 (" in text and "the map's" in text and "*follower (reference)*" in text
