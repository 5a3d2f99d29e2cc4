"""The animation renderer and writers on the built-in town: cars where their poses put them, rays
against shapely, route progress against project_on_route, GIF/MP4 files read back."""

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from taichi_ads.view import animate as A
from taichi_ads.view import render as R
from taichi_ads.errors import ConfigError
from taichi_ads.files.recordings import END_NAMES, Recording
from taichi_ads.scenario.spawns import poses_along as route_poses, project_on_route
from taichi_ads.scenario.store import load_scenario

SIZE = (320, 240)


@pytest.fixture(scope="module")
def town():
    return load_scenario("town")


def recording(sc, n_cars=3, n_steps=100, dt_s=0.04, generation=3, stop=None, end=None):
    """n_cars on the route from the spawn at 10 m/s, 5 m apart; car i stops at stop[i]."""
    _, s0 = project_on_route(sc, *sc.spawns[0][:2])
    steps = np.full(n_cars, n_steps, np.int32) if stop is None else np.asarray(stop, np.int32)
    t = np.arange(n_steps + 1)
    poses = np.stack(
        [route_poses(sc, s0 - 5.0 * i + 10.0 * np.minimum(t, steps[i]) * dt_s) for i in range(n_cars)]
    ).astype(np.float32)
    poses[:, :, 4] = 10.0
    return Recording(
        generation=generation,
        dt_s=dt_s,
        genome=np.arange(n_cars),
        rank=np.arange(n_cars),
        fitness=-np.arange(n_cars, dtype=np.float32),
        end=np.zeros(n_cars, np.int8) if end is None else np.asarray(end, np.int8),
        steps=steps,
        poses=poses,
    )


def colour_mask(img, colour):
    return np.all(np.asarray(img) == np.array(colour, np.uint8), axis=2)


def pose(x, y, heading=0.0, z=0.0):
    return np.array([[x, y, z, heading, 0.0]])


# ---------------------------------------------------------------- renderer


def test_car_is_drawn_at_its_projected_pixel_and_nowhere_else(town):
    r = R.FrameRenderer(town, SIZE, ((0.0, 0.0), (200.0, 150.0)))
    x, y = 120.0, 40.0
    empty = np.asarray(r.render(np.zeros((0, 5)), [], []))
    img = np.asarray(r.render(pose(x, y), [0], [0]))
    px, py = np.round(r.to_pixels([[x, y]], r.view()[1])[0]).astype(int)
    assert tuple(img[py, px]) == R.BEST
    changed = np.argwhere(np.any(img != empty, axis=2))  # (row, col)
    assert len(changed) > 0
    dist = np.hypot(changed[:, 1] - px, changed[:, 0] - py)
    # the body at MIN_CAR_PX long plus the zoomed-out ring around the best car
    assert dist.max() <= 1.5 * R.MIN_CAR_PX + 3
    assert np.array_equal(img[:20, 200:], empty[:20, 200:])


def test_car_turned_90_degrees_has_its_long_side_vertical(town):
    r = R.FrameRenderer(town, SIZE, ((0.0, 0.0), (200.0, 150.0)), follow=True, view_m=40.0)
    for heading, tall in ((0.0, False), (np.pi / 2, True)):
        img = r.render(pose(60.0, 0.0, heading), [0], [0], follow_car=0).crop((120, 80, 200, 160))
        rows, cols = np.nonzero(colour_mask(img, R.BEST))  # the centre only: not the legend or inset
        h, w = np.ptp(rows) + 1, np.ptp(cols) + 1
        assert (h > 1.8 * w) if tall else (w > 1.8 * h), (heading, h, w)
        assert max(h, w) == pytest.approx(4.5 * SIZE[0] / 40.0, abs=3)  # 4.5 m at 8 px/m


