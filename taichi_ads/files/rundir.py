"""The run directory: the one place that knows its files, reads and validates them, and says what a
resume may change. Every problem is a ConfigError naming the file, so the CLI prints one line.

Imports config, errors, records and recordings; never Taichi (plot, analyze and sweep planning use it).
"""

from __future__ import annotations

import csv
import fcntl
import json
import os
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .. import atomic
from .. import config as config_mod
from ..config import RunConfig
from ..errors import ConfigError
from . import records, recordings

# What reading a damaged record can raise: a bad cell or JSON (ValueError, UnicodeDecodeError too), a
# value of the wrong shape (TypeError), a truncated or overwritten .npz/.npy, a folder where a file belongs.
_DAMAGED = (ValueError, TypeError, KeyError, EOFError, csv.Error, zipfile.BadZipFile, zlib.error, IsADirectoryError)


FIGURES = ("fitness.png", "diversity.png", "replay.png", "best.gif")  # what plot and replay write by default
LOCK_FILE = ".lock"  # holds the writer's PID; locked with flock while it writes
_HELD: dict[str, int] = {}  # run directories this process writes: resolved path -> locked fd
_MADE: dict[str, tuple] = {}  # resolved path -> (folders its lock created, was the lock file there before)


_SETS = [k + ".*" if k == "record" else k + "=" for k in config_mod.RESUMABLE_KEYS]
_RESUMABLE_SETS = ", ".join(_SETS[:-1]) + " and " + _SETS[-1]  # what the resume refusal names


