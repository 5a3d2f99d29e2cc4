"""Random routes (`route: {random: {count, length_m, seed}}`): drawn from the seed alone, each one
checked, keeping one-way directions, kept with the scenario."""

import numpy as np
import pytest

from taichi_ads.errors import ScenarioError
from taichi_ads.scenario import cities
from taichi_ads.scenario.city import build_city
from taichi_ads.scenario.core import Scenario
from taichi_ads.scenario.oneway import wrong_way
from taichi_ads.scenario.random_routes import START_IN_M
from taichi_ads.scenario.routing import DEAD_END_TRIM_M
from taichi_ads.scenario.route_check import check_route
from taichi_ads.scenario.store import load_scenario

from .test_route_check import _grid_map


def _one_way_grid():
    """The 4 x 4 grid with row 2 one-way eastbound."""
    rm = _grid_map()
    ways = [w if w.name != "Row 2" else type(w)(**{**w.__dict__, "oneway": True}) for w in rm.ways]
    return type(rm)(rm.source, 0.0, 0.0, ways)


def test_random_routes_repeat_from_the_seed_and_each_passes_the_check():
    rm = _one_way_grid()
    a = build_city(rm, name="g", route=("random", 6, 600.0, 3))
    b = build_city(rm, name="g", route=("random", 6, 600.0, 3))
    c = build_city(rm, name="g", route=("random", 6, 600.0, 4))
    assert a.n_routes == 6 and a.digest == b.digest and a.digest != c.digest
    lengths = []
    for r in range(a.n_routes):
        one = a.with_route(r)
        assert one.n_routes == 1 and not one.route_closed
        assert check_route(one).ok
        lengths.append(one.route_length_m)
        # starts on its first waypoint heading along the route
        x, y, z, h = one.spawns[0]
        d = one.route[1, :2] - one.route[0, :2]
        assert (x, y) == tuple(one.route[0, :2]) and abs(np.arctan2(d[1], d[0]) - h) < 0.2
        # never against the one-way row
        mid = 0.5 * (one.route[1:] + one.route[:-1])
        heading = np.arctan2(*(one.route[1:, 1::-1] - one.route[:-1, 1::-1]).T)
        assert not any(wrong_way(a.way_pieces, p[0], p[1], p[2], hh) for p, hh in zip(mid, heading))
    # 600 m each, less the start on the first road, a dead end's trim, and a corner's arc inside its kink
    assert all(600.0 - START_IN_M - DEAD_END_TRIM_M - 10.0 <= x <= 600.0 + 1e-6 for x in lengths), lengths


def test_routes_survive_the_cache_file():
    sc = build_city(_grid_map(), name="g", route=("random", 3, 500.0, 1))
    back = Scenario.from_npz_bytes(sc.to_npz_bytes())
    assert back.n_routes == 3 and back.digest == sc.digest
    for r in range(3):
        assert np.array_equal(back.with_route(r).route, sc.with_route(r).route)
        assert np.array_equal(back.with_route(r).spawns, sc.with_route(r).spawns)
    one = build_city(_grid_map(), name="g", route=("explore", 1000.0))
    assert Scenario.from_npz_bytes(one.to_npz_bytes()).n_routes == 1


def test_asking_for_more_than_the_map_holds_says_how_many_were_found():
    with pytest.raises(ScenarioError) as e:
        build_city(_grid_map(n=2, block=120.0), name="g", route=("random", 3, 5000.0, 1))
    assert "found only 0 of 3" in e.value.line() and e.value.key == "route.random"


@pytest.mark.parametrize(
    "route, key",
    [
        ({"random": {"count": 0}}, "route.random.count"),
        ({"random": {"count": 2.5}}, "route.random.count"),
        ({"random": {"length_m": 10}}, "route.random.length_m"),
        ({"random": {"seed": -1}}, "route.random.seed"),
        ({"random": {"lenght_m": 500}}, "route.random.lenght_m"),
        ({"random": 5}, "route.random"),
        ({"random": {}, "via": [[0, 0], [1, 1]]}, "route"),
    ],
)
def test_bad_random_blocks_name_the_key(route, key, tmp_path):
    with pytest.raises(ScenarioError) as e:
        cities.route_option(route, tmp_path / "x.yaml", lambda p: p)
    assert e.value.key == key


def test_defaults_of_the_random_block():
    assert cities.route_option({"random": {}}, "x.yaml", None) == ("random", 10, 500.0, 0)


