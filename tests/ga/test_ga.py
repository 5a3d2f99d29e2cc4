"""The GA kernels against the plain readings in ga_reference.py, plus their invariants.

Populations are cached per shape: each new field set costs a kernel compile, so hypothesis
draws the data (fitness, genomes, seed, generation, rates) freely and the shape from a few
sizes spanning n 5-50, weights 3-20.
"""

import dataclasses

import numpy as np
import pytest
import taichi as ti
from hypothesis import given, settings, strategies as st

from taichi_ads import config, rng
from taichi_ads.ga import PopulationFields, breed, configure, reset_count, select

from .. import ga_reference as ref

SHAPES = [(5, 3), (8, 20), (13, 7), (24, 11), (50, 4)]
SELECTIONS = ["tournament", "elitist", "tournament_random", "roulette"]
EXAMPLES = settings(max_examples=20, deadline=None)

_pops: dict = {}


def population(n, w) -> PopulationFields:
    if (n, w) not in _pops:
        _pops[(n, w)] = PopulationFields(n, w)
    return _pops[(n, w)]


@st.composite
def fitnesses(draw, n):
    """f32 fitness, often with ties (small integers) so the tie rules are exercised."""
    if draw(st.booleans()):
        values = draw(st.lists(st.integers(-3, 3), min_size=n, max_size=n))
    else:
        values = draw(st.lists(st.floats(-1e3, 1e3, width=32), min_size=n, max_size=n))
    return np.array(values, dtype=np.float32)


@st.composite
def generations(draw, selection=None, mutation_chance=None, quirks=None):
    """(cfg, pop, genomes, fitness, gen) with the population loaded and ranked."""
    n, w = draw(st.sampled_from(SHAPES))
    sel = selection or draw(st.sampled_from(SELECTIONS))
    cfg = config.resolve(
        {
            "population": n,
            "seed": draw(st.integers(0, 2**31 - 1)),
            "selection": sel,
            "tournament_size": draw(st.integers(2, n)),
            "elitist_fraction": draw(st.floats(2.5 / n, 1.0)),
            "random_fraction": draw(st.sampled_from([0.0, 0.2, 0.5])),
            "elites": draw(st.integers(0, min(3, n - 1))),
            "mutation": draw(st.sampled_from(["multiplicative", "gaussian"])),
            "mutation_chance": (
                draw(st.sampled_from([0.0, 10.0, 50.0, 100.0])) if mutation_chance is None else mutation_chance
            ),
            "mutation_rate": draw(st.floats(0.0, 50.0)),
            "network": {"init_range": draw(st.floats(0.1, 10.0))},
            "thesis_quirks": draw(st.booleans()) if quirks is None else quirks,
        }
    )
    gen = draw(st.integers(0, 10_000))
    genomes = ref.uniform_genomes(draw(st.integers(0, 1000)), 0, n, w, 3.0, rng.INIT)
    fitness = draw(fitnesses(n))
    pop = population(n, w)
    pop.load_genomes(genomes)
    pop.set_fitness(fitness)
    return cfg, pop, genomes, fitness, gen


def bits(a):
    return np.asarray(a, dtype=np.float32).view(np.uint32)


# ---------------------------------------------------------------- population


@EXAMPLES
@given(shape=st.sampled_from(SHAPES), seed=st.integers(0, 2**31 - 1), a=st.floats(0.01, 100.0))
def test_init_random_inside_open_range_and_equals_numpy_twin(shape, seed, a):
    pop = population(*shape)
    pop.init_random(seed, a)
    g = pop.genomes_numpy()
    a32 = np.float32(a)
    assert np.all(g > -a32) and np.all(g < a32)
    np.testing.assert_array_equal(g, ref.uniform_genomes(seed, 0, *shape, a, rng.INIT))


@EXAMPLES
@given(data=st.data())
def test_set_fitness_orders_best_first_ties_to_lower_index(data):
    n, w = data.draw(st.sampled_from(SHAPES))
    fitness = data.draw(fitnesses(n))
    pop = population(n, w)
    pop.set_fitness(fitness)
    order, rank = ref.ranking(fitness)
    np.testing.assert_array_equal(pop.order.to_numpy(), order)
    np.testing.assert_array_equal(pop.rank.to_numpy(), rank)
    np.testing.assert_array_equal(bits(pop.fitness.to_numpy()), bits(fitness))


