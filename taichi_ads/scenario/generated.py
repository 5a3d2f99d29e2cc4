"""Generated training maps as scenarios: `procedural:S`, `kind: procedural` blocks and pools of maps.

A reference `procedural:S` is map S with the default parameters; `procedural:{...}` (compact JSON, as
the run config writes an inline `scenario: {kind: procedural, ...}` block) takes the keys of a
`kind: procedural` scenario file: `seed`, the generator's parameters (`procedural.ProceduralParams`),
`route` (default: random routes, DEFAULT_ROUTES per map, seeded by the map's seed) and `pool: M`, the M
maps of seeds S .. S + M - 1 laid side by side as tiles of one world, TILE_GAP_M apart, with every
map's routes: a run samples them per generation (`episode.route_sample`) as it does a city's routes,
on one uploaded track. Each map is cached on its own, so pools that share seeds share builds.
Imports numpy, `config`, `errors`, `scenario.{core, procedural, cities, city}`; no Taichi.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

from ..config import GENERATED_PREFIX, inline_spec
from ..errors import ScenarioError
from .core import Scenario

PREFIX = GENERATED_PREFIX
POOL_RANGE = (1, 1000)  # maps in a pool
DEFAULT_ROUTES = {"random": {"count": 8, "length_m": 300}}  # a generated map's routes unless `route` says
TILE_GAP_M = 200.0  # between the tiles of a pool: far beyond any ray, so maps never see each other [m]


def parse_ref(ref: str, file=None) -> dict:
    """The spec of a `procedural:S` or `procedural:{json}` reference."""
    body = str(ref)[len(PREFIX) :]
    if body.isdigit():
        return {"seed": int(body)}
    spec = inline_spec(ref, PREFIX)
    if spec is None:
        raise ScenarioError(
            f"expected procedural:SEED or procedural:{{...}} (a JSON mapping), got {ref!r}", file=file, key="scenario"
        )
    return spec


def _route_arg(route, seed: int, file) -> tuple:
    from .cities import route_option

    if isinstance(route, dict) and "via" in route:
        raise ScenarioError(
            "a generated map takes explore, {length_m: M} or {random: {...}}; via points need a real map",
            file=file,
            key="scenario.route",
        )
    arg = route_option(route, file or "procedural", None)
    if arg[0] == "random" and not (isinstance(route.get("random"), dict) and "seed" in route["random"]):
        arg = (*arg[:3], None)  # None: each map's routes from the map's own seed
    return arg


def map_spec(spec: dict, file=None) -> tuple[int, object, tuple, int]:
    """(first seed, generator parameters, build_city route argument, pool size) of a spec."""
    from .procedural import parse_params

    spec = dict(spec)
    spec.pop("kind", None)
    pool = spec.pop("pool", 1)
    if isinstance(pool, bool) or not isinstance(pool, int) or not POOL_RANGE[0] <= pool <= POOL_RANGE[1]:
        raise ScenarioError(
            f"expected a whole number of maps from {POOL_RANGE[0]} to {POOL_RANGE[1]}, got {pool!r}",
            file=file,
            key="scenario.pool",
        )
    route = spec.pop("route", DEFAULT_ROUTES)
    seed, params = parse_params(spec, file)
    return seed, params, _route_arg(route, seed, file), pool


def build_one(seed: int, params, route: tuple, name: str) -> Scenario:
    """One generated map with its routes (a random route set keeps the map's own seed unless given)."""
    from .city import build_city
    from .procedural import CREDITS, _kinds_kept, generate_roadmap

    roadmap = generate_roadmap(seed, params)
    meta = {
        "kind": "procedural",
        "seed": int(seed),
        "params": params.as_dict(),
        "credits": CREDITS,
        "blocks": dict(sorted(_kinds_kept(roadmap).items())),
    }
    return build_city(roadmap, name=name, route=route, spawn=("auto",), metadata=meta)


def map_key(seed: int, params, route: tuple) -> str:
    return hashlib.sha256(
        json.dumps([int(seed), params.as_dict(), list(route)], sort_keys=True, default=str).encode()
    ).hexdigest()[:32]


def tile(maps: list[Scenario], name: str) -> Scenario:
    """The maps side by side in rows, TILE_GAP_M apart, as one scenario holding every map's routes in
    order (map 0's first route is route 0)."""
    cols = int(np.ceil(np.sqrt(len(maps))))
    sizes = np.array([[b[2] - b[0], b[3] - b[1]] for b in (m.bounds for m in maps)])
    cell = sizes.max(axis=0) + TILE_GAP_M
    walls, verts, faces, pieces, routes = [], [], [], [], []
    n_verts = 0
    for n, m in enumerate(maps):
        x0, y0 = m.bounds[0], m.bounds[1]
        shift = np.array([(n % cols) * cell[0] - x0, (n // cols) * cell[1] - y0])
        w = np.array(m.walls, np.float64)
        w[:, [0, 2]] += shift[0]
        w[:, [1, 3]] += shift[1]
        walls.append(w)
        v = np.array(m.vertices, np.float64)
        v[:, :2] += shift
        verts.append(v)
        faces.append(np.asarray(m.faces, np.int64) + n_verts)
        n_verts += len(v)
        p = np.array(m.way_pieces, np.float64).reshape(-1, 8)
        p[:, [0, 2]] += shift[0]
        p[:, [1, 3]] += shift[1]
        pieces.append(p)
        for r in range(m.n_routes):
            one = m.with_route(r)
            wp = np.array(one.route, np.float64)
            wp[:, :2] += shift
            sp = np.array(one.spawns[0], np.float64)
            sp[:2] += shift
            routes.append((wp, bool(one.route_closed), sp))
    meta = {
        "kind": "procedural",
        "pool": len(maps),
        "seeds": [m.metadata.get("seed") for m in maps],
        "credits": maps[0].metadata.get("credits", ""),
        "routes_per_map": [m.n_routes for m in maps],
        "road_km": float(sum(m.metadata.get("road_km", 0.0) for m in maps)),
    }
    first = routes[0]
    return Scenario(
        name=name,
        walls=np.vstack(walls),
        vertices=np.vstack(verts),
        faces=np.vstack(faces).astype(np.int32),
        route=first[0],
        route_closed=first[1],
        spawns=first[2][None, :],
        metadata=meta,
        cell_m=maps[0].cell_m,
        way_pieces=np.vstack(pieces),
        more_routes=tuple(routes[1:]),
    )


def build_generated(spec: dict, file=None, name: str | None = None, load_map=None) -> Scenario:
    """The scenario of a procedural spec: one map, or a pool of them tiled. load_map(seed, params,
    route, name) -> Scenario builds (or fetches from a cache) one map; default: build it."""
    seed, params, route, pool = map_spec(spec, file)
    load_map = load_map or build_one
    label = name or spec.get("name") or (f"procedural-{seed}" if pool == 1 else f"procedural-{seed}-pool{pool}")

    def route_of(map_seed):
        return (*route[:3], map_seed) if route[0] == "random" and route[3] is None else route

    maps = [load_map(seed + m, params, route_of(seed + m), f"procedural-{seed + m}") for m in range(pool)]
    if pool == 1:
        from dataclasses import replace

        return replace(maps[0], name=label)
    return tile(maps, label)


__all__ = ["parse_ref", "build_generated", "build_one", "map_key", "tile", "PREFIX", "POOL_RANGE"]