class RunDir:
    """A run directory: every file in it, read and validated, one-line errors naming the file."""

    FILES: dict[str, str] = {
        "config.yaml": "the resolved run config, every key explicit (written first: it marks a run directory)",
        "name.txt": "the run's name: its config file's stem, or its label in a sweep",
        "history.csv": "one row per generation: fitness statistics, diversity, alive cars, speed",
        "history_by_episode.csv": "one row per generation and episode (scenario, spawn): fitness and progress",
        "checkpoint.npz": "what a resume needs: the bred population, the last fitness, the history, the best so far",
        "best.npz": "the best genome so far, with its fitness, generation and layer sizes",
        "summary.json": "the outcome: best fitness, generations done, speed, config digest (written last)",
        "recordings/": "gen_NNNNNN.npz: the recorded cars' poses per step of a generation (layout: recordings.py)",
        "trajectories/": "runs made before recordings: gen_NNNNNN.npy, the best car's path, (T, 5) x, y, z, heading, speed",
        "eval.csv": "`taichi-ads eval`: the best genome driven again, one row per episode",
    }

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.is_dir():
            raise ConfigError("no such run directory", file=str(self.path))
        if not self.has("config.yaml"):
            raise ConfigError("holds no run (no config.yaml)", file=str(self.path))
        self._config: RunConfig | None = None

    def __repr__(self) -> str:
        return f"RunDir({str(self.path)!r})"

    def has(self, name: str) -> bool:
        return self.file(name).exists()

    def file(self, name: str) -> Path:
        return self.path / name

    def _require(self, name: str, why: str = "") -> Path:
        path = self.file(name)
        if not path.exists():
            raise ConfigError(f"not found{why}", file=str(path))
        return path

    # ------------------------------------------------------------ reading

    def config(self) -> RunConfig:
        """The saved config, resolved (read once: a run never changes it behind our back)."""
        if self._config is None:
            self._config = self._resolve([])
        return self._config

    def _resolve(self, overrides: list[str]) -> RunConfig:
        path = self.file("config.yaml")
        try:
            return config_mod.resolve(config_mod.read_yaml_mapping(path), overrides, file=str(path))
        except ConfigError as exc:
            if exc.file is None and not overrides:
                raise ConfigError(exc.message, file=str(path), key=exc.key) from None
            raise

    def name(self) -> str:
        if self.has("name.txt"):
            text = self.file("name.txt").read_text(encoding="utf-8", errors="replace").strip()
            if text:
                return text
        return self.path.name

    def history(self) -> list[dict]:
        """history.csv's rows; a ConfigError when it is unreadable or disagrees with the checkpoint
        (`--resume` rebuilds it from the checkpoint's own copy)."""
        path = self._require("history.csv", ": the run has not finished a generation yet")
        try:
            rows = records.read_history(path)
        except _DAMAGED as exc:
            raise ConfigError(
                f"unreadable: {_one_line(exc)}; --resume rebuilds it from checkpoint.npz", file=str(path)
            ) from None
        if self.has("checkpoint.npz"):
            done = self.checkpoint().generation
            if len(rows) != done:
                raise ConfigError(
                    f"holds {len(rows)} generations, checkpoint.npz {done}; --resume rebuilds it from the checkpoint",
                    file=str(path),
                )
        return rows

    def records_problem(self) -> str | None:
        """Why the run's records disagree (history.csv against the checkpoint), or None."""
        try:
            self.history()
        except ConfigError as exc:
            return exc.line()
        return None

    def checkpoint(self) -> records.Checkpoint:
        path = self._require("checkpoint.npz")
        try:
            ck = records.Checkpoint.load(self.path)
        except _DAMAGED as exc:
            raise ConfigError(f"unreadable: {_one_line(exc)}", file=str(path)) from None
        problem = _checkpoint_problem(ck)
        if problem is None and ck.genomes.shape[0] != self.config().population:
            problem = f"holds {ck.genomes.shape[0]} genomes, config.yaml says population {self.config().population}"
        if problem:
            raise ConfigError(f"unusable: {problem}", file=str(path))
        return ck

    def best(self) -> records.Best:
        path = self._require("best.npz", ": the run has not finished a generation yet")
        try:
            best = records.Best.load(self.path)
        except _DAMAGED as exc:
            raise ConfigError(f"unreadable: {_one_line(exc)}", file=str(path)) from None
        if best.genome.ndim != 1 or len(best.layer_sizes) < 2 or min(best.layer_sizes) < 1:
            raise ConfigError(
                f"unusable: genome of shape {best.genome.shape}, layer sizes {best.layer_sizes}", file=str(path)
            )
        return best

    def summary(self) -> dict:
        path = self._require("summary.json")
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except _DAMAGED as exc:
            raise ConfigError(f"unreadable: {_one_line(exc)}", file=str(path)) from None
        if not isinstance(data, dict):
            raise ConfigError(f"expected a JSON object, got {type(data).__name__}", file=str(path))
        done = data.get("generations_done")
        if isinstance(done, bool) or not isinstance(done, int) or done < 0:
            raise ConfigError(f"expected a whole number, got {done!r}", file=str(path), key="generations_done")
        return data

    def recorded(self) -> list[int]:
        """The 0-based generations that have a recording (recordings/, or trajectories/ of older runs)."""
        return list(recordings.recorded_generations(self.path) or records.trajectory_paths(self.path))

    def recording(self, generation: int) -> recordings.Recording:
        """One recorded generation; ConfigError naming the recorded ones when it was not recorded."""
        new = recordings.recorded_generations(self.path)
        if generation in new:
            return recordings.load(new[generation])
        old = records.trajectory_paths(self.path)
        if not new and generation in old:
            try:
                t = np.load(old[generation])
            except (*_DAMAGED, OSError) as exc:
                raise ConfigError(f"unreadable: {_one_line(exc)}", file=str(old[generation])) from None
            if t.ndim != 2 or t.shape[0] < 1 or t.shape[1] < 2:
                raise ConfigError(
                    f"unusable: expected (steps, 5) positions, got shape {t.shape}", file=str(old[generation])
                )
            return recordings.from_trajectory(generation, t, self.config().episode.dt_s)
        have = self.recorded()
        if not have:
            raise ConfigError(
                "no generation was recorded (record.every: 0 and no record.generations, or "
                "record_best: false); record from now on with: taichi-ads run --resume "
                f"{self.path} --set record_best=true --set record.every=10",
                file=str(self.path),
            )
        raise ConfigError(f"generation {generation} was not recorded; recorded: {_ranges(have)}", file=str(self.path))

    # ------------------------------------------------------------ resuming and creating

    def resume_config(self, overrides: list[str]) -> RunConfig:
        """The saved config with `--set` overrides, saved back: a resume may run longer or checkpoint
        differently, nothing else (the checkpoint's genomes belong to the rest), and never shorter
        than the generations already done (they cannot be undone)."""
        if not self.has("checkpoint.npz"):
            raise ConfigError(
                f"no checkpoint.npz to resume from: the run stopped before its first generation "
                f"finished; start it again with: taichi-ads run {self.path / 'config.yaml'} "
                f"--out {self.path}",
                file=str(self.path),
            )
        path = self.file("config.yaml")
        saved = self.config()
        cfg = self._resolve(overrides)
        if saved.digest() not in cfg.results_digests():
            raise ConfigError(
                f"--resume accepts only {_RESUMABLE_SETS} "
                "overrides (recording changes what is written from then on); start a new run to "
                "change anything else",
                file=str(path),
            )
        done = self.checkpoint().generation
        if cfg.generations < done:
            raise ConfigError(
                f"{cfg.generations} is fewer than the {done} generations already done; "
                f"resume with generations={done} or more",
                file=str(path),
                key="generations",
            )
        atomic.write_atomic(path, config_mod.dump(cfg))
        self._config = cfg
        return cfg

    # ------------------------------------------------------------ one writer

    def lock(self) -> None:
        """Become this run directory's only writer (see `lock_directory`)."""
        lock_directory(self.path)

    def unlock(self) -> None:
        unlock_directory(self.path)

    @classmethod
    def create(cls, path: str | Path, cfg: RunConfig, name: str) -> "RunDir":
        """A new run directory holding the resolved config and the name, locked for this process;
        never over another run or over files taichi-ads did not write."""
        path = Path(path)
        lock_directory(path)
        if (path / "checkpoint.npz").exists() or (path / "history.csv").exists():
            refuse_directory(path)
            raise ConfigError("already holds a run; use --resume DIR to continue it, or another --out", file=str(path))
        # a start killed before its first complete generation leaves only files of ours, name.txt among
        # them, beside the lock it took; the same names without that lock are someone else's
        own = {name.rstrip("/") for name in cls.FILES} | set(FIGURES)
        others = sorted(p.name for p in path.iterdir() if p.name != LOCK_FILE)
        if others and not (_had_lock(path) and set(others) <= own and "name.txt" in others):
            refuse_directory(path)
            shown = ", ".join(others[:3]) + (", ..." if len(others) > 3 else "")
            raise ConfigError(
                f"holds files taichi-ads did not write ({shown}); choose an empty or new --out", file=str(path)
            )
        atomic.write_atomic(path / "config.yaml", config_mod.dump(cfg))
        atomic.write_atomic(path / "name.txt", name + "\n")
        return cls(path)


