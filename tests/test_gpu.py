"""The CUDA backend, checked where Taichi has a CUDA device: rays against shapely, the vehicle step
against hand-worked answers, the MLP against NumPy (the CPU suite's own tests, re-run on CUDA with
their tolerances), then `run`, `eval`, `bench` and a sweep with --arch cuda, and two runs of one
seed giving identical histories.

Marked `gpu`: without a device each test skips and says why (TAICHI_ADS_REQUIRE_GPU=1 turns the
skip into a failure, as benchmarks/gpu.sh sets it). Taichi has one runtime per process and this
suite's is the CPU (conftest.py), so every CUDA check runs in a child process:
`python -m tests.test_gpu FOLDER.NAME [ARCH]` starts Taichi on ARCH (default cuda) and runs the CPU tests of
tests/FOLDER/test_NAME.py there (with ARCH cpu it checks this runner itself on any machine).
"""

from __future__ import annotations

import csv
import functools
import inspect
import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from taichi_ads.files.records import TIMING_COLUMNS

from .conftest import REPO

gpu = pytest.mark.gpu

# a run small enough for seconds, large enough that the GA and the freezing rules all act
RUN_SETS = ("population=64", "generations=3", "episode.max_s=8", "record_best=false", "seed=3")
PROBE = """
import sys
from taichi_ads import runtime
from taichi_ads.errors import ConfigError
try:
    runtime.init("cuda")
except ConfigError as exc:
    sys.exit(str(exc))
print(runtime.device_name())
"""


def _env() -> dict:
    return {**os.environ, "ENABLE_TAICHI_HEADER_PRINT": "0", "PYTHONPATH": str(REPO)}


@functools.cache
def cuda_missing() -> str | None:
    """None when Taichi starts on a CUDA device here, else why not (asked in a child process)."""
    try:
        out = subprocess.run(
            [sys.executable, "-c", PROBE], capture_output=True, text=True, cwd=REPO, env=_env(), timeout=120
        )
    except subprocess.TimeoutExpired:
        return "starting Taichi on CUDA took over 120 s"
    if out.returncode == 0:
        return None
    lines = [line for line in (out.stderr + out.stdout).splitlines() if line.strip()]
    return f"no CUDA device for Taichi: {lines[-1].strip() if lines else f'the probe exited {out.returncode}'}"


@pytest.fixture(scope="module")
def cuda():
    """Skip (or, with TAICHI_ADS_REQUIRE_GPU=1, fail) saying why when there is no CUDA device."""
    why = cuda_missing()
    if why is not None:
        if os.environ.get("TAICHI_ADS_REQUIRE_GPU") == "1":
            pytest.fail(why + "; TAICHI_ADS_REQUIRE_GPU=1 says there must be one")
        pytest.skip(why)


def on_cuda(check: str) -> str:
    """Run CHECKS[check] in a child process on CUDA; its stdout."""
    out = subprocess.run(
        [sys.executable, "-m", "tests.test_gpu", check],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=_env(),
        timeout=900,
    )
    assert out.returncode == 0, f"{check} on CUDA failed:\n{out.stdout[-4000:]}\n{out.stderr[-4000:]}"
    return out.stdout


def cli(*args: str, timeout: int = 900) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "taichi_ads", *args],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=_env(),
        timeout=timeout,
    )


def history(run_dir: Path) -> list[dict]:
    """history.csv without its timing columns (wall time differs run to run, nothing else may)."""
    with open(run_dir / "history.csv", newline="") as f:
        return [{k: v for k, v in row.items() if k not in TIMING_COLUMNS} for row in csv.DictReader(f)]


# ---------------------------------------------------------------- kernels against the references


@gpu
def test_rays_on_cuda_match_shapely(cuda):
    assert "passed" in on_cuda("sim.sensors")


@gpu
def test_vehicle_step_on_cuda_matches_the_hand_worked_answers(cuda):
    assert "passed" in on_cuda("sim.vehicles")


@gpu
def test_mlp_on_cuda_matches_numpy(cuda):
    assert "passed" in on_cuda("sim.policy")


# ---------------------------------------------------------------- the commands with --arch cuda


@pytest.fixture(scope="module")
def two_runs(cuda, tmp_path_factory):
    """The same seeded run twice on CUDA, each in its own process."""
    base = tmp_path_factory.mktemp("gpu-runs")
    dirs = []
    for k in range(2):
        out = base / f"run{k}"
        sets = [a for s in RUN_SETS for a in ("--set", s)]
        proc = cli("run", *sets, "--arch", "cuda", "--quiet", "--out", str(out))
        assert proc.returncode == 0, proc.stderr
        dirs.append(out)
    return dirs


