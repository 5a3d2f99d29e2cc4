"""The population: two genome buffers, fitness, ranking and parent indices, as Taichi fields.

Owns the GA's state. Imports only Taichi, NumPy and `rng` (never `sim/`). The simulator reads
`current`; `ga.breed` writes the next generation into the other buffer and calls `swap()`.
"""

import numpy as np
import taichi as ti

from .. import rng

# Offset that centres the 2^24 grid of `rng.uniform` values: 2u - 1 + 2^-24 lies in the open
# interval (-1, 1), symmetric about 0, and is exact in f32, so init and reset equal the NumPy twin.
HALF_STEP = 2.0**-24


@ti.func
def symmetric_unit(u):
    """A uniform u in [0, 1) mapped exactly onto the open interval (-1, 1)."""
    return u * 2.0 - 1.0 + ti.f32(HALF_STEP)


@ti.kernel
def _fill_uniform(genomes: ti.template(), runs: ti.template(), gen: ti.i32, purpose: ti.i32):
    """Row r * n + i (run r, car i) from run r's seed and init range, keyed (seed, gen, i, j, purpose)."""
    n = genomes.shape[0] // runs.shape[0]
    for row, j in genomes:
        r, i = row // n, row % n
        genomes[row, j] = symmetric_unit(rng.uniform(runs[r].seed, gen, i, j, purpose)) * runs[r].init_range


# Genes summed side by side in one task: each pass over the cars then reads whole cache lines
# (3x faster than one gene per task) while each gene's sum keeps its serial order.
STD_LANES = 8


