"""City data is found where the user put it, and a miss names every place looked in (issue 26, item 2)."""

from taichi_ads import cli

from ..conftest import osm_dir


def test_a_missing_extract_names_every_place_and_how_to_point_at_one(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("TAICHI_ADS_OSM_DIR", raising=False)
    monkeypatch.setenv("TAICHI_ADS_CACHE", str(tmp_path / "cache"))
    assert cli.main(["scenario", "list"]) == 0
    out = capsys.readouterr().out
    tampa = next(line for line in out.splitlines() if line.startswith("tampa "))
    assert (
        "missing: looked in" in tampa and "$TAICHI_ADS_OSM_DIR (not set)" in tampa and str(tmp_path / "cache") in tampa
    )
    assert "export TAICHI_ADS_OSM_DIR=" in out
    assert cli.main(["run", "--set", "scenario=tampa", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "tampa.yaml" in err and "$TAICHI_ADS_OSM_DIR (not set)" in err
    assert "export TAICHI_ADS_OSM_DIR=" in err and "scenario fetch tampa" in err
    assert not (tmp_path / "r").exists()


def test_the_folder_in_taichi_ads_osm_dir_is_where_scenario_list_finds_the_data(tmp_path, monkeypatch, capsys):
    folder = osm_dir()
    monkeypatch.setenv("TAICHI_ADS_OSM_DIR", str(folder))
    monkeypatch.setenv("TAICHI_ADS_CACHE", str(tmp_path / "cache"))
    assert cli.main(["scenario", "list"]) == 0
    tampa = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("tampa "))
    assert f"present {folder / 'tampa_heights.osm'}" in tampa
