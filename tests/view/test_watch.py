"""Watching runs from the command line: replay --animate (GIF, MP4), replay --glb, run --view under Xvfb."""

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import trimesh
from PIL import Image, ImageSequence

from taichi_ads.files.rundir import RunDir
from taichi_ads.view import render

from ..conftest import REPO
from ..run.test_evolve import history_without_timing

RUN = [
    "--set",
    "population=16",
    "--set",
    "generations=3",
    "--set",
    "episode.max_s=8",
    "--set",
    "seed=4",
    "--set",
    "record.cars=top:4",
    "--quiet",
]


def cli(*args, env=None):
    return subprocess.run(
        [sys.executable, "-m", "taichi_ads", *args],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=300,
        env=env or os.environ.copy(),
    )


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("watch") / "run"
    proc = cli("run", *RUN, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert f"taichi-ads replay {out} --animate" in proc.stderr  # the final line says how to look
    return out


def test_animate_writes_a_gif_of_the_chosen_generations(recorded_run, tmp_path):
    out = tmp_path / "two.gif"
    proc = cli(
        "replay",
        str(recorded_run),
        "--animate",
        "--generation",
        "0",
        "--generation",
        "2",
        "--cars",
        "top:4",
        "--fps",
        "10",
        "--size",
        "320x240",
        "--out",
        str(out),
    )
    assert proc.returncode == 0, proc.stderr
    assert "2 generation(s)" in proc.stdout
    im = Image.open(out)
    frames = [f.convert("RGB") for f in ImageSequence.Iterator(im)]
    assert im.size == (320, 240) and len(frames) > 4
    best = np.array(render.BEST, np.uint8)
    with_best = [bool(np.all(np.asarray(f) == best, axis=2).any()) for f in frames]
    assert sum(with_best) >= len(frames) // 2  # the best car is drawn in most frames


def test_animate_follows_the_best_car_into_an_mp4(recorded_run, tmp_path):
    import imageio_ffmpeg

    out = tmp_path / "follow.mp4"
    proc = cli(
        "replay",
        str(recorded_run),
        "--animate",
        "--generation",
        "2",
        "--follow",
        "best",
        "--size",
        "320x240",
        "--fps",
        "10",
        "--out",
        str(out),
    )
    assert proc.returncode == 0, proc.stderr
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    assert tuple(meta["size"]) == (320, 240) and sum(1 for _ in reader) > 10


@pytest.mark.parametrize(
    "args, says",
    [
        (["--generation", "9"], "generation 9 was not recorded; recorded: 0-2"),
        (["--out", "x.avi"], "--animate needs --out FILE.gif or FILE.mp4"),
        (["--cars", "worst", "--out", "x.gif"], "--cars"),
        (["--size", "12x9000", "--out", "x.gif"], "--size"),
    ],
)
def test_animate_refuses_bad_input_in_one_line(recorded_run, tmp_path, args, says):
    if "--out" not in args:
        args = args + ["--out", str(tmp_path / "x.gif")]
    proc = cli("replay", str(recorded_run), "--animate", *args)
    assert proc.returncode == 2 and says in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr


def test_glb_holds_the_road_and_the_paths_at_their_heights(recorded_run, tmp_path):
    out = tmp_path / "paths.glb"
    proc = cli("replay", str(recorded_run), "--glb", str(out), "--generation", "0", "--generation", "2")
    assert proc.returncode == 0, proc.stderr
    scene = trimesh.load(out)
    names = set(scene.geometry)
    assert "road" in names and {"path_gen0_rank0", "path_gen2_rank0"} <= names
    run = RunDir(recorded_run)
    rec = run.recording(2)
    path = rec.path(rec.best())
    mesh = scene.geometry["path_gen2_rank0"].copy()
    mesh.apply_transform(scene.graph.get("path_gen2_rank0")[0])  # as a viewer places it
    # glTF is y-up: the ribbon's height is its y, the recorded z lifted by RIBBON_LIFT_M
    from taichi_ads.view.paths3d import RIBBON_LIFT_M

    heights = np.unique(np.round(mesh.vertices[:, 1], 3))
    assert np.allclose(heights.min(), path[:, 2].min() + RIBBON_LIFT_M, atol=0.02)
    # the ribbon follows the path: x and -y of the glTF frame are the map's x and y
    assert np.abs(mesh.vertices[:, 0].min() - path[:, 0].min()) < 1.0
    assert np.abs(-mesh.vertices[:, 2].max() - path[:, 1].min()) < 1.0


def test_glb_of_a_missing_generation_says_which_were_recorded(recorded_run, tmp_path):
    proc = cli("replay", str(recorded_run), "--glb", str(tmp_path / "x.glb"), "--generation", "5")
    assert proc.returncode == 2 and "recorded: 0-2" in proc.stderr


def test_view_without_a_display_points_to_animate(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = cli("run", *RUN, "--view", "--out", str(tmp_path / "v"), env=env)
    assert proc.returncode == 2 and "replay RUN_DIR --animate" in proc.stderr and proc.stderr.count("\n") == 1
    assert not (tmp_path / "v").exists()


def test_view_with_a_display_nobody_serves_says_so(tmp_path):
    """Issue 26, item 15: DISPLAY set, no X server behind it: SDL drew into an invisible surface, exit 0."""
    env = {**{k: v for k, v in os.environ.items() if k not in ("WAYLAND_DISPLAY", "SDL_VIDEODRIVER")}, "DISPLAY": ":97"}
    proc = cli("run", *RUN, "--view", "--out", str(tmp_path / "v"), env=env)
    assert proc.returncode == 2, proc.stderr
    assert "could not open a window" in proc.stderr and "':97'" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "v").exists()


def xvfb_run() -> str:
    path = shutil.which("xvfb-run")
    if path is None:
        reason = "needs xvfb-run (apt-get install xvfb) to open the live view on a virtual display"
        if os.environ.get("TAICHI_ADS_REQUIRE_DISPLAY") == "1":
            pytest.fail(reason + "; TAICHI_ADS_REQUIRE_DISPLAY=1 says it must be there")
        pytest.skip(reason)
    return path


@pytest.mark.slow
def test_live_view_draws_cars_and_hud_and_changes_no_result(recorded_run, tmp_path):
    frames = tmp_path / "frames"
    proc = subprocess.run(
        [
            xvfb_run(),
            "-a",
            sys.executable,
            "-m",
            "taichi_ads",
            "run",
            *RUN,
            "--view",
            "--view-frames",
            str(frames),
            "--out",
            str(tmp_path / "viewed"),
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert history_without_timing(tmp_path / "viewed") == history_without_timing(recorded_run)
    a, b = RunDir(tmp_path / "viewed"), RunDir(recorded_run)
    np.testing.assert_array_equal(a.best().genome, b.best().genome)
    np.testing.assert_array_equal(a.recording(2).poses, b.recording(2).poses)
    shots = sorted(frames.glob("frame_*.png"))
    assert len(shots) >= 3  # at least one per generation
    img = np.asarray(Image.open(shots[-1]).convert("RGB"))
    assert img.shape == (720, 960, 3)
    assert np.all(img == np.array(render.BEST, np.uint8), axis=2).sum() > 10  # the best car's body
    hud = img[10:120, 10:230]
    assert np.all(hud == np.array(render.PANEL, np.uint8), axis=2).mean() > 0.5  # the HUD panel ...
    assert (hud.sum(axis=2) < 200).sum() > 100  # ... with dark text on it
    curve = img[-140:-28, 10:250]
    assert np.all(curve == np.array([200, 40, 40], np.uint8), axis=2).sum() > 5  # the fitness curve
    first = np.asarray(Image.open(shots[0]).convert("RGB"))
    assert (first != img).any(axis=2).sum() > 500  # the cars moved between frames


def test_a_ribbon_climbs_a_bridge_with_its_path():
    from taichi_ads.view.paths3d import RIBBON_LIFT_M, RIBBON_WIDTH_M, ribbon

    s = np.linspace(0.0, 100.0, 401)
    z = 6.0 * np.sin(np.pi * s / 100.0)  # up over a 6 m bridge and down again
    path = np.stack([s, 0.2 * s, z], axis=1)
    mesh = ribbon(path, (255, 0, 0, 255))
    v = np.asarray(mesh.vertices)
    near = np.interp(v[:, 0], path[:, 0], path[:, 2])  # the path's height under each vertex (x ~ s)
    assert np.abs(v[:, 2] - near - RIBBON_LIFT_M).max() < 0.1
    assert v[:, 2].max() > 6.0 + RIBBON_LIFT_M - 0.05
    half = np.abs((v[:, 1] - 0.2 * v[:, 0]) / np.hypot(1.0, 0.2))  # distance from the path's line
    assert np.allclose(half, RIBBON_WIDTH_M / 2, atol=0.01)
    assert len(mesh.faces) % 2 == 0 and mesh.faces.shape[1] == 3  # two-sided: each face twice