def test_set_fitness_rejects_wrong_shape_and_nan():
    pop = population(5, 3)
    with pytest.raises(ValueError, match="shape"):
        pop.set_fitness(np.zeros(4))
    with pytest.raises(ValueError, match="non-finite"):
        pop.set_fitness(np.array([0, 1, np.nan, 2, 3]))


@EXAMPLES
@given(shape=st.sampled_from(SHAPES), seed=st.integers(0, 1000), a=st.floats(0.01, 100.0))
def test_diversity_equals_numpy_mean_gene_std(shape, seed, a):
    pop = population(*shape)
    pop.init_random(seed, a)
    g = pop.genomes_numpy()
    assert pop.diversity() == pytest.approx(ref.diversity(g), rel=1e-6, abs=1e-12)
    pop.load_genomes(np.ones_like(g))
    assert pop.diversity() == 0.0


def test_state_dict_round_trip_restores_genomes_fitness_and_ranking():
    cfg = config.resolve({"population": 13, "seed": 4})
    src, dst = population(13, 7), PopulationFields(13, 7)
    src.init_random(9, 1.0)
    src.set_fitness(np.arange(13, dtype=np.float32) % 4)
    state = src.state_dict()
    dst.swap()  # which buffer is active must not matter after a load
    dst.load_state_dict(state)
    for key in ("genomes", "fitness"):
        np.testing.assert_array_equal(dst.state_dict()[key], state[key])
    np.testing.assert_array_equal(dst.order.to_numpy(), src.order.to_numpy())
    breed(src, cfg, 3)
    breed(dst, cfg, 3)
    np.testing.assert_array_equal(dst.genomes_numpy(), src.genomes_numpy())


# ---------------------------------------------------------------- selection


@EXAMPLES
@given(data=st.data())
def test_selection_parents_equal_reference_and_lie_in_range(data):
    cfg, pop, _, fitness, gen = data.draw(generations())
    configure(pop, cfg, gen)
    select.select_parents(pop)
    parents = pop.parents.to_numpy()
    assert parents.min() >= 0 and parents.max() < cfg.population
    np.testing.assert_array_equal(parents, ref.select(cfg, fitness, gen))


@EXAMPLES
@given(data=st.data())
def test_tournament_parents_equal_reference(data):
    cfg, pop, _, fitness, gen = data.draw(generations("tournament"))
    configure(pop, cfg, gen)
    select.select_parents(pop)
    np.testing.assert_array_equal(
        pop.parents.to_numpy(), ref.select_tournament(fitness, cfg.tournament_size, cfg.seed, gen)
    )


@EXAMPLES
@given(data=st.data())
def test_elitist_parents_distinct_and_within_best_m(data):
    cfg, pop, _, fitness, gen = data.draw(generations("elitist"))
    configure(pop, cfg, gen)
    select.select_parents(pop)
    parents = pop.parents.to_numpy()
    np.testing.assert_array_equal(parents, ref.select_elitist(fitness, cfg.elitist_fraction, cfg.seed, gen))
    m = select.elitist_pool_size(cfg.elitist_fraction, cfg.population)
    best = set(ref.ranking(fitness)[0][:m].tolist())
    assert np.all(parents[:, 0] != parents[:, 1])
    assert set(parents.ravel().tolist()) <= best


@EXAMPLES
@given(data=st.data())
def test_roulette_parents_equal_reference(data):
    cfg, pop, _, fitness, gen = data.draw(generations("roulette"))
    configure(pop, cfg, gen)
    select.select_parents(pop)
    np.testing.assert_array_equal(
        pop.parents.to_numpy(), ref.select_roulette(fitness, cfg.seed, gen, cfg.thesis_quirks)
    )


