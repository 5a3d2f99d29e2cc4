"""How long does `animate()` take to write a 1,000-frame animation of 20 cars?

    python benchmarks/animate.py [--size 960x720] [--scenario town] [--out-dir /tmp/animate-bench]
                                 [--seconds 40]

Builds a synthetic 40 s recording on the built-in town or --scenario (20 cars driving along the
route at 6 to 14 m/s, every third one stopping early as collided, stalled, timed out or at the
route end), then times it written as a GIF and an MP4, in the fixed view and in the follow view
with rays: 1,001 frames of driving plus the title card and the hold. Prints frames (at 25 fps),
frames stored (a GIF merges repeats), wall seconds, frames per second and megabytes for each.
Target: under 60 s for each GIF on a 2-core machine. No Taichi, no simulation.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from taichi_ads.view import animate
from taichi_ads.view.render import RaySpec
from taichi_ads.files.recordings import Recording
from taichi_ads.scenario.spawns import poses_along as route_poses, project_on_route
from taichi_ads.scenario.store import load_scenario

FPS = 25


def synthetic_recording(sc, n_cars: int = 20, seconds: float = 40.0, dt_s: float = 0.04, seed: int = 0) -> Recording:
    """n_cars driving the route from the spawn at 14 down to 6 m/s; every third stops early."""
    rng = np.random.default_rng(seed)
    n_steps = round(seconds / dt_s)
    _, s0 = project_on_route(sc, *sc.spawns[0][:2])
    speed = np.linspace(14.0, 6.0, n_cars)
    steps = np.full(n_cars, n_steps, np.int32)
    end = np.zeros(n_cars, np.int8)
    for i in range(2, n_cars, 3):
        steps[i] = rng.integers(n_steps // 10, n_steps)
        end[i] = 1 + (i // 3) % 4  # collided, stalled, timed_out, route_end in turn
    poses = np.zeros((n_cars, n_steps + 1, 5), np.float32)
    t = np.arange(n_steps + 1)
    for i in range(n_cars):
        driven = np.minimum(t, steps[i]) * dt_s
        poses[i] = route_poses(sc, s0 + speed[i] * driven - 2.0 * i, rng.uniform(-1.0, 1.0))
        poses[i, :, 4] = np.where(t < steps[i], speed[i], 0.0)
    return Recording(
        generation=7,
        dt_s=dt_s,
        genome=np.arange(n_cars, dtype=np.int32),
        rank=np.arange(n_cars, dtype=np.int32),
        fitness=-np.arange(n_cars, dtype=np.float32),
        end=end,
        steps=steps,
        poses=poses,
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", default="960x720")
    ap.add_argument("--scenario", default="town", help="a scenario name or file (a city: its OSM extract)")
    ap.add_argument("--out-dir", type=Path, default=Path("/tmp/animate-bench"))
    ap.add_argument("--seconds", type=float, default=40.0, help="recorded drive [s]: 25 frames each")
    args = ap.parse_args(argv)
    size = animate.parse_size(args.size)
    sc = load_scenario(args.scenario)
    rec = synthetic_recording(sc, seconds=args.seconds)
    rays = RaySpec(count=5, spread_deg=180.0, length_m=25.0)
    runs = [
        ("gif, fixed", "fixed.gif", {}),
        ("mp4, fixed", "fixed.mp4", {}),
        ("gif, follow + rays", "follow.gif", {"follow": "best", "rays": rays}),
        ("mp4, follow + rays", "follow.mp4", {"follow": "best", "rays": rays}),
    ]
    print(
        f"{sc.name}: {rec.n_cars} cars, {rec.poses.shape[1] - 1} steps of {rec.dt_s} s, {size[0]}x{size[1]} px, "
        f"{FPS} fps",
        file=sys.stderr,
        flush=True,
    )
    print(f"{'run':<20} {'frames':>6} {'stored':>6} {'s':>6} {'fps':>6} {'MB':>6}")
    for label, name, kw in runs:
        t0 = time.perf_counter()
        res = animate.animate([rec], sc, args.out_dir / name, cars="all", fps=FPS, size=size, title="benchmark", **kw)
        wall = time.perf_counter() - t0
        print(
            f"{label:<20} {res['frames']:>6} {res['stored']:>6} {wall:>6.1f} {res['frames'] / wall:>6.0f} "
            f"{res['bytes'] / 1e6:>6.2f}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
