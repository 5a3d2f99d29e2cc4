"""A run that cannot fit is refused from its config, before Taichi allocates anything (issue 13, section 3)."""

import subprocess
import sys

import pytest

from taichi_ads import config
from taichi_ads.run import memory
from taichi_ads.errors import ConfigError

from ..conftest import REPO


def test_the_estimate_grows_with_what_the_run_holds():
    base = memory.estimate(config.resolve({"population": 1000}))
    double = memory.estimate(config.resolve({"population": 2000}))
    assert double["cars"] == pytest.approx(2 * base["cars"])
    assert double["recording"] - base["recording"] == pytest.approx(1000 * 2001 * 20)  # every genome's pose log
    spawns = memory.estimate(config.resolve({"population": 1000, "episode": {"spawns": 4}}))
    assert spawns["cars"] == pytest.approx(4 * base["cars"]) and spawns["recording"] == base["recording"]
    off = memory.estimate(config.resolve({"population": 1000, "record": {"every": 0}}))
    assert off["recording"] == 0.0
    # 1000 genomes x 2001 steps x 5 f32: the pose log of a recorded generation, and the best car's copy
    assert base["recording"] == pytest.approx(1000 * 2001 * 20 + 2001 * memory.RECORDED_POSE_BYTES)
    every = memory.estimate(config.resolve({"population": 1000, "record": {"cars": "all"}}))
    assert every["recording"] == pytest.approx(1000 * 2001 * (20 + memory.RECORDED_POSE_BYTES))


def test_a_run_that_does_not_fit_names_the_biggest_part():
    cfg = config.resolve({"population": 100_000, "episode": {"max_s": 600}})
    with pytest.raises(ConfigError) as e:
        memory.check(cfg, available=8e9)
    line = e.value.line()
    assert "needs about 60.6 GB" in line and "(recording: 60.0 GB" in line and "8.0 GB is available" in line
    assert "record.every: 0" in line
    assert memory.check(config.resolve({}), available=8e9)["total"] < 1e9  # the default run fits


def test_the_cli_refuses_it_in_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "huge"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "taichi_ads",
            "run",
            "--set",
            "population=100000",
            "--set",
            "episode.spawns=64",
            "--set",
            "network.neurons_per_layer=64",
            "--set",
            "network.hidden_layers=10",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
    )
    assert proc.returncode == 2 and "of memory (cars:" in proc.stderr and proc.stderr.count("\n") == 1
    assert not out.exists()


# the process's own peak resident memory: VmHWM (ru_maxrss would carry the forking test worker's peak over exec)
PEAK = (
    "import sys; from taichi_ads.entry import main; sys.argv = ['taichi-ads'] + sys.argv[1:]; rc = main(); "
    "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM:')][0].split()[1]; "
    "print('PEAK', int(hwm) * 1024); sys.exit(rc)"
)


@pytest.mark.parametrize("shape", ["many cars", "every car of a long episode recorded", "a city"])
@pytest.mark.slow
def test_the_estimate_is_within_a_quarter_of_the_measured_peak(tmp_path, shape):
    """Issue 26, item 12: it estimated 2.96 GB where 4.64 GB was measured."""
    from taichi_ads.scenario.store import load_scenario
    from ..conftest import osm_dir

    sets = {
        "many cars": [
            "population=10000",
            "network.hidden_layers=2",
            "network.neurons_per_layer=16",
            "episode.spawns=4",
            "episode.max_s=2",
            "record.every=0",
        ],
        "every car of a long episode recorded": [
            "population=1500",
            "episode.max_s=160",
            "episode.stall_s=200",
            "record.cars=all",
        ],
        "a city": [
            f"scenario={osm_dir() / 'tampa_heights.osm'}",
            "population=1000",
            "episode.spawns=4",
            "episode.max_s=2",
        ],
    }[shape]
    cfg, _ = config.load(None, sets)
    scenarios = [load_scenario(r) for r in cfg.scenarios]
    want = memory.check(cfg, scenarios, available=1e12)["total"]
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            PEAK,
            "run",
            "--quiet",
            "--set",
            "generations=1",
            "--out",
            str(tmp_path / "r"),
            *[x for s in sets for x in ("--set", s)],
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    peak = float(next(line for line in proc.stdout.splitlines() if line.startswith("PEAK")).split()[1])
    assert abs(want - peak) <= 0.25 * peak, (want / 1e9, peak / 1e9)


