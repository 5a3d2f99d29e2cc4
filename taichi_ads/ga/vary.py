"""Variation: offspring written into the spare genome buffer from the current one.

Offspring slot i belongs to car i of the evaluated generation (as in the thesis): the best
`elites` slots by rank are copied bit for bit; under `tournament_random` the worst
floor(random_fraction * n) slots (elites excluded) get fresh uniform genomes; every other slot
gets uniform crossover of its two parents, then mutation. One kernel, parallel over cars and
blocks of genes.
Imports Taichi, `config` (types only) and `rng`; never `sim/`.
"""

import math

import taichi as ti

from .. import rng
from ..config import RunConfig
from .population import PopulationFields, symmetric_unit

MUTATIONS = {"multiplicative": 0, "gaussian": 1}

# Genes per parallel task: per-car work (rank, the parent row, the hash stages that depend on
# (seed, gen, i) only) can leave a block's serial loop. Measured 2.3x faster on the CPU than one
# task per gene (Taichi 1.7.4), while n * n_weights / 32 tasks still fill a GPU.
GENE_BLOCK = 32


@ti.func
def _offspring_gene(src, parents, i, j, p, n, elites, n_reset, chance, rate, kind: ti.template(),
                    init_range, seed, gen, quirks):
    """Gene j of slot i (rank p): an elite copy, a reset, or crossover then mutation.

    One function returning one value, stored once: the same branches each storing into dst,
    or calling a separate crossover function, measured 3x slower on the CPU (Taichi 1.7.4).
    """
    out = 0.0
    reset_pos = p  # the worst slots by rank; the thesis's tool took the last slots by index
    if quirks != 0:
        reset_pos = i
    if p < elites:
        out = src[i, j]
    elif reset_pos >= n - n_reset:
        out = symmetric_unit(rng.uniform(seed, gen, i, j, rng.RESET)) * init_range
    else:
        side = ti.cast(rng.hash_u32(seed, gen, i, j, rng.CROSS) & ti.u32(1), ti.i32)
        w = src[parents[i, side], j]
        draw = rng.uniform(seed, gen, i, j, rng.MUTATE_DRAW)
        hit = draw * 100.0 < chance
        if quirks != 0:  # NextInt(0, 100) <= MC: 101 outcomes, MC + 1 of them hit
            hit = ti.floor(draw * 101.0) <= chance
        if ti.static(kind == MUTATIONS["multiplicative"]):
            # branch-free (a random 50 % branch mispredicts); w * 1.0 is exactly w
            u = rng.uniform(seed, gen, i, j, rng.MUTATE_SIZE)
            w *= ti.select(hit, 1.0 + rate * (2.0 * u - 1.0), 1.0)
        elif hit:  # the normal's log and cos cost more than a mispredicted branch
            w += rate * rng.normal(seed, gen, i, j, rng.MUTATE_SIZE)
        out = w
    return out


@ti.kernel
def _write_offspring(src: ti.template(), dst: ti.template(), parents: ti.template(),
                     rank: ti.template(), elites: ti.i32, n_reset: ti.i32, chance: ti.f32,
                     rate: ti.f32, kind: ti.template(), init_range: ti.f32, seed: ti.i32,
                     gen: ti.i32, quirks: ti.i32):
    n, n_w = src.shape[0], src.shape[1]
    for i, b in ti.ndrange(n, (n_w + GENE_BLOCK - 1) // GENE_BLOCK):
        p = rank[i]
        for j in range(b * GENE_BLOCK, ti.min(b * GENE_BLOCK + GENE_BLOCK, n_w)):
            dst[i, j] = _offspring_gene(src, parents, i, j, p, n, elites, n_reset, chance, rate,
                                        kind, init_range, seed, gen, quirks)


def reset_count(cfg: RunConfig, n: int) -> int:
    """Cars given fresh genomes: floor(random_fraction * n) under tournament_random, else 0."""
    return math.floor(cfg.random_fraction * n) if cfg.selection == "tournament_random" else 0


def write_offspring(pop: PopulationFields, cfg: RunConfig, gen: int) -> None:
    """Write generation gen's offspring into `pop.spare`: uniform crossover, then mutation of
    each weight when uniform * 100 < mutation_chance, multiplicative w *= 1 + r (2u - 1) (the
    thesis's U(1-r, 1+r)) or gaussian w += r N(0, 1), with r = mutation_rate / 100.

    Keys are (seed, gen, i, j, purpose): crossover takes gene j from parents[i, hash & 1] (CROSS),
    then MUTATE_DRAW decides and MUTATE_SIZE sizes the mutation; resets use RESET.
    Does not swap: `breed` does.

    `thesis_quirks` reproduces two defects of the thesis's tool: a weight mutates when
    floor(101 u) <= mutation_chance, i.e. with chance (MC + 1) / 101 (its RecombineAndMutate,
    Figure 41: `NextInt(0, 100) <= MutationChance`); and tournament_random resets the last
    floor(random_fraction * n) slots by index, not the worst by rank (its WorstRandom class,
    Appendix Figure 3-4, resets slots from the end of the array). Elites are still kept first.
    """
    _write_offspring(pop.current, pop.spare, pop.parents, pop.rank,
                     min(cfg.elites, pop.n_pop), reset_count(cfg, pop.n_pop),
                     cfg.mutation_chance, cfg.mutation_rate / 100.0, MUTATIONS[cfg.mutation],
                     cfg.network.init_range, cfg.seed, gen, int(cfg.thesis_quirks))
