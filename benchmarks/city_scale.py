"""How a scenario build scales with the size of the map: real extracts tiled side by side.

    python benchmarks/city_scale.py [--source greenville_downtown.osm] [--tiles 1 9 25] [--mb 50]

Each size writes one synthetic extract into a temporary folder: the source extract (from
$TAICHI_ADS_OSM_DIR, default ../shared/osm) copied onto a near-square grid of tiles, every copy's
node ids, way ids and coordinates offset so the tiles lie side by side without touching (a gap of
--gap times a tile's node extent between them; relations are left out). `--mb M` adds one extract
of about M megabytes whose tiles are spread over about --spread-km (30 x 35 km by default), the
footprint of a realistic city extract of that size. Each extract is then built in a fresh process
(`store.build_scenario_file`, no cache), which prints its road km, build seconds and peak memory
(`resource.getrusage(RUSAGE_SELF).ru_maxrss`). The extracts are deleted afterwards.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
ID_STEP = 10**11  # id offset between tiles: above every OSM node and way id so far
_NODE = re.compile(r'<node id="(\d+)" lat="([-\d.]+)" lon="([-\d.]+)"')
_WAY = re.compile(r'<way id="(\d+)"')
_ND = re.compile(r'<nd ref="(\d+)"')
_RELATION = re.compile(r"<relation\b.*?</relation>\s*", re.S)
_BOUNDS = re.compile(r"<bounds[^>]*/>")


def read_source(path: Path) -> tuple[str, tuple[float, float, float, float]]:
    """The source's node and way elements (relations left out) and its nodes' (lat, lon) extent."""
    text = path.read_text(encoding="utf-8")
    body = text[text.index("<node") : text.rindex("</osm>")]
    body = _RELATION.sub("", body)
    lats, lons = zip(*((float(m.group(2)), float(m.group(3))) for m in _NODE.finditer(body)))
    return body, (min(lats), min(lons), max(lats), max(lons))


def tile(body: str, t: int, dlat: float, dlon: float) -> str:
    """Copy t of the source: ids + t * ID_STEP, coordinates + (dlat, dlon) degrees."""
    off = t * ID_STEP

    def node(m):
        return (
            f'<node id="{int(m.group(1)) + off}" lat="{float(m.group(2)) + dlat:.7f}" '
            f'lon="{float(m.group(3)) + dlon:.7f}"'
        )

    body = _NODE.sub(node, body)
    body = _WAY.sub(lambda m: f'<way id="{int(m.group(1)) + off}"', body)
    return _ND.sub(lambda m: f'<nd ref="{int(m.group(1)) + off}"', body)


def write_tiled(
    body: str, extent, n_tiles: int, out: Path, gap: float = 0.05, spread_km: tuple[float, float] | None = None
) -> Path:
    """n_tiles copies on a near-square grid, each one step of its extent (plus the gap) apart, or
    spread evenly over spread_km (east, north) when given."""
    s, w, n, e = extent
    cols = math.ceil(math.sqrt(n_tiles))
    rows = math.ceil(n_tiles / cols)
    step_lat, step_lon = (n - s) * (1 + gap), (e - w) * (1 + gap)
    if spread_km is not None:
        km_lat = 111.32
        km_lon = 111.32 * math.cos(math.radians(0.5 * (s + n)))
        step_lat = max(step_lat, spread_km[1] / km_lat / rows)
        step_lon = max(step_lon, spread_km[0] / km_lon / cols)
    with open(out, "w", encoding="utf-8") as f:
        f.write('<?xml version="1.0" encoding="UTF-8"?>\n<osm version="0.6" generator="city_scale.py">\n')
        f.write(
            f'  <bounds minlat="{s:.7f}" minlon="{w:.7f}" maxlat="{s + rows * step_lat:.7f}" '
            f'maxlon="{w + cols * step_lon:.7f}"/>\n  '
        )
        for t in range(n_tiles):
            f.write(tile(body, t, (t // cols) * step_lat, (t % cols) * step_lon))
        f.write("</osm>\n")
    return out


def build_one(path: str) -> None:
    """Child process: build the extract and print one line of figures."""
    import resource

    from taichi_ads.scenario.store import build_scenario_file

    t0 = time.perf_counter()
    scenario = build_scenario_file(path)
    wall_s = time.perf_counter() - t0
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB on Linux
    m = scenario.metadata
    print(
        f"RESULT road_km={m['road_km']:.0f} ways={m['n_ways']} walls={len(scenario.walls)} "
        f"faces={len(scenario.faces)} build_s={wall_s:.1f} peak_gb={peak_gb:.2f}",
        flush=True,
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", default="greenville_downtown.osm", help="extract in $TAICHI_ADS_OSM_DIR")
    ap.add_argument("--tiles", type=int, nargs="*", default=[1, 9, 25], help="tile counts, one build each")
    ap.add_argument("--mb", type=float, default=50.0, help="also an extract of about this many MB (0: none)")
    ap.add_argument(
        "--spread-km",
        type=float,
        nargs=2,
        default=(30.0, 35.0),
        help="east and north footprint of the --mb extract [km]",
    )
    ap.add_argument("--gap", type=float, default=0.05, help="gap between tiles, a fraction of a tile's extent")
    ap.add_argument("--one", help=argparse.SUPPRESS)  # child: build this file
    args = ap.parse_args(argv)
    if args.one:
        build_one(args.one)
        return 0
    osm_dir = Path(os.environ.get("TAICHI_ADS_OSM_DIR", REPO.parent / "shared" / "osm"))
    body, extent = read_source(osm_dir / args.source)
    src_mb = len(body.encode()) / 1e6
    sizes = [(n, None) for n in args.tiles]
    if args.mb > 0:
        sizes.append((max(1, round(args.mb / src_mb)), tuple(args.spread_km)))
    print(f"source {args.source}: {src_mb:.2f} MB of nodes and ways; python {sys.version.split()[0]}")
    print(f"{'tiles':>5s} {'file MB':>7s} {'road km':>7s} {'ways':>7s} {'build s':>7s} {'peak GB':>7s}  layout")
    with tempfile.TemporaryDirectory(prefix="city-scale-") as tmp:
        for n, spread in sizes:
            path = write_tiled(body, extent, n, Path(tmp) / f"tiled{n}.osm", args.gap, spread)
            mb = path.stat().st_size / 1e6
            proc = subprocess.run([sys.executable, __file__, "--one", str(path)], capture_output=True, text=True)
            line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT")), None)
            layout = f"spread over {spread[0]:.0f} x {spread[1]:.0f} km" if spread else "side by side"
            if line is None:
                tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
                print(f"{n:5d} {mb:7.1f}  failed (exit {proc.returncode}): {tail}")
                continue
            f = dict(kv.split("=") for kv in line.split()[1:])
            print(
                f"{n:5d} {mb:7.1f} {f['road_km']:>7s} {f['ways']:>7s} {f['build_s']:>7s} {f['peak_gb']:>7s}  {layout}",
                flush=True,
            )
            path.unlink()
    return 0


if __name__ == "__main__":
    sys.exit(main())