def _address_space(limit_bytes):
    import resource

    return lambda: resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))


@pytest.mark.slow
def test_the_address_space_limit_is_a_bound(tmp_path):
    """`ulimit -v 3.5 GB`: a run that fits runs; one that does not is one line, not Taichi's traceback."""

    def run(population, spawns, out):
        return subprocess.run(
            [
                sys.executable,
                "-m",
                "taichi_ads",
                "run",
                "--quiet",
                "--set",
                "generations=1",
                "--set",
                f"population={population}",
                "--set",
                f"episode.spawns={spawns}",
                "--set",
                "episode.max_s=1",
                "--out",
                str(out),
            ],
            capture_output=True,
            text=True,
            cwd=REPO,
            timeout=600,
            preexec_fn=_address_space(int(3.5e9)),
        )

    big = run(100000, 16, tmp_path / "big")
    assert big.returncode == 2 and big.stderr.count("\n") == 1 and "address-space limit (ulimit -v)" in big.stderr
    assert not (tmp_path / "big").exists()
    fits = run(40000, 2, tmp_path / "fits")
    assert fits.returncode == 0, fits.stderr[-2000:]


def _fake_cgroup(root, membership: str, files: dict):
    """A /proc/self/cgroup and the limit files it points to, under root: (proc path, cgroup root)."""
    for rel, text in files.items():
        (root / "sys/fs/cgroup" / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / "sys/fs/cgroup" / rel).write_text(text + "\n")
    (root / "cgroup").write_text(membership)
    return root / "cgroup", root / "sys/fs/cgroup"


def test_the_cgroup_limit_is_read_for_v2_and_v1(tmp_path, monkeypatch):
    v2 = {"job/memory.max": "4000000000", "job/memory.current": "1000000000"}
    assert memory.cgroup_bytes(*_fake_cgroup(tmp_path / "v2", "0::/job\n", v2)) == 3e9
    assert memory.cgroup_bytes(*_fake_cgroup(tmp_path / "v2", "0::/job\n", {"job/memory.max": "max"})) is None
    v1 = {"memory/job/memory.limit_in_bytes": "2000000000", "memory/job/memory.usage_in_bytes": "500000000"}
    assert memory.cgroup_bytes(*_fake_cgroup(tmp_path / "v1", "4:cpu,cpuacct:/job\n3:memory:/job\n", v1)) == 1.5e9
    monkeypatch.setattr(memory, "cgroup_bytes", lambda: 1e8)
    with pytest.raises(ConfigError, match="is left under the cgroup's memory limit"):
        memory.check(config.resolve({"population": 100_000}))


@pytest.mark.slow
def test_eval_and_bench_are_checked_too(tmp_path):
    bench = subprocess.run(
        [sys.executable, "-m", "taichi_ads", "bench", "--population", "100000", "--spawns", "64"],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
        preexec_fn=_address_space(int(3.5e9)),
    )
    assert bench.returncode == 2 and "the benchmark needs about" in bench.stderr and bench.stderr.count("\n") == 1
    run = tmp_path / "r"
    assert (
        subprocess.run(
            [
                sys.executable,
                "-m",
                "taichi_ads",
                "run",
                "--quiet",
                "--set",
                "generations=1",
                "--set",
                "population=20000",
                "--set",
                "episode.max_s=1",
                "--out",
                str(run),
            ],
            cwd=REPO,
            timeout=600,
        ).returncode
        == 0
    )
    ev = subprocess.run(
        [sys.executable, "-m", "taichi_ads", "eval", str(run), "--drivers", "all", "--spawns", "64"],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
        preexec_fn=_address_space(int(3.5e9)),
    )
    assert ev.returncode == 2 and "the evaluation needs about" in ev.stderr and ev.stderr.count("\n") == 1
