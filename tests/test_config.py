"""Configuration: defaults are the paper's, TOML < flags, bad keys and values named."""

import pytest

from gcs.config import PlanConfig, config_from_mapping, load_config
from gcs.errors import ConfigError


def test_defaults_are_the_papers_values():
    cfg = PlanConfig()
    assert cfg.grid.cell_m == 20.0
    assert (cfg.grid.alt_min_m, cfg.grid.alt_max_m) == (120.0, 180.0)
    assert cfg.deploy.threshold == 0.9
    assert (cfg.trajectory.alpha, cfg.trajectory.gamma, cfg.trajectory.episodes) == (0.6, 0.6, 40)


def test_toml_file_overrides_defaults_and_flags_override_the_file(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("seed = 7\n[grid]\ncell_m = 10\nalt_min_m = 30\n")
    cfg = load_config(f, {"grid": {"cell_m": 5.0}})
    assert cfg.seed == 7
    assert cfg.grid.alt_min_m == 30.0
    assert cfg.grid.cell_m == 5.0          # flag wins over the file
    assert cfg.grid.alt_max_m == 180.0     # untouched default


@pytest.mark.parametrize("data, needle", [
    ({"grid": {"cell": 10}}, "unknown key 'grid.cell'"),
    ({"gird": {}}, "unknown key 'gird'"),
    ({"grid": {"cell_m": -1}}, "grid.cell_m = -1"),
    ({"grid": {"cell_m": "ten"}}, "expected a number"),
    ({"deploy": {"threshold": 1.5}}, "deploy.threshold = 1.5 is out of range"),
    ({"deploy": {"threshold": 0}}, "must be > 0"),
    ({"deploy": {"method": "magic"}}, "expected one of kmeans, greedy, exact"),
    ({"deploy": {"hps": 2.5}}, "expected a whole number"),
    ({"seed": -3}, "seed = -3"),
])
def test_bad_keys_and_values_are_named(data, needle):
    with pytest.raises(ConfigError, match=None) as err:
        config_from_mapping(data)
    assert needle in str(err.value)


def test_inverted_altitude_band_is_refused():
    with pytest.raises(ConfigError, match="alt_min_m = 200 m is above grid.alt_max_m = 180 m"):
        load_config(None, {"grid": {"alt_min_m": 200}})


def test_unreadable_toml_is_a_config_error(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[grid\ncell_m = 1\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(f)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.toml")


def test_config_is_immutable():
    cfg = PlanConfig()
    with pytest.raises(Exception):
        cfg.grid.cell_m = 5  # type: ignore[misc]
