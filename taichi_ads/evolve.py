"""`taichi_ads.evolve.evolve`: a public path the README's Python example uses; the loop lives in `run.evolve`."""

from .run.evolve import evolve

__all__ = ["evolve"]
