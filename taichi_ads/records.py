"""Run records on disk: history.csv, checkpoint.npz, best.npz, summary.json, trajectories/.

Every file is written atomically (temp file in the same folder, then rename), so an interrupted run
never leaves a half-written record. Never imports Taichi.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HISTORY_COLUMNS = (
    "generation", "max_fitness", "median_fitness", "mean_fitness", "min_fitness", "std_fitness",
    "alive_at_end", "diversity", "sim_steps", "car_steps", "wall_s", "distinct_progress",
)
# Columns added after the first release: runs written before them read as NaN there.
LATER_COLUMNS = ("distinct_progress",)
PROGRESS_BIN_M = 10.0  # distinct_progress counts the 10 m stretches of route where cars ended
TIMING_COLUMNS = ("wall_s",)
_UMASK = os.umask(0)
os.umask(_UMASK)


def write_atomic(path: Path, data: bytes | str) -> None:
    """Write a whole file or nothing: temp file beside it, fsync, rename over."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode() if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; records are ordinary files
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def distinct_progress(progress: np.ndarray) -> int:
    """How many different 10 m stretches of the route the cars ended in: exploration in behaviour,
    where genome diversity measures it in weights (many genomes can crash at the same corner)."""
    p = np.asarray(progress, dtype=np.float64)
    return int(len(np.unique(np.floor(p / PROGRESS_BIN_M))))


def generation_row(generation: int, fitness: np.ndarray, progress: np.ndarray, alive_at_end: int,
                   diversity: float, sim_steps: int, car_steps: int, wall_s: float) -> dict:
    """One history row from the generation's fitness array (median is the true median) and the
    cars' final route progress in metres (not the fitness: the 'seed' formula differs from it)."""
    f = np.asarray(fitness, dtype=np.float64)
    return {
        "generation": int(generation),
        "max_fitness": float(f.max()),
        "median_fitness": float(np.median(f)),
        "mean_fitness": float(f.mean()),
        "min_fitness": float(f.min()),
        "std_fitness": float(f.std()),
        "alive_at_end": int(alive_at_end),
        "diversity": float(diversity),
        "distinct_progress": distinct_progress(progress),
        "sim_steps": int(sim_steps),
        "car_steps": int(car_steps),
        "wall_s": float(wall_s),
    }


def history_csv(rows: list[dict]) -> str:
    out = io.StringIO()
    w = csv.DictWriter(out, fieldnames=HISTORY_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return out.getvalue()


def read_history(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    ints = {"generation", "alive_at_end", "sim_steps", "car_steps", "distinct_progress"}
    absent = {k: float("nan") for k in LATER_COLUMNS}  # a file from before them, or a run resumed across them

    def cell(k: str, v: str):
        if v == "" and k in absent:
            return absent[k]
        return int(v) if k in ints else float(v)

    return [{**absent, **{k: cell(k, v) for k, v in r.items()}} for r in rows]


@dataclass
class Checkpoint:
    """What a resumed run needs: the population after `generation` was bred, and the history so far."""

    generation: int  # generations completed (the next one to evaluate has this index)
    genomes: np.ndarray  # (population, n_weights) f32, the genomes of the next generation
    fitness: np.ndarray  # (population,) f32 fitness of the last evaluated generation
    config_digest: str
    history: list[dict]
    best_genome: np.ndarray
    best_fitness: float
    best_generation: int
    wall_s: float  # wall time spent so far

    def save(self, run_dir: Path) -> None:
        write_atomic(Path(run_dir) / "checkpoint.npz", npz_bytes(
            generation=np.int64(self.generation), genomes=self.genomes, fitness=self.fitness,
            config_digest=np.array(self.config_digest), history=np.array(json.dumps(self.history)),
            best_genome=self.best_genome, best_fitness=np.float64(self.best_fitness),
            best_generation=np.int64(self.best_generation), wall_s=np.float64(self.wall_s)))

    @classmethod
    def load(cls, run_dir: Path) -> "Checkpoint":
        with np.load(Path(run_dir) / "checkpoint.npz") as z:
            return cls(generation=int(z["generation"]), genomes=z["genomes"], fitness=z["fitness"],
                       config_digest=str(z["config_digest"]), history=json.loads(str(z["history"])),
                       best_genome=z["best_genome"], best_fitness=float(z["best_fitness"]),
                       best_generation=int(z["best_generation"]), wall_s=float(z["wall_s"]))


def save_best(run_dir: Path, genome: np.ndarray, fitness: float, generation: int,
              layer_sizes: tuple[int, ...]) -> None:
    write_atomic(Path(run_dir) / "best.npz", npz_bytes(
        genome=genome, fitness=np.float64(fitness), generation=np.int64(generation),
        layer_sizes=np.array(layer_sizes, dtype=np.int64)))


def save_trajectory(run_dir: Path, generation: int, trajectory: np.ndarray) -> None:
    """The best car's path of one generation, (T, 5) x, y, z, heading, speed; one file each."""
    write_atomic(Path(run_dir) / "trajectories" / f"gen_{generation:06d}.npy", _npy_bytes(trajectory))


def _npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def load_trajectories(run_dir: Path) -> dict[int, np.ndarray]:
    folder = Path(run_dir) / "trajectories"
    if not folder.is_dir():
        return {}
    return {int(p.stem.split("_")[1]): np.load(p) for p in sorted(folder.glob("gen_*.npy"))}


def write_summary(run_dir: Path, summary: dict) -> None:
    write_atomic(Path(run_dir) / "summary.json", json.dumps(summary, indent=2) + "\n")
