"""The genetic algorithm on Taichi fields: population state, parent selection, variation.

Imports `config` and `rng` only, never `sim/`. One generation's breeding is `breed`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..config import RunConfig
from .population import PopulationFields
from .select import SELECTORS
from .vary import write_offspring


def breed(pop: PopulationFields, cfg: RunConfig, gen: int) -> None:
    """Select parents, write offspring into the spare buffer, swap: `pop.current` is gen + 1.

    Needs `pop.set_fitness` for generation gen first; seed and rates come from cfg per call.
    """
    SELECTORS[cfg.selection](pop, cfg, gen)
    write_offspring(pop, cfg, gen)
    pop.swap()


# The generation key of the mutated copies `seed_from_driver` makes: one no run reaches, so its
# random numbers are never reused by a generation's breeding (generations are at most 1e6).
SEED_COPIES_GEN = 2**31 - 1


def seed_from_driver(pop: PopulationFields, cfg: RunConfig, genome: np.ndarray) -> None:
    """Generation 0 from one saved driver: slot 0 holds it unchanged, every other slot a copy
    mutated with cfg's mutation settings (the offspring kernel with both parents that driver)."""
    n = pop.n_pop
    pop.load_genomes(np.tile(np.asarray(genome, np.float32), (n, 1)))
    marks = np.zeros(n, np.float32)
    marks[0] = 1.0  # rank 0: the one elite, copied bit for bit
    pop.set_fitness(marks)
    pop.parents.from_numpy(np.zeros((n, 2), np.int32))
    plain = dataclasses.replace(cfg, elites=1, selection="tournament")  # no elites beyond 0, no resets
    write_offspring(pop, plain, SEED_COPIES_GEN)
    pop.swap()


__all__ = ["PopulationFields", "SELECTORS", "breed", "seed_from_driver", "write_offspring"]
