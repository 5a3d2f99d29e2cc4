"""Sweeps: many runs of one base config (a grid, named runs, seeds), planned, validated and resumed.

A sweep file holds `base` (a config file, relative to the sweep file, or an inline mapping), `grid`
(dotted key -> list of values, the cartesian product) and/or `runs` (a list of {name, overrides}),
`seeds` (a list) or `replicates` (N seeds: base seed + 0..N-1), and an optional `name`.
Each run is one normal run in DIR/runs/<name>-s<seed>/. Everything is validated before anything
starts; a re-run on the same DIR skips finished runs and resumes unfinished ones.
The runs themselves go to an executor (executors.py). Imports config, errors, files,
scenario (spawns, store), analysis and executors; never Taichi.
"""

from __future__ import annotations

import difflib
import itertools
import os
import re
import shutil
import sys
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, Callable


from .. import config as config_mod
from ..config import RunConfig
from ..errors import ConfigError
from ..files.sweepdir import SweepDir

SWEEP_KEYS = {
    "name": "sweep name, used for the default output folder (default: the file name)",
    "base": "the base run config: a config file path (relative to the sweep file) or an inline mapping",
    "grid": "dotted config key -> list of values; every combination is one configuration",
    "runs": "list of named configurations: {name: ..., dotted or nested config keys: values}",
    "seeds": "list of seeds; every configuration runs once per seed",
    "replicates": "number of seeds, derived from the base seed: seed, seed + 1, ...",
    "eval": "after each run, drive its best driver elsewhere: {scenarios: [names or paths], spawns: K}; "
    "writes the run's eval.csv, and the analysis a train x test matrix",
}
EVAL_KEYS = ("scenarios", "spawns")
SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]*$")
MAX_SEED = 2**31 - 1


@dataclass(frozen=True)
class SweepRun:
    """One run of a sweep: a configuration (label) with one seed."""

    name: str  # directory name under DIR/runs/: "<label>-s<seed>"
    label: str  # the configuration's name, shared by its seeds
    seed: int
    overrides: dict  # dotted key -> value applied on the base config (grid point and run entry)
    config: RunConfig  # fully resolved, seed included


@dataclass(frozen=True)
class Sweep:
    name: str
    file: str  # the sweep file (or "<inline>")
    base: RunConfig  # the base config after `base.*` overrides
    swept: tuple[str, ...]  # dotted keys that vary between configurations (grid and runs)
    runs: tuple[SweepRun, ...]
    eval: dict | None = None  # {"scenarios": [...], "spawns": K}: each run's best driven there afterwards

    def resolved(self) -> dict:
        """What DIR/sweep.yaml holds: the base config and every run with its full overrides."""
        return {
            "name": self.name,
            "file": self.file,
            "swept": list(self.swept),
            "base": self.base.to_dict(),
            "eval": self.eval,
            "runs": [
                {
                    "name": r.name,
                    "label": r.label,
                    "seed": r.seed,
                    "overrides": {**r.overrides, "seed": r.seed},
                    "config_digest": r.config.digest(),
                }
                for r in self.runs
            ],
        }


# ---------------------------------------------------------------- small helpers


def _slug(value: Any) -> str:
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif value is None:
        text = "null"
    elif isinstance(value, dict):
        return "_".join(f"{k.split('.')[-1]}-{_slug(v)}" for k, v in config_mod.flatten(value).items())
    elif isinstance(value, str) and ("/" in value or value.endswith((".yaml", ".yml"))):
        text = Path(value).stem  # a scenario path: its file name is the readable part
    else:
        text = str(value)
    return re.sub(r"[^A-Za-z0-9.+-]+", "-", text).strip("-") or "x"


def point_name(point: dict) -> str:
    """`{network.hidden_layers: 2, selection: roulette}` -> `hidden_layers-2_selection-roulette`."""
    return "_".join(f"{key.split('.')[-1]}-{_slug(v)}" for key, v in point.items())


def _hint(key: str, allowed) -> str:
    close = difflib.get_close_matches(str(key), list(allowed), n=1)
    return f"; did you mean '{close[0]}'?" if close else ""


# ---------------------------------------------------------------- reading and --set


