"""The recording file: exact to its quanta, small, and chosen by rank."""

import numpy as np
import pytest
import yaml

from taichi_ads import config
from taichi_ads.errors import ConfigError
from taichi_ads.files import recordings


def recording(poses, steps, generation=3):
    r = len(poses)
    return recordings.Recording(
        generation=generation,
        dt_s=0.02,
        genome=np.arange(r, dtype=np.int32)[::-1],
        rank=np.arange(r, dtype=np.int32),
        fitness=np.linspace(9, 1, r, dtype=np.float32),
        end=np.full(r, 1, np.int8),
        steps=np.asarray(steps, np.int32),
        poses=np.asarray(poses, np.float32),
    )


def circling(n=400, radius=30.0, speed=12.0, dt=0.02):
    """A car driving circles: its heading wraps through +-pi twice."""
    t = np.arange(n + 1) * dt
    a = speed / radius * t
    return np.stack(
        [
            1500.0 + radius * np.sin(a),
            -800.0 - radius * np.cos(a),
            2.0 + 0.01 * t,
            np.arctan2(np.sin(a), np.cos(a)),
            np.full_like(t, speed),
        ],
        axis=1,
    )


def test_a_round_trip_is_exact_to_the_quanta(tmp_path):
    p = np.stack([circling(), circling(radius=55.0, speed=20.0)])
    rec = recording(p, [400, 400])
    back = recordings.load(rec.save(tmp_path))
    assert back.generation == 3 and back.dt_s == 0.02
    for k in ("genome", "rank", "fitness", "end", "steps"):
        np.testing.assert_array_equal(getattr(back, k), getattr(rec, k))
    err = np.abs(back.poses - p)
    assert err[..., :3].max() <= 0.005 + 1e-4  # 1 cm quantum, rounded
    turn = np.abs((back.poses[..., 3] - p[..., 3] + np.pi) % (2 * np.pi) - np.pi)
    assert turn.max() <= recordings.HEADING_UNIT / 2 + 1e-6  # heading wraps without drift
    assert err[..., 4].max() <= 0.005 + 1e-4


def test_reading_the_paths_only_gives_the_same_paths_and_ends(tmp_path):
    """The analysis reads many recordings for where the cars went: that reading skips the genome rows,
    generation and time step, and gives the very same poses, ranks, fitness, ends and steps."""
    rec = recording(np.stack([circling(), circling(radius=55.0, speed=20.0)]), [400, 250])
    path = rec.save(tmp_path)
    full, light = recordings.load(path), recordings.load(path, paths_only=True)
    for k in ("rank", "fitness", "end", "steps", "poses"):
        np.testing.assert_array_equal(getattr(light, k), getattr(full, k))
    assert light.best() == full.best() and light.end_name(1) == full.end_name(1)
    assert light.generation == -1 and light.genome.tolist() == [-1, -1]
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(ConfigError, match="gen_000003"):
        recordings.load(path, paths_only=True)


def test_a_frozen_car_costs_almost_nothing_and_a_drive_about_two_bytes_a_step(tmp_path):
    p = circling(2000)
    moving = recording(p[None], [2000]).save(tmp_path / "a").stat().st_size
    frozen = p.copy()
    frozen[50:] = frozen[50]
    still = recording(frozen[None], [50]).save(tmp_path / "b").stat().st_size
    empty = recording(np.repeat(p[:1], 2001, axis=0)[None], [0]).save(tmp_path / "c").stat().st_size
    assert moving - empty < 2.5 * 2000  # bytes per driven step, beyond the file's fixed ~2 KB
    assert still - empty < (moving - empty) / 10


def test_fast_steps_fall_back_to_wider_integers(tmp_path):
    p = circling(50, speed=300.0)  # 6 m per step: does not fit a byte of centimetres
    back = recordings.load(recording(p[None], [50]).save(tmp_path))
    assert np.abs(back.poses[0, :, :2] - p[:, :2]).max() < 0.006


def test_a_damaged_recording_is_named(tmp_path):
    path = recording(circling()[None], [400]).save(tmp_path)
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(ConfigError, match="gen_000003.npz"):
        recordings.load(path)


def test_chosen_cars_come_best_first_ties_by_index():
    fit = np.array([3.0, 7.0, 7.0, 1.0, 5.0], np.float32)
    assert list(recordings.chosen_genomes(fit, "best")) == [1]
    assert list(recordings.chosen_genomes(fit, "top:3")) == [1, 2, 4]
    assert list(recordings.chosen_genomes(fit, "top:99")) == [1, 2, 4, 0, 3]
    assert list(recordings.chosen_genomes(fit, "all")) == [1, 2, 4, 0, 3]


@pytest.mark.parametrize(
    "sets, every, gens, cars",
    [
        ([], 1, (), "best"),
        (["record.every=10"], 10, (), "best"),
        (["record.generations={every: 5}"], 5, (), "best"),
        (["record.generations=[40, 0, 10]", "record.cars=top:20"], 0, (0, 10, 40), "top:20"),
        (["record.every=25", "record.generations=[3]", "record.cars=all"], 25, (3,), "all"),
    ],
)
def test_record_block_forms(sets, every, gens, cars):
    cfg = config.resolve({}, sets)
    assert (cfg.record.every, cfg.record.generations, cfg.record.cars) == (every, gens, cars)
    assert config.resolve(yaml.safe_load(config.dump(cfg))).record == cfg.record  # config.yaml reads back


def test_which_generations_are_recorded():
    r = config.resolve({}, ["record.every=10", "record.generations=[3]"]).record
    assert [g for g in range(50) if r.records(g, 49)] == [0, 3, 10, 20, 30, 40, 49]


@pytest.mark.parametrize(
    "data, key",
    [
        ({"record": {"cars": "top:0"}}, "record.cars"),
        ({"record": {"cars": "worst"}}, "record.cars"),
        ({"record": {"generations": [1, -2]}}, "record.generations"),
        ({"record": {"generations": {"each": 3}}}, "record.generations"),
        ({"record": {"every": -1}}, "record.every"),
        ({"record": {"evry": 3}}, "record.evry"),
    ],
)
def test_bad_record_blocks_are_named(data, key):
    with pytest.raises(ConfigError) as e:
        config.resolve(data, file="run.yaml")
    assert e.value.key == key and "\n" not in e.value.line()


def test_recording_settings_leave_the_digest_alone():
    assert config.resolve({}, ["record.cars=all", "record.every=7"]).digest() == config.resolve({}).digest()