@pytest.mark.parametrize("value", [0.0, -7.5, 123.0])
def test_roulette_all_equal_fitness_falls_back_to_uniform(value):
    n = 24
    cfg = config.resolve({"population": n, "selection": "roulette", "seed": 11})
    pop = population(n, 11)
    pop.set_fitness(np.full(n, value, dtype=np.float32))
    configure(pop, cfg, 5)
    select.select_parents(pop)
    i = np.arange(n)
    expect = np.stack(
        [rng.np_randint(n, 11, 5, i, 0, rng.ROULETTE_A), rng.np_randint(n, 11, 5, i, 0, rng.ROULETTE_B)], axis=1
    )
    np.testing.assert_array_equal(pop.parents.to_numpy(), expect)


def test_roulette_frequencies_follow_fitness_shares():
    """4000 cars in 5 fitness classes c = 0..4 (weight c - 0): 8000 draws, each class within
    3 sigma of its binomial expectation 8000 * c / 10; class 0 (weight 0) is never drawn."""
    n = 4000
    fitness = (np.arange(n) % 5).astype(np.float32) + 2.0  # min 2 -> weights 0..4
    cfg = config.resolve({"population": n, "selection": "roulette", "seed": 3})
    pop = population(n, 3)
    pop.set_fitness(fitness)
    configure(pop, cfg, 0)
    select.select_parents(pop)
    classes = pop.parents.to_numpy().ravel() % 5
    counts = np.bincount(classes, minlength=5)
    draws = 2 * n
    for c in range(5):
        p = c / 10
        assert abs(counts[c] - draws * p) <= 3 * np.sqrt(draws * p * (1 - p)) + 1e-9, (c, counts)
    assert counts[0] == 0


# ---------------------------------------------------------------- variation


@EXAMPLES
@given(data=st.data())
def test_offspring_without_mutation_equal_reference_exactly(data):
    cfg, pop, genomes, fitness, gen = data.draw(generations(mutation_chance=0.0, quirks=False))
    parents, expect = ref.breed(cfg, genomes, fitness, gen)
    breed(pop, cfg, gen)
    np.testing.assert_array_equal(pop.parents.to_numpy(), parents)
    np.testing.assert_array_equal(bits(pop.genomes_numpy()), bits(expect))


@EXAMPLES
@given(data=st.data())
def test_offspring_with_mutation_equal_reference_within_1e6(data):
    cfg, pop, genomes, fitness, gen = data.draw(generations())
    _, expect = ref.breed(cfg, genomes, fitness, gen)
    breed(pop, cfg, gen)
    np.testing.assert_allclose(pop.genomes_numpy(), expect, rtol=1e-6, atol=1e-6)


@EXAMPLES
@given(data=st.data())
def test_elitism_keeps_best_genomes_bit_for_bit(data):
    cfg, pop, genomes, fitness, gen = data.draw(generations())
    breed(pop, cfg, gen)
    elite = ref.ranking(fitness)[0][: cfg.elites]
    np.testing.assert_array_equal(bits(pop.genomes_numpy()[elite]), bits(genomes[elite]))


@EXAMPLES
@given(data=st.data())
def test_mutation_chance_zero_every_child_gene_comes_from_a_parent(data):
    cfg, pop, genomes, fitness, gen = data.draw(generations(mutation_chance=0.0, quirks=False))
    cfg = dataclasses.replace(cfg, mutation_rate=500.0)  # a large rate must still do nothing
    breed(pop, cfg, gen)
    child, parents = pop.genomes_numpy(), pop.parents.to_numpy()
    n_reset = reset_count(cfg, cfg.population)
    rank = ref.ranking(fitness)[1]
    bred = (rank >= cfg.elites) & (rank < cfg.population - n_reset)  # elite and reset slots have none
    a, b = genomes[parents[:, 0]], genomes[parents[:, 1]]
    from_parent = (bits(child) == bits(a)) | (bits(child) == bits(b))
    assert np.all(from_parent[bred])


