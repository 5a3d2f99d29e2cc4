"""The generation loop: evaluate every car, record, breed, checkpoint. The only module that joins sim/ and ga/.

One generation reads as a recipe: reset -> run -> fitness and route progress (the bulk reads) -> records -> breed.
A checkpoint holds the bred population, so a resumed run repeats the uninterrupted one exactly.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from . import config as config_mod
from . import records
from .config import RunConfig
from .errors import ConfigError
from .ga import breed
from .ga.population import PopulationFields
from .scenario.store import load_scenario
from .sim.policy import genome_size
from .sim.rollout import Rollout


@dataclass
class RunState:
    """What the loop carries between generations (all NumPy or plain values)."""

    history: list[dict] = field(default_factory=list)
    best_genome: np.ndarray | None = None
    best_fitness: float = -np.inf
    best_generation: int = -1
    wall_s: float = 0.0


class Interrupted(Exception):
    """Ctrl-C or SIGTERM arrived; the checkpoint of the last finished generation is on disk."""


def _on_main_thread() -> bool:
    """Python lets only the main thread install signal handlers (a dask worker runs tasks on others)."""
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def _interrupts_deferred():
    """Hold SIGINT/SIGTERM while records are written, then raise once they are safe."""
    if not _on_main_thread():
        yield
        return
    pending = []

    def hold(signum, frame):
        pending.append(signum)

    old = {s: signal.signal(s, hold) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if pending:
            raise KeyboardInterrupt


def _raise_on_term(signum, frame):
    raise KeyboardInterrupt


def prepare_run_dir(cfg: RunConfig, out_dir: Path) -> None:
    """A new run directory holding the resolved config; refuses to overwrite another run."""
    out_dir.mkdir(parents=True, exist_ok=True)
    if (out_dir / "checkpoint.npz").exists() or (out_dir / "history.csv").exists():
        raise ConfigError("already holds a run; use --resume DIR to continue it, or another --out",
                          file=str(out_dir))
    records.write_atomic(out_dir / "config.yaml", config_mod.dump(cfg))


def load_for_resume(run_dir: Path, overrides: list[str]) -> RunConfig:
    """The saved config of a stopped run, with `--set` overrides (only more generations change it)."""
    path = run_dir / "config.yaml"
    if not (run_dir / "checkpoint.npz").exists():
        raise ConfigError("no checkpoint.npz to resume from", file=str(run_dir))
    data = config_mod.read_yaml_mapping(path)
    cfg = config_mod.resolve(data, overrides, file=str(path))
    saved = config_mod.resolve(data, [], file=str(path))
    if cfg.digest() != saved.digest():
        raise ConfigError("--resume accepts only generations= and checkpoint_every= overrides; "
                          "start a new run to change anything else", file=str(path))
    records.write_atomic(path, config_mod.dump(cfg))
    return cfg


def evolve(cfg: RunConfig, name: str, out_dir: Path, *, resume: bool = False,
           progress: Callable[[dict, RunConfig, float], None] | None = None,
           threads: int | None = None, arch: str = "cpu") -> dict:
    """Run (or continue) an evolution in `out_dir`; returns the summary written to summary.json."""
    out_dir = Path(out_dir)
    scenario = load_scenario(cfg.scenario)
    n_weights = genome_size(cfg.layer_sizes)
    pop = PopulationFields(cfg.population, n_weights)
    sim = Rollout(cfg, scenario, cfg.population)

    state = RunState()
    start_gen = 0
    if resume:
        ckpt = records.Checkpoint.load(out_dir)
        if ckpt.config_digest != cfg.digest() or ckpt.genomes.shape != (cfg.population, n_weights):
            raise ConfigError("the checkpoint belongs to a different config", file=str(out_dir / "checkpoint.npz"))
        pop.load_genomes(ckpt.genomes)
        state = RunState(history=ckpt.history, best_genome=ckpt.best_genome, best_fitness=ckpt.best_fitness,
                         best_generation=ckpt.best_generation, wall_s=ckpt.wall_s)
        start_gen = ckpt.generation
    else:
        pop.init_random(cfg.seed, cfg.network.init_range)

    def checkpoint(generation: int) -> None:
        records.Checkpoint(generation=generation, genomes=pop.genomes_numpy(), fitness=pop.fitness.to_numpy(),
                           config_digest=cfg.digest(), history=state.history,
                           best_genome=state.best_genome if state.best_genome is not None
                           else np.zeros(n_weights, np.float32),
                           best_fitness=state.best_fitness, best_generation=state.best_generation,
                           wall_s=state.wall_s).save(out_dir)

    old_term = signal.signal(signal.SIGTERM, _raise_on_term) if _on_main_thread() else None
    gen = start_gen
    try:
        for gen in range(start_gen, cfg.generations):
            t0 = time.perf_counter()
            sim.reset()
            stats = sim.run(pop.current)
            fitness = sim.fitness()
            route_progress = sim.progress()  # before trajectory() below drives car 0 again
            with _interrupts_deferred():
                pop.set_fitness(fitness)
                diversity = pop.diversity()
                best_i = int(np.lexsort((np.arange(len(fitness)), -fitness))[0])
                improved = fitness[best_i] > state.best_fitness
                if improved or cfg.record_best:
                    best_genome = pop.genomes_numpy()[best_i].copy()
                if improved:
                    state.best_genome = best_genome
                    state.best_fitness = float(fitness[best_i])
                    state.best_generation = gen
                    records.save_best(out_dir, best_genome, state.best_fitness, gen, cfg.layer_sizes)
                if cfg.record_best:
                    records.save_trajectory(out_dir, gen, sim.trajectory(best_genome))
                breed(pop, cfg, gen)
                wall = time.perf_counter() - t0
                state.wall_s += wall
                row = records.generation_row(gen, fitness, route_progress, stats["alive_at_end"], diversity,
                                             stats["sim_steps"], stats["car_steps"], wall)
                state.history.append(row)
                records.write_atomic(out_dir / "history.csv", records.history_csv(state.history))
                done = gen + 1
                if done % cfg.checkpoint_every == 0 or done == cfg.generations:
                    checkpoint(done)
            if progress:
                progress(row, cfg, state.wall_s)
    except KeyboardInterrupt:
        # pop.current holds generation `gen` before evaluation (breeding is never interrupted midway).
        with _interrupts_deferred():
            if len(state.history) > 0 and state.history[-1]["generation"] == gen:
                gen += 1  # the signal came after this generation's records were complete
            checkpoint(gen)
            _write_summary(cfg, name, out_dir, state, threads, arch)
        raise Interrupted from None
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
    return _write_summary(cfg, name, out_dir, state, threads, arch)


def _write_summary(cfg: RunConfig, name: str, out_dir: Path, state: RunState, threads, arch) -> dict:
    car_steps = sum(r["car_steps"] for r in state.history)
    sim_wall = sum(r["wall_s"] for r in state.history)
    summary = {
        "config_name": name,
        "scenario": cfg.scenario,
        "seed": cfg.seed,
        "population": cfg.population,
        "generations_done": len(state.history),
        "generations": cfg.generations,
        "best_fitness": state.best_fitness if state.history else None,
        "best_generation": state.best_generation,
        "final_max_fitness": state.history[-1]["max_fitness"] if state.history else None,
        "final_median_fitness": state.history[-1]["median_fitness"] if state.history else None,
        "wall_s": state.wall_s,
        "car_steps": car_steps,
        "car_steps_per_s": car_steps / sim_wall if sim_wall > 0 else 0.0,
        "threads": threads,
        "arch": arch,
        "config_digest": cfg.digest(),
    }
    records.write_summary(out_dir, summary)
    return summary