@gpu
def test_short_run_on_cuda_completes(cuda, two_runs):
    run = two_runs[0]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["arch"] == "cuda"
    assert [int(r["generation"]) for r in history(run)] == [0, 1, 2]


@gpu
def test_runs_on_cuda_are_deterministic_run_to_run(cuda, two_runs):
    a, b = (history(d) for d in two_runs)
    assert a == b


@gpu
def test_eval_on_cuda_writes_its_table(cuda, two_runs):
    out = two_runs[0] / "eval-cuda.csv"
    proc = cli("eval", str(two_runs[0]), "--arch", "cuda", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    with open(out, newline="") as f:
        assert len(list(csv.DictReader(f))) >= 1


@gpu
def test_bench_on_cuda_reports_the_device(cuda):
    proc = cli("bench", "--arch", "cuda", "--population", "64", "--steps", "50", "--json")
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["machine"]["arch"] == "cuda"
    assert report["machine"]["device"] != report["machine"]["cpu"]  # the GPU's name, not the CPU's
    assert report["results"][0]["cars"] == 64 and report["results"][0]["car_steps_per_s"] > 0


@gpu
def test_small_sweep_on_cuda_completes(cuda, tmp_path):
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(
        yaml.safe_dump(
            {
                "base": {"population": 20, "generations": 3, "episode": {"max_s": 6}, "record_best": False},
                "grid": {"selection": ["elitist", "roulette"]},
                "replicates": 2,
            }
        )
    )
    out = tmp_path / "out"
    proc = cli("sweep", str(sweep), "--arch", "cuda", "--out", str(out), "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert len(runs) == 4
    assert all(len(history(out / "runs" / r)) == 3 for r in runs)


def test_arch_cuda_without_a_device_is_one_line_and_exit_2():
    """Where there is no device, --arch cuda says so in one line (no traceback) and exits 2."""
    if cuda_missing() is None:
        pytest.skip("this machine has a CUDA device; the gpu tests cover it")
    proc = cli("bench", "--arch", "cuda", "--population", "2", "--steps", "1", timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "taichi-ads: error: --arch cuda: Taichi has no cuda device here; use --arch cpu"
    ]


# ---------------------------------------------------------------- the child process


def _maps():
    """tests/sim/test_sensors.py's `maps` fixture, built the same way."""
    import numpy as np

    from taichi_ads.sim.track import TrackFields

    from .sim import test_sensors as S

    rng = np.random.default_rng(7)
    return [(sc, S.RayProbe(TrackFields(sc))) for sc in (S.random_map(rng, cell_m=c) for c in (4.0, 10.0, 25.0))]


FIXTURES = {"sim.sensors": {"maps": _maps}}  # the fixtures a module's tests take, by name


def _cases(fn):
    """Every argument set pytest would call `fn` with from its parametrize marks."""
    marks = [m for m in getattr(fn, "pytestmark", []) if m.name == "parametrize"]
    axes = []
    for m in marks:
        names = [n.strip() for n in (m.args[0].split(",") if isinstance(m.args[0], str) else m.args[0])]
        values = [v if len(names) > 1 else (v,) for v in m.args[1]]
        axes.append([dict(zip(names, v)) for v in values])
    for combo in itertools.product(*axes):
        yield {k: v for d in combo for k, v in d.items()}


def module_path(name: str) -> str:
    """The file of check NAME: "sim.sensors" is tests/sim/test_sensors.py (no folder: a file at tests/)."""
    *folders, base = name.split(".")
    return "/".join(["tests", *folders, f"test_{base}.py"])


def run_module_tests(name: str) -> int:
    """Call every test_* of tests/FOLDER/test_NAME.py for NAME "FOLDER.NAME" (each parametrized case),
    fixtures from FIXTURES."""
    import importlib

    module = importlib.import_module(module_path(name)[: -len(".py")].replace("/", "."))
    made = {k: make() for k, make in FIXTURES.get(name, {}).items()}
    n = 0
    for fname, fn in inspect.getmembers(module, inspect.isfunction):
        if not fname.startswith("test_") or fn.__module__ != module.__name__:
            continue
        for case in _cases(fn):
            wanted = [p for p in inspect.signature(fn).parameters if p not in case]
            missing = [p for p in wanted if p not in made]
            if missing:
                raise RuntimeError(f"{fname} needs fixtures {missing}: add them to FIXTURES")
            fn(*[made[p] for p in wanted], **case)
            print(f"{fname}{case or ''} passed")
            n += 1
    return n


if __name__ == "__main__":
    from taichi_ads import runtime

    runtime.init(sys.argv[2] if len(sys.argv) > 2 else "cuda")
    count = run_module_tests(sys.argv[1])
    print(f"{count} tests of {module_path(sys.argv[1])} passed on {runtime.device_name()}")
