"""Config validation and the CLI's bad-input contract: exit 2, one line naming the file or key."""

import dataclasses
import json
import subprocess
import sys

import pytest
import yaml

from taichi_ads import config
from taichi_ads.cli import main
from taichi_ads.errors import ConfigError

from .conftest import REPO


def run_cli(capsys, *argv):
    code = main(list(argv))
    err = capsys.readouterr().err
    return code, err


def write(tmp_path, text, name="cfg.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def assert_one_line_error(code, err, *needles):
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])


# ---------------------------------------------------------------- one fixture per error


def test_unknown_key_is_named_with_a_hint(tmp_path, capsys):
    p = write(tmp_path, "populaton: 20\n")
    code, err = run_cli(capsys, "run", str(p))
    assert_one_line_error(code, err, str(p), "populaton", "did you mean 'population'")


def test_unknown_nested_key_is_named_dotted(tmp_path, capsys):
    p = write(tmp_path, "network:\n  hiden_layers: 2\n")
    code, err = run_cli(capsys, "run", str(p))
    assert_one_line_error(code, err, "network.hiden_layers", "network.hidden_layers")


def test_wrong_type_is_named(tmp_path, capsys):
    p = write(tmp_path, "population: many\n")
    code, err = run_cli(capsys, "run", str(p))
    assert_one_line_error(code, err, "'population'", "expected an integer", "2 to 100000")


def test_value_out_of_range_is_named(tmp_path, capsys):
    p = write(tmp_path, "network:\n  hidden_layers: 11\n")
    code, err = run_cli(capsys, "run", str(p))
    assert_one_line_error(code, err, "network.hidden_layers", "out of range", "0 to 10")


def test_unknown_enum_value_lists_the_allowed(tmp_path, capsys):
    p = write(tmp_path, "selection: rank\n")
    code, err = run_cli(capsys, "run", str(p))
    assert_one_line_error(code, err, "'selection'", "'rank'", "tournament, elitist, tournament_random, roulette")


def test_missing_scenario_is_named(tmp_path, capsys):
    p = write(tmp_path, "scenario: atlantis\n")
    code, err = run_cli(capsys, "run", str(p))
    assert_one_line_error(code, err, "atlantis", "town")


def test_missing_config_file_is_named(tmp_path, capsys):
    code, err = run_cli(capsys, "run", str(tmp_path / "nope.yaml"))
    assert_one_line_error(code, err, "nope.yaml", "not found")


def test_malformed_yaml_names_file_and_line(tmp_path, capsys):
    p = write(tmp_path, "seed: 1\nnetwork: [1, 2\npopulation: 3\n")
    code, err = run_cli(capsys, "run", str(p))
    assert_one_line_error(code, err, str(p), "malformed YAML", "line")


def test_empty_config_file_says_it_is_empty(tmp_path, capsys):
    p = write(tmp_path, "\n  \n")
    code, err = run_cli(capsys, "run", str(p))
    assert_one_line_error(code, err, str(p), "empty", "configs/default.yaml")


def test_bad_set_value_is_named(capsys):
    code, err = run_cli(capsys, "run", "--set", "network.hidden_layers=abc")
    assert_one_line_error(code, err, "--set network.hidden_layers=abc", "expected an integer")


def test_set_without_equals_is_rejected(capsys):
    code, err = run_cli(capsys, "run", "--set", "population")
    assert_one_line_error(code, err, "KEY=VALUE")


def test_bad_option_is_one_line(capsys):
    code, err = run_cli(capsys, "run", "--threads", "zero")
    assert_one_line_error(code, err, "--threads")


def test_cross_key_rule_names_the_key(tmp_path, capsys):
    p = write(tmp_path, "population: 5\nelites: 5\n")
    code, err = run_cli(capsys, "run", str(p))
    assert_one_line_error(code, err, "'elites'", "less than population")