@EXAMPLES
@given(data=st.data())
def test_tournament_random_resets_exactly_the_worst_fraction(data):
    cfg, pop, genomes, fitness, gen = data.draw(generations("tournament_random", quirks=False))
    cfg = dataclasses.replace(cfg, random_fraction=0.2)
    n, w = genomes.shape
    breed(pop, cfg, gen)
    child = pop.genomes_numpy()
    fresh = ref.uniform_genomes(cfg.seed, gen, n, w, cfg.network.init_range, rng.RESET)
    rank = ref.ranking(fitness)[1]
    should = (rank >= n - n // 5) & (rank >= cfg.elites)
    is_fresh = np.all(bits(child) == bits(fresh), axis=1)
    np.testing.assert_array_equal(is_fresh, should)


def test_breed_is_deterministic_and_swaps_buffers():
    cfg = config.resolve({"population": 24, "seed": 8, "selection": "tournament"})
    pop = population(24, 11)
    outs = []
    for _ in range(2):
        pop.init_random(8, 1.0)
        pop.set_fitness(np.linspace(0, 1, 24, dtype=np.float32)[::-1].copy())
        before = pop.current
        breed(pop, cfg, 2)
        assert pop.current is not before
        outs.append((pop.parents.to_numpy(), pop.genomes_numpy()))
    np.testing.assert_array_equal(outs[0][0], outs[1][0])
    np.testing.assert_array_equal(bits(outs[0][1]), bits(outs[1][1]))


# ---------------------------------------------------------------- the thesis tool's defects


def test_quirk_roulette_second_parent_is_always_slot_0():
    n = 24
    fitness = np.arange(n, dtype=np.float32)
    for quirks in (False, True):
        cfg = config.resolve({"population": n, "selection": "roulette", "seed": 2, "thesis_quirks": quirks})
        pop = population(n, 11)
        pop.set_fitness(fitness)
        configure(pop, cfg, 7)
        select.select_parents(pop)
        b = pop.parents.to_numpy()[:, 1]
        assert np.all(b == 0) == quirks


def test_quirk_tournament_random_resets_the_last_slots_by_index():
    n, w = 24, 11
    fitness = np.arange(n, dtype=np.float32)  # the best cars sit in the last slots
    genomes = ref.uniform_genomes(5, 0, n, w, 3.0, rng.INIT)
    reset = ref.uniform_genomes(9, 3, n, w, 1.0, rng.RESET)
    for quirks, expect in ((False, range(0, 4)), (True, range(n - 4, n - 1))):  # slot 23 is the elite
        cfg = config.resolve(
            {
                "population": n,
                "selection": "tournament_random",
                "random_fraction": 0.2,
                "elites": 1,
                "seed": 9,
                "mutation_chance": 0.0,
                "thesis_quirks": quirks,
                "network": {"init_range": 1.0},
            }
        )
        pop = population(n, w)
        pop.load_genomes(genomes)
        pop.set_fitness(fitness)
        breed(pop, cfg, 3)
        out = pop.genomes_numpy()
        fresh = [i for i in range(n) if np.array_equal(bits(out[i]), bits(reset[i]))]
        assert fresh == list(expect), (quirks, fresh)


def test_quirk_mutation_chance_is_mc_plus_one_over_101():
    """MC 0 mutates nothing; with the quirk 1 weight in 101 (3 sigma over 4000 x 20 draws)."""
    n, w = 4000, 20
    genomes = np.ones((n, w), np.float32)
    for quirks in (False, True):
        cfg = config.resolve(
            {
                "population": n,
                "selection": "elitist",
                "elites": 0,
                "seed": 4,
                "mutation": "gaussian",
                "mutation_chance": 0.0,
                "mutation_rate": 10.0,
                "thesis_quirks": quirks,
            }
        )
        pop = population(n, w)
        pop.load_genomes(genomes)
        pop.set_fitness(np.zeros(n, np.float32))
        breed(pop, cfg, 0)
        hits = int((pop.genomes_numpy() != 1.0).sum())
        p = 1 / 101 if quirks else 0.0
        assert abs(hits - n * w * p) <= 3 * np.sqrt(n * w * p * (1 - p)) + 1e-9, (quirks, hits)


# ---------------------------------------------------------------- batches of runs


@settings(max_examples=10, deadline=None)
@given(data=st.data())
def test_runs_bred_in_one_batch_equal_each_run_bred_alone(data):
    """Runs of every method, both mutation kinds, the thesis's quirks or not, and their own rates,
    seeds and generations share launches; each run's parents, ranking, offspring and diversity equal
    that run's own, bit for bit."""
    n, w = 13, 7
    cfgs = [
        config.resolve(
            {
                "population": n,
                "selection": sel,
                "seed": data.draw(st.integers(0, 2**31 - 1)),
                "tournament_size": data.draw(st.integers(2, n)),
                "elitist_fraction": data.draw(st.floats(0.2, 1.0)),
                "random_fraction": data.draw(st.sampled_from([0.0, 0.2, 0.5])),
                "elites": data.draw(st.integers(0, 3)),
                "mutation": mutation,
                "mutation_chance": data.draw(st.sampled_from([0.0, 10.0, 50.0, 100.0])),
                "mutation_rate": data.draw(st.floats(0.0, 50.0)),
                "thesis_quirks": data.draw(st.booleans()),
                "network": {"init_range": data.draw(st.floats(0.1, 10.0))},
            }
        )
        for sel in SELECTIONS
        for mutation in ("multiplicative", "gaussian")
    ]
    genomes = [ref.uniform_genomes(k + 1, 0, n, w, 3.0, rng.INIT) for k in range(len(cfgs))]
    fitness = [data.draw(fitnesses(n)) for _ in cfgs]
    gens = [data.draw(st.integers(0, 10_000)) for _ in cfgs]
    batch = _batch(len(cfgs), n, w)
    batch.load_genomes(np.concatenate(genomes))
    batch.set_fitness(np.concatenate(fitness))
    div = batch.diversities()
    breed(batch, cfgs, gens)
    alone = population(n, w)
    for r, cfg in enumerate(cfgs):
        alone.load_genomes(genomes[r])
        alone.set_fitness(fitness[r])
        assert alone.diversity() == div[r]
        np.testing.assert_array_equal(batch.order.to_numpy()[r * n : (r + 1) * n], alone.order.to_numpy())
        breed(alone, cfg, gens[r])
        rows = slice(r * n, (r + 1) * n)
        np.testing.assert_array_equal(batch.parents.to_numpy()[rows], alone.parents.to_numpy())
        np.testing.assert_array_equal(bits(batch.genomes_numpy()[rows]), bits(alone.genomes_numpy()))


def test_a_batch_of_runs_starts_each_from_its_own_seed():
    batch = _batch(3, 5, 3)
    batch.init_random([4, 9, 4], [1.0, 2.0, 1.0])
    g = batch.genomes_numpy()
    np.testing.assert_array_equal(g[0:5], ref.uniform_genomes(4, 0, 5, 3, 1.0, rng.INIT))
    np.testing.assert_array_equal(g[5:10], ref.uniform_genomes(9, 0, 5, 3, 2.0, rng.INIT))
    np.testing.assert_array_equal(g[10:15], g[0:5])


_batches: dict = {}


def _batch(runs, n, w) -> PopulationFields:
    if (runs, n, w) not in _batches:
        _batches[(runs, n, w)] = PopulationFields(n, w, n_runs=runs)
    return _batches[(runs, n, w)]


def test_set_runs_uploads_every_member_of_every_run():
    """The one settings kernel writes each run's own value of each member (distinct values, so a
    swapped member or run shows)."""
    from taichi_ads.ga.population import RunSettings

    pop = PopulationFields(4, 3, n_runs=3)
    members = list(RunSettings.members)
    settings = [
        {k: (100 * r + m + 0.5 if RunSettings.members[k] == ti.f32 else 100 * r + m) for m, k in enumerate(members)}
        for r in range(3)
    ]
    pop.set_runs(settings, [7, 8, 9])
    got = pop.runs.to_numpy()
    for k in members:
        assert got[k].tolist() == [st[k] for st in settings], k
    assert pop.run_gen.to_numpy().tolist() == [7, 8, 9]
