"""`taichi-ads scenario export`: the road surface with heights, plus extruded buildings, for 3D viewers.

Buildings come from the scenario's OSM extract (cars never see them, so `Scenario` does not keep
them). Any format trimesh writes: .glb (default), .gltf, .obj, .ply, .stl. No Taichi.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from shapely.geometry import Polygon

from ..errors import ScenarioError
from . import cities, store

ROAD_RGBA = (90, 90, 95, 255)
BUILDING_RGBA = (205, 190, 170, 255)
# glTF is y-up: turn the east-north-up frame so viewers show the map the right way up
Y_UP = trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0])


def _buildings(source: Path | None, bbox, origin: tuple[float, float] | None) -> list[trimesh.Trimesh]:
    from .osm import read_osm

    if source is None:
        return []
    roadmap = read_osm(source, bbox=bbox, origin=origin)
    out = []
    for b in roadmap.buildings:
        poly = Polygon(b.xy)
        if not poly.is_valid:
            poly = poly.buffer(0)
        if poly.is_empty or poly.area < 1.0 or poly.geom_type != "Polygon":
            continue
        mesh = trimesh.creation.extrude_polygon(poly, height=float(b.height_m))
        mesh.visual.vertex_colors = BUILDING_RGBA
        out.append(mesh)
    return out


def export_scenario(name: str, out: Path) -> tuple[Path, str]:
    """Write the 3D file; returns it and a line saying what it holds (buildings, or why there are none)."""
    scenario = store.load_scenario(name)
    out = Path(out)
    if out.suffix.lower() not in (".glb", ".gltf", ".obj", ".ply", ".stl"):
        raise ScenarioError("unsupported file type; allowed: .glb, .gltf, .obj, .ply, .stl", file=str(out))
    road = trimesh.Trimesh(vertices=np.asarray(scenario.vertices), faces=np.asarray(scenario.faces), process=False)
    road.visual.vertex_colors = ROAD_RGBA
    meshes = [road]
    spec_path = store.resolve_scenario_path(name)
    meta = scenario.metadata
    origin = (meta["origin_lat"], meta["origin_lon"]) if "origin_lat" in meta else None
    if cities.is_osm_path(spec_path):
        meshes += _buildings(spec_path, None, origin)
        why_none = "the extract has no buildings"
    else:
        spec = store.read_spec(spec_path)
        if spec.get("kind") == "osm":
            source = cities.find_source(spec, spec_path)
            meshes += _buildings(source, cities.spec_bbox(spec, spec_path), origin)
            why_none = "the extract has no buildings" if source else "its extract is not here"
        else:
            why_none = "a hand-drawn scenario has none"
    n_buildings = len(meshes) - 1
    what = (
        f"the road surface ({len(scenario.faces)} triangles) and {n_buildings} buildings"
        if n_buildings
        else f"the road surface ({len(scenario.faces)} triangles) only: no buildings, {why_none}"
    )
    scene = trimesh.Scene()
    for n, m in enumerate(meshes):
        scene.add_geometry(m, node_name="road" if n == 0 else f"building_{n}")
    scene.apply_transform(Y_UP)
    out.parent.mkdir(parents=True, exist_ok=True)
    data = scene.export(file_type=out.suffix.lower().lstrip("."))
    from ..atomic import write_atomic

    write_atomic(out, data if isinstance(data, bytes) else str(data))
    return out, what
