"""Variation: offspring written into the spare genome buffer from the current one.

Offspring slot i belongs to car i of the evaluated generation (as in the thesis): the best
`elites` slots by rank are copied bit for bit; under `tournament_random` the worst
floor(random_fraction * n) slots (elites excluded) get fresh uniform genomes; every other slot
gets uniform crossover of its two parents, then mutation. One kernel, parallel over (i, j).
Imports Taichi, `config` (types only) and `rng`; never `sim/`.
"""

import math

import taichi as ti

from .. import rng
from ..config import RunConfig
from .population import PopulationFields, symmetric_unit

MUTATIONS = {"multiplicative": 0, "gaussian": 1}


@ti.kernel
def _vary(src: ti.template(), dst: ti.template(), parents: ti.template(), rank: ti.template(),
          elites: ti.i32, n_reset: ti.i32, chance: ti.f32, rate: ti.f32, kind: ti.i32,
          init_range: ti.f32, seed: ti.i32, gen: ti.i32):
    n = src.shape[0]
    for i, j in src:
        p = rank[i]
        if p < elites:
            dst[i, j] = src[i, j]
        elif p >= n - n_reset:
            dst[i, j] = symmetric_unit(rng.uniform(seed, gen, i, j, rng.RESET)) * init_range
        else:
            side = ti.cast(rng.hash_u32(seed, gen, i, j, rng.CROSS) & ti.u32(1), ti.i32)
            w = src[parents[i, side], j]
            if rng.uniform(seed, gen, i, j, rng.MUTATE_DRAW) * 100.0 < chance:
                if kind == 0:
                    u = rng.uniform(seed, gen, i, j, rng.MUTATE_SIZE)
                    w *= 1.0 + rate * (2.0 * u - 1.0)
                else:
                    w += rate * rng.normal(seed, gen, i, j, rng.MUTATE_SIZE)
            dst[i, j] = w


def reset_count(cfg: RunConfig, n: int) -> int:
    """Cars given fresh genomes: floor(random_fraction * n) under tournament_random, else 0."""
    return math.floor(cfg.random_fraction * n) if cfg.selection == "tournament_random" else 0


def vary(pop: PopulationFields, cfg: RunConfig, gen: int) -> None:
    """Write generation gen's offspring into `pop.spare` (crossover `cross_uniform`, then
    `mutate_multiplicative`: w *= 1 + r (2u - 1), or `mutate_gaussian`: w += r N(0, 1); r =
    mutation_rate / 100, each weight mutating when uniform * 100 < mutation_chance).

    Keys are (seed, gen, i, j, purpose): crossover takes gene j from parents[i, hash & 1] (CROSS),
    then MUTATE_DRAW decides and MUTATE_SIZE sizes the mutation; resets use RESET.
    Does not swap: `breed` does.
    """
    _vary(pop.current, pop.spare, pop.parents, pop.rank,
          min(cfg.elites, pop.n_pop), reset_count(cfg, pop.n_pop),
          cfg.mutation_chance, cfg.mutation_rate / 100.0, MUTATIONS[cfg.mutation],
          cfg.network.init_range, cfg.seed, gen)
