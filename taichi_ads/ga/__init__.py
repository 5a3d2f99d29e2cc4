"""The genetic algorithm on Taichi fields: population state, parent selection, variation.

Imports `config`, `methods` and `rng` only, never `sim/`. One generation's breeding is `breed`,
for one run or a batch of runs bred together (each with its own settings and generation).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from ..config import RunConfig
from ..methods import MUTATIONS, SELECTIONS
from .population import PopulationFields
from .select import elitist_pool_size, select_parents
from .vary import write_offspring


def reset_count(cfg: RunConfig, n: int) -> int:
    """Cars given fresh genomes: floor(random_fraction * n) under a method that resets its worst, else 0."""
    return math.floor(cfg.random_fraction * n) if SELECTIONS[cfg.selection].resets_worst else 0


def run_settings(cfg: RunConfig, n_pop: int) -> dict:
    """One run's `population.RunSettings`."""
    method = SELECTIONS[cfg.selection]
    if method.tournament and not 1 <= cfg.tournament_size <= n_pop:
        raise ValueError(f"tournament_size {cfg.tournament_size} must be 1 to n_pop ({n_pop})")
    return {
        "seed": int(cfg.seed),
        "selection": method.code,
        "tournament_size": int(cfg.tournament_size),
        "elitist_m": elitist_pool_size(cfg.elitist_fraction, n_pop),
        "elites": min(int(cfg.elites), n_pop),
        "n_reset": reset_count(cfg, n_pop),
        "mutation": MUTATIONS[cfg.mutation].code,
        "quirks": int(cfg.thesis_quirks),
        "chance": float(cfg.mutation_chance),
        "rate": cfg.mutation_rate / 100.0,
        "init_range": float(cfg.network.init_range),
    }


def configure(pop: PopulationFields, cfgs: RunConfig | Sequence[RunConfig], gens: int | Sequence[int]) -> None:
    """Upload each run's settings for generation gens[r] (one config and generation for a lone run)."""
    cfgs = [cfgs] if isinstance(cfgs, RunConfig) else list(cfgs)
    gens = [gens] * len(cfgs) if isinstance(gens, (int, np.integer)) else list(gens)
    if len(cfgs) != len(gens):
        raise ValueError(f"{len(cfgs)} configs for {len(gens)} generations")
    pop.set_runs([run_settings(c, pop.n_pop) for c in cfgs], gens)


def breed(pop: PopulationFields, cfgs: RunConfig | Sequence[RunConfig], gens: int | Sequence[int]) -> None:
    """Select parents, write offspring into the spare buffer, swap: `pop.current` is each run's gen + 1.

    Needs `pop.set_fitness` for the generation first; run r breeds with cfgs[r] at generation gens[r].
    """
    configure(pop, cfgs, gens)
    select_parents(pop)
    write_offspring(pop)
    pop.swap()


# The generation key of the mutated copies `seed_from_driver` makes: one no run reaches, so its
# random numbers are never reused by a generation's breeding (generations are at most 1e6).
SEED_COPIES_GEN = 2**31 - 1


def seed_from_driver(pop: PopulationFields, cfg: RunConfig, genome: np.ndarray) -> None:
    """Generation 0 of a lone run from one saved driver: slot 0 holds it unchanged, every other
    slot a copy mutated with cfg's mutation settings (the offspring kernel with both parents that driver)."""
    n = pop.n_pop
    pop.load_genomes(np.tile(np.asarray(genome, np.float32), (n, 1)))
    marks = np.zeros(n, np.float32)
    marks[0] = 1.0  # rank 0: the one elite, copied bit for bit
    pop.set_fitness(marks)
    pop.parents.from_numpy(np.zeros((n, 2), np.int32))
    plain = dataclasses.replace(cfg, elites=1, selection="tournament")  # no elites beyond 0, no resets
    configure(pop, plain, SEED_COPIES_GEN)
    write_offspring(pop)
    pop.swap()


__all__ = [
    "PopulationFields",
    "breed",
    "configure",
    "reset_count",
    "run_settings",
    "seed_from_driver",
    "select_parents",
    "write_offspring",
]