def test_console_script_exits_2_without_traceback(tmp_path):
    p = write(tmp_path, "mutation: bitflip\n")
    proc = subprocess.run(
        [sys.executable, "-m", "taichi_ads", "run", str(p)], capture_output=True, text=True, cwd=REPO, timeout=120
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "mutation" in proc.stderr and "multiplicative, gaussian" in proc.stderr


# ---------------------------------------------------------------- resolution


def test_default_config_file_equals_code_defaults_where_it_speaks():
    cfg, name = config.load()
    assert name == "default"
    assert cfg.scenario == "town" and cfg.population == 100 and cfg.selection == "elitist"
    assert cfg.layer_sizes == (6, 6, 6, 6, 2)


def test_set_overrides_dotted_keys():
    cfg, _ = config.load(None, ["network.hidden_layers=2", "selection=roulette", "mutation_rate=2.5"])
    assert cfg.network.hidden_layers == 2 and cfg.selection == "roulette" and cfg.mutation_rate == 2.5


def test_thesis_preset_sets_the_thesis_behaviour():
    cfg, _ = config.load(REPO / "configs" / "thesis.yaml")
    assert cfg.population == 20 and cfg.fitness == "seed" and not cfg.normalize_inputs
    assert cfg.mutation == "multiplicative" and cfg.sensors.count == 5 and cfg.sensors.length_m == 25
    assert (cfg.network.hidden_layers, cfg.network.neurons_per_layer) == (3, 6)


def test_file_keys_override_the_preset():
    cfg = config.resolve({"preset": "thesis", "population": 50})
    assert cfg.population == 50 and cfg.fitness == "seed"


def test_resolved_dump_reloads_to_the_same_config(tmp_path):
    cfg = config.resolve({"preset": "thesis", "seed": 7, "navigator": True, "vehicle": {"model": "kinematic"}})
    p = tmp_path / "config.yaml"
    p.write_text(config.dump(cfg))
    again, _ = config.load(p)
    assert again == cfg and again.digest() == cfg.digest()


def test_navigator_adds_three_inputs():
    assert config.resolve({"navigator": True}).n_inputs == config.resolve({}).n_inputs + 3


def test_every_option_has_a_doc_and_shows_its_default():
    rows = {key: (doc, default) for key, doc, default in config.describe()}
    for key, (doc, default) in rows.items():
        assert doc and default.startswith("default: "), key
    assert rows["selection"][1] == 'default: "elitist"; allowed: tournament, elitist, tournament_random, roulette'
    assert rows["episode.max_s"][1] == "default: 40.0"
    assert rows["init_from.run"][1] == "default: null"


# The keys `preset: thesis` must pin (issue 11): a later change of a code default must not change them.
THESIS_PINNED = (
    "population",
    "selection",
    "elitist_fraction",
    "tournament_size",
    "random_fraction",
    "elites",
    "mutation",
    "mutation_chance",
    "mutation_rate",
    "fitness",
    "normalize_inputs",
    "episode.dt_s",
    "episode.max_s",
    "episode.stall_s",
    "episode.stall_progress_m",
    "episode.stall_measure",
    "sensors.count",
    "sensors.length_m",
    "sensors.spread_deg",
    "sensors.origin_ahead_m",
    "sensors.height_m",
    "network.activation",
    "network.bias",
    "network.init_range",
    "navigator.kind",
    "rules.oneway",
    "vehicle.max_steer_deg",
    "vehicle.mass_kg",
    "vehicle.wheelbase_m",
    "vehicle.length_m",
    "vehicle.width_m",
    "vehicle.steer_rate_dps",
    "vehicle.engine_force_n",
)


def test_the_thesis_preset_pins_every_key_it_relies_on():
    pinned = config.flatten(config.PRESETS["thesis"])
    missing = [k for k in THESIS_PINNED if k not in pinned]
    assert not missing, missing
    cfg = config.flatten(config.resolve({"preset": "thesis"}).to_dict())
    for key, value in pinned.items():
        assert cfg[key] == (tuple(value) if isinstance(value, list) else value), key
    # the thesis tool's car and rules, not the code defaults
    assert (cfg["vehicle.max_steer_deg"], cfg["vehicle.mass_kg"], cfg["vehicle.wheelbase_m"]) == (55.0, 1000.0, 3.12)
    assert cfg["episode.stall_measure"] == "fitness" and cfg["rules.oneway"] == "freeze"
    assert (cfg["selection"], cfg["elitist_fraction"]) == ("elitist", 0.5)


def test_the_file_s_keys_win_over_the_preset():
    cfg = config.resolve({"preset": "thesis", "selection": "roulette", "vehicle": {"mass_kg": 1200}})
    assert cfg.selection == "roulette" and cfg.vehicle.mass_kg == 1200.0 and cfg.vehicle.max_steer_deg == 55.0


def test_int_given_for_float_is_accepted_but_bool_is_not():
    assert config.resolve({"mutation_rate": 2}).mutation_rate == 2.0
    with pytest.raises(ConfigError):
        config.resolve({"mutation_rate": True})


def test_all_shipped_configs_are_valid():
    """Every run config loads, and every sweep file (configs/ and configs/thesis/) resolves all its runs."""
    from taichi_ads.sweep.plan import load_sweep

    sweeps = 0
    for p in sorted([*(REPO / "configs").glob("*.yaml"), *(REPO / "configs" / "thesis").glob("*.yaml")]):
        data = yaml.safe_load(p.read_text())
        if p.name == "reference.yaml":  # the thesis's published results, read by `analyze --reference`
            continue
        if "base" in data:
            sweep = load_sweep(p)
            assert sweep.runs and all(r.config.digest() for r in sweep.runs), p
            sweeps += 1
        else:
            config.load(p)
    assert sweeps >= 5  # the generalisation, hypotheses, ablation, targets and thesis sweeps at least


def test_run_dry_run_prints_the_resolved_preset_and_creates_nothing(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "taichi_ads",
            "run",
            str(REPO / "configs" / "thesis.yaml"),
            "--dry-run",
            "--set",
            "seed=7",
            "--out",
            str(tmp_path / "never"),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    shown = yaml.safe_load(proc.stdout)
    assert shown["seed"] == 7 and shown["preset"] is None
    assert shown["vehicle"]["max_steer_deg"] == 55.0 and shown["episode"]["stall_measure"] == "fitness"
    assert config.resolve(shown) == config.load(REPO / "configs" / "thesis.yaml", ["seed=7"])[0]
    assert not (tmp_path / "never").exists() and not (tmp_path / "results").exists()
    assert proc.stderr == ""  # Taichi never started


def test_one_default_for_every_entry_point(tmp_path, monkeypatch, capsys):
    """The code defaults, configs/default.yaml, `keys`, `bench` and an inline sweep base agree (issue 25)."""
    from taichi_ads import cli
    from taichi_ads.run import bench
    from taichi_ads.sweep.plan import load_sweep

    defaults = config.resolve({})
    assert config.load(None)[0] == defaults  # `run` without a config: configs/default.yaml
    assert config.load(REPO / "configs" / "default.yaml")[0] == defaults
    assert defaults.selection == "elitist" and defaults.mutation == "gaussian"  # the default experiment's GA
    sweep = tmp_path / "s.yaml"
    sweep.write_text("base: {population: 100}\ngrid: {mutation_chance: [30, 70]}\nseeds: [0]\n")
    runs = load_sweep(sweep).runs
    assert [r.config for r in runs] == [dataclasses.replace(defaults, mutation_chance=mc) for mc in (30.0, 70.0)]
    seen = {}

    def fake_bench(cfg, *args, **kwargs):
        seen["cfg"] = cfg
        raise SystemExit(0)

    monkeypatch.setattr(bench, "run_bench", fake_bench)
    with pytest.raises(SystemExit):
        cli.main(["bench", "--population", "2", "--steps", "1"])
    assert dataclasses.replace(seen["cfg"], scenario=defaults.scenario) == defaults
    capsys.readouterr()
    assert cli.main(["keys"]) == 0
    shown = capsys.readouterr().out
    checked = 0
    for line in shown.splitlines():
        key = line.split(" ", 1)[0]
        if key in ("selection", "elites", "mutation", "mutation_rate", "elitist_fraction", "population"):
            value = getattr(defaults, key)
            assert f"[default: {json.dumps(value) if isinstance(value, str) else value}" in line, line
            checked += 1
    assert checked == 6


def test_one_list_of_keys_a_resume_may_change():
    """config.RESUMABLE_KEYS: the digest leaves them out (record_best aside: results_digests takes
    either), and resume_overrides carries exactly them from one config onto another."""
    base = config.resolve({"population": 6})
    longer = config.resolve(
        {
            "population": 6,
            "generations": 9,
            "checkpoint_every": 3,
            "record": {"every": 4, "cars": "all"},
            "record_best": False,
        }
    )
    assert base.digest() in longer.results_digests()
    assert config.resolve({"population": 6}, config.resume_overrides(longer)) == longer
    assert all(config.resumable(k) for item in config.resume_overrides(longer) for k in [item.split("=")[0]])
    assert not config.resumable("population") and config.resumable("record.every")
    assert config.resolve({"population": 7}).digest() not in longer.results_digests()