def test_follow_view_centres_the_followed_car(town):
    r = R.FrameRenderer(town, SIZE, ((0.0, 0.0), (300.0, 200.0)), follow=True, view_m=60.0)
    poses = np.vstack([pose(40.0, 0.0), pose(250.0, 150.0, 0.7)])
    for target in (0, 1):
        rank = [0, 1] if target == 0 else [1, 0]  # the followed one is the best, so drawn in BEST
        img = r.render(poses, rank, [0, 0], follow_car=target)
        rows, cols = np.nonzero(colour_mask(img.crop((120, 80, 200, 160)), R.BEST))  # not the inset or legend
        rows, cols = rows + 80, cols + 120
        assert abs(cols.mean() - SIZE[0] / 2) <= 1.5 and abs(rows.mean() - SIZE[1] / 2) <= 1.5


def test_best_car_is_drawn_on_top_and_ranks_get_distinct_colours(town):
    r = R.FrameRenderer(town, SIZE, ((0.0, -20.0), (100.0, 50.0)), follow=True, view_m=40.0)
    poses = np.vstack([pose(60.0, 0.0), pose(60.5, 0.0), pose(90.0, 0.0)])  # 0 and 1 overlap
    img = r.render(poses, [2, 0, 1], [0, 0, 0], follow_car=1)
    cols = r.rank_colours(np.array([2, 0, 1]))
    assert cols[1] == R.BEST and len(set(cols)) == 3
    assert tuple(np.asarray(img)[SIZE[1] // 2, SIZE[0] // 2]) == R.BEST


@pytest.mark.parametrize(
    "end, colour",
    [("collided", R.X_MARK), ("stalled", R.STALL_MARK), ("timed_out", R.GREY_CAR), ("route_end", R.FLAG_MARK)],
)
def test_frozen_cars_are_marked_by_why_they_stopped(town, end, colour):
    r = R.FrameRenderer(town, SIZE, ((0.0, -20.0), (100.0, 50.0)), follow=True, view_m=40.0)
    poses = np.vstack([pose(60.0, 0.0), pose(70.0, 0.0)])
    code = END_NAMES.index(end)
    driving = np.asarray(r.render(poses, [0, 1], [0, 0], follow_car=0))
    stopped = np.asarray(r.render(poses, [0, 1], [0, code], follow_car=0))
    cx = round(r.to_pixels([[70.0, 0.0]], r.view(poses, 0)[1])[0, 0])
    near = slice(cx - 40, cx + 40)
    legend_free = slice(0, 180)  # rows above the legend
    was = colour_mask(driving[legend_free, near], colour).sum()
    now = colour_mask(stopped[legend_free, near], colour).sum()
    assert now > was + 5


def test_credit_line_is_drawn_only_when_the_scenario_has_credits(town):
    with_credit = R.FrameRenderer(town, SIZE, ((0.0, 0.0), (200.0, 150.0)))
    without = R.FrameRenderer(dataclasses.replace(town, metadata={}), SIZE, ((0.0, 0.0), (200.0, 150.0)))
    strip = (slice(SIZE[1] - 8, SIZE[1]), slice(0, 60))
    a = np.asarray(with_credit.render(np.zeros((0, 5)), [], []))[strip]
    b = np.asarray(without.render(np.zeros((0, 5)), [], []))[strip]
    assert colour_mask(a, R.PANEL).sum() > 0 and colour_mask(b, R.PANEL).sum() == 0


def test_hud_lines_are_drawn_as_text(town):
    r = R.FrameRenderer(town, SIZE, ((0.0, 0.0), (200.0, 150.0)))
    bare = np.asarray(r.render(pose(50.0, 0.0), [0], [0]))
    hud = np.asarray(r.render(pose(50.0, 0.0), [0], [0], hud={"generation": "4", "time": "1.0 s"}))
    box = (slice(0, 60), slice(0, 150))

    def dark(a):
        return (a.astype(int).sum(axis=2) < 200).sum()  # antialiased glyphs

    assert dark(hud[box]) > 15 and dark(bare[box]) == 0


# ---------------------------------------------------------------- rays


def shapely_distance(walls, ox, oy, z, d, length):
    from shapely.geometry import LineString, Point

    ray = LineString([(ox, oy), (ox + d[0] * length, oy + d[1] * length)])
    best = length
    for x0, y0, x1, y1, z0, z1 in walls:
        if not z0 <= z <= z1:
            continue
        hit = ray.intersection(LineString([(x0, y0), (x1, y1)]))
        if not hit.is_empty:
            best = min(best, Point(ox, oy).distance(hit))
    return best


def test_ray_distances_agree_with_shapely_and_respect_the_z_range():
    walls = np.array(
        [
            [5.0, -10.0, 5.0, 10.0, -1.0, 4.0],  # a wall 5 m east
            [3.0, -10.0, 3.0, 10.0, 6.0, 9.0],  # nearer, but only from 6 to 9 m up
            [-10.0, 7.0, 10.0, 7.0, -1.0, 4.0],  # 7 m north
            [-4.0, -6.0, -8.0, 2.0, -1.0, 4.0],
        ]
    )  # slanted, south-west
    rng = np.random.default_rng(1)
    for _ in range(40):
        ox, oy = rng.uniform(-2.0, 2.0, 2)
        ang = rng.uniform(-np.pi, np.pi, 7)
        dirs = np.column_stack([np.cos(ang), np.sin(ang)])
        for z in (0.5, 7.0):
            got = R.ray_distances(walls, ox, oy, z, dirs, 12.0)
            want = [shapely_distance(walls, ox, oy, z, d, 12.0) for d in dirs]
            np.testing.assert_allclose(got, want, atol=1e-6)
    east = np.array([[1.0, 0.0]])
    assert R.ray_distances(walls, 0.0, 0.0, 0.5, east, 12.0)[0] == pytest.approx(5.0)
    assert R.ray_distances(walls, 0.0, 0.0, 7.0, east, 12.0)[0] == pytest.approx(3.0)
    assert R.ray_distances(walls, 0.0, 0.0, 5.0, east, 12.0)[0] == pytest.approx(12.0)  # in no range


def test_renderer_rays_fan_from_the_nose_and_prefiltering_changes_nothing(town):
    spec = R.RaySpec(count=7, spread_deg=180.0, length_m=25.0, origin_ahead_m=1.5, height_m=0.5)
    r = R.FrameRenderer(town, SIZE, rays=spec)
    np.testing.assert_allclose(R.RaySpec(1, 90.0, 10.0).offsets_rad(), [0.0])
    rng = np.random.default_rng(2)
    for p in route_poses(town, rng.uniform(0.0, town.route_length_m, 10)):
        origin, dirs, dist = r.cast(p)
        np.testing.assert_allclose(origin, p[:2] + 1.5 * np.array([np.cos(p[3]), np.sin(p[3])]))
        assert np.degrees(
            np.arctan2(dirs[-1, 1], dirs[-1, 0]) - np.arctan2(dirs[0, 1], dirs[0, 0])
        ) % 360 == pytest.approx(180.0)
        ahead = np.array([np.cos(p[3]), np.sin(p[3])])
        np.testing.assert_allclose(dirs[3], ahead, atol=1e-12)  # the middle ray looks ahead
        assert ahead[0] * dirs[0, 1] - ahead[1] * dirs[0, 0] == pytest.approx(-1.0)  # the first points right
        full = R.ray_distances(town.walls, *origin, p[2] + 0.5, dirs, 25.0)
        np.testing.assert_array_equal(dist, full)
        assert (dist <= 25.0).all() and (dist < 25.0).any()  # on the road, some ray meets a kerb


# ---------------------------------------------------------------- route progress


def test_route_arc_agrees_with_project_on_route(town):
    rng = np.random.default_rng(3)
    b = town.bounds
    pts = np.column_stack([rng.uniform(b[0], b[2], 300), rng.uniform(b[1], b[3], 300)])
    got = A.route_arc(town, pts)
    want = [project_on_route(town, x, y)[1] for x, y in pts]
    np.testing.assert_allclose(got, want, atol=1e-6)


def test_route_progress_counts_the_arc_driven_across_the_loop_seam(town):
    lap = town.route_length_m
    s = np.linspace(lap - 100.0, lap + 1.2 * lap, 600)  # crosses the seam twice
    back = np.linspace(50.0, -150.0, 600)  # backwards through the seam
    prog = A.route_progress(town, np.stack([route_poses(town, s), route_poses(town, back)]))
    assert prog.shape == (2, 600) and prog.dtype == np.float32
    np.testing.assert_allclose(prog[0], s - s[0], atol=0.01)
    np.testing.assert_allclose(prog[1], back - back[0], atol=0.01)
    assert prog[0, -1] > lap  # a lap and more: the seam did not reset it


# ---------------------------------------------------------------- files


def gif_frames(path):
    with Image.open(path) as im:
        n, size = im.n_frames, im.size
        durations = []
        for k in range(n):
            im.seek(k)
            durations.append(im.info["duration"])
        last = im.convert("RGB")
    return n, size, durations, last


def test_gif_round_trip_has_title_frames_each_step_and_the_hold(town, tmp_path):
    recs = [recording(town, generation=3), recording(town, generation=9, stop=[100, 60, 30], end=[0, 1, 2])]
    out = tmp_path / "anim.gif"
    seen = []
    res = A.animate(
        recs,
        town,
        out,
        cars="top:2",
        fps=25,
        speed=10.0,
        size=SIZE,
        title="test",
        progress=lambda done, total: seen.append((done, total)),
    )
    n_title, n_hold = round(A.TITLE_S * 25), round(A.HOLD_S * 25)
    clip = 100 // 10 + 1  # steps 0, 10, ..., 100
    assert res["frames"] == 2 * (n_title + clip + n_hold) and seen[-1] == (res["frames"], res["frames"])
    n, size, durations, _ = gif_frames(out)
    # each recording: one title frame, one per step shown, the hold merged into the last
    assert size == SIZE and n == res["stored"] == 2 * (1 + clip)
    assert sum(durations) == res["frames"] * 40
    assert durations[0] == n_title * 40 and durations[clip] == (1 + n_hold) * 40
    assert res["bytes"] == out.stat().st_size and res["path"] == out
    assert [p.name for p in tmp_path.iterdir()] == ["anim.gif"]  # the temp file was renamed


def test_gif_frames_keep_the_rendered_colours(town):
    spec = R.RaySpec(5, 180.0, 25.0)
    r = R.FrameRenderer(town, SIZE, follow=True, rays=spec)
    poses = route_poses(town, [10.0, 30.0, 50.0])
    img = r.render(poses, [0, 1, 2], [0, 1, 3], follow_car=0, hud={"generation": "1"})
    q = img.quantize(palette=R.gif_palette(), dither=Image.Dither.NONE).convert("RGB")
    same = np.all(np.asarray(q) == np.asarray(img), axis=2).mean()
    assert same > 0.97  # all but antialiased text and resampled edges


def test_follow_mode_gif_and_full_extent(town, tmp_path):
    rec = recording(town, n_steps=20)
    res = A.animate(
        [rec],
        town,
        tmp_path / "f.gif",
        follow="best",
        fps=10,
        speed=2.0,
        size=SIZE,
        rays=R.RaySpec(3, 90.0, 20.0),
        extent="full",
    )
    assert res["frames"] == round(A.TITLE_S * 10) + (20 // 5 + 1) + round(A.HOLD_S * 10)
    assert gif_frames(tmp_path / "f.gif")[0] == res["stored"]


def test_mp4_writes_every_frame_at_an_even_size(town, tmp_path):
    import imageio_ffmpeg

    out = tmp_path / "anim.mp4"
    res = A.animate([recording(town, n_steps=20)], town, out, cars="all", fps=25, speed=5.0, size=(161, 121))
    assert out.stat().st_size > 0 and res["bytes"] == out.stat().st_size
    frames = imageio_ffmpeg.read_frames(str(out))
    meta = next(frames)
    assert tuple(meta["size"]) == (160, 120)
    assert sum(1 for _ in frames) == res["frames"] == round(A.TITLE_S * 25) + 5 + round(A.HOLD_S * 25)


def test_a_failed_animation_leaves_the_old_file_and_no_temp(town, tmp_path):
    out = tmp_path / "anim.gif"
    out.write_bytes(b"old")

    def stop(done, total):
        if done > 20:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        A.animate([recording(town)], town, out, size=SIZE, progress=stop)
    assert out.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["anim.gif"]


# ---------------------------------------------------------------- choices and errors


def test_cars_choose_by_rank_and_top_k_shows_what_was_recorded(town):
    rec = recording(town, n_cars=3)
    rec.rank = np.array([2, 0, 1])
    assert A.chosen_rows(rec, A.parse_cars("best")).tolist() == [1]
    assert A.chosen_rows(rec, A.parse_cars("top:2")).tolist() == [1, 2]
    assert A.chosen_rows(rec, A.parse_cars("top:10")).tolist() == [1, 2, 0]
    assert A.chosen_rows(rec, A.parse_cars("all")).tolist() == [1, 2, 0]


@pytest.mark.parametrize("name", ["anim.avi", "anim", "anim.png"])
def test_unknown_extension_is_a_config_error(town, tmp_path, name):
    with pytest.raises(ConfigError, match=r"unsupported extension.*allowed: \.gif, \.mp4") as e:
        A.animate([recording(town)], town, tmp_path / name)
    assert e.value.file == str(tmp_path / name) and not (tmp_path / name).exists()


@pytest.mark.parametrize("text", ["960", "960x", "x720", "63x720", "960x4097", "axb", "960x720x3", "-960x720"])
def test_bad_size_is_a_config_error(text):
    with pytest.raises(ConfigError) as e:
        A.parse_size(text)
    assert e.value.key == "--size"


def test_good_sizes_parse():
    assert A.parse_size("960x720") == (960, 720) and A.parse_size("64X4096") == (64, 4096)


@pytest.mark.parametrize(
    "kw, key",
    [
        ({"cars": "top:0"}, "--cars"),
        ({"cars": "best:3"}, "--cars"),
        ({"follow": "worst"}, "--follow"),
        ({"extent": "city"}, "--extent"),
        ({"fps": 60}, "--fps"),
        ({"speed": 0.0}, "--speed"),
    ],
)
def test_bad_options_are_config_errors_naming_the_key(town, tmp_path, kw, key):
    with pytest.raises(ConfigError) as e:
        A.animate([recording(town)], town, tmp_path / "a.gif", **kw)
    assert e.value.key == key


def test_animate_never_imports_taichi():
    code = (
        "import sys; import taichi_ads.view.animate as A, taichi_ads.view.render as R, taichi_ads.view.liveview, "
        "taichi_ads.view.paths3d; from taichi_ads.scenario.store import load_scenario; "
        "R.FrameRenderer(load_scenario('town'), (64, 64), follow=True).render([[0, 0, 0, 0, 0]], [0], [0], 0); "
        "assert 'taichi' not in sys.modules, 'taichi imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.slow
def test_a_long_city_replay_at_the_default_size_stays_under_3_mb(tmp_path):
    """Issue 26, item 5: replays of 160 s city episodes were 6-10 MB GIFs. The reference driver drives a
    full 160 s Tampa episode; its GIF at the default size and rate is under 3 MB and says its size."""
    from ..conftest import REPO, osm_dir

    run_dir = tmp_path / "city"
    env = {**os.environ, "TAICHI_ADS_OSM_DIR": str(osm_dir())}
    made = subprocess.run(
        [
            sys.executable,
            "-m",
            "taichi_ads",
            "run",
            "configs/city.yaml",
            "--set",
            "policy=follower",
            "--set",
            "population=10",
            "--set",
            "generations=1",
            "--set",
            "episode.spawns=1",
            "--quiet",
            "--out",
            str(run_dir),
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=env,
        timeout=600,
    )
    assert made.returncode == 0, made.stderr[-2000:]
    gif = tmp_path / "city.gif"
    shown = subprocess.run(
        [sys.executable, "-m", "taichi_ads", "replay", str(run_dir), "--animate", "--out", str(gif)],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=env,
        timeout=600,
    )
    assert shown.returncode == 0, shown.stderr[-2000:]
    size = gif.stat().st_size
    assert size < 3e6 and f"{size / 1e6:.2f} MB" in shown.stdout
    with Image.open(gif) as im:
        assert im.size == (960, 720) and im.n_frames > 160 * 5  # 160 s at no fewer than 5 frames a second