def _apply_sets(data: dict, sets: list[str], file: str) -> tuple[dict, list[str]]:
    """Split `--set` items: sweep keys change `data`; `base.KEY=V` become config overrides."""
    data = dict(data)
    base_sets = []
    config_keys = [k for k, *_ in config_mod.describe()]
    for item in sets:
        key, value = config_mod.parse_set(item)
        if key.startswith("base."):
            raw_key, raw_value = item.split("=", 1)
            base_sets.append(f"{raw_key.strip()[len('base.') :]}={raw_value}")
        elif key == "grid" or key.startswith("grid."):
            if key == "grid":
                raise ConfigError(
                    f"--set {item}: set one grid key at a time, e.g. --set grid.selection=[elitist,roulette]"
                )
            data["grid"] = {**(data.get("grid") or {}), key[len("grid.") :]: value}
        elif key in ("name", "base", "seeds", "replicates"):
            # a base path typed on the command line is relative to the current folder
            data[key] = str(Path(value).resolve()) if key == "base" and isinstance(value, str) else value
            other = {"seeds": "replicates", "replicates": "seeds"}.get(key)
            if other:
                data.pop(other, None)  # the command line's choice replaces the file's
        elif key == "eval" or key.startswith("eval."):
            if key == "eval":
                data["eval"] = value
            else:  # eval.scenarios=[...] or eval.spawns=K, onto the file's block (checked with it)
                block = data.get("eval")
                data["eval"] = {**(block if isinstance(block, dict) else {}), key[len("eval.") :]: value}
        elif key == "runs":
            raise ConfigError(f"--set {item}: runs cannot be set from the command line; edit the sweep file")
        else:
            tip = f"; did you mean 'base.{key}'?" if key in config_keys else _hint(key, SWEEP_KEYS)
            raise ConfigError(
                f"--set {item}: unknown sweep key{tip} (sweep keys: {', '.join(SWEEP_KEYS)}; "
                "config keys go as base.KEY=VALUE)",
                file=file,
            )
    return data, base_sets


def _read_base(data: dict, sweep_dir: Path, file: str) -> tuple[dict, str]:
    base = data.get("base", {})
    if isinstance(base, str):
        path = Path(base).expanduser()
        path = path if path.is_absolute() else sweep_dir / path
        return config_mod.read_yaml_mapping(path), str(path)
    if isinstance(base, dict):
        return base, file
    raise ConfigError(f"expected a config file path or a mapping, got {type(base).__name__}", file=file, key="base")


def _seeds(data: dict, base_seed: int, file: str) -> list[int]:
    if "seeds" in data and "replicates" in data:
        raise ConfigError("give seeds or replicates, not both", file=file, key="replicates")
    if "seeds" in data:
        seeds = data["seeds"]
        if not isinstance(seeds, list) or not seeds:
            raise ConfigError(f"expected a non-empty list of seeds, got {seeds!r}", file=file, key="seeds")
        for s in seeds:
            if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= MAX_SEED:
                raise ConfigError(f"{s!r} is not a seed; allowed: integers 0 to {MAX_SEED}", file=file, key="seeds")
        if len(set(seeds)) != len(seeds):
            raise ConfigError(f"duplicate seeds in {seeds}", file=file, key="seeds")
        return list(seeds)
    n = data.get("replicates", 1)
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 10_000:
        raise ConfigError(f"expected a whole number of seeds 1 to 10000, got {n!r}", file=file, key="replicates")
    if base_seed + n - 1 > MAX_SEED:
        raise ConfigError(f"base seed {base_seed} + {n} replicates passes {MAX_SEED}", file=file, key="replicates")
    return [base_seed + k for k in range(n)]


def _grid_points(data: dict, file: str) -> tuple[list[dict], list[str]]:
    if "grid" not in data:
        return [{}], []
    grid = data["grid"]
    if not isinstance(grid, dict) or not grid:
        raise ConfigError(
            "expected a mapping of dotted keys to lists of values; an empty grid has no runs", file=file, key="grid"
        )
    for key, values in grid.items():
        if not isinstance(values, list):
            raise ConfigError(f"expected a list of values, got {values!r}", file=file, key=f"grid.{key}")
        if not values:
            raise ConfigError("empty list: the grid's product has no runs", file=file, key=f"grid.{key}")
        if key == "seed" or str(key).startswith("seed."):
            raise ConfigError("sweep seeds with seeds: or replicates:, not the grid", file=file, key="grid.seed")
    keys = list(grid)
    points = [dict(zip(keys, combo)) for combo in itertools.product(*(grid[k] for k in keys))]
    return points, keys