@pytest.mark.shared
@pytest.mark.slow
def test_twenty_routes_of_500_m_on_an_unseen_city(shared_osm_dir, tmp_path):
    spec = tmp_path / "austin_routes.yaml"
    spec.write_text(
        f"name: austin_routes\nkind: osm\nsource: {shared_osm_dir / 'austin_downtown.osm'}\n"
        "route: {random: {count: 20, length_m: 500, seed: 1}}\n"
    )
    sc = load_scenario(spec, use_cache=False)
    assert sc.n_routes == 20 and len(sc.metadata["routes"]["length_m"]) == 20
    starts = {tuple(np.round(sc.with_route(r).route[0, :2])) for r in range(20)}
    assert len(starts) >= 15  # drawn all over the map, not one route twenty times
    assert all(check_route(sc.with_route(r)).ok for r in range(20))


def _drive(cfg, sc, routes, spawns, genomes):
    import taichi as ti

    from taichi_ads.scenario.spawns import episode_starts
    from taichi_ads.sim.rollout import Rollout

    ro = Rollout(cfg, sc, len(genomes), spawns=episode_starts(sc, routes, spawns))
    g = ti.field(ti.f32, shape=genomes.shape)
    g.from_numpy(genomes)
    ro.run(g)
    return ro.episodes()


@pytest.mark.slow
def test_every_route_of_a_map_drives_in_one_rollout_as_it_does_alone():
    from taichi_ads.sim.policy import genome_size

    from .. import sim_helpers as H

    sc = build_city(_grid_map(), name="g", route=("random", 4, 400.0, 2))
    cfg = H.cfg(navigator={"kind": "route"}, episode={"max_s": 30.0})
    genomes = np.random.default_rng(5).uniform(-1, 1, (6, genome_size(cfg.layer_sizes))).astype(np.float32)
    together = _drive(cfg, sc, [0, 1, 2, 3], 2, genomes)  # (genomes, 4 routes x 2 spawns)
    for r in range(4):
        alone = _drive(cfg, sc, [r], 2, genomes)
        for key in ("fitness", "progress_m", "steps", "end"):
            assert np.array_equal(together[key][:, 2 * r : 2 * r + 2], alone[key]), (r, key)
    # route r of the map is the map with route r as its only one, to float rounding (the one-route
    # map's kernels bake its sizes in as constants)
    fcfg = H.cfg(policy="follower", episode={"max_s": 30.0})
    zero = np.zeros((1, genome_size(fcfg.layer_sizes)), np.float32)
    many = _drive(fcfg, sc, [0, 1, 2, 3], 1, zero)
    for r in range(4):
        one = _drive(fcfg, sc.with_route(r), [0], 1, zero)
        assert many["end"][0, r] == one["end"][0, 0]
        assert many["progress_m"][0, r] == pytest.approx(one["progress_m"][0, 0], abs=0.05)
        assert many["progress_m"][0, r] > 100.0  # the follower drives each route


def test_sample_routes_comes_from_the_seed_and_generation_alone():
    from taichi_ads.sim.episodes import sample_routes

    a = sample_routes(20, 4, 3, 7, 0)
    assert a == sample_routes(20, 4, 3, 7, 0) and a == sorted(set(a)) and len(a) == 4
    assert a != sample_routes(20, 4, 3, 8, 0) or a != sample_routes(20, 4, 4, 7, 0)
    assert len({tuple(sample_routes(20, 4, 3, g, 0)) for g in range(10)}) > 5  # each generation its own
    assert sample_routes(3, 4, 1, 1, 0) == [0, 1, 2]


@pytest.fixture(scope="module")
def routes_spec(tmp_path_factory):
    from .test_explored_routes import grid, write_osm

    d = tmp_path_factory.mktemp("routes")
    write_osm(d / "grid.osm", grid(3, 200.0))
    spec = d / "grid6.yaml"
    spec.write_text("kind: osm\nsource: grid.osm\nroute: {random: {count: 6, length_m: 300, seed: 2}}\n")
    return spec


