"""Generated maps as scenarios: `procedural:S`, inline blocks, `kind: procedural` files and pools."""

import numpy as np
import pytest

from taichi_ads import config
from taichi_ads.errors import ScenarioError, UserError
from taichi_ads.scenario.generated import TILE_GAP_M, parse_ref
from taichi_ads.scenario.route_check import check_route
from taichi_ads.scenario.store import load_scenario


@pytest.fixture(scope="module", autouse=True)
def own_cache(tmp_path_factory):
    """One cache for the module: each map is built once here, then read back (as users' are)."""
    mp = pytest.MonkeyPatch()
    mp.setenv("TAICHI_ADS_CACHE", str(tmp_path_factory.mktemp("cache")))
    yield
    mp.undo()


def test_a_generated_map_has_checked_random_routes_of_its_own_seed():
    a, b = load_scenario("procedural:5"), load_scenario("procedural:6")
    assert a.name == "procedural-5" and a.n_routes == 8 and a.digest != b.digest
    assert all(check_route(a.with_route(r)).ok for r in range(a.n_routes))
    assert a.metadata["routes"]["seed"] == 5 and b.metadata["routes"]["seed"] == 6
    assert load_scenario("procedural:5").digest == a.digest  # from the cache, the same map


def test_a_pool_tiles_its_maps_apart_and_keeps_every_route():
    ref = config.generated_ref({"kind": "procedural", "seed": 5, "pool": 3})
    assert ref == 'procedural:{"pool":3,"seed":5}' and config.scenario_label(ref) == "procedural-5-pool3"
    pool = load_scenario(ref)
    maps = [load_scenario(f"procedural:{s}") for s in (5, 6, 7)]
    assert pool.n_routes == sum(m.n_routes for m in maps)
    assert len(pool.walls) == sum(len(m.walls) for m in maps)
    # each map's routes, shifted with its tile: same shape, and no wall of another tile within the gap
    r = 0
    for m in maps:
        for k in range(m.n_routes):
            mine, theirs = m.with_route(k).route, pool.with_route(r).route
            shift = theirs[0] - mine[0]
            assert np.allclose(theirs - shift, mine) and shift[2] == 0.0
            assert check_route(pool.with_route(r)).ok
            r += 1
    xs = [pool.with_route(r).route[0, 0] for r in range(pool.n_routes)]
    assert max(xs) - min(xs) > TILE_GAP_M  # the tiles sit apart


def test_inline_blocks_in_a_run_config_become_references():
    cfg = config.resolve({"scenario": [{"kind": "procedural", "seed": 2}, "town"]})
    assert cfg.scenarios == ("procedural:2", "town")
    assert config.scenario_label("procedural:2") == "procedural-2"
    named = config.generated_ref({"kind": "procedural", "seed": 2, "blocks": 5, "name": "small"})
    assert config.scenario_label(named) == "small"


@pytest.mark.parametrize(
    "ref, key",
    [
        ("procedural:x", "scenario"),
        ('procedural:{"seed": 1, "pool": 0}', "scenario.pool"),
        ('procedural:{"seed": 1, "blocks": 99}', "scenario.blocks"),
        ('procedural:{"seed": 1, "route": {"via": [[0, 0], [1, 1]]}}', "scenario.route"),
        ('procedural:{"pool": 2}', "scenario.seed"),
    ],
)
def test_bad_generated_references_name_the_key(ref, key):
    with pytest.raises(ScenarioError) as e:
        load_scenario(ref)
    assert e.value.key == key


def test_a_procedural_scenario_file(tmp_path):
    f = tmp_path / "gen.yaml"
    f.write_text("kind: procedural\nseed: 4\nblocks: 6\nroute: {random: {count: 3, length_m: 250}}\n")
    sc = load_scenario(f)
    assert sc.name == "gen" and sc.n_routes == 3 and sc.metadata["params"]["blocks"] == 6
    assert parse_ref("procedural:4") == {"seed": 4}


@pytest.mark.slow
def test_scenario_commands_take_a_generated_map(tmp_path, capsys):
    from taichi_ads import cli

    assert cli.main(["scenario", "show", "procedural:5", "--out", str(tmp_path / "p.png")]) == 0
    assert (tmp_path / "p.png").stat().st_size > 10_000
    assert cli.main(["scenario", "check", "procedural:5"]) == 0
    assert "drivable: 8 of 8 routes" in capsys.readouterr().out
    with pytest.raises(UserError):
        load_scenario("procedural:{}")