def _run_entries(data: dict, file: str) -> list[tuple[str | None, dict]]:
    if "runs" not in data:
        return [(None, {})]
    runs = data["runs"]
    if not isinstance(runs, list) or not runs:
        raise ConfigError("expected a non-empty list of {name: ..., keys: values}", file=file, key="runs")
    out = []
    for i, entry in enumerate(runs):
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise ConfigError(
                "each run is a mapping with a name: {name: A, selection: elitist}", file=file, key=f"runs[{i}]"
            )
        name = entry["name"]
        if not SAFE_NAME.match(name):
            raise ConfigError(
                f"run name {name!r} must be letters, digits and . _ + - (a folder name)",
                file=file,
                key=f"runs[{i}].name",
            )
        over = config_mod.flatten({k: v for k, v in entry.items() if k != "name"})
        if "seed" in over:
            raise ConfigError("sweep seeds with seeds: or replicates:, not per run", file=file, key=f"runs[{i}].seed")
        out.append((name, over))
    return out


def load_sweep(path: str | Path | None, sets: list[str] = (), data: dict | None = None) -> Sweep:
    """Read, expand and validate a sweep; every run's config is resolved. Raises ConfigError."""
    if data is None:
        path = Path(path)
        data = config_mod.read_yaml_mapping(path)
        file, sweep_dir = str(path), path.parent
    else:
        file, sweep_dir = str(path or "<inline>"), Path(path).parent if path else Path.cwd()
    for key in data:
        if key not in SWEEP_KEYS:
            tip = "; config keys go under base:" if key in _fields_top() else _hint(key, SWEEP_KEYS)
            raise ConfigError(f"unknown sweep key{tip} (allowed: {', '.join(SWEEP_KEYS)})", file=file, key=str(key))
    data, base_sets = _apply_sets(data, list(sets), file)
    if "grid" not in data and "runs" not in data:
        raise ConfigError("a sweep needs a grid, a runs list, or both", file=file, key="grid")
    name = data.get("name", Path(file).stem if path else "sweep")
    if not isinstance(name, str) or not SAFE_NAME.match(name):
        raise ConfigError(f"sweep name {name!r} must be letters, digits and . _ + -", file=file, key="name")

    base_data, base_file = _read_base(data, sweep_dir, file)
    try:
        base = config_mod.resolve(base_data, base_sets, file=base_file)  # base errors name the base file
    except ConfigError as exc:
        for item in base_sets:  # name the --set as the user typed it
            exc.message = exc.message.replace(f"--set {item}:", f"--set base.{item}:", 1)
        raise ConfigError(exc.message, file=exc.file, key=exc.key) from None
    for item in base_sets:
        k, v = config_mod.parse_set(item)
        base_data = config_mod.merge(base_data, config_mod.nest(k, v))

    points, grid_keys = _grid_points(data, file)
    entries = _run_entries(data, file)
    for key in grid_keys:  # each grid value alone, so a bad one is named by its own key
        for value in data["grid"][key]:
            _resolve_named(base_data, {key: value}, file, f"grid.{key}", f"grid value {value!r}")
    for run_name, over in entries:
        both = set(over) & set(grid_keys)
        if both:
            raise ConfigError(
                f"also set by run {run_name!r}; a key is either swept by the grid or set by runs",
                file=file,
                key=f"grid.{sorted(both)[0]}",
            )
    seeds = _seeds(data, base.seed, file)

    runs, seen = [], {}
    for (run_name, over), point in itertools.product(entries, points):
        label = "_".join(p for p in (run_name, point_name(point)) if p) or name
        overrides = {**over, **point}
        for seed in seeds:
            cfg = _resolve_named(base_data, {**overrides, "seed": seed}, file, None, f"run '{label}-s{seed}'")
            if cfg.init_from.run is not None:
                raise ConfigError(
                    "a sweep starts its runs from random genomes; start a run from another with "
                    "taichi-ads run CONFIG --init-from RUN_DIR",
                    file=file,
                    key="init_from.run",
                )
            run = SweepRun(name=f"{label}-s{seed}", label=label, seed=seed, overrides=overrides, config=cfg)
            if run.name in seen:
                raise ConfigError(
                    f"duplicate run name {run.name!r} (from {seen[run.name]} and {overrides}); "
                    "give the runs distinct names",
                    file=file,
                    key="runs" if run_name else "grid",
                )
            seen[run.name] = overrides
            runs.append(run)
    _check_scenarios(runs, file)
    swept = tuple(dict.fromkeys(k for r in runs for k in r.overrides))
    return Sweep(name=name, file=file, base=base, swept=swept, runs=tuple(runs), eval=_eval_spec(data, file))


