"""`taichi-ads replay --glb`: the road surface with its heights plus the recorded paths as 3D ribbons.

A bridge crossing shows in any glTF viewer: a path over a bridge runs at the bridge's height. Ribbons
(not lines) because glTF viewers draw lines one pixel wide; each is two-sided so no viewer culls it.
No Taichi.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from matplotlib import colormaps

from .. import atomic
from ..errors import ConfigError
from ..scenario.export import ROAD_RGBA, Y_UP

RIBBON_WIDTH_M = 1.2
RIBBON_LIFT_M = 0.3  # above the recorded car height, so the road never hides the path
MIN_SPACING_M = 0.5  # path points closer than this are dropped (a file for viewers, not analysis)


def _thinned(path: np.ndarray) -> np.ndarray:
    """The path's points at least MIN_SPACING_M apart, first and last kept."""
    keep, last = [0], path[0, :2]
    for i in range(1, len(path)):
        if np.hypot(*(path[i, :2] - last)) >= MIN_SPACING_M:
            keep.append(i)
            last = path[i, :2]
    if keep[-1] != len(path) - 1:
        keep.append(len(path) - 1)
    return path[keep]


def ribbon(path: np.ndarray, rgba, width: float = RIBBON_WIDTH_M) -> trimesh.Trimesh | None:
    """A flat strip along the (n, >=3) path x, y, z, lifted RIBBON_LIFT_M; None for a path under 2 points."""
    p = _thinned(np.asarray(path, np.float64))
    if len(p) < 2:
        return None
    tangent = np.gradient(p[:, :2], axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-9)
    side = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1) * (width / 2)
    z = p[:, 2:3] + RIBBON_LIFT_M
    left, right = np.hstack([p[:, :2] + side, z]), np.hstack([p[:, :2] - side, z])
    verts = np.vstack([left, right])
    n = len(p)
    a, b = np.arange(n - 1), np.arange(n - 1) + n
    faces = np.vstack([np.stack([a, b, a + 1], 1), np.stack([a + 1, b, b + 1], 1)])
    faces = np.vstack([faces, faces[:, ::-1]])  # both sides
    mesh = trimesh.Trimesh(vertices=verts, faces=faces, process=False)
    mesh.visual.vertex_colors = rgba
    return mesh


def export_paths(run, scenario, out: Path, generations: list[int]) -> tuple[Path, str]:
    """Write the road surface and every recorded car's path of `generations` (a RunDir's); returns the
    file and a line saying what it holds."""
    out = Path(out)
    if out.suffix.lower() not in (".glb", ".gltf"):
        raise ConfigError("unsupported file type for --glb; allowed: .glb, .gltf", file=str(out), key="--glb")
    chosen = generations or run.recorded()
    recs = [run.recording(g) for g in chosen]  # a generation not recorded: says which were
    if not recs:
        run.recording(0)  # raises: nothing was recorded
    scene = trimesh.Scene()
    road = trimesh.Trimesh(vertices=np.asarray(scenario.vertices), faces=np.asarray(scenario.faces), process=False)
    road.visual.vertex_colors = ROAD_RGBA
    scene.add_geometry(road, node_name="road", geom_name="road")
    cmap = colormaps["plasma"]
    n_paths = 0
    for k, rec in enumerate(recs):
        rgba = (np.array(cmap(0.1 + 0.8 * k / max(1, len(recs) - 1))) * 255).astype(np.uint8)
        for car in np.argsort(rec.rank):
            mesh = ribbon(rec.path(car), rgba)
            if mesh is not None:
                name = f"path_gen{rec.generation}_rank{int(rec.rank[car])}"
                scene.add_geometry(mesh, node_name=name, geom_name=name)
                n_paths += 1
    scene.apply_transform(Y_UP)
    data = scene.export(file_type=out.suffix.lower().lstrip("."))
    atomic.write_atomic(out, data if isinstance(data, bytes) else str(data))
    return out, (
        f"the road surface ({len(scenario.faces)} triangles) and {n_paths} recorded paths of "
        f"generation{'s' if len(recs) > 1 else ''} {', '.join(str(r.generation) for r in recs)}"
    )
