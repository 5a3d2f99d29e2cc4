"""Hostile config files: duplicate keys, alias bombs, deep nesting, bytes that are not UTF-8.
Each is one line and exit code 2, quickly and in bounded memory (the CLI runs under an address-space limit)."""

import resource
import subprocess
import sys

import pytest

from taichi_ads import config
from taichi_ads.errors import ConfigError

from .conftest import REPO

BOMB = """a: &a ["x","x","x","x","x","x","x","x","x","x"]
b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a,*a]
c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b,*b]
d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c,*c]
e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d,*d]
f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e,*e]
g: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f,*f]
h: &h [*g,*g,*g,*g,*g,*g,*g,*g,*g,*g]
seed: [*h,*h,*h,*h,*h,*h,*h,*h,*h,*h]
"""


def limited_memory():
    resource.setrlimit(resource.RLIMIT_AS, (1_500_000_000, 1_500_000_000))  # 1.5 GB


def run_cli(tmp_path, name, content: bytes, *extra):
    path = tmp_path / name
    path.write_bytes(content)
    return subprocess.run(
        [sys.executable, "-m", "taichi_ads", "run", str(path), "--dry-run", *extra],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=60,
        preexec_fn=limited_memory,
    )


@pytest.mark.parametrize(
    "name, content, says",
    [
        ("dup.yaml", b"seed: 1\npopulation: 20\nseed: 2\n", "duplicate key 'seed' (first given on line 1)"),
        ("dup_nested.yaml", b"network:\n  hidden_layers: 2\n  hidden_layers: 3\n", "duplicate key 'hidden_layers'"),
        ("bomb.yaml", BOMB.encode(), "more than 100,000 values once its aliases are expanded"),
        ("deep.yaml", b"seed: " + b"[" * 5000 + b"]" * 5000 + b"\n", "nested more than 32 levels deep"),
        ("latin1.yaml", "scenario: m\xfcnchen\n".encode("latin-1"), "is not UTF-8 text (byte 11 is 0xfc)"),
    ],
)
def test_hostile_config_files_are_one_line_and_exit_2(tmp_path, name, content, says):
    proc = run_cli(tmp_path, name, content)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert says in proc.stderr and name in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr[-2000:]


@pytest.mark.slow
def test_an_alias_bomb_in_a_set_value_is_refused_too():
    bomb = "[" + ",".join(["[" + ",".join(["x"] * 400) + "]"] * 400) + "]"  # 160,000 values, no aliases
    with pytest.raises(ConfigError, match="more than 100,000 values"):
        config.resolve({}, [f"seed={bomb}"])


def test_a_huge_bad_value_is_shortened_in_the_message():
    with pytest.raises(ConfigError) as e:
        config.resolve({"seed": list(range(50_000))})
    assert len(e.value.line()) < 300 and "..." in e.value.line()


def test_ordinary_aliases_and_merge_keys_still_work(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text("x: &n 3\nnetwork:\n  hidden_layers: *n\nbase: &b {count: 7}\nsensors:\n  <<: *b\n")
    data = config.read_yaml_mapping(path)
    data.pop("x"), data.pop("base")
    cfg = config.resolve(data)
    assert cfg.network.hidden_layers == 3 and cfg.sensors.count == 7
