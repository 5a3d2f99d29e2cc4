"""Figures: the fitness axis names the run's unit, curve bands stay inside the data, and the plotting and
analysis modules load without Taichi (and the replay's figures without SciPy)."""

import subprocess
import sys

import numpy as np
import pytest

from taichi_ads.analysis import figures, plots, resample

from ..conftest import REPO
from .test_analysis import write_run


@pytest.mark.parametrize(
    "overrides, unit",
    [
        ({"fitness": "route"}, "fitness [m of route progress]"),
        ({"fitness": "seed"}, "fitness [thesis waypoint score, unitless]"),
        ({"fitness_scale": "route_fraction"}, "fitness [fraction of the route driven, 1 = completed]"),
    ],
)
def test_plot_names_the_unit_of_the_runs_fitness_formula(tmp_path, monkeypatch, overrides, unit):
    run = write_run(tmp_path, "r", 1, overrides, 10.0, 0.1, distinct=1)
    seen = {}

    def keep(fig, out, tight=True):
        seen["ylabel"] = fig.axes[0].get_ylabel()
        return out

    monkeypatch.setattr(figures, "save", keep)
    plots.plot_fitness(run)
    assert seen["ylabel"] == unit


def test_pooled_fitness_kinds_say_both_units():
    assert figures.fitness_unit(["seed", "route"]) == (
        "mixed: route: m of route progress; seed: thesis waypoint score, unitless"
    )


def test_bootstrap_band_never_leaves_the_range_of_the_runs():
    rng = np.random.default_rng(3)
    runs = np.clip(rng.normal(0.5, 0.4, size=(3, 50)), 0.0, 1.0)  # a metric bounded to [0, 1]
    mean, lo, hi = resample.bootstrap_band(runs)
    assert np.all(lo >= runs.min(axis=0) - 1e-12) and np.all(hi <= runs.max(axis=0) + 1e-12)
    assert np.all(lo <= mean + 1e-12) and np.all(mean <= hi + 1e-12)
    # one column is the same bootstrap as a table cell
    assert (lo[7], hi[7]) == pytest.approx(resample.bootstrap_ci(runs[:, 7]))


def test_bootstrap_band_without_gaps_equals_the_nan_aware_band_bit_for_bit():
    """The fast path for runs of equal length gives the very values of the NaN-aware path."""
    runs = np.random.default_rng(5).normal(500.0, 120.0, size=(5, 40))
    mean, lo, hi = resample.bootstrap_band(runs)
    idx = resample._indices(5, resample.N_BOOT, resample.BOOT_SEED)
    want = np.nanpercentile(np.nanmean(runs[idx], axis=1), [2.5, 97.5], axis=0)
    assert np.array_equal(lo, want[0]) and np.array_equal(hi, want[1])
    gappy = runs.copy()
    gappy[0, -3:] = np.nan  # a shorter run: the NaN-aware path
    _, lo2, hi2 = resample.bootstrap_band(gappy)  # its full columns: the same values again
    assert np.array_equal(lo2[:-3], lo[:-3]) and np.array_equal(hi2[:-3], hi[:-3])
    assert not np.array_equal(lo2[-3:], lo[-3:])


def test_band_is_nan_with_one_run():
    mean, lo, hi = resample.bootstrap_band(np.arange(5.0)[None, :])
    assert np.array_equal(mean, np.arange(5.0)) and np.isnan(lo).all() and np.isnan(hi).all()


def test_analysis_and_plots_import_no_taichi_and_replay_figures_no_scipy():
    code = (
        "import sys; import taichi_ads.analysis.plots, taichi_ads.analysis.figures; "
        "assert 'scipy' not in sys.modules, 'scipy'; "
        "import taichi_ads.analysis.report, taichi_ads.analysis.places; "
        "assert not [m for m in sys.modules if m == 'taichi' or m.startswith('taichi.')], 'taichi'"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_stop_figure_labels_stay_whole_and_distinct():
    """Configuration names that differ only at the end (a 30-character cut made two rows read the
    same) wrap after underscores into lines that put the whole name back together."""
    names = [
        "selection-elitist_mutation_chance-30",
        "selection-elitist_mutation_chance-70",
        "TSim1",
        "wide_hidden_layers-2_selection-tournament_random",
        "no_underscore_" + "x" * 40,
    ]
    wrapped = [figures.wrap_label(n) for n in names]
    assert [w.replace("\n", "") for w in wrapped] == names
    assert len(set(wrapped)) == len(names)
    for w in wrapped:
        lines = w.split("\n")
        assert all(lines) and all(
            len(ln) <= 26 or "_" not in ln.rstrip("_") for ln in lines
        )  # only an unbreakable piece is longer


def test_plateau_labels_too_close_go_on_separate_levels():
    levels = figures.label_levels([265.0, 280.0, 500.0, 270.0, 600.0], gap=45.0)
    assert levels == [0, 1, 0, 2, 0]
    xs = [265.0, 280.0, 500.0, 270.0, 600.0]
    for a in range(len(xs)):
        for b in range(a):
            if levels[a] == levels[b]:
                assert abs(xs[a] - xs[b]) >= 45.0


def test_generalisation_tick_labels_never_overlap_under_long_names(tmp_path):
    """Issue 26, item 6: generalisation.png's x labels collided for long scenario names."""
    from taichi_ads.analysis import generalisation

    class Matrix:
        trained = ["procedural-1000-pool40 + tampa_routes + san_diego_routes", "maps-1"]
        tested = ["austin_downtown_test_routes", "greenville_downtown_routes", "procedural-1000-pool40", "tampa"]

        def cell(self, a, b):
            return 100.0, 90.0, 110.0, 2

    seen = {}

    def save(fig, out):
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        ax = fig.axes[0]
        for axis, labels in (("x", ax.get_xticklabels()), ("y", ax.get_yticklabels())):
            boxes = [t.get_window_extent(renderer) for t in labels]
            seen[axis] = [t.get_text().replace("\n", "") for t in labels]
            assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1 :]), axis
        return figures.save(fig, out)

    generalisation.figure(Matrix(), tmp_path / "g.png", save)
    assert seen["x"] == Matrix.tested  # whole names, only wrapped
    assert [s.replace(" +", " + ").replace("  ", " ") for s in seen["y"]] == Matrix.trained
