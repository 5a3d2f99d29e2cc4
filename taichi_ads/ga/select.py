"""Parent selection: kernels writing `pop.parents[i, 0]`, `pop.parents[i, 1]` for every slot i.

Each selector reads `order`, `rank` and `fitness` of a `PopulationFields` and draws from `rng`
keyed (seed, gen, i, ...), so it repeats exactly and equals the plain reading in
tests/ga_reference.py. The thesis's sequential loops run as serialized kernels. Imports Taichi,
`config` (types only) and `rng`; never `sim/`.
"""

from typing import Callable

import taichi as ti

from .. import rng
from ..config import RunConfig
from .population import PopulationFields


@ti.kernel
def _tournament(rank: ti.template(), parents: ti.template(), pool: ti.template(),
                size: ti.i32, seed: ti.i32, gen: ti.i32):
    n = rank.shape[0]
    for i in range(n):
        parents[i, 0] = rng.randint(n, seed, gen, i, 0, rng.PARENT_A)
    left = 0  # live pool members are pool[0 .. left-1]; the pool starts empty
    ti.loop_config(serialize=True)
    for i in range(n):
        if left < size:
            for k in range(n):
                pool[k] = k
            left = n
        best = -1
        for d in range(size):
            r = rng.randint(left, seed, gen, i, d, rng.TOURNAMENT)
            member = pool[r]
            left -= 1
            pool[r] = pool[left]
            if best < 0 or rank[member] < rank[best]:
                best = member
        parents[i, 1] = best


def select_tournament(pop: PopulationFields, cfg: RunConfig, gen: int) -> None:
    """Parent A uniform over all cars; parent B wins a tournament drawn from the thesis's pool.

    A[i] = randint(n, seed, gen, i, 0, PARENT_A). For B the slots run in order i = 0..n-1 over
    one shared pool, an array of car indices whose first `left` entries are live (it starts
    empty). Before slot i, if left < tournament_size the pool is refilled to [0, 1, ..., n-1] and
    left = n. Then tournament_size draws d = 0.. each take r = randint(left, seed, gen, i, d,
    TOURNAMENT), pick member pool[r], move pool[left-1] into slot r and decrement left, so drawn
    members stay out of the pool for later slots. B is the drawn member with the best rank
    (fitness highest, ties to the lower index).
    """
    if not 1 <= cfg.tournament_size <= pop.n_pop:
        raise ValueError(f"tournament_size {cfg.tournament_size} must be 1 to n_pop ({pop.n_pop})")
    _tournament(pop.rank, pop.parents, pop.pool, cfg.tournament_size, cfg.seed, gen)


@ti.kernel
def _elitist(order: ti.template(), parents: ti.template(), m: ti.i32, seed: ti.i32, gen: ti.i32):
    for i in range(order.shape[0]):
        ia = rng.randint(m, seed, gen, i, 0, rng.ELITIST_A)
        r2 = rng.randint(m - 1, seed, gen, i, 0, rng.ELITIST_B)
        ib = r2 + (1 if r2 >= ia else 0)
        parents[i, 0] = order[ia]
        parents[i, 1] = order[ib]


def elitist_pool_size(fraction: float, n: int) -> int:
    """m = max(2, round(fraction * n)), at most n: the best m cars may parent."""
    return min(n, max(2, round(fraction * n)))


def select_elitist(pop: PopulationFields, cfg: RunConfig, gen: int) -> None:
    """Two distinct parents uniformly from the best m cars.

    Positions ia = randint(m, .., ELITIST_A) and ib = r2 + (r2 >= ia) with
    r2 = randint(m - 1, .., ELITIST_B), both keyed (seed, gen, i, 0); parents are order[ia], order[ib].
    """
    m = elitist_pool_size(cfg.elitist_fraction, pop.n_pop)
    _elitist(pop.order, pop.parents, m, cfg.seed, gen)


@ti.kernel
def _roulette_prefix(fitness: ti.template(), cum: ti.template()):
    n = fitness.shape[0]
    lowest = fitness[0]
    for _ in range(1):  # one serial task: min and prefix sums in index order
        for k in range(n):
            lowest = ti.min(lowest, fitness[k])
        acc = ti.f64(0.0)
        for k in range(n):
            acc += ti.cast(fitness[k], ti.f64) - ti.cast(lowest, ti.f64)
            cum[k] = acc


@ti.func
def _spin(cum, n, seed, gen, i, purpose):
    """First index whose cumulative weight exceeds u * total; uniform when all weights are 0."""
    total = cum[n - 1]
    out = 0
    if total > 0.0:
        target = ti.cast(rng.uniform(seed, gen, i, 0, purpose), ti.f64) * total
        lo, hi = 0, n - 1  # cum is non-decreasing and cum[n-1] > target: binary search
        while lo < hi:
            mid = (lo + hi) // 2
            if cum[mid] > target:
                hi = mid
            else:
                lo = mid + 1
        out = lo
    else:
        out = rng.randint(n, seed, gen, i, 0, purpose)
    return out


@ti.kernel
def _roulette(cum: ti.template(), parents: ti.template(), seed: ti.i32, gen: ti.i32, b_is_slot0: ti.i32):
    n = cum.shape[0]
    for i in range(n):
        parents[i, 0] = _spin(cum, n, seed, gen, i, rng.ROULETTE_A)
        if b_is_slot0 != 0:
            parents[i, 1] = 0
        else:
            parents[i, 1] = _spin(cum, n, seed, gen, i, rng.ROULETTE_B)


def select_roulette(pop: PopulationFields, cfg: RunConfig, gen: int) -> None:
    """Both parents fitness-proportional on weights w_i = fitness_i - min(fitness) (f64).

    target = u * sum(w) with u = uniform(seed, gen, i, 0, ROULETTE_A) (B: ROULETTE_B); the parent
    is the first index, in index order, whose running sum of w exceeds target (a binary search on
    serial f64 prefix sums, equal to the linear scan). If every weight is 0 the parent is
    randint(n) under the same key. The thesis's code always took slot 0 as the second parent
    (its listing, Appendix 3-5, Figure 3-6, fills CarPairs[i][1] from the first wheel slot);
    here B is drawn like A unless `thesis_quirks` asks for that defect.
    """
    _roulette_prefix(pop.fitness, pop.cum_weight)
    _roulette(pop.cum_weight, pop.parents, cfg.seed, gen, int(cfg.thesis_quirks))


SELECTORS: dict[str, Callable[[PopulationFields, RunConfig, int], None]] = {
    "tournament": select_tournament,
    "tournament_random": select_tournament,  # same parents; vary.py resets the worst cars
    "elitist": select_elitist,
    "roulette": select_roulette,
}
