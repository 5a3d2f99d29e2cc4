"""Plain-Python readings of the GA operators, using the NumPy twin of `rng`.

Written from the spec, not from the kernels: Python lists and loops where the algorithm is a
loop, so each Taichi kernel in taichi_ads/ga can be checked exactly against it.
"""

import math

import numpy as np

from taichi_ads import rng

F32 = np.float32


def ranking(fitness):
    """order: car indices best first (ties: lower index first); rank[i]: position of car i."""
    n = len(fitness)
    order = sorted(range(n), key=lambda i: (-float(fitness[i]), i))
    rank = [0] * n
    for pos, i in enumerate(order):
        rank[i] = pos
    return np.array(order, dtype=np.int32), np.array(rank, dtype=np.int32)


def uniform_genomes(seed, gen, n, w, a, purpose):
    """Weights U(-a, a): (2u - 1 + 2^-24) * a in float32, keyed (seed, gen, i, j, purpose)."""
    u = rng.np_uniform(seed, gen, np.arange(n)[:, None], np.arange(w)[None, :], purpose)
    return ((u * F32(2) - F32(1) + F32(2.0**-24)) * F32(a)).astype(np.float32)


def diversity(genomes):
    return float(np.asarray(genomes, dtype=np.float64).std(axis=0).mean())


def _randint(n, seed, gen, i, d, purpose):
    return int(rng.np_randint(n, seed, gen, i, d, purpose))


def select_tournament(fitness, size, seed, gen):
    """Parent A uniform; parent B the fittest of `size` cars drawn from the shared pool."""
    n = len(fitness)
    parents = np.zeros((n, 2), dtype=np.int32)
    pool = []
    for i in range(n):
        parents[i, 0] = _randint(n, seed, gen, i, 0, rng.PARENT_A)
        if len(pool) < size:
            pool = list(range(n))
        drawn = []
        for d in range(size):
            r = _randint(len(pool), seed, gen, i, d, rng.TOURNAMENT)
            drawn.append(pool[r])
            pool[r] = pool[-1]
            pool.pop()
        parents[i, 1] = min(drawn, key=lambda c: (-float(fitness[c]), c))
    return parents


def select_elitist(fitness, fraction, seed, gen):
    n = len(fitness)
    order, _ = ranking(fitness)
    m = min(n, max(2, round(fraction * n)))
    parents = np.zeros((n, 2), dtype=np.int32)
    for i in range(n):
        ia = _randint(m, seed, gen, i, 0, rng.ELITIST_A)
        r2 = _randint(m - 1, seed, gen, i, 0, rng.ELITIST_B)
        ib = r2 + 1 if r2 >= ia else r2
        parents[i] = order[ia], order[ib]
    return parents


def select_roulette(fitness, seed, gen, quirks=False):
    n = len(fitness)
    f = [float(np.float32(x)) for x in fitness]
    lowest = min(f)
    weights = [x - lowest for x in f]
    total = 0.0
    for x in weights:
        total += x
    parents = np.zeros((n, 2), dtype=np.int32)
    for i in range(n):
        for side, purpose in enumerate((rng.ROULETTE_A, rng.ROULETTE_B)):
            if side == 1 and quirks:  # the thesis's tool: the second parent is slot 0
                parents[i, side] = 0
                continue
            if total == 0.0:
                parents[i, side] = _randint(n, seed, gen, i, 0, purpose)
                continue
            target = float(rng.np_uniform(seed, gen, i, 0, purpose)) * total
            running = 0.0
            for k, x in enumerate(weights):
                running += x
                if running > target:
                    parents[i, side] = k
                    break
    return parents


def select(cfg, fitness, gen):
    if cfg.selection in ("tournament", "tournament_random"):
        return select_tournament(fitness, cfg.tournament_size, cfg.seed, gen)
    if cfg.selection == "elitist":
        return select_elitist(fitness, cfg.elitist_fraction, cfg.seed, gen)
    return select_roulette(fitness, cfg.seed, gen, cfg.thesis_quirks)


def vary(cfg, genomes, fitness, parents, gen):
    """Offspring for every slot: elite copy, reset, or uniform crossover then mutation."""
    n, w = genomes.shape
    seed = cfg.seed
    _, rank = ranking(fitness)
    n_reset = math.floor(cfg.random_fraction * n) if cfg.selection == "tournament_random" else 0
    reset = uniform_genomes(seed, gen, n, w, cfg.network.init_range, rng.RESET)
    ii, jj = np.arange(n)[:, None], np.arange(w)[None, :]
    side = rng.np_hash_u32(seed, gen, ii, jj, rng.CROSS) & np.uint32(1)
    draw = rng.np_uniform(seed, gen, ii, jj, rng.MUTATE_DRAW)
    size_u = rng.np_uniform(seed, gen, ii, jj, rng.MUTATE_SIZE)
    size_n = rng.np_normal(seed, gen, ii, jj, rng.MUTATE_SIZE)
    chance, r = F32(cfg.mutation_chance), F32(cfg.mutation_rate / 100.0)
    out = np.zeros_like(genomes, dtype=np.float32)
    for i in range(n):
        if rank[i] < cfg.elites:
            out[i] = genomes[i]
            continue
        if (i if cfg.thesis_quirks else rank[i]) >= n - n_reset:  # quirk: the last slots by index
            out[i] = reset[i]
            continue
        for j in range(w):
            x = genomes[parents[i, int(side[i, j])], j]
            if cfg.thesis_quirks:  # NextInt(0, 100) <= MC
                hit = math.floor(float(draw[i, j] * F32(101))) <= chance
            else:
                hit = draw[i, j] * F32(100) < chance
            if hit:
                if cfg.mutation == "multiplicative":
                    x = x * (F32(1) + r * (F32(2) * size_u[i, j] - F32(1)))
                else:
                    x = x + r * size_n[i, j]
            out[i, j] = x
    return out


def breed(cfg, genomes, fitness, gen):
    """(parents, offspring) of one generation."""
    parents = select(cfg, fitness, gen)
    return parents, vary(cfg, genomes, fitness, parents, gen)
