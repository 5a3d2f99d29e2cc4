"""A run that cannot fit is refused from its config, before Taichi allocates anything (issue 13, section 3)."""

import subprocess
import sys

import pytest

from taichi_ads import config, memory
from taichi_ads.errors import ConfigError

from .conftest import REPO


def test_the_estimate_grows_with_what_the_run_holds():
    base = memory.estimate(config.resolve({"population": 1000}))
    double = memory.estimate(config.resolve({"population": 2000}))
    assert double["cars"] == pytest.approx(2 * base["cars"]) and double["recording"] == pytest.approx(2 * base["recording"])
    spawns = memory.estimate(config.resolve({"population": 1000, "episode": {"spawns": 4}}))
    assert spawns["cars"] == pytest.approx(4 * base["cars"]) and spawns["recording"] == base["recording"]
    off = memory.estimate(config.resolve({"population": 1000, "record": {"every": 0}}))
    assert off["recording"] == 0.0
    # 1000 genomes x 2001 steps x 5 f32: the pose log of a recorded generation
    assert base["recording"] == pytest.approx(1000 * 2001 * 20)


def test_a_run_that_does_not_fit_names_the_biggest_part():
    cfg = config.resolve({"population": 100_000, "episode": {"max_s": 600}})
    with pytest.raises(ConfigError) as e:
        memory.check(cfg, available=8e9)
    line = e.value.line()
    assert "needs about 60.7 GB" in line and "(recording: 60.0 GB)" in line and "8.0 GB is available" in line
    assert "record.every: 0" in line
    assert memory.check(config.resolve({}), available=8e9)["total"] < 1e9  # the default run fits


def test_the_cli_refuses_it_in_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "huge"
    proc = subprocess.run([sys.executable, "-m", "taichi_ads", "run", "--set", "population=100000",
                           "--set", "episode.spawns=64", "--set", "network.neurons_per_layer=64",
                           "--set", "network.hidden_layers=10", "--out", str(out)],
                          capture_output=True, text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 2 and "of memory (cars:" in proc.stderr and proc.stderr.count("\n") == 1
    assert not out.exists()
