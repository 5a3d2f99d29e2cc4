"""Batched runs: many runs as one simulation, each run's records equal to the run made alone."""

import numpy as np
import pytest

from taichi_ads import config
from taichi_ads.files import recordings
from taichi_ads.files.rundir import RunDir
from taichi_ads.run.evolve import RunJob, evolve, evolve_batch

from .test_evolve import history_without_timing

BASE = {"population": 8, "episode": {"max_s": 6}, "record": {"every": 2, "cars": "top:2"}}
# every selection method with each mutation kind across the two shapes, and their own rates, seeds
# and lengths (a run that ends early sits out the batch's last generations)
RUNS = [
    ({"selection": "tournament", "mutation": "multiplicative", "seed": 1, "generations": 4}, 1),
    ({"selection": "elitist", "mutation": "gaussian", "seed": 2, "generations": 3, "mutation_rate": 9}, 1),
    ({"selection": "tournament_random", "mutation": "multiplicative", "seed": 3, "generations": 4}, 1),
    ({"selection": "roulette", "mutation": "gaussian", "seed": 4, "generations": 4, "thesis_quirks": True}, 1),
    ({"selection": "tournament", "mutation": "gaussian", "seed": 5, "generations": 3, "mutation_chance": 90}, 2),
    ({"selection": "elitist", "mutation": "multiplicative", "seed": 6, "generations": 4}, 2),
    ({"selection": "tournament_random", "mutation": "gaussian", "seed": 7, "generations": 4}, 2),
    ({"selection": "roulette", "mutation": "multiplicative", "seed": 8, "generations": 3}, 2),
]


def _cfg(overrides, layers):
    return config.resolve({**BASE, **overrides, "network": {"hidden_layers": layers, "neurons_per_layer": 3}})


def _same_files(a, b):
    assert history_without_timing(a) == history_without_timing(b)
    ca, cb = RunDir(a).checkpoint(), RunDir(b).checkpoint()
    assert ca.generation == cb.generation
    np.testing.assert_array_equal(ca.genomes, cb.genomes)
    np.testing.assert_array_equal(ca.evaluated_genomes, cb.evaluated_genomes)
    assert ca.best_fitness == cb.best_fitness and ca.best_generation == cb.best_generation
    gens = sorted(p.name for p in (a / "recordings").iterdir())
    assert gens and gens == sorted(p.name for p in (b / "recordings").iterdir())
    for name in gens:
        ra, rb = recordings.load(a / "recordings" / name), recordings.load(b / "recordings" / name)
        np.testing.assert_array_equal(ra.poses, rb.poses)
        np.testing.assert_array_equal(ra.genome, rb.genome)


@pytest.mark.parametrize("layers", [1, 2])
@pytest.mark.slow
def test_runs_in_one_batch_equal_the_same_runs_made_alone(tmp_path, layers):
    runs = [(o, n) for o, n in RUNS if n == layers]
    jobs = []
    for k, (overrides, _) in enumerate(runs):
        cfg = _cfg(overrides, layers)
        alone = tmp_path / f"alone{k}"
        RunDir.create(alone, cfg, f"r{k}")
        evolve(cfg, f"r{k}", alone)
        batched = tmp_path / f"batched{k}"
        RunDir.create(batched, cfg, f"r{k}")
        jobs.append(RunJob(cfg, f"r{k}", batched))
    outcomes = evolve_batch(jobs)
    for k, (overrides, _) in enumerate(runs):
        assert outcomes[k]["generations_done"] == overrides["generations"]
        _same_files(tmp_path / f"alone{k}", tmp_path / f"batched{k}")


def test_a_batch_refuses_runs_that_cannot_share_a_simulation(tmp_path):
    jobs = [RunJob(_cfg({}, 1), "a", tmp_path / "a"), RunJob(_cfg({}, 2), "b", tmp_path / "b")]
    with pytest.raises(ValueError, match="network"):
        evolve_batch(jobs)


@pytest.mark.slow
def test_one_runs_bad_start_leaves_the_others_running(tmp_path):
    good, bad = _cfg({"generations": 2}, 1), _cfg({"generations": 2, "seed": 9}, 1)
    RunDir.create(tmp_path / "good", good, "good")
    RunDir.create(tmp_path / "bad", bad, "bad")
    outcomes = evolve_batch(
        [
            RunJob(bad, "bad", tmp_path / "bad", resume=True),  # no checkpoint to resume
            RunJob(good, "good", tmp_path / "good"),
        ]
    )
    assert isinstance(outcomes[0], Exception) and "checkpoint" in str(outcomes[0]).lower()
    assert outcomes[1]["generations_done"] == 2
