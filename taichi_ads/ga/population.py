"""The population: two genome buffers, fitness, ranking and parent indices, as Taichi fields.

Owns the GA's state. Imports only Taichi, NumPy and `rng` (never `sim/`). The simulator reads
`current`; `ga.breed` writes the next generation into the other buffer and calls `swap()`.
"""

import numpy as np
import taichi as ti

from .. import rng

# Offset that centres the 2^24 grid of `rng.uniform` values: 2u - 1 + 2^-24 lies in the open
# interval (-1, 1), symmetric about 0, and is exact in f32, so init and reset equal the NumPy twin.
HALF_STEP = 2.0 ** -24


@ti.func
def symmetric_unit(u):
    """A uniform u in [0, 1) mapped exactly onto the open interval (-1, 1)."""
    return u * 2.0 - 1.0 + ti.f32(HALF_STEP)


@ti.kernel
def _fill_uniform(genomes: ti.template(), a: ti.f32, seed: ti.i32, gen: ti.i32, purpose: ti.i32):
    for i, j in genomes:
        genomes[i, j] = symmetric_unit(rng.uniform(seed, gen, i, j, purpose)) * a


# Genes summed side by side in one task: each pass over the cars then reads whole cache lines
# (3x faster than one gene per task) while each gene's sum keeps its serial order.
STD_LANES = 8


@ti.kernel
def _gene_std(genomes: ti.template(), out: ti.template()):
    """Population std (ddof 0) of each gene: parallel over genes, serial f64 over individuals."""
    n, n_w = genomes.shape[0], genomes.shape[1]
    for b in range((n_w + STD_LANES - 1) // STD_LANES):
        acc = ti.Vector.zero(ti.f64, STD_LANES)
        for i in range(n):
            for lane in ti.static(range(STD_LANES)):
                acc[lane] += ti.cast(genomes[i, ti.min(b * STD_LANES + lane, n_w - 1)], ti.f64)
        mean = acc / n
        sq = ti.Vector.zero(ti.f64, STD_LANES)
        for i in range(n):
            for lane in ti.static(range(STD_LANES)):
                d = ti.cast(genomes[i, ti.min(b * STD_LANES + lane, n_w - 1)], ti.f64) - mean[lane]
                sq[lane] += d * d
        for lane in ti.static(range(STD_LANES)):
            if b * STD_LANES + lane < n_w:
                out[b * STD_LANES + lane] = ti.sqrt(sq[lane] / n)


@ti.kernel
def _mean_serial(values: ti.template()) -> ti.f64:
    acc = ti.f64(0.0)
    ti.loop_config(serialize=True)
    for j in range(values.shape[0]):
        acc += values[j]
    return acc / values.shape[0]


def ranking(fitness: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(order, rank): indices best first with ties to the lower index, and its inverse."""
    n = fitness.shape[0]
    order = np.lexsort((np.arange(n), -fitness.astype(np.float64))).astype(np.int32)
    rank = np.empty(n, dtype=np.int32)
    rank[order] = np.arange(n, dtype=np.int32)
    return order, rank


@ti.data_oriented
class PopulationFields:
    """Genomes, fitness and selection state for `n_pop` cars of `n_weights` weights each.

    Sizes are fixed here; seed, generation and rates reach the kernels as arguments per call.
    """

    def __init__(self, n_pop: int, n_weights: int):
        if n_pop < 2 or n_weights < 1:
            raise ValueError(f"need n_pop >= 2 and n_weights >= 1, got {n_pop}, {n_weights}")
        self.n_pop = n_pop
        self.n_weights = n_weights
        # two (n_pop, n_weights) f32 network weights [1]: one read by the simulator, one bred into
        self.buffers = (ti.field(ti.f32, shape=(n_pop, n_weights)),
                        ti.field(ti.f32, shape=(n_pop, n_weights)))
        self.fitness = ti.field(ti.f32, shape=n_pop)     # (n_pop,) f32 fitness, larger is better
        self.order = ti.field(ti.i32, shape=n_pop)       # (n_pop,) i32 car index, best first
        self.rank = ti.field(ti.i32, shape=n_pop)        # (n_pop,) i32 position in `order`, 0 = best
        self.parents = ti.field(ti.i32, shape=(n_pop, 2))  # (n_pop, 2) i32 parent car indices of slot i
        self.pool = ti.field(ti.i32, shape=n_pop)        # (n_pop,) i32 scratch: tournament pool
        self.cum_weight = ti.field(ti.f64, shape=n_pop)  # (n_pop,) f64 scratch: roulette prefix sums
        self.gene_std = ti.field(ti.f64, shape=n_weights)  # (n_weights,) f64 scratch: per-gene std
        self._active = 0

    # ------------------------------------------------------------ buffers

    @property
    def current(self):
        """The active genome buffer, (n_pop, n_weights) f32: the generation being evaluated."""
        return self.buffers[self._active]

    @property
    def spare(self):
        """The inactive genome buffer that breeding writes offspring into."""
        return self.buffers[1 - self._active]

    def swap(self) -> None:
        """Make the freshly bred buffer the current one."""
        self._active = 1 - self._active

    # ------------------------------------------------------------ generation boundaries

    def init_random(self, seed: int, init_range: float) -> None:
        """Weights uniform in (-a, a), keyed (seed, gen 0, car i, gene j, INIT)."""
        _fill_uniform(self.current, float(init_range), int(seed), 0, rng.INIT)

    def set_fitness(self, fitness_np: np.ndarray) -> None:
        """Upload the generation's fitness and its ranking (the generation's one bulk write)."""
        f = np.asarray(fitness_np, dtype=np.float32)
        if f.shape != (self.n_pop,):
            raise ValueError(f"fitness must have shape ({self.n_pop},), got {f.shape}")
        if not np.all(np.isfinite(f)):
            raise ValueError(f"fitness holds {int(np.sum(~np.isfinite(f)))} non-finite values")
        order, rank = ranking(f)
        self.fitness.from_numpy(f)
        self.order.from_numpy(order)
        self.rank.from_numpy(rank)

    def diversity(self) -> float:
        """Mean over genes of the population std (ddof 0) of the current genomes."""
        _gene_std(self.current, self.gene_std)
        return float(_mean_serial(self.gene_std))

    # ------------------------------------------------------------ bulk I/O

    def genomes_numpy(self) -> np.ndarray:
        return self.current.to_numpy()

    def load_genomes(self, genomes: np.ndarray) -> None:
        g = np.asarray(genomes, dtype=np.float32)
        if g.shape != (self.n_pop, self.n_weights):
            raise ValueError(f"genomes must have shape ({self.n_pop}, {self.n_weights}), got {g.shape}")
        self.current.from_numpy(np.ascontiguousarray(g))

    def state_dict(self) -> dict[str, np.ndarray]:
        """Genomes and fitness; order and rank follow from fitness, parents are rewritten per use."""
        return {"genomes": self.genomes_numpy(), "fitness": self.fitness.to_numpy()}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        self.load_genomes(state["genomes"])
        self.set_fitness(state["fitness"])
