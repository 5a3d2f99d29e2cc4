"""Executors for sweeps: run batches of `plan.Task`s and yield (task, outcome) as each run finishes.

A batch is a list of runs simulated together (`run.evolve.evolve_batch`): one car launch and one GA launch
serve all of them, and each run's records equal the run made alone. A batch of one is a run on its own.
An outcome is {"ok": True, "summary": dict, "wall_s": s} or {"ok": False, "error": one line, "wall_s": s}.
A run's exception is caught where it ran and becomes its error line, so one bad run never stops the others.
- `local`: a pool of worker processes (spawn), each starting one Taichi runtime with its share of the cores.
- `dask`: one task per batch on a dask.distributed cluster; the worker runs in a scratch folder and returns
  the runs' files, which the client writes under DIR/runs/<run>/ (workers share no filesystem).
The per-batch functions are module-level so they pickle. Taichi is imported only inside workers.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import ctypes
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

from .. import atomic
from .. import interrupts
from ..errors import ConfigError, UserError
from ..files.rundir import RunDir, unlock_directory

INSTALL_DASK = "pip install 'taichi-ads[distributed]'"
RUNS_PER_WORKER = 50  # batches a local worker process makes before a fresh one takes over


def _error_line(exc: BaseException) -> str:
    if isinstance(exc, UserError):
        return exc.line()
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def execute(tasks, threads: int | None, arch: str = "cpu") -> list[dict]:
    """Run one batch of tasks in this process (Taichi must be started); an outcome per task, in order.
    Never raises for a run's own errors; Ctrl-C or SIGTERM checkpoints every run, then KeyboardInterrupt."""
    from .. import config as config_mod
    from ..run import evolve as evolve_mod
    from ..run.startup import start_run

    t0 = time.perf_counter()
    outcomes: list = [None] * len(tasks)
    jobs, where = [], []
    shared = None  # the batch's scenarios, loaded by its first run's start
    try:
        for k, task in enumerate(tasks):
            try:
                cfg = config_mod.resolve(task.config, [])
                job, _ = start_run(
                    cfg,
                    task.label,
                    task.run_dir,
                    resume=task.resume,
                    overrides=config_mod.resume_overrides(cfg),
                    by_sweep=True,
                    scenarios=shared,
                )
                shared = job.scenarios
                jobs.append(job)
                where.append(k)
            except Exception as exc:  # reported as this run's failure; the batch goes on
                outcomes[k] = {"ok": False, "error": _error_line(exc), "wall_s": time.perf_counter() - t0}
        if jobs:
            try:
                results = evolve_mod.evolve_batch(jobs, threads=threads, arch=arch)
            except evolve_mod.Interrupted:  # every run's checkpoint is written; the sweep stops
                raise KeyboardInterrupt from None
            except Exception as exc:  # the batch's own loop failed: each of its runs reports it
                results = [exc] * len(jobs)
            for k, result in zip(where, results):
                task = tasks[k]
                if isinstance(result, BaseException):
                    outcomes[k] = {"ok": False, "error": _error_line(result), "wall_s": time.perf_counter() - t0}
                    continue
                try:
                    if task.eval:
                        _evaluate_best(Path(task.run_dir), task.eval)
                    outcomes[k] = {"ok": True, "summary": result, "wall_s": time.perf_counter() - t0}
                except Exception as exc:
                    outcomes[k] = {"ok": False, "error": _error_line(exc), "wall_s": time.perf_counter() - t0}
    finally:
        for task in tasks:
            unlock_directory(Path(task.run_dir))  # a worker process runs many batches
    return outcomes


def _evaluate_best(run_dir: Path, spec: dict) -> None:
    """The finished run's best driver on the sweep's test scenarios: its eval.csv."""
    from ..files import records
    from ..run import evaluate

    run = RunDir(run_dir)
    rows = evaluate.evaluate(run.config(), evaluate.saved_drivers(run, "best"), spec["scenarios"], spec["spawns"])
    records.write_eval(run.file("eval.csv"), rows)


# ---------------------------------------------------------------- local


_worker_threads: int | None = None


