"""Mission templates: shipped files, lookup order, validation of keys and values by name."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from gcs.errors import ConfigError
from gcs.mission import templates as tm
from gcs.mission.templates import MissionTemplate, load_template, parse_template

ROOT = Path(__file__).resolve().parents[1]
REPO_DIR = ROOT / "mission_templates"
PKG_DIR = ROOT / "gcs" / "templates"


def test_repo_and_package_template_folders_are_identical():
    repo = {p.name: p.read_bytes() for p in REPO_DIR.glob("*.toml")}
    pkg = {p.name: p.read_bytes() for p in PKG_DIR.glob("*.toml")}
    assert repo.keys() == pkg.keys(), "mission_templates/ and gcs/templates/ hold different files"
    for name in repo:
        assert repo[name] == pkg[name], f"{name} differs between mission_templates/ and gcs/templates/"


def test_shipped_templates_load_and_the_default_is_coverage_hover():
    assert {"coverage-hover", "survey-fast"} <= set(tm.list_templates())
    t = load_template()
    assert t.name == tm.DEFAULT_TEMPLATE == "coverage-hover"
    assert (t.takeoff_alt_m, t.cruise_speed_m_s, t.dwell_s, t.return_mode, t.land_at) == \
        (None, 10.0, 60.0, "planned", "launch")
    assert t.max_items("ardupilot") == 650 and t.max_items("px4") == 500
    fast = load_template("survey-fast")
    assert fast.dwell_s < t.dwell_s and fast.cruise_speed_m_s > t.cruise_speed_m_s
    assert fast.usable_endurance_s == pytest.approx(1200.0 * 0.75)


def test_every_shipped_template_sets_every_key_explicitly():
    for name in tm.list_templates():
        data = tomllib.loads((REPO_DIR / f"{name}.toml").read_text(encoding="utf-8"))
        missing = set(tm.template_fields()) - set(data) - {"rtl_alt_m"}
        assert not missing, f"{name}.toml leaves {sorted(missing)} to defaults"


def test_package_data_is_used_when_the_repo_folder_is_absent(monkeypatch, tmp_path):
    monkeypatch.setattr(tm, "_REPO_DIR", tmp_path / "nowhere")
    t = load_template("survey-fast")
    assert t.source == "gcs/templates/survey-fast.toml" and t.dwell_s == 10.0


def test_repo_folder_takes_precedence_over_package_data(monkeypatch, tmp_path):
    (tmp_path / "coverage-hover.toml").write_text("dwell_s = 5\n", encoding="utf-8")
    monkeypatch.setattr(tm, "_REPO_DIR", tmp_path)
    t = load_template("coverage-hover")
    assert t.dwell_s == 5.0 and t.source.endswith("coverage-hover.toml")


def test_a_path_loads_with_defaults_for_missing_keys(tmp_path):
    p = tmp_path / "relay.toml"
    p.write_text('dwell_s = 600\ntakeoff_alt_m = 30\n[max_items]\npx4 = 1000\n', encoding="utf-8")
    t = load_template(p)
    assert isinstance(t, MissionTemplate) and t.name == "relay"
    assert (t.dwell_s, t.takeoff_alt_m, t.max_items("px4"), t.max_items("ardupilot")) == (600.0, 30.0, 1000, 650)
    assert load_template(str(p)) == t


@pytest.mark.parametrize("line, message", [
    ("dwell_s = -3", r"x\.toml: dwell_s = -3 must be >= 0"),
    ("dwel_s = 3", r"x\.toml: unknown key 'dwel_s': known keys are .*dwell_s"),
    ("cruise_speed_m_s = 0", r"cruise_speed_m_s = 0 must be > 0"),
    ("cruise_speed_m_s = 500", r"cruise_speed_m_s = 500 must be <= 100"),
    ("cruise_speed_m_s = true", r"cruise_speed_m_s = True must be a finite number"),
    ("acceptance_radius_m = nan", r"acceptance_radius_m = nan must be a finite number"),
    ('return_mode = "straight"', r"return_mode = 'straight' must be one of 'planned', 'rtl'"),
    ('land_at = "roof"', r"land_at = 'roof' must be one of 'launch', 'home'"),
    ('takeoff_alt_m = "high"', r"takeoff_alt_m = 'high' must be a number of metres or \"cruise\""),
    ("takeoff_alt_m = -5", r"takeoff_alt_m = -5 must be > 0"),
    ("reserve_fraction = 1.0", r"reserve_fraction = 1.0 must be <= 0.95"),
    ("rtl_alt_m = 50", r"rtl_alt_m is only used with return_mode = \"rtl\""),
    ("description = 3", r"description = 3 must be a string"),
    ("max_items = 5", r"max_items must be a table \[max_items\]"),
    ("[max_items]\ninav = 100", r"unknown key 'max_items.inav': known autopilots are ardupilot, px4"),
    ("[max_items]\nardupilot = 1", r"max_items.ardupilot = 1 must be a whole number in 2..65535"),
    ("[max_items]\npx4 = 12.5", r"max_items.px4 = 12.5 must be a whole number"),
    ("dwell_s = ", r"x\.toml: not valid TOML"),
])
def test_bad_keys_and_values_are_refused_by_name(tmp_path, line, message):
    p = tmp_path / "x.toml"
    p.write_text(line + "\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=message):
        load_template(p)


def test_rtl_template_carries_its_altitude():
    t = parse_template('return_mode = "rtl"\nrtl_alt_m = 60\n', "rtl-home")
    assert (t.return_mode, t.rtl_alt_m) == ("rtl", 60.0)


def test_unknown_names_missing_files_and_autopilots_are_refused():
    with pytest.raises(ConfigError, match=r"unknown mission template 'hover' .*coverage-hover, survey-fast"):
        load_template("hover")
    with pytest.raises(ConfigError, match=r"mission template name 'Bad Name'"):
        load_template("Bad Name")
    with pytest.raises(ConfigError, match=r"nope\.toml: mission template file not found"):
        load_template("some/dir/nope.toml")
    with pytest.raises(ConfigError, match=r"autopilot 'inav': expected one of ardupilot, px4"):
        load_template().max_items("inav")
