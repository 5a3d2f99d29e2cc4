"""A run's start-up, one function for `run`, a sweep's workers and (its first half) `eval`.

`start_run` does, in an order that refuses bad input before anything is written: take the run
directory (a resume locks it and checks the overrides against its checkpoint), make the init-from
population, load the scenarios once, check that the run fits in memory, create the directory. What
it returns is the `RunJob` that `evolve` / `evolve_batch` drive, scenarios included, so nothing is
loaded twice. `load_checked` is the shared first half: scenarios loaded once and the memory check,
before Taichi starts. The CLI only parses arguments and prints.
Imports `config`, `files`, `scenario.store`, `run.memory`, `run.evaluate` (init-from); never starts Taichi.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .. import config as config_mod
from ..config import RunConfig
from ..files.rundir import RunDir, check_outside_running_sweeps
from ..scenario.store import load_scenario
from .memory import check as check_memory
from .reporters import Reporter


@dataclass
class RunJob:
    """One run of a batch: what `evolve` is given for it."""

    cfg: RunConfig
    name: str
    out_dir: Path
    resume: bool = False
    reporters: Sequence[Reporter] = ()
    initial_genomes: np.ndarray | None = None
    initial_driver: np.ndarray | None = None
    scenarios: list | None = None  # [(label, Scenario)] already loaded (`startup.start_run`), else loaded here
    memory_checked: bool = False  # `startup.start_run` checked this run alone fits: a batch of one skips it


def load_scenarios(cfg: RunConfig, refs, fit_route: bool = True) -> list[tuple[str, object]]:
    """[(label, Scenario)] of refs, each loaded once (an unknown one fails before Taichi starts).
    fit_route: refuse a route shorter than the car (a run's scenarios; `eval` drives any)."""
    length = cfg.vehicle.length_m if fit_route else None
    return [(config_mod.scenario_label(ref), load_scenario(ref, car_length_m=length)) for ref in refs]


def load_checked(
    cfg: RunConfig,
    refs,
    *,
    n_genomes: int | None = None,
    spawns: int | None = None,
    max_routes: int | None = None,
    what: str = "the run",
    fit_route: bool = True,
) -> list[tuple[str, object]]:
    """[(label, Scenario)] of refs, each loaded once (an unknown one fails before Taichi starts), after
    checking that n_genomes (default: the population) driving them fits in memory: `spawns` start poses
    (default episode.spawns) on each of the first `max_routes` routes (default all) of each scenario.
    fit_route: as `load_scenarios`."""
    loaded = load_scenarios(cfg, refs, fit_route)
    sized = cfg if n_genomes is None else dataclasses.replace(cfg, population=int(n_genomes), record_best=False)
    n_episodes = None
    if spawns is not None or max_routes is not None:
        routes = sum(min(sc.n_routes, max_routes or sc.n_routes) for _, sc in loaded)
        n_episodes = routes * (spawns or cfg.episode.spawns)
    check_memory(sized, [sc for _, sc in loaded], n_episodes=n_episodes, what=what)
    return loaded


def start_run(
    cfg: RunConfig | None,
    name: str | None,
    run_dir: str | Path,
    *,
    resume: bool = False,
    overrides=(),
    init_from: str | Path | None = None,
    by_sweep: bool = False,
    scenarios: list | None = None,
):
    """(RunJob, message) for a new run (cfg, name) or a resumed one (run_dir, its `--set` overrides).
    message: what init-from took, or None. by_sweep: a sweep's worker starts it, inside the sweep's
    directory, and `evolve_batch` checks the memory of its whole batch. scenarios: [(label, Scenario)]
    its batch has loaded already."""
    run_dir = Path(run_dir)
    message, genomes, driver = None, None, None
    if resume:
        run = RunDir(run_dir)
        run.lock()
        cfg = run.resume_config(list(overrides))
        name = run.name()
    else:
        if not by_sweep:
            check_outside_running_sweeps(run_dir)
        if init_from is not None:
            cfg = dataclasses.replace(cfg, init_from=config_mod.InitFromConfig(run=str(init_from)))
        if cfg.init_from.run is not None:
            from .evaluate import initial_population

            init = initial_population(cfg, cfg.init_from.run)
            cfg, genomes, driver, message = init.cfg, init.genomes, init.best, init.message
    if not by_sweep:  # a run that cannot fit is refused before anything is written
        scenarios = load_checked(cfg, cfg.scenarios)
    elif scenarios is None:
        scenarios = load_scenarios(cfg, cfg.scenarios)
    if not resume:
        RunDir.create(run_dir, cfg, name)
    job = RunJob(
        cfg,
        name,
        run_dir,
        resume=resume,
        initial_genomes=genomes,
        initial_driver=driver,
        scenarios=scenarios,
        memory_checked=not by_sweep,
    )
    return job, message
