"""A run's start-up (`run.startup`): `run`, a sweep's workers and `eval` load each scenario once, check
memory before writing anything, and a sweep refuses what it cannot start."""

import pytest

from taichi_ads import cli, config
from taichi_ads.errors import ConfigError
from taichi_ads.run import startup

from .test_evolve import history_without_timing, run_in_process

SMALL = ["population=6", "generations=2", "episode.max_s=4", "record_best=false"]


def _count_loads(monkeypatch) -> list:
    """Every scenario load of run, evolve and eval goes through startup.load_scenarios."""
    calls = []
    real = startup.load_scenario

    def counted(ref, *a, **k):
        calls.append(ref)
        return real(ref, *a, **k)

    monkeypatch.setattr(startup, "load_scenario", counted)
    return calls


@pytest.mark.slow
def test_run_and_eval_load_each_scenario_once_and_run_as_evolve_does(tmp_path, monkeypatch, capsys):
    calls = _count_loads(monkeypatch)
    out = tmp_path / "via_cli"
    args = ["run", "--quiet", "--out", str(out)] + [a for s in SMALL for a in ("--set", s)]
    assert cli.main(args) == 0
    assert calls == ["town"]  # the start-up's load; evolve drives the scenarios it was handed
    _, alone, _ = run_in_process(tmp_path, "alone", SMALL)
    assert history_without_timing(out) == history_without_timing(alone)
    calls.clear()
    assert cli.main(["eval", str(out), "--scenario", "town", "--scenario", "procedural:1001"]) == 0
    assert calls == ["town", "procedural:1001"]  # the follower's rows reuse them
    capsys.readouterr()


def test_a_run_too_big_for_memory_is_refused_before_its_directory_exists(tmp_path):
    cfg = config.resolve({}, ["population=100000", "episode.spawns=64", "episode.max_s=3600"])
    with pytest.raises(ConfigError, match="needs about .* of memory"):
        startup.start_run(cfg, "big", tmp_path / "big")
    assert not (tmp_path / "big").exists()


def test_a_sweep_refuses_init_from_instead_of_ignoring_it(tmp_path):
    from taichi_ads.sweep.plan import load_sweep

    sweep = tmp_path / "s.yaml"
    sweep.write_text(f"base: {{init_from: {{run: {tmp_path}}}}}\ngrid: {{mutation_chance: [30, 70]}}\n")
    with pytest.raises(ConfigError, match="init_from.run.*--init-from"):
        load_sweep(sweep)
