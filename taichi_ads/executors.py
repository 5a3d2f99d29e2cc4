"""Executors for sweeps: run a list of `sweep.Task`s and yield (task, outcome) as each one finishes.

An outcome is {"ok": True, "summary": dict, "wall_s": s} or {"ok": False, "error": one line, "wall_s": s}.
A run's exception is caught where it ran and becomes its error line, so one bad run never stops the others.
- `local`: a pool of worker processes (spawn), each starting one Taichi runtime with its share of the cores.
- `dask`: one task per run on a dask.distributed cluster; the worker runs in a scratch folder and returns
  the run's files, which the client writes under DIR/runs/<run>/ (workers share no filesystem).
The per-run functions are module-level so they pickle. Taichi is imported only inside workers.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import signal
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path
from typing import Iterator

from . import records
from .errors import ConfigError, UserError
from .rundir import RunDir, lock_directory, unlock_directory

INSTALL_DASK = "pip install 'taichi-ads[distributed]'"
RUNS_PER_WORKER = 50  # runs a local worker process makes before a fresh one takes over


def _error_line(exc: BaseException) -> str:
    if isinstance(exc, UserError):
        return exc.line()
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def execute(task, threads: int | None) -> dict:
    """Run one task in this process (Taichi must be started); never raises for the run's own errors."""
    from . import config as config_mod
    from . import evolve as evolve_mod

    t0 = time.perf_counter()
    try:
        cfg = config_mod.resolve(task.config, [])
        run_dir = Path(task.run_dir)
        lock_directory(run_dir)
        if task.resume:
            cfg = RunDir(run_dir).resume_config(
                [f"generations={cfg.generations}", f"checkpoint_every={cfg.checkpoint_every}"])
        else:
            RunDir.create(run_dir, cfg, task.label)
        summary = evolve_mod.evolve(cfg, task.label, run_dir, resume=task.resume, threads=threads)
        if task.eval:
            _evaluate_best(run_dir, task.eval)
        return {"ok": True, "summary": summary, "wall_s": time.perf_counter() - t0}
    except evolve_mod.Interrupted:  # its checkpoint is written; the sweep stops, not just this run
        raise KeyboardInterrupt from None
    except Exception as exc:  # reported as this run's failure; the sweep goes on
        return {"ok": False, "error": _error_line(exc), "wall_s": time.perf_counter() - t0}
    finally:
        unlock_directory(Path(task.run_dir))  # a worker process runs many tasks


def _evaluate_best(run_dir: Path, spec: dict) -> None:
    """The finished run's best driver on the sweep's test scenarios: its eval.csv."""
    from . import evaluate
    run = RunDir(run_dir)
    rows = evaluate.evaluate(run.config(), evaluate.saved_drivers(run, "best"), spec["scenarios"], spec["spawns"])
    records.write_atomic(run.file("eval.csv"), evaluate.eval_csv(rows))


# ---------------------------------------------------------------- local


_worker_threads: int | None = None


PARENT_POLL_S = 1.0  # how often a local worker checks that its sweep is still alive [s]


_parent_gone = threading.Event()


def _die_with_parent(parent: int) -> None:
    """A worker whose sweep was killed (even with kill -9) must not finish the queue and idle forever:
    once the parent is gone it sends itself SIGTERM, so the run in hand checkpoints, and `_run_local`
    then ends the process (an idle worker ends at once: SIGTERM's default action)."""
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent:
            _parent_gone.set()
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(60)
            os._exit(1)  # the run in hand did not stop within a minute


def _init_local_worker(threads: int) -> None:
    global _worker_threads
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")
    threading.Thread(target=_die_with_parent, args=(os.getppid(),), daemon=True).start()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the sweep, which stops its workers
    from . import runtime
    runtime.init("cpu", threads=threads)
    _worker_threads = threads


def _run_local(task) -> dict:
    if _parent_gone.is_set():
        os._exit(1)
    try:
        outcome = execute(task, _worker_threads)
    except KeyboardInterrupt:  # SIGTERM from the stopping sweep: the run checkpointed; take no next task
        os._exit(1)
    if _parent_gone.is_set():  # nobody is left to report to
        os._exit(1)
    return outcome


def run_local(tasks, workers: int, scheduler: str | None = None) -> Iterator[tuple]:
    """A process pool of `workers` (spawn), threads split so the cores are not oversubscribed.

    With one worker the runs go in this process (Taichi started here, with whatever threads it has).
    """
    if scheduler:
        raise ConfigError("--scheduler needs --executor dask")
    if not tasks:
        return
    n = min(workers, len(tasks))
    threads = max(1, (os.cpu_count() or 1) // n)
    if n == 1:
        from . import runtime
        runtime.init("cpu", None)  # keeps the threads of a runtime already started
        for task in tasks:
            yield task, execute(task, threads)
        return
    ctx = multiprocessing.get_context("spawn")
    # A fresh worker every RUNS_PER_WORKER runs: Taichi never frees a field's SNode tree and holds at
    # most 512 per process (a run takes 2 or 3), so a long sweep must not run in one process forever.
    recycle = {"max_tasks_per_child": RUNS_PER_WORKER} if sys.version_info >= (3, 11) else {}
    pool = cf.ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_init_local_worker,
                                  initargs=(threads,), **recycle)
    try:
        futures = {pool.submit(_run_local, t): t for t in tasks}
        for fut in cf.as_completed(futures):
            task = futures[fut]
            try:
                outcome = fut.result()
            except Exception as exc:  # the worker process died (crash, out of memory)
                outcome = {"ok": False, "error": f"worker died: {_error_line(exc)}", "wall_s": 0.0}
            yield task, outcome
    except BaseException:  # Ctrl-C or SIGTERM: each worker checkpoints its run and exits, then the pool ends
        procs = list(getattr(pool, "_processes", {}).values())
        for proc in procs:
            with contextlib.suppress(OSError):
                proc.terminate()  # SIGTERM: the worker's run writes its checkpoint; the worker exits
        for proc in procs:
            proc.join(timeout=60)
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


