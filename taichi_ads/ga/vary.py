"""Variation: offspring written into the spare genome buffer from the current one.

Offspring slot i belongs to car i of the evaluated generation (as in the thesis): the best
`elites` slots by rank are copied bit for bit; under `tournament_random` the worst
floor(random_fraction * n) slots (elites excluded) get fresh uniform genomes; every other slot
gets uniform crossover of its two parents, then mutation. One kernel, parallel over cars and
blocks of genes.
Imports Taichi, `methods`, `rng` and `population`; never `sim/`.
"""

import taichi as ti

from .. import rng
from ..methods import MULTIPLICATIVE
from .population import PopulationFields, symmetric_unit

# Genes per parallel task: per-car work (rank, the parent row, the hash stages that depend on
# (seed, gen, i) only) can leave a block's serial loop. Measured 2.3x faster on the CPU than one
# task per gene (Taichi 1.7.4), while n * n_weights / 32 tasks still fill a GPU.
GENE_BLOCK = 32


@ti.func
def _offspring_gene(src, parents, base, i, j, p, n, s, gen):
    """Gene j of slot i (rank p) of the run whose rows start at `base` and settings are s:
    an elite copy, a reset, or crossover then mutation.

    One function returning one value, stored once: the same branches each storing into dst,
    or calling a separate crossover function, measured 3x slower on the CPU (Taichi 1.7.4).
    """
    seed = s.seed
    out = 0.0
    reset_pos = p  # the worst slots by rank; the thesis's tool took the last slots by index
    if s.quirks != 0:
        reset_pos = i
    if p < s.elites:
        out = src[base + i, j]
    elif reset_pos >= n - s.n_reset:
        out = symmetric_unit(rng.uniform(seed, gen, i, j, rng.RESET)) * s.init_range
    else:
        side = ti.cast(rng.hash_u32(seed, gen, i, j, rng.CROSS) & ti.u32(1), ti.i32)
        w = src[base + parents[base + i, side], j]
        draw = rng.uniform(seed, gen, i, j, rng.MUTATE_DRAW)
        hit = draw * 100.0 < s.chance
        if s.quirks != 0:  # NextInt(0, 100) <= MC: 101 outcomes, MC + 1 of them hit
            hit = ti.floor(draw * 101.0) <= s.chance
        if s.mutation == MULTIPLICATIVE:
            # branch-free (a random 50 % branch mispredicts); w * 1.0 is exactly w
            u = rng.uniform(seed, gen, i, j, rng.MUTATE_SIZE)
            w *= ti.select(hit, 1.0 + s.rate * (2.0 * u - 1.0), 1.0)
        elif hit:  # the normal's log and cos cost more than a mispredicted branch
            w += s.rate * rng.normal(seed, gen, i, j, rng.MUTATE_SIZE)
        out = w
    return out


@ti.kernel
def _write_offspring(
    src: ti.template(),
    dst: ti.template(),
    parents: ti.template(),
    rank: ti.template(),
    runs: ti.template(),
    run_gen: ti.template(),
):
    n_w = src.shape[1]
    n = src.shape[0] // runs.shape[0]
    for row, b in ti.ndrange(src.shape[0], (n_w + GENE_BLOCK - 1) // GENE_BLOCK):
        r, i = row // n, row % n
        s, gen = runs[r], run_gen[r]
        p = rank[row]
        for j in range(b * GENE_BLOCK, ti.min(b * GENE_BLOCK + GENE_BLOCK, n_w)):
            dst[row, j] = _offspring_gene(src, parents, r * n, i, j, p, n, s, gen)


def write_offspring(pop: PopulationFields) -> None:
    """Write each run's offspring into `pop.spare`, with the settings in `pop.runs` and generations in `pop.run_gen` (see `ga.breed`):
    uniform crossover, then mutation of each weight when uniform * 100 < mutation_chance,
    multiplicative w *= 1 + r (2u - 1) (the thesis's U(1-r, 1+r)) or gaussian w += r N(0, 1), with
    r = mutation_rate / 100.

    Keys are (seed, gen, i, j, purpose): crossover takes gene j from parents[i, hash & 1] (CROSS),
    then MUTATE_DRAW decides and MUTATE_SIZE sizes the mutation; resets use RESET.
    Does not swap: `breed` does.

    `thesis_quirks` reproduces two defects of the thesis's tool: a weight mutates when
    floor(101 u) <= mutation_chance, i.e. with chance (MC + 1) / 101 (its RecombineAndMutate,
    Figure 41: `NextInt(0, 100) <= MutationChance`); and tournament_random resets the last
    floor(random_fraction * n) slots by index, not the worst by rank (its WorstRandom class,
    Appendix Figure 3-4, resets slots from the end of the array). Elites are still kept first.
    """
    _write_offspring(pop.current, pop.spare, pop.parents, pop.rank, pop.runs, pop.run_gen)
