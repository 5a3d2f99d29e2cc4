"""The genetic algorithm on Taichi fields: population state, parent selection, variation.

Imports `config` and `rng` only, never `sim/`. One generation's breeding is `breed`.
"""

from __future__ import annotations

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


__all__ = ["PopulationFields", "SELECTORS", "breed", "write_offspring"]