WRITTEN_SUBFOLDERS = ("recordings", "analysis")  # where a run or a sweep also writes files atomically


def lock_directory(path: Path) -> None:
    """Become the directory's only writer for this process's life: an OS lock (flock) on DIR/.lock,
    which holds the PID, so a killed holder releases it. A second writer gets a ConfigError naming
    the holder's PID. Temp files a killed write left behind are removed once the lock is held.
    A run directory and a sweep directory are locked alike."""
    path = Path(path)
    key = str(path.resolve())
    if key in _HELD:
        return
    if path.exists() and not path.is_dir():
        raise ConfigError("is a file, expected a directory", file=str(path))
    made = [p for p in (path, *path.parents) if not p.exists()][::-1]  # the folders this lock creates
    lock_was_there = (path / LOCK_FILE).exists()
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd = os.open(path / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise ConfigError(f"cannot write here: {exc.strerror or exc}", file=str(path)) from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = _pid_in(fd)
        os.close(fd)
        raise ConfigError(
            f"another taichi-ads process (PID {holder}) is writing this directory; wait for it "
            "to finish or choose another --out",
            file=str(path),
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    _HELD[key] = fd
    _MADE[key] = (made, lock_was_there)
    for folder in ("", *WRITTEN_SUBFOLDERS):  # atomic.write_atomic's temp files, from a killed write
        for stale in (path / folder).glob(".*.tmp"):
            stale.unlink(missing_ok=True)


def _pid_in(fd: int) -> str:
    """The PID a lock file holds (its holder wrote it there)."""
    return os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"


def _had_lock(path: Path) -> bool:
    """Was DIR's lock file there before this process locked it (a start of ours, killed, left it)?"""
    return _MADE.get(str(Path(path).resolve()), ([], True))[1]


def holder_of(path: Path) -> str | None:
    """The PID of the process that holds DIR's lock now, or None when none does (nothing is changed)."""
    lock = Path(path) / LOCK_FILE
    try:
        fd = os.open(lock, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return _pid_in(fd)
    finally:
        os.close(fd)
    return None


def check_not_being_written(path: Path) -> None:
    """A command that writes a file into `path` (or into a folder there) refuses while another
    taichi-ads process holds that folder's lock (a run or a sweep still writing it): its files would
    interleave with the writer's."""
    for folder in (Path(path), *Path(path).parents[:1]):
        if folder.is_dir() and str(folder.resolve()) not in _HELD:
            pid = holder_of(folder)
            if pid is not None:
                raise ConfigError(
                    f"another taichi-ads process (PID {pid}) is writing this directory; wait for it "
                    "to finish, or write elsewhere with --out",
                    file=str(folder),
                )


def check_outside_running_sweeps(path: Path) -> None:
    """A run started by hand never writes inside a sweep directory that a running sweep holds (its
    analysis would take the run for one of its own)."""
    for folder in Path(path).resolve().parents:
        if (folder / "sweep.yaml").exists() and str(folder) not in _HELD:
            pid = holder_of(folder)
            if pid is not None:
                raise ConfigError(
                    f"is inside the sweep directory {folder}, which a running sweep (PID {pid}) "
                    "writes; choose another --out",
                    file=str(path),
                )


def unlock_directory(path: Path) -> None:
    fd = _HELD.pop(str(Path(path).resolve()), None)
    _MADE.pop(str(Path(path).resolve()), None)
    if fd is not None:
        os.close(fd)


def refuse_directory(path: Path) -> None:
    """Unlock a directory this process is refusing to write, leaving no trace: the lock file goes if
    it was not there before, and the folders the lock made go if they are still empty."""
    key = str(Path(path).resolve())
    made, lock_was_there = _MADE.get(key, ([], True))
    unlock_directory(path)
    if not lock_was_there:
        (Path(path) / LOCK_FILE).unlink(missing_ok=True)
    for folder in reversed(made):
        try:
            folder.rmdir()
        except OSError:
            break


def _ranges(gens: list[int]) -> str:
    """[0, 1, 2, 5, 10, 20, 30] as '0-2, 5, 10, 20, 30' (long lists shortened)."""
    parts, start = [], None
    for n, g in enumerate(gens):
        if start is None:
            start = g
        if n + 1 == len(gens) or gens[n + 1] != g + 1:
            parts.append(str(g) if g == start else f"{start}-{g}")
            start = None
    return ", ".join(parts) if len(parts) <= 12 else ", ".join(parts[:6] + ["..."] + parts[-5:])


def _one_line(exc: BaseException) -> str:
    text = str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)  # KeyError quotes itself
    return " ".join(text.split()) or type(exc).__name__


def _checkpoint_problem(ck: records.Checkpoint) -> str | None:
    """What makes a checkpoint that loaded unusable (shapes that disagree), or None."""
    g = ck.genomes
    if g.ndim != 2 or g.shape[0] < 1:
        return f"genomes of shape {g.shape}, expected (population, weights)"
    if ck.fitness.shape != (g.shape[0],):
        return f"fitness of shape {ck.fitness.shape} for {g.shape[0]} genomes"
    if ck.best_genome.shape != (g.shape[1],):
        return f"best_genome of shape {ck.best_genome.shape} for genomes of {g.shape[1]} weights"
    if ck.evaluated_genomes is not None and ck.evaluated_genomes.shape != g.shape:
        return f"evaluated_genomes of shape {ck.evaluated_genomes.shape}, genomes {g.shape}"
    if ck.generation < 0 or not isinstance(ck.history, list) or not all(isinstance(r, dict) for r in ck.history):
        return "generation or history malformed"
    return None
