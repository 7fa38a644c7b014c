"""The bundled examples load and their configuration gives the documented plan settings."""

from pathlib import Path

from gcs.config import load_config
from gcs.site import load_site

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_kawasaki_config_sets_the_documented_band_and_cell():
    cfg = load_config(EXAMPLES / "kawasaki.toml")
    assert (cfg.grid.cell_m, cfg.grid.alt_min_m, cfg.grid.alt_max_m) == (10.0, 30.0, 100.0)
    assert cfg.swarm.tails == 4 and cfg.deploy.threshold == 0.9          # untouched default


def test_every_example_site_loads_without_warnings_but_the_one_as_exported():
    for path in sorted(EXAMPLES.glob("*.geojson")):
        site = load_site(path)
        if path.name == "kawasaki_raw_site.geojson":   # its broken footprints are repaired, one warning each
            assert site.warnings and all("repaired conservatively" in w for w in site.warnings)
            continue
        assert len(site.users) > 0 and not site.warnings, path.name