@pytest.mark.slow
def test_route_sampling_batched_alone_and_resumed_give_the_same_records(routes_spec, tmp_path):
    import csv

    from taichi_ads import config
    from taichi_ads.run.evolve import RunJob, evolve, evolve_batch
    from taichi_ads.files.rundir import RunDir
    from taichi_ads.sim.episodes import sample_routes

    from ..run.test_evolve import history_without_timing

    base = {
        "population": 6,
        "generations": 4,
        "scenario": str(routes_spec),
        "navigator": {"kind": "route"},
        "episode": {"max_s": 8, "route_sample": 2, "spawns": 2},
    }
    cfgs = [config.resolve({**base, "seed": s}) for s in (1, 2)]
    jobs = []
    for k, cfg in enumerate(cfgs):
        RunDir.create(tmp_path / f"alone{k}", cfg, f"r{k}")
        evolve(cfg, f"r{k}", tmp_path / f"alone{k}")
        RunDir.create(tmp_path / f"batched{k}", cfg, f"r{k}")
        jobs.append(RunJob(cfg, f"r{k}", tmp_path / f"batched{k}"))
    evolve_batch(jobs)
    for k, cfg in enumerate(cfgs):
        a, b = tmp_path / f"alone{k}", tmp_path / f"batched{k}"
        assert history_without_timing(a) == history_without_timing(b)
        assert (a / "history_by_episode.csv").read_text() == (b / "history_by_episode.csv").read_text()
        with open(a / "history_by_episode.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        from taichi_ads.files import recordings

        for g in range(4):  # each generation drove the routes its (seed, generation) draws, 2 spawns each
            got = [int(r["route"]) for r in rows if int(r["generation"]) == g]
            assert got == [r for r in sample_routes(6, 2, cfg.seed, g, 0) for _ in range(2)]
            # its recording says which route its cars drove: the generation's first
            assert recordings.load(recordings.file_for(a, g)).route == sample_routes(6, 2, cfg.seed, g, 0)[0]
    # resumed from generation 2: the same records as uninterrupted
    cfg2 = config.resolve({**base, "seed": 1, "generations": 2})
    part = tmp_path / "part"
    RunDir.create(part, cfg2, "r0")
    evolve(cfg2, "r0", part)
    from taichi_ads import cli

    assert cli.main(["run", "--resume", str(part), "--set", "generations=4", "--quiet"]) == 0
    assert history_without_timing(part) == history_without_timing(tmp_path / "alone0")
    assert (part / "history_by_episode.csv").read_text() == (tmp_path / "alone0" / "history_by_episode.csv").read_text()


def _left_turns_at_centre(sc) -> int:
    """Routes that come into the centre junction eastbound from the west arm and leave it northbound."""
    xmin, ymin, xmax, ymax = sc.bounds
    centre = np.array([(xmin + xmax) / 2.0, (ymin + ymax) / 2.0])  # the map's frame is centred on its data
    n = 0
    for r in range(sc.n_routes):
        wp = sc.with_route(r).route[:, :2]
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=1))])
        k = int(np.argmin(np.linalg.norm(wp - centre, axis=1)))
        if np.linalg.norm(wp[k] - centre) > 6.0 or s[k] < 20.0 or s[-1] - s[k] < 20.0:
            continue
        before = np.array([np.interp(s[k] - 20.0, s, wp[:, c]) for c in range(2)])
        after = np.array([np.interp(s[k] + 20.0, s, wp[:, c]) for c in range(2)])
        n += bool(before[0] < centre[0] - 10.0 and after[1] > centre[1] + 10.0)
    return n


@pytest.mark.parametrize("kind", ["no_left_turn", "only_straight_on"])
@pytest.mark.slow
def test_random_routes_keep_to_the_extracts_turn_restrictions(tmp_path, kind):
    from taichi_ads.scenario.osm import read_osm

    from .test_explored_routes import grid, write_osm

    ways = grid(2, 150.0)
    write_osm(tmp_path / "free.osm", ways)
    ids: dict = {}
    for _, _, pts in ways:  # write_osm's node numbering: points in order of first use
        for x, y in pts:
            ids.setdefault((round(x, 3), round(y, 3)), len(ids) + 1)
    west = next(n for n, (_, _, p) in enumerate(ways, 1) if p == [(0.0, 150.0), (150.0, 150.0)])
    north = next(n for n, (_, _, p) in enumerate(ways, 1) if p == [(150.0, 150.0), (150.0, 300.0)])
    east = next(n for n, (_, _, p) in enumerate(ways, 1) if p == [(150.0, 150.0), (300.0, 150.0)])
    to = north if kind.startswith("no_") else east
    relation = (
        f'  <relation id="1" version="1">\n    <member type="way" ref="{west}" role="from"/>\n'
        f'    <member type="node" ref="{ids[(150.0, 150.0)]}" role="via"/>\n'
        f'    <member type="way" ref="{to}" role="to"/>\n    <tag k="type" v="restriction"/>\n'
        f'    <tag k="restriction" v="{kind}"/>\n  </relation>\n</osm>\n'
    )
    (tmp_path / "kept.osm").write_text((tmp_path / "free.osm").read_text().replace("</osm>\n", relation))
    kept = read_osm(tmp_path / "kept.osm")
    assert kept.restrictions == [(kind, west, ids[(150.0, 150.0)], to)]
    free = build_city(read_osm(tmp_path / "free.osm"), name="g", route=("random", 60, 250.0, 3))
    ruled = build_city(kept, name="g", route=("random", 60, 250.0, 3))
    assert _left_turns_at_centre(free) > 0  # the turn is there to be taken
    assert _left_turns_at_centre(ruled) == 0
