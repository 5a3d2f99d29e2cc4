"""`RecordsWriter`: the reporter that owns the files a run's generations leave, and when they are due.

history.csv (and history_by_episode.csv), best.npz, recordings/ and checkpoint.npz are written
together, the checkpoint last (a resumed run never lacks a recording, and history.csv always agrees
with the checkpoint), at most every RECORDS_EVERY_S and at the run's end or interruption: a
generation of 20 cars takes tens of milliseconds, and writing every one of them cost a quarter of a
thesis run. A killed run redoes the few seconds since its last records, to the same results.
The generation loop scores into the run's state (a `records.Checkpoint`); this writer only writes it.
Never imports Taichi.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .. import atomic
from ..files import records
from .reporters import Generation, Recorder, Reporter, Wants

RECORDS_EVERY_S = 2.0  # a run's records are written at most this often while it runs [s]


class RecordsWriter(Reporter):
    """A run's records: its state and history log (held by the loop), the recordings it makes."""

    def __init__(self, cfg, out_dir: Path, state: records.Checkpoint, log: records.HistoryLog, resumed: bool):
        self.cfg, self.out_dir, self.state, self.log, self.resumed = cfg, Path(out_dir), state, log, resumed
        self.recorder = Recorder()
        self.by_episode = False  # the run drives several episodes: history_by_episode.csv too (set at start)
        self.last_write: float | None = None  # perf_counter of the last records written; None: none yet
        self.best_unsaved = False

    def on_run_start(self, cfg, out_dir: Path, first_generation: int) -> None:
        if self.resumed:
            # history.csv may lag or lead the checkpoint (killed between the two writes, or damaged): the
            # checkpoint's own copy is the truth, written back before anything else
            self.write_histories()

    def on_generation_start(self, gen: Generation) -> Wants | None:
        return self.recorder.on_generation_start(gen)

    def on_generation_end(self, gen: Generation) -> None:
        self.recorder.on_generation_end(gen)
        if self.state.best_generation == gen.index:  # the loop found a new best in this generation
            self.best_unsaved = True

    def due(self, generations_done: int) -> bool:
        """After a generation: at the run's end, and at multiples of checkpoint_every once RECORDS_EVERY_S
        have passed since the last records (the first generation's are written at once)."""
        if generations_done == self.cfg.generations:
            return True
        if generations_done % self.cfg.checkpoint_every != 0:
            return False
        return self.last_write is None or time.perf_counter() - self.last_write >= RECORDS_EVERY_S

    def write(self, generations_done: int, genomes: np.ndarray, fitness: np.ndarray, evaluated) -> None:
        """Everything not written yet, the checkpoint last: genomes (population, n_weights) the next
        generation's, fitness the last evaluated one's, evaluated the genomes it belongs to (None: the
        checkpoint's own, nothing was evaluated in this process)."""
        st = self.state
        self.recorder.flush(self.out_dir)
        if self.best_unsaved:
            records.save_best(self.out_dir, st.best_genome, st.best_fitness, st.best_generation, self.cfg.layer_sizes)
            self.best_unsaved = False
        self.write_histories()
        if evaluated is not None:
            st.evaluated_genomes = evaluated
        st.generation, st.genomes, st.fitness = generations_done, genomes, fitness
        st.config_digest = self.cfg.digest()
        st.save(self.out_dir, history_json=self.log.json(), by_episode=self.by_episode)
        self.last_write = time.perf_counter()

    def write_histories(self) -> None:
        """history.csv (and history_by_episode.csv) as the run holds them now."""
        atomic.write_atomic(self.out_dir / "history.csv", self.log.csv())
        if self.by_episode:
            atomic.write_atomic(
                self.out_dir / "history_by_episode.csv", records.episode_history_csv(self.state.episode_history)
            )