def _eval_spec(data: dict, file: str) -> dict | None:
    """The sweep's `eval` block, validated: test scenarios (they must resolve) and spawns 1-64."""
    if "eval" not in data:
        return None
    spec = data["eval"]
    if not isinstance(spec, dict):
        raise ConfigError("expected {scenarios: [names or paths], spawns: K}", file=file, key="eval")
    for k in spec:
        if k not in EVAL_KEYS:
            raise ConfigError(
                f"unknown key{_hint(k, EVAL_KEYS)} (allowed: {', '.join(EVAL_KEYS)})", file=file, key=f"eval.{k}"
            )
    scen = spec.get("scenarios")
    if not isinstance(scen, list) or not scen or not all(isinstance(s, str) and s for s in scen):
        raise ConfigError(
            f"expected a non-empty list of scenario names or paths, got {scen!r}", file=file, key="eval.scenarios"
        )
    if config_mod.shared_label(scen):
        raise ConfigError(
            "two scenarios would share a name in eval.csv (a path counts by its file stem)",
            file=file,
            key="eval.scenarios",
        )
    from ..scenario.spawns import MAX_SPAWNS

    spawns = spec.get("spawns", 1)
    if isinstance(spawns, bool) or not isinstance(spawns, int) or not 1 <= spawns <= MAX_SPAWNS:
        raise ConfigError(f"expected a whole number 1 to {MAX_SPAWNS}, got {spawns!r}", file=file, key="eval.spawns")
    from ..errors import ScenarioError
    from ..scenario.store import check_scenario_ref

    for ref in scen:
        try:
            check_scenario_ref(ref)
        except ScenarioError as exc:
            raise ConfigError(exc.message, file=file, key="eval.scenarios") from None
    return {"scenarios": list(scen), "spawns": spawns}


def _fields_top() -> set[str]:
    return {k.split(".")[0] for k, *_ in config_mod.describe()}


def _resolve_named(base_data: dict, overrides: dict, file: str, key: str | None, what: str) -> RunConfig:
    data = base_data
    for k, v in overrides.items():
        data = config_mod.merge(data, config_mod.nest(k, v))
    try:
        return config_mod.resolve(data, [], file=file)
    except ConfigError as exc:
        raise ConfigError(f"{what}: {exc.message}", file=file, key=key or exc.key) from None


def _check_scenarios(runs: list[SweepRun], file: str) -> None:
    from ..errors import ScenarioError
    from ..scenario.store import check_scenario_ref

    for ref in dict.fromkeys(ref for r in runs for ref in r.config.scenarios):
        try:
            check_scenario_ref(ref)
        except ScenarioError as exc:
            raise ConfigError(exc.message, file=file, key="scenario") from None


# ---------------------------------------------------------------- planning against DIR


@dataclass(frozen=True)
class Task:
    """What an executor needs for one run (plain values, picklable)."""

    name: str
    label: str
    seed: int
    config: dict  # RunConfig.to_dict()
    run_dir: str
    resume: bool  # continue from run_dir/checkpoint.npz
    eval: dict | None = None  # the sweep's eval block: drive the best driver there once the run is done
    batch_key: str = ""  # RunConfig.batch_key(): runs with the same key may be simulated together


BATCH_CARS_MAX = 65_536  # car slots in one batch: beyond this a batch gains no speed, only memory [cars]


def parse_batch(text: str) -> int | None:
    """--batch: auto (None), off (1) or N runs per batch (N >= 1)."""
    if text == "auto":
        return None
    if text == "off":
        return 1
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise ConfigError(f"--batch {text!r}: allowed: auto, off or a number of runs per batch (1 or more)")
    return value


