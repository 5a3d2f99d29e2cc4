"""The generation loop: evaluate every car, record, breed, checkpoint. The only module that joins sim/ and ga/.

One generation reads as a recipe: reset -> run -> fitness and route progress (the bulk reads) -> records -> breed;
reporters (progress lines, recordings, live views) are called at fixed points of it.
A checkpoint holds the bred population, so a resumed run repeats the uninterrupted one exactly.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from . import records, recordings
from .config import RunConfig, scenario_label
from .errors import ConfigError
from .ga import breed, seed_from_driver
from .ga.population import PopulationFields
from .memory import check as check_memory
from .reporters import Generation, Recorder, Reporter
from .rundir import RunDir, lock_directory, unlock_directory
from .scenario.store import load_scenario
from .sim.episodes import EpisodeSet, aggregate
from .sim.policy import genome_size


@dataclass
class RunState:
    """What the loop carries between generations (all NumPy or plain values)."""

    history: list[dict] = field(default_factory=list)
    best_genome: np.ndarray | None = None
    best_fitness: float = -np.inf
    best_generation: int = -1
    wall_s: float = 0.0
    episode_history: list[dict] = field(default_factory=list)  # rows of history_by_episode.csv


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


def evolve(cfg: RunConfig, name: str, out_dir: Path, *, resume: bool = False,
           reporters: Sequence[Reporter] = (), threads: int | None = None, arch: str = "cpu",
           initial_genomes: np.ndarray | None = None, initial_driver: np.ndarray | None = None) -> dict:
    """Run (or continue) an evolution in `out_dir`; returns the summary written to summary.json.

    reporters: progress lines, live views, your own (see `reporters`); the recorder is always on.
    A new run's generation 0 (`--init-from`): initial_genomes (population, n_weights) as they are, or
    initial_driver (n_weights,) unchanged plus mutated copies; else random genomes.
    """
    out_dir = Path(out_dir)
    lock_directory(out_dir)  # held already when RunDir.create made it; released when evolve returns
    try:
        return _evolve(cfg, name, out_dir, resume, reporters, threads, arch, initial_genomes, initial_driver)
    finally:
        unlock_directory(out_dir)


def _evolve(cfg, name, out_dir, resume, reporters, threads, arch, initial_genomes, initial_driver) -> dict:
    reporters = [Recorder(), *reporters]
    n_weights = genome_size(cfg.layer_sizes)
    pop = PopulationFields(cfg.population, n_weights)
    scenarios = [(scenario_label(ref), load_scenario(ref)) for ref in cfg.scenarios]
    check_memory(cfg, [sc for _, sc in scenarios])  # before Taichi allocates (a sweep's run reports it)
    sim = EpisodeSet(cfg, scenarios, cfg.population, cfg.episode.spawns, record=cfg.records_poses)
    by_episode = sim.n_episodes > 1

    state = RunState()
    start_gen = 0
    if resume:
        ckpt = RunDir(out_dir).checkpoint()
        if ckpt.config_digest != cfg.digest() or ckpt.genomes.shape != (cfg.population, n_weights):
            raise ConfigError("the checkpoint belongs to a different config", file=str(out_dir / "checkpoint.npz"))
        pop.load_genomes(ckpt.genomes)
        state = RunState(history=ckpt.history, best_genome=ckpt.best_genome, best_fitness=ckpt.best_fitness,
                         best_generation=ckpt.best_generation, wall_s=ckpt.wall_s,
                         episode_history=list(ckpt.episode_history or []))
        start_gen = ckpt.generation
        # history.csv may lag or lead the checkpoint (killed between the two writes, or damaged): the
        # checkpoint's own copy is the truth, written back before anything else
        records.write_atomic(out_dir / "history.csv", records.history_csv(state.history))
        if by_episode:
            records.write_atomic(out_dir / "history_by_episode.csv",
                                 records.episode_history_csv(state.episode_history))
    elif initial_genomes is not None:
        pop.load_genomes(initial_genomes)
    elif initial_driver is not None:
        seed_from_driver(pop, cfg, initial_driver)
    else:
        pop.init_random(cfg.seed, cfg.network.init_range)
    evaluated = np.zeros((cfg.population, n_weights), np.float32)  # the genomes `fitness` belongs to
    if resume and ckpt.evaluated_genomes is not None:
        evaluated = ckpt.evaluated_genomes

    def checkpoint(generation: int) -> None:
        records.Checkpoint(generation=generation, genomes=pop.genomes_numpy(), fitness=pop.fitness.to_numpy(),
                           config_digest=cfg.digest(), history=state.history,
                           best_genome=state.best_genome if state.best_genome is not None
                           else np.zeros(n_weights, np.float32),
                           best_fitness=state.best_fitness, best_generation=state.best_generation,
                           wall_s=state.wall_s, evaluated_genomes=evaluated,
                           episode_history=state.episode_history if by_episode else None).save(out_dir)

    old_term = signal.signal(signal.SIGTERM, _raise_on_term) if _on_main_thread() else None
    gen = start_gen
    for r in reporters:
        r.on_run_start(cfg, out_dir, start_gen)
    try:
        for gen in range(start_gen, cfg.generations):
            t0 = time.perf_counter()
            report = Generation(index=gen, cfg=cfg, out_dir=out_dir, sim=sim, run_wall_s=state.wall_s)
            for r in reporters:
                r.on_generation_start(report)

            def on_chunk(steps_done: int, cars_driving: int) -> None:
                for r in reporters:
                    r.on_chunk(report, steps_done, cars_driving)

            stats = sim.run(pop.current, record=report.record, on_chunk=on_chunk, chunk_steps=report.chunk_steps)
            episodes = sim.results()
            fitness = aggregate(episodes["fitness"], cfg.fitness_aggregate)
            report.fitness, report.episodes = fitness, episodes
            route_progress = aggregate(episodes["progress_m"], "mean")
            with _interrupts_deferred():
                pop.set_fitness(fitness)
                diversity = pop.diversity()
                evaluated = pop.genomes_numpy()
                best_i = int(recordings.ranking(fitness)[0][0])
                if fitness[best_i] > state.best_fitness:
                    state.best_genome = evaluated[best_i].copy()
                    state.best_fitness = float(fitness[best_i])
                    state.best_generation = gen
                    records.save_best(out_dir, state.best_genome, state.best_fitness, gen, cfg.layer_sizes)
                breed(pop, cfg, gen)
                wall = time.perf_counter() - t0
                state.wall_s += wall
                row = records.generation_row(gen, fitness, route_progress, stats["alive_at_end"], diversity,
                                             stats["sim_steps"], stats["car_steps"], wall)
                state.history.append(row)
                records.write_atomic(out_dir / "history.csv", records.history_csv(state.history))
                if by_episode:
                    state.episode_history += records.episode_rows(gen, sim.labels, episodes["fitness"],
                                                                  episodes["progress_m"])
                    records.write_atomic(out_dir / "history_by_episode.csv",
                                         records.episode_history_csv(state.episode_history))
                report.row, report.run_wall_s = row, state.wall_s
                for r in reporters:  # before the checkpoint: a resumed run never lacks a recording
                    r.on_generation_end(report)
                done = gen + 1
                if done % cfg.checkpoint_every == 0 or done == cfg.generations:
                    checkpoint(done)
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
    summary = _write_summary(cfg, name, out_dir, state, threads, arch)
    for r in reporters:
        r.on_run_end(summary)
    return summary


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