PARENT_POLL_S = 1.0  # how often a local worker checks that its sweep is still alive [s]
PR_SET_PDEATHSIG = 1  # prctl(2): the signal a process gets when the thread that made it ends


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


_worker_arch = "cpu"


def _die_with(parent: int) -> None:
    """End this worker with the sweep process `parent` at any moment: the kernel's parent-death signal
    (Linux) and the watchdog thread. The PID comes from the parent itself: read here, after a kill -9
    of the parent in its first seconds, it would be 1 (init) and the watchdog would never fire."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM))
    if os.getppid() != parent:  # already gone before the signal was asked for
        os._exit(1)
    threading.Thread(target=_die_with_parent, args=(parent,), daemon=True).start()


def _init_local_worker(threads: int, arch: str = "cpu", parent: int | None = None) -> None:
    global _worker_threads, _worker_arch
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")
    _die_with(parent if parent is not None else os.getppid())
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the sweep, which stops its workers
    from .. import runtime

    runtime.init(arch, threads=threads)
    _worker_threads, _worker_arch = threads, arch


def _run_local(batch) -> list[dict]:
    if _parent_gone.is_set():
        os._exit(1)
    try:
        outcomes = execute(batch, _worker_threads, _worker_arch)
    except KeyboardInterrupt:  # SIGTERM from the stopping sweep: the runs checkpointed; take no next batch
        os._exit(1)
    if _parent_gone.is_set():  # nobody is left to report to
        os._exit(1)
    return outcomes


def run_local(
    batches, workers: int, scheduler: str | None = None, arch: str = "cpu", threads: int | None = None
) -> Iterator[tuple]:
    """A process pool of `workers` (spawn), threads split so the cores are not oversubscribed
    (`threads` caps each worker's share).

    With one worker the batches go in this process (Taichi started here, with whatever threads it has).
    """
    if scheduler:
        raise ConfigError("--scheduler needs --executor dask")
    if not batches:
        return
    n = min(workers, len(batches))
    share = max(1, (os.cpu_count() or 1) // n)
    share = min(share, threads) if threads else share
    if n == 1:
        from .. import runtime

        runtime.init(arch, threads)  # keeps the threads of a runtime already started
        interrupts.check()  # Ctrl-C while Taichi imported, which its catch-all handlers swallow
        for batch in batches:
            yield from zip(batch, execute(batch, share, arch))
        return
    ctx = multiprocessing.get_context("spawn")
    # A fresh worker every RUNS_PER_WORKER batches: Taichi never frees a field's SNode tree and holds at
    # most 512 per process (a batch takes 2 or 3), so a long sweep must not run in one process forever.
    recycle = {"max_tasks_per_child": RUNS_PER_WORKER} if sys.version_info >= (3, 11) else {}
    pool = cf.ProcessPoolExecutor(
        max_workers=n, mp_context=ctx, initializer=_init_local_worker, initargs=(share, arch, os.getpid()), **recycle
    )
    try:
        futures = {pool.submit(_run_local, b): b for b in batches}
        for fut in cf.as_completed(futures):
            batch = futures[fut]
            try:
                outcomes = fut.result()
            except Exception as exc:  # the worker process died (crash, out of memory)
                outcomes = [{"ok": False, "error": f"worker died: {_error_line(exc)}", "wall_s": 0.0}] * len(batch)
            yield from zip(batch, outcomes)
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


def run_dask_batch(
    tasks, files: list[dict], threads_by_host: dict, arch: str = "cpu", max_threads: int | None = None
) -> list[dict]:
    """On a worker: run a batch, each task in its own scratch folder seeded with its `files`;
    return each task's outcome with its new files. max_threads: `--threads`, a cap on the worker's share."""
    with _task_lock, tempfile.TemporaryDirectory(prefix="taichi-ads-batch-") as scratch:
        os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")
        from dataclasses import replace

        from .. import runtime

        threads = _threads_here(threads_by_host)
        if max_threads:
            threads = min(threads, max_threads) if threads else max_threads
        try:
            runtime.init(arch, threads)
        except RuntimeError:  # already started in this worker with its own share
            threads = None
        dirs = [Path(scratch) / f"run{k}" for k in range(len(tasks))]
        for run_dir, sent in zip(dirs, files):
            for rel, data in sent.items():
                (run_dir / rel).parent.mkdir(parents=True, exist_ok=True)
                (run_dir / rel).write_bytes(data)
        outcomes = execute([replace(t, run_dir=str(d)) for t, d in zip(tasks, dirs)], threads, arch)
        for outcome, run_dir, sent in zip(outcomes, dirs, files):
            back = {}
            for p in sorted(run_dir.rglob("*")) if run_dir.is_dir() else []:
                rel = p.relative_to(run_dir).as_posix()
                if p.is_file() and not p.name.startswith("."):
                    data = p.read_bytes()
                    if sent.get(rel) != data:
                        back[rel] = data
            outcome["files"] = back
        return outcomes


def _files_to_send(task) -> dict:
    if not task.resume:
        return {}
    run_dir = Path(task.run_dir)
    return {name: (run_dir / name).read_bytes() for name in SENT_FILES if (run_dir / name).is_file()}


def write_run_files(run_dir: Path, files: dict) -> None:
    """Each file atomically; summary.json last, so a run reads as finished only once all is written."""
    for rel in sorted(files, key=lambda r: (r == "summary.json", r == "checkpoint.npz", r)):
        atomic.write_atomic(Path(run_dir) / rel, files[rel])


def check_scheduler_address(scheduler: str) -> None:
    """A ConfigError before anything starts when `scheduler` is no address a dask client could dial
    (reaching it is checked when the sweep connects)."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        protocol, location = parse_address(scheduler)
        if protocol in ("tcp", "tls"):
            parse_host_port(location)
    except ValueError as exc:
        raise ConfigError(
            f"--scheduler {scheduler}: not a dask scheduler address, expected tcp://HOST:PORT ({_error_line(exc)})"
        ) from None


def run_dask(
    batches, workers: int, scheduler: str | None = None, arch: str = "cpu", threads: int | None = None
) -> Iterator[tuple]:
    """Submit every batch to a cluster at `scheduler`, or to a LocalCluster of `workers` processes."""
    dd = require_dask()
    if not batches:
        return
    with contextlib.ExitStack() as stack:
        if scheduler:
            try:
                client = stack.enter_context(dd.Client(scheduler, timeout=30))
            except ValueError as exc:  # distributed's parser: no port, an unknown protocol, ...
                raise ConfigError(
                    f"--scheduler {scheduler}: not a dask scheduler address, expected "
                    f"tcp://HOST:PORT ({_error_line(exc)})"
                ) from None
            except (OSError, TimeoutError) as exc:
                raise ConfigError(
                    f"--scheduler {scheduler}: cannot reach the dask scheduler ({_error_line(exc)})"
                ) from None
        else:
            cluster = stack.enter_context(
                dd.LocalCluster(
                    n_workers=min(workers, len(batches)),
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=40,
                )
            )
            client = stack.enter_context(dd.Client(cluster))
        hosts: dict = {}
        for addr in client.scheduler_info()["workers"]:
            from urllib.parse import urlparse

            host = urlparse(addr).hostname
            hosts[host] = hosts.get(host, 0) + 1
        token = uuid.uuid4().hex[:8]
        futures = {
            client.submit(
                run_dask_batch,
                b,
                [_files_to_send(t) for t in b],
                hosts,
                arch,
                threads,
                key=f"taichi-ads-{b[0].name}-{len(b)}-{token}",
                pure=False,
                retries=0,
            ): b
            for b in batches
        }
        for fut in dd.as_completed(futures):
            batch = futures[fut]
            try:
                outcomes = fut.result()
            except Exception as exc:  # the worker died or the task could not be unpickled
                outcomes = [
                    {"ok": False, "error": f"dask task failed: {_error_line(exc)}", "wall_s": 0.0} for _ in batch
                ]
            for task, outcome in zip(batch, outcomes):
                files = outcome.pop("files", {})
                if files:
                    write_run_files(Path(task.run_dir), files)
                yield task, outcome


EXECUTORS = {"local": run_local, "dask": run_dask}
