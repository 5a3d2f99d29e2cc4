"""taichi-ads: a genetic algorithm evolves neural-network drivers on city streets, simulated in Taichi."""

__version__ = "0.1.0"