def make_batches(
    tasks: list[Task], per_batch: int | None, workers: int, cars_per_run: dict[str, int]
) -> list[list[Task]]:
    """Runs that can share a simulation (same batch_key), in batches of `per_batch` runs; auto (None):
    as few batches as keep every worker busy, each at most BATCH_CARS_MAX cars, and when the batches
    queue (more than workers) the last one is spread over the workers: it starts last, so otherwise
    the other workers wait idle while it runs alone (a thesis suite's last shape: 20-45 s). Sweep order
    is kept within a batch, and batches go out in the order of their first run."""
    groups: dict[str, list[Task]] = {}
    for task in tasks:
        groups.setdefault(task.batch_key, []).append(task)
    auto = per_batch is None
    if auto:
        per_batch = max(1, -(-len(tasks) // max(1, workers)))
    out = []
    for key, group in groups.items():
        size = max(1, min(per_batch, BATCH_CARS_MAX // max(1, cars_per_run.get(key, 1))))
        out += _even_batches(group, -(-len(group) // size))
    if auto and len(out) > workers > 1:
        out += _even_batches(out.pop(), workers)
    return out


def _even_batches(group: list[Task], n: int) -> list[list[Task]]:
    """`group` in at most n batches of ceil(len / n) runs, the last the rest (12 runs in 3: 4 + 4 + 4;
    5 in 2: 3 + 2)."""
    size = -(-len(group) // max(1, min(n, len(group))))
    return [group[i : i + size] for i in range(0, len(group), size)]


def plan(sweep: Sweep, out: Path, force: bool = False) -> list[tuple[SweepRun, str, str]]:
    """Every run with its status; a changed run is refused (ConfigError) unless `force`."""
    out_plan = []
    folder = SweepDir(out)
    for run in sweep.runs:
        run_dir = folder.run_path(run.name)
        status, detail = folder.run_status(run.name, run.config, needs_eval=bool(sweep.eval))
        if status == "changed":
            if not force:
                raise ConfigError(
                    f"run '{run.name}' was made with another config ({detail}); "
                    "use another --out, or --force to start it over",
                    file=str(run_dir / "config.yaml"),
                )
            status, detail = "restart", f"forced: {detail}"
        out_plan.append((run, status, detail))
    return out_plan


def plan_lines(sweep: Sweep, out: Path, steps) -> list[str]:
    """`--dry-run`: the header with the resolved base config (one block), then one line per run with its
    status and every key where its resolved config differs from the base (the seed has its own column)."""
    base_yaml = config_mod.dump(sweep.base).rstrip("\n").replace("\n", "\n    ")
    lines = [
        f"sweep {sweep.name}: {len(sweep.runs)} runs -> {out}\n"
        f"  base config, resolved (code defaults, then the preset, then the base's keys and base.* --set):\n"
        f"    {base_yaml}\n"
        f"  runs: name, seed, status, what differs from the base (key: base -> run)"
    ]
    base = config_mod.flatten(sweep.base.to_dict())
    for run, status, detail in steps:
        mine = config_mod.flatten(run.config.to_dict())
        diff = (
            ", ".join(f"{k}: {base.get(k)!r} -> {v!r}" for k, v in mine.items() if k != "seed" and base.get(k) != v)
            or "(same as the base)"
        )
        lines.append(f"  {run.name:40s} seed {run.seed:<6d} {status:8s} {detail:24s} {diff}")
    return lines


# ---------------------------------------------------------------- the command


class Progress:
    """One line per finished run, with the overall count, failures and ETA."""

    def __init__(self, total: int, print_fn: Callable[[str], None]):
        self.total, self.print = total, print_fn
        self.done = self.failed = 0
        self.started = time.perf_counter()

    def finished(self, task: Task, outcome: dict) -> None:
        if outcome["ok"]:
            self.done += 1
        else:
            self.failed += 1
        finished = self.done + self.failed
        elapsed = time.perf_counter() - self.started
        left = elapsed / finished * (self.total - finished)
        tally = f"[{finished}/{self.total} done, {self.failed} failed, ETA {_clock(left)}]"
        if outcome["ok"]:
            s = outcome["summary"]
            best = s["best_fitness"]
            best_text = f"{best:.1f}" if best is not None else "-"
            self.print(f"{tally} {task.label} seed {task.seed}: best {best_text}, {outcome['wall_s']:.1f} s")
        else:
            self.print(f"{tally} {task.label} seed {task.seed}: FAILED: {outcome['error']}")


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def default_out(sweep: Sweep) -> Path:
    return Path("results") / f"{sweep.name}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def run_sweep_command(
    path,
    overrides=(),
    out=None,
    executor: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    dry_run: bool = False,
    force: bool = False,
    print_fn: Callable[[str], None] | None = None,
    batch: str = "auto",
    arch: str = "cpu",
    threads: int | None = None,
) -> int:
    """`taichi-ads sweep`: 0 when every run finished, 1 when any failed, 130 when interrupted.

    batch: auto, off or N runs simulated together (see `make_batches`); arch and threads: the Taichi
    backend and each worker's thread cap. Bad input raises ConfigError before anything starts (the CLI
    prints it and exits 2).
    """
    from . import executors

    print_fn = print_fn or _stderr
    per_batch = parse_batch(str(batch))
    sweep = load_sweep(path, list(overrides))
    if executor not in executors.EXECUTORS:
        raise ConfigError(f"unknown --executor {executor!r}; allowed: {', '.join(executors.EXECUTORS)}")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers {workers}: must be at least 1")
    if executor == "dask":
        executors.require_dask()
        if scheduler:
            executors.check_scheduler_address(scheduler)
    elif scheduler:
        raise ConfigError("--scheduler needs --executor dask")
    out = Path(out) if out else default_out(sweep)
    steps = plan(sweep, out, force)
    if dry_run:
        for line in plan_lines(sweep, out, steps):
            print_fn(line)
        return 0

    folder = SweepDir(out)
    folder.lock()  # one sweep writes a sweep directory (its runs are locked by their workers)
    folder.write_plan(sweep.resolved())
    tasks = []
    unreadable = [(run, detail) for run, status, detail in steps if status == "unreadable"]
    for run, detail in unreadable:
        print_fn(
            f"sweep {sweep.name}: run '{run.name}' left alone: {detail}; mend or delete "
            f"{folder.run_path(run.name)} and run the sweep again"
        )
    for run, status, _ in steps:
        run_dir = folder.run_path(run.name)
        if status in ("done", "unreadable"):
            continue
        if status == "restart" and run_dir.exists():
            shutil.rmtree(run_dir)
        tasks.append(
            Task(
                name=run.name,
                label=run.label,
                seed=run.seed,
                config=run.config.to_dict(),
                run_dir=str(run_dir),
                resume=status == "resume",
                eval=sweep.eval,
                batch_key=run.config.batch_key(),
            )
        )
    n_done = len(steps) - len(tasks) - len(unreadable)
    n_resume = sum(t.resume for t in tasks)
    workers = workers or (1 if arch != "cpu" else os.cpu_count() or 1)  # one GPU: one worker drives it
    cars = {run.config.batch_key(): run.config.population * run.config.n_episodes for run, _, _ in steps}
    batches = make_batches(tasks, per_batch, workers, cars)
    where = f"dask at {scheduler}" if scheduler else f"{executor} x{workers}"
    in_batches = (
        f", in {len(batches)} batch{'es' if len(batches) != 1 else ''} of up to "
        f"{max((len(b) for b in batches), default=0)} runs"
        if len(batches) < len(tasks)
        else ""
    )
    print_fn(
        f"sweep {sweep.name}: {len(steps)} runs ({len(tasks) - n_resume} to start, {n_resume} to resume, "
        f"{n_done} already done) on {where}{in_batches} -> {out}"
    )
    progress = Progress(len(tasks), print_fn)
    failed = 0
    try:
        for task, outcome in executors.EXECUTORS[executor](
            batches, workers=workers, scheduler=scheduler, arch=arch, threads=threads
        ):
            failed += not outcome["ok"]
            progress.finished(task, outcome)
    except KeyboardInterrupt:
        print_fn(f"sweep {sweep.name}: interrupted; run the same command with --out {out} to continue")
        return 130
    failed += len(unreadable)
    print_fn(
        f"sweep {sweep.name}: {progress.done + n_done}/{len(steps)} runs done, {failed} failed"
        f"{f' ({len(unreadable)} unreadable)' if unreadable else ''}, "
        f"{_clock(time.perf_counter() - progress.started)}. Results in {out}"
    )
    from ..analysis import analyze

    try:  # the analysis of whatever finished, failed runs or not
        print_fn(f"sweep {sweep.name}: analysis in {analyze(out)}")
    except ConfigError as exc:
        print_fn(f"sweep {sweep.name}: no analysis: {exc.line()}")
    return 1 if failed else 0


__all__ = [
    "Sweep",
    "SweepRun",
    "Task",
    "load_sweep",
    "make_batches",
    "parse_batch",
    "plan",
    "plan_lines",
    "point_name",
    "run_sweep_command",
]