@ti.kernel
def _gene_std(genomes: ti.template(), out: ti.template()):
    """Each run's population std (ddof 0) of each gene: parallel over (run, genes), serial f64 over its cars."""
    n_runs, n_w = out.shape[0], out.shape[1]
    n = genomes.shape[0] // n_runs
    for r, b in ti.ndrange(n_runs, (n_w + STD_LANES - 1) // STD_LANES):
        acc = ti.Vector.zero(ti.f64, STD_LANES)
        for i in range(n):
            for lane in ti.static(range(STD_LANES)):
                acc[lane] += ti.cast(genomes[r * n + i, ti.min(b * STD_LANES + lane, n_w - 1)], ti.f64)
        mean = acc / n
        sq = ti.Vector.zero(ti.f64, STD_LANES)
        for i in range(n):
            for lane in ti.static(range(STD_LANES)):
                d = ti.cast(genomes[r * n + i, ti.min(b * STD_LANES + lane, n_w - 1)], ti.f64) - mean[lane]
                sq[lane] += d * d
        for lane in ti.static(range(STD_LANES)):
            if b * STD_LANES + lane < n_w:
                out[r, b * STD_LANES + lane] = ti.sqrt(sq[lane] / n)


@ti.kernel
def _mean_per_run(values: ti.template(), out: ti.template()):
    """out[r] = mean of values[r, :], summed serially in gene order (parallel over runs)."""
    for r in range(values.shape[0]):
        acc = ti.f64(0.0)
        for j in range(values.shape[1]):
            acc += values[r, j]
        out[r] = acc / values.shape[1]


def ranking(fitness: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(order, rank): indices best first with ties to the lower index, and its inverse."""
    order, rank = ranking_per_run(np.asarray(fitness)[None, :])
    return order[0], rank[0]


def ranking_per_run(fitness: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`ranking` of each row of (n_runs, n) fitness: (order, rank), each (n_runs, n) of car indices in the run."""
    n_runs, n = fitness.shape
    cars = np.broadcast_to(np.arange(n), (n_runs, n))
    runs = np.broadcast_to(np.arange(n_runs)[:, None], (n_runs, n))
    flat = np.lexsort((cars.ravel(), -fitness.astype(np.float64).ravel(), runs.ravel()))
    order = (flat.reshape(n_runs, n) % n).astype(np.int32)
    rank = np.empty((n_runs, n), dtype=np.int32)
    np.put_along_axis(rank, order, np.broadcast_to(np.arange(n, dtype=np.int32), (n_runs, n)), axis=1)
    return order, rank


# Each run's GA settings, one struct per run (uploaded when they change), and its generation (uploaded
# before every breeding), so runs of different methods, rates, seeds and ages breed in the same launches.
RunSettings = ti.types.struct(
    seed=ti.i32,
    selection=ti.i32,
    tournament_size=ti.i32,
    elitist_m=ti.i32,
    elites=ti.i32,
    n_reset=ti.i32,
    mutation=ti.i32,
    quirks=ti.i32,
    chance=ti.f32,
    rate=ti.f32,
    init_range=ti.f32,
)


_INT_MEMBERS = tuple(k for k, kind in RunSettings.members.items() if kind != ti.f32)
_FLOAT_MEMBERS = tuple(k for k, kind in RunSettings.members.items() if kind == ti.f32)


@ti.kernel
def _write_settings(
    runs: ti.template(), ints: ti.types.ndarray(dtype=ti.i32, ndim=2), floats: ti.types.ndarray(dtype=ti.f32, ndim=2)
):
    """runs[r]'s members from row r of ints (the i32 members in order) and floats (the f32 ones): one
    kernel for the whole struct, where its from_numpy compiles one per member (11, about 0.6 s cold)."""
    for r in range(runs.shape[0]):
        for k in ti.static(range(len(_INT_MEMBERS))):
            ti.static(getattr(runs, _INT_MEMBERS[k]))[r] = ints[r, k]
        for k in ti.static(range(len(_FLOAT_MEMBERS))):
            ti.static(getattr(runs, _FLOAT_MEMBERS[k]))[r] = floats[r, k]


@ti.data_oriented
class PopulationFields:
    """Genomes, fitness and selection state of `n_runs` runs of `n_pop` cars of `n_weights` weights.

    Run r owns rows r * n_pop .. (r + 1) * n_pop - 1 of every per-car field; `order`, `rank` and
    `parents` hold car indices within the run, so a run bred in a batch equals the run bred alone.
    Sizes are fixed here; each run's seed, generation and rates reach the kernels per call (`runs`).
    """

    def __init__(self, n_pop: int, n_weights: int, n_runs: int = 1):
        if n_pop < 2 or n_weights < 1 or n_runs < 1:
            raise ValueError(f"need n_pop >= 2, n_weights >= 1, n_runs >= 1, got {n_pop}, {n_weights}, {n_runs}")
        self.n_pop = n_pop
        self.n_weights = n_weights
        self.n_runs = n_runs
        rows = n_runs * n_pop
        # two (rows, n_weights) f32 network weights [1]: one read by the simulator, one bred into
        self.buffers = (ti.field(ti.f32, shape=(rows, n_weights)), ti.field(ti.f32, shape=(rows, n_weights)))
        self.fitness = ti.field(ti.f32, shape=rows)  # (rows,) f32 fitness, larger is better
        self.order = ti.field(ti.i32, shape=rows)  # (rows,) i32 car index in its run, best first
        self.rank = ti.field(ti.i32, shape=rows)  # (rows,) i32 position in its run's `order`, 0 = best
        self.parents = ti.field(ti.i32, shape=(rows, 2))  # (rows, 2) i32 parent car indices (in the run) of slot i
        self.pool = ti.field(ti.i32, shape=rows)  # (rows,) i32 scratch: tournament pool
        self.cum_weight = ti.field(ti.f64, shape=rows)  # (rows,) f64 scratch: roulette prefix sums
        self.gene_std = ti.field(ti.f64, shape=(n_runs, n_weights))  # (n_runs, n_weights) f64 scratch: per-gene std
        self.run_diversity = ti.field(ti.f64, shape=n_runs)  # (n_runs,) f64 mean gene std of each run
        self.runs = RunSettings.field(shape=n_runs)  # (n_runs,) each run's GA settings
        self.run_gen = ti.field(ti.i32, shape=n_runs)  # (n_runs,) i32 the generation each run breeds from
        self._active = 0
        self._uploaded: list | None = None

    # ------------------------------------------------------------ buffers

    @property
    def current(self):
        """The active genome buffer, (rows, n_weights) f32: the generation being evaluated."""
        return self.buffers[self._active]

    @property
    def spare(self):
        """The inactive genome buffer that breeding writes offspring into."""
        return self.buffers[1 - self._active]

    def swap(self) -> None:
        """Make the freshly bred buffer the current one."""
        self._active = 1 - self._active

    def set_runs(self, settings: list[dict], gens) -> None:
        """Each run's settings (a dict of RunSettings members per run; see ga.run_settings), uploaded
        only when they differ from the last ones, and each run's generation."""
        if len(settings) != self.n_runs or len(gens) != self.n_runs:
            raise ValueError(f"need settings and generations for {self.n_runs} runs, got {len(settings)}, {len(gens)}")
        if settings != self._uploaded:
            _write_settings(
                self.runs,
                np.array([[st[k] for k in _INT_MEMBERS] for st in settings], np.int32),
                np.array([[st[k] for k in _FLOAT_MEMBERS] for st in settings], np.float32),
            )
            self._uploaded = [dict(st) for st in settings]
        self.run_gen.from_numpy(np.asarray(gens, np.int32))

    # ------------------------------------------------------------ generation boundaries

    def init_random(self, seed, init_range) -> None:
        """Weights uniform in (-a, a), keyed (seed, gen 0, car i, gene j, INIT); seed and init_range
        are one value, or one per run."""
        seeds = np.broadcast_to(np.asarray(seed, np.int64), (self.n_runs,))
        ranges = np.broadcast_to(np.asarray(init_range, np.float64), (self.n_runs,))
        self.set_runs(
            [{**_NO_GA, "seed": int(s), "init_range": float(a)} for s, a in zip(seeds, ranges)], [0] * self.n_runs
        )
        _fill_uniform(self.current, self.runs, 0, rng.INIT)

    def set_fitness(self, fitness_np: np.ndarray) -> None:
        """Upload the generation's fitness, (rows,) run-major, and each run's ranking (one bulk write each)."""
        f = np.asarray(fitness_np, dtype=np.float32)
        if f.shape != (self.n_runs * self.n_pop,):
            raise ValueError(f"fitness must have shape ({self.n_runs * self.n_pop},), got {f.shape}")
        if not np.all(np.isfinite(f)):
            raise ValueError(f"fitness holds {int(np.sum(~np.isfinite(f)))} non-finite values")
        order, rank = ranking_per_run(f.reshape(self.n_runs, self.n_pop))
        self.fitness.from_numpy(f)
        self.order.from_numpy(order.ravel())
        self.rank.from_numpy(rank.ravel())

    def diversities(self) -> np.ndarray:
        """(n_runs,) f64: each run's mean over genes of its population std (ddof 0) of the current genomes."""
        _gene_std(self.current, self.gene_std)
        _mean_per_run(self.gene_std, self.run_diversity)
        return self.run_diversity.to_numpy()

    def diversity(self) -> float:
        """`diversities` of a population of one run."""
        return float(self.diversities()[0])

    # ------------------------------------------------------------ bulk I/O

    def genomes_numpy(self) -> np.ndarray:
        """(rows, n_weights) f32, run-major."""
        return self.current.to_numpy()

    def load_genomes(self, genomes: np.ndarray) -> None:
        g = np.asarray(genomes, dtype=np.float32)
        shape = (self.n_runs * self.n_pop, self.n_weights)
        if g.shape != shape:
            raise ValueError(f"genomes must have shape {shape}, got {g.shape}")
        self.current.from_numpy(np.ascontiguousarray(g))

    def state_dict(self) -> dict[str, np.ndarray]:
        """Genomes and fitness; order and rank follow from fitness, parents are rewritten per use."""
        return {"genomes": self.genomes_numpy(), "fitness": self.fitness.to_numpy()}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        self.load_genomes(state["genomes"])
        self.set_fitness(state["fitness"])


# Settings that concern breeding only, zero where a kernel needs just the seed and init range
_NO_GA = {k: 0 for k in RunSettings.members}