# ---------------------------------------------------------------- dask


def require_dask():
    """The dask.distributed module, or a ConfigError saying how to install it."""
    try:
        import dask.distributed as dd
    except ImportError:
        raise ConfigError(f"--executor dask needs dask.distributed: {INSTALL_DASK}") from None
    return dd


SENT_FILES = ("config.yaml", "name.txt", "checkpoint.npz", "best.npz", "summary.json")
_task_lock = threading.Lock()  # one run per worker process: Taichi's runtime is per process


def _threads_here(threads_by_host: dict) -> int | None:
    """This worker's share of its machine's cores, from how many workers the scheduler saw there."""
    try:
        from dask.distributed import get_worker
        from urllib.parse import urlparse
        host = urlparse(get_worker().address).hostname
    except Exception:
        return None
    return max(1, (os.cpu_count() or 1) // max(1, threads_by_host.get(host, 1)))


def run_dask_task(task, files: dict, threads_by_host: dict) -> dict:
    """On a worker: run `task` in a scratch folder seeded with `files`; return the outcome and new files."""
    with _task_lock, tempfile.TemporaryDirectory(prefix="taichi-ads-run-") as scratch:
        os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")
        from dataclasses import replace

        from . import runtime
        threads = _threads_here(threads_by_host)
        try:
            runtime.init("cpu", threads)
        except RuntimeError:  # already started in this worker with its own share
            threads = None
        scratch = Path(scratch)
        for rel, data in files.items():
            (scratch / rel).parent.mkdir(parents=True, exist_ok=True)
            (scratch / rel).write_bytes(data)
        outcome = execute(replace(task, run_dir=str(scratch)), threads)
        back = {}
        for p in sorted(scratch.rglob("*")):
            rel = p.relative_to(scratch).as_posix()
            if p.is_file() and not p.name.startswith("."):
                data = p.read_bytes()
                if files.get(rel) != data:
                    back[rel] = data
        return {**outcome, "files": back}


def _files_to_send(task) -> dict:
    if not task.resume:
        return {}
    run_dir = Path(task.run_dir)
    return {name: (run_dir / name).read_bytes() for name in SENT_FILES if (run_dir / name).is_file()}


def write_run_files(run_dir: Path, files: dict) -> None:
    """Each file atomically; summary.json last, so a run reads as finished only once all is written."""
    for rel in sorted(files, key=lambda r: (r == "summary.json", r == "checkpoint.npz", r)):
        records.write_atomic(Path(run_dir) / rel, files[rel])


def run_dask(tasks, workers: int, scheduler: str | None = None) -> Iterator[tuple]:
    """Submit every run to a cluster at `scheduler`, or to a LocalCluster of `workers` processes."""
    dd = require_dask()
    if not tasks:
        return
    with contextlib.ExitStack() as stack:
        if scheduler:
            try:
                client = stack.enter_context(dd.Client(scheduler, timeout=30))
            except (OSError, TimeoutError) as exc:
                raise ConfigError(f"--scheduler {scheduler}: cannot reach the dask scheduler ({_error_line(exc)})") \
                    from None
        else:
            cluster = stack.enter_context(dd.LocalCluster(
                n_workers=min(workers, len(tasks)), threads_per_worker=1, processes=True,
                dashboard_address=None, silence_logs=40))
            client = stack.enter_context(dd.Client(cluster))
        hosts: dict = {}
        for addr in client.scheduler_info()["workers"]:
            from urllib.parse import urlparse
            host = urlparse(addr).hostname
            hosts[host] = hosts.get(host, 0) + 1
        token = uuid.uuid4().hex[:8]
        futures = {client.submit(run_dask_task, t, _files_to_send(t), hosts, key=f"taichi-ads-{t.name}-{token}",
                                 pure=False, retries=0): t for t in tasks}
        for fut in dd.as_completed(futures):
            task = futures[fut]
            try:
                outcome = fut.result()
            except Exception as exc:  # the worker died or the task could not be unpickled
                outcome = {"ok": False, "error": f"dask task failed: {_error_line(exc)}", "wall_s": 0.0}
            files = outcome.pop("files", {})
            if files:
                write_run_files(Path(task.run_dir), files)
            yield task, outcome


EXECUTORS = {"local": run_local, "dask": run_dask}
