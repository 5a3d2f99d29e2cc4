"""Parent selection: kernels writing `pop.parents[row, 0]`, `pop.parents[row, 1]` for every slot of every run.

Each run's method comes from the one table in `methods`; its selector reads that run's slice of
`order`, `rank` and `fitness` and draws from `rng` keyed (its seed, its gen, car i, ...), so a run
selects the same parents in a batch as alone, and equal to the plain reading in tests/ga_reference.py.
Two launches serve any mix of methods: one task per run for the thesis's sequential loops
(the tournament's shared pool, the roulette's prefix sums), then one task per car.
Imports Taichi, `methods`, `rng` and `population`; never `sim/`.
"""

import taichi as ti

from .. import rng
from ..methods import ELITIST, ROULETTE, SELECTIONS
from .population import PopulationFields


@ti.func
def _tournament_run(rank, parents, pool, r, n, size, seed, gen):
    """Run r's slots in order over one shared pool (see select_parents)."""
    base = r * n
    left = 0  # live pool members are pool[base .. base+left-1]; the pool starts empty
    for i in range(n):
        parents[base + i, 0] = rng.randint(n, seed, gen, i, 0, rng.PARENT_A)
        if left < size:
            for k in range(n):
                pool[base + k] = k
            left = n
        best = -1
        for d in range(size):
            pick = rng.randint(left, seed, gen, i, d, rng.TOURNAMENT)
            member = pool[base + pick]
            left -= 1
            pool[base + pick] = pool[base + left]
            if best < 0 or rank[base + member] < rank[base + best]:
                best = member
        parents[base + i, 1] = best


@ti.func
def _roulette_prefix(fitness, cum, r, n):
    """Run r's cumulative weights fitness - min(fitness), in f64 and index order."""
    base = r * n
    lowest = fitness[base]
    for k in range(n):
        lowest = ti.min(lowest, fitness[base + k])
    acc = ti.f64(0.0)
    for k in range(n):
        acc += ti.cast(fitness[base + k], ti.f64) - ti.cast(lowest, ti.f64)
        cum[base + k] = acc


@ti.kernel
def _per_run(
    fitness: ti.template(),
    rank: ti.template(),
    parents: ti.template(),
    pool: ti.template(),
    cum: ti.template(),
    runs: ti.template(),
    run_gen: ti.template(),
):
    n = fitness.shape[0] // runs.shape[0]
    for r in range(runs.shape[0]):
        s = runs[r]
        if s.selection == ROULETTE:
            _roulette_prefix(fitness, cum, r, n)
        elif s.selection != ELITIST:
            _tournament_run(rank, parents, pool, r, n, s.tournament_size, s.seed, run_gen[r])


@ti.func
def _spin(cum, base, n, seed, gen, i, purpose):
    """First index whose cumulative weight exceeds u * total; uniform when all weights are 0."""
    total = cum[base + n - 1]
    out = 0
    if total > 0.0:
        target = ti.cast(rng.uniform(seed, gen, i, 0, purpose), ti.f64) * total
        lo, hi = 0, n - 1  # cum is non-decreasing and cum[n-1] > target: binary search
        while lo < hi:
            mid = (lo + hi) // 2
            if cum[base + mid] > target:
                hi = mid
            else:
                lo = mid + 1
        out = lo
    else:
        out = rng.randint(n, seed, gen, i, 0, purpose)
    return out


@ti.kernel
def _per_car(
    order: ti.template(), parents: ti.template(), cum: ti.template(), runs: ti.template(), run_gen: ti.template()
):
    n = order.shape[0] // runs.shape[0]
    for row in range(order.shape[0]):
        r, i = row // n, row % n
        s, gen = runs[r], run_gen[r]
        base = r * n
        if s.selection == ELITIST:
            m = s.elitist_m
            ia = rng.randint(m, s.seed, gen, i, 0, rng.ELITIST_A)
            r2 = rng.randint(m - 1, s.seed, gen, i, 0, rng.ELITIST_B)
            ib = r2 + (1 if r2 >= ia else 0)
            parents[row, 0] = order[base + ia]
            parents[row, 1] = order[base + ib]
        elif s.selection == ROULETTE:
            parents[row, 0] = _spin(cum, base, n, s.seed, gen, i, rng.ROULETTE_A)
            if s.quirks != 0:
                parents[row, 1] = 0
            else:
                parents[row, 1] = _spin(cum, base, n, s.seed, gen, i, rng.ROULETTE_B)


def elitist_pool_size(fraction: float, n: int) -> int:
    """m = max(2, round(fraction * n)), at most n: the best m cars may parent."""
    return min(n, max(2, round(fraction * n)))


def select_parents(pop: PopulationFields) -> None:
    """Each run's parents by its own method; `pop.runs` and `pop.run_gen` hold the settings and generations (see `ga.breed`).

    - tournament and tournament_random: parent A uniform over all cars, A[i] = randint(n, seed,
      gen, i, 0, PARENT_A). For B the slots run in order i = 0..n-1 over one shared pool, an
      array of car indices whose first `left` entries are live (it starts empty). Before slot i,
      if left < tournament_size the pool is refilled to [0, 1, ..., n-1] and left = n. Then
      tournament_size draws d = 0.. each take r = randint(left, seed, gen, i, d, TOURNAMENT), pick
      member pool[r], move pool[left-1] into slot r and decrement left, so drawn members stay out
      of the pool for later slots. B is the drawn member with the best rank (fitness highest, ties
      to the lower index).
    - elitist: two distinct parents uniformly from the best m = elitist_pool_size cars: positions
      ia = randint(m, .., ELITIST_A) and ib = r2 + (r2 >= ia) with r2 = randint(m - 1, .., ELITIST_B),
      both keyed (seed, gen, i, 0); parents are order[ia], order[ib].
    - roulette: both parents fitness-proportional on weights w_i = fitness_i - min(fitness) (f64).
      target = u * sum(w) with u = uniform(seed, gen, i, 0, ROULETTE_A) (B: ROULETTE_B); the parent
      is the first index, in index order, whose running sum of w exceeds target (a binary search
      on serial f64 prefix sums, equal to the linear scan). If every weight is 0 the parent is
      randint(n) under the same key. The thesis's code always took slot 0 as the second parent
      (its listing, Appendix 3-5, Figure 3-6, fills CarPairs[i][1] from the first wheel slot);
      here B is drawn like A unless `thesis_quirks` asks for that defect.
    """
    _per_run(pop.fitness, pop.rank, pop.parents, pop.pool, pop.cum_weight, pop.runs, pop.run_gen)
    _per_car(pop.order, pop.parents, pop.cum_weight, pop.runs, pop.run_gen)


assert set(SELECTIONS) == {"tournament", "tournament_random", "elitist", "roulette"}, (
    "a new method needs a branch above"
)
