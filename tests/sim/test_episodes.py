"""`EpisodeSet` results under `fitness_scale`: route fractions are the metres divided by each episode's
route ahead, group by group under route sampling."""

import numpy as np
import pytest

from taichi_ads.scenario.city import build_city

from .. import sim_helpers as H
from ..scenario.test_route_check import _grid_map


def _route_left_m(sc, route: int, x: float, y: float) -> float:
    """Plain NumPy: the open route's polyline length less the arc length of its point nearest (x, y)."""
    wp = sc.with_route(route).route[:, :2]
    a, b = wp[:-1], wp[1:]
    seg = b - a
    length = np.linalg.norm(seg, axis=1)
    t = np.clip(((np.array([x, y]) - a) * seg).sum(1) / length**2, 0.0, 1.0)
    k = int(np.argmin(np.linalg.norm(a + t[:, None] * seg - [x, y], axis=1)))
    return float(length.sum() - (length[:k].sum() + t[k] * length[k]))


@pytest.mark.parametrize("policy", ["network", "follower"])
def test_route_fraction_fitness_is_the_metres_over_each_episodes_route_ahead(policy):
    import taichi as ti

    from taichi_ads.sim.episodes import EpisodeSet
    from taichi_ads.sim.policy import genome_size

    sc = build_city(_grid_map(), name="g", route=("random", 5, 400.0, 2))
    kw = dict(policy=policy, navigator={"kind": "route"}, episode={"max_s": 20.0, "route_sample": 2})
    metres, fraction = H.cfg(**kw), H.cfg(fitness_scale="route_fraction", **kw)
    genomes = np.random.default_rng(3).uniform(-1, 1, (4, genome_size(metres.layer_sizes))).astype(np.float32)
    field = ti.field(ti.f32, shape=genomes.shape)
    field.from_numpy(genomes)
    got = {}
    for name, cfg in (("metres", metres), ("fraction", fraction)):
        es = EpisodeSet(cfg, [("g", sc)], len(genomes), 2, n_groups=2)
        es.sample_routes([(1, 0), (2, 5)])  # two batched runs, each its own routes
        es.run(field)
        got[name] = es.results()
        labels = es.group_labels
        starts = [es.rollouts[0].spawn_sets[g] for g in range(2)]
    assert labels[0] != labels[1]  # the groups drove different routes
    for key in ("progress_m", "steps", "end"):
        assert np.array_equal(got["metres"][key], got["fraction"][key])
    for g in range(2):
        left = [_route_left_m(sc, int(r), *pose[:2]) for r, pose in zip(starts[g].route_of(), starts[g].poses)]
        rows = slice(2 * g, 2 * g + 2)
        want = got["metres"]["fitness"][rows].astype(np.float64) / np.array(left)[None, :]
        np.testing.assert_allclose(got["fraction"]["fitness"][rows], want, rtol=1e-4)
    if policy == "follower":  # the reference driver completes its routes: fractions of about 1
        done = got["fraction"]["end"] == got["fraction"]["end"].max()
        assert np.all(got["fraction"]["fitness"] <= 1.01)
        assert got["fraction"]["fitness"].max() > 0.9 and done.any()


def test_route_fraction_needs_the_route_fitness(tmp_path):
    from taichi_ads import config
    from taichi_ads.errors import ConfigError

    p = tmp_path / "c.yaml"
    p.write_text("fitness: seed\nfitness_scale: route_fraction\n")
    with pytest.raises(ConfigError, match="fitness_scale.*needs fitness: route"):
        config.load(p)
