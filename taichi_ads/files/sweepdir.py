"""`SweepDir`: the folder one sweep leaves, beside `RunDir` for one run.

    DIR/sweep.yaml       the resolved plan: base config, every run with its overrides and digest
    DIR/runs/NAME/       one run directory per (configuration, seed), a `RunDir`
    DIR/analysis/        what `taichi-ads analyze` writes

It writes and reads that layout and judges how far each run got (new, done, resume, restart,
changed, unreadable), so the sweep command and the analysis read sweeps the same way. Imports
`atomic`, `config`, `errors` and `files.rundir`; never Taichi.
"""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from .. import atomic
from .. import config as config_mod
from ..config import RunConfig
from ..errors import ConfigError
from .rundir import RunDir, lock_directory

PLAN = "sweep.yaml"
RUNS = "runs"
ANALYSIS = "analysis"


def natural(s: str):
    """Sort key: digit runs compare as numbers (s2 before s10)."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", s)]


class SweepDir:
    """One sweep's folder (it need not exist yet: a sweep's first start creates it)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def run_path(self, name: str) -> Path:
        return self.path / RUNS / name

    def run_paths(self) -> list[Path]:
        """Every folder under DIR/runs/, in natural order of names."""
        runs = self.path / RUNS
        return sorted((p for p in runs.glob("*") if p.is_dir()), key=lambda p: natural(p.name)) if runs.is_dir() else []

    def lock(self) -> None:
        """Become the sweep directory's only writer (its runs are locked by their workers)."""
        lock_directory(self.path)

    def write_plan(self, resolved: dict) -> None:
        atomic.write_atomic(self.path / PLAN, yaml.safe_dump(resolved, sort_keys=False))

    def plan(self) -> dict:
        """DIR/sweep.yaml as a mapping; {} when there is none (runs gathered by hand)."""
        path = self.path / PLAN
        if not path.exists():
            return {}
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
        except yaml.YAMLError as exc:
            raise ConfigError(f"malformed YAML: {' '.join(str(exc).split())}", file=str(path)) from None
        if not isinstance(data, dict):
            raise ConfigError(f"expected a mapping, got {type(data).__name__}", file=str(path))
        return data

    def run_status(self, name: str, cfg: RunConfig, needs_eval: bool = False) -> tuple[str, str]:
        """("new" | "done" | "resume" | "restart" | "changed" | "unreadable", detail) of run `name` against
        the config the sweep asks of it; "unreadable": its config.yaml cannot be read (the sweep reports
        it and goes on with the others). needs_eval: a done run without eval.csv is resumed to write it."""
        status, detail = _status(self.run_path(name), cfg)
        if status == "done" and needs_eval and not (self.run_path(name) / "eval.csv").exists():
            return "resume", "evaluation still to do"
        return status, detail


def _status(run_dir: Path, cfg: RunConfig) -> tuple[str, str]:
    try:
        folder = RunDir(run_dir)
    except ConfigError:  # no folder, or one without config.yaml: nothing was started there
        return "new", ""
    try:
        saved = folder.config()
    except ConfigError as exc:
        return "unreadable", exc.line()
    if saved.digest() not in cfg.results_digests():
        a, b = config_mod.flatten(saved.to_dict()), config_mod.flatten(cfg.to_dict())
        diff = [k for k in b if a.get(k) != b[k] and not config_mod.resumable(k)]
        return "changed", "differs in " + ", ".join(f"{k} ({a.get(k)!r} -> {b[k]!r})" for k in diff[:4])
    finished = folder.has("summary.json")
    try:
        done = folder.summary()["generations_done"] if finished else 0
    except ConfigError:  # a damaged summary: the checkpoint says how far the run got
        finished, done = False, 0
    if folder.has("checkpoint.npz"):
        try:
            done = max(done, folder.checkpoint().generation)
        except ConfigError as exc:
            return "restart", f"its checkpoint is unusable ({exc.message})"
    if done > cfg.generations:
        return "changed", f"has {done} generations done, the sweep asks for {cfg.generations}"
    if done == cfg.generations and finished and folder.has("history.csv"):
        problem = folder.records_problem()
        if problem is None:
            return "done", f"{done} generations"
        return "resume", "its records disagree; the resume rebuilds them"
    if folder.has("checkpoint.npz"):
        return "resume", f"from generation {done}"
    return "restart", "no checkpoint yet"
