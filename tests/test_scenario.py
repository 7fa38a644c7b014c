"""``gcs scenario paper``: the paper's Section IV scenario as a loadable, seeded site GeoJSON."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Point

from gcs.cli import main
from gcs.errors import ConfigError
from gcs.scenario import HOME_CLEARANCE_M, dumps_geojson, paper_scenario
from gcs.site import load_site, parse_site

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "paper_site.geojson"


@pytest.fixture(scope="module")
def site():
    return parse_site(json.loads(dumps_geojson(paper_scenario(seed=1))), source="paper")


def test_same_seed_gives_byte_identical_text_and_another_seed_differs():
    a = dumps_geojson(paper_scenario(seed=5, users=30))
    assert a == dumps_geojson(paper_scenario(seed=5, users=30))
    assert a != dumps_geojson(paper_scenario(seed=6, users=30))


def test_area_is_a_2000_m_square_centred_on_the_requested_point():
    data = paper_scenario(seed=2, lat=-33.9, lon=18.4)
    s = parse_site(data)
    assert s.area.area == pytest.approx(4.0e6, rel=1e-5)
    assert shapely.minimum_rotated_rectangle(s.area).area == pytest.approx(4.0e6, rel=1e-5)
    # axis-aligned in the home frame the site is read in, so the grid is exactly 100 x 100 cells
    minx, miny, maxx, maxy = s.area.bounds
    assert maxx - minx == pytest.approx(2000.0, abs=1e-3) and maxy - miny == pytest.approx(2000.0, abs=1e-3)
    e, n = s.frame.to_local(18.4, -33.9)
    c = s.area.centroid          # the centre moves by the frames' few-centimetre convergence only
    assert abs(c.x - e) < 0.05 and abs(c.y - n) < 0.05


def test_users_default_to_40_from_a_seeded_ppp_inside_the_area(site):
    assert len(site.users) == 40 and not site.warnings
    assert shapely.contains_xy(site.area, site.users[:, 0], site.users[:, 1]).all()
    assert len(parse_site(paper_scenario(users=7, seed=3)).users) == 7


def test_buildings_span_below_inside_and_above_the_band(site):
    h = np.array([o.height_m for o in site.obstacles])
    assert len(h) == 60
    assert (h > 180).sum() >= 1
    assert ((h >= 120) & (h <= 180)).sum() >= 1
    assert (h < 120).sum() > len(h) / 2


def test_building_footprints_are_rectangles_of_20_to_80_m(site):
    for o in site.obstacles:
        fp = o.footprint
        assert len(fp.exterior.coords) == 5
        rect = shapely.minimum_rotated_rectangle(fp)
        assert fp.area == pytest.approx(rect.area, rel=1e-5)  # 1e-9° rounding
        x, y = np.asarray(rect.exterior.coords).T
        sides = np.hypot(np.diff(x), np.diff(y))[:2]
        assert np.all((sides > 20 - 1e-3) & (sides < 80 + 1e-3)), sides
        assert site.area.contains(fp)


def test_one_or_two_small_nofly_zones(site):
    assert 1 <= len(site.nofly) <= 2
    counts = {len(parse_site(paper_scenario(seed=s)).nofly) for s in range(8)}
    assert counts == {1, 2}
    for z in site.nofly:
        assert z.footprint.area < np.pi * 121.0**2


def test_home_is_inside_the_area_and_clear_of_every_obstacle_by_30_m():
    for seed in range(6):
        s = parse_site(paper_scenario(seed=seed))
        home = Point(0.0, 0.0)
        assert s.area.contains(home)
        for z in (*s.obstacles, *s.nofly):
            assert z.footprint.distance(home) >= HOME_CLEARANCE_M - 1e-3


def test_coordinates_are_written_with_at_least_7_decimals():
    text = dumps_geojson(paper_scenario(seed=1))
    coords = re.findall(r"-?\d+\.\d+", "".join(re.findall(r'"coordinates": (\[[^A-Za-z]*\])', text)))
    assert len(coords) > 500
    assert all(len(c.split(".")[1]) >= 7 for c in coords)


def test_bad_parameters_are_config_errors():
    for kw in ({"users": 0}, {"lat": 89.0}, {"lon": 200.0}, {"buildings": 1}, {"seed": -1}):
        with pytest.raises(ConfigError):
            paper_scenario(**kw)


def test_cli_writes_a_loadable_site_and_exits_0(tmp_path):
    out = tmp_path / "s.geojson"
    proc = subprocess.run([sys.executable, "-m", "gcs", "scenario", "paper", "--users", "25", "--seed", "3",
                           "--lat", "48.85", "--lon", "2.35", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {out}" in proc.stdout
    s = load_site(out)
    assert len(s.users) == 25
    assert abs(s.home_lat - 48.85) < 0.01 and abs(s.home_lon - 2.35) < 0.02
    assert [p.name for p in tmp_path.iterdir()] == ["s.geojson"]
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask   # not mkstemp's 0600


def test_cli_output_is_the_seeded_text(tmp_path):
    out = tmp_path / "a.geojson"
    assert main(["scenario", "paper", "--seed", "4", "--quiet", "--out", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == dumps_geojson(paper_scenario(seed=4))


def test_cli_bad_argument_exits_2_with_one_line_and_leaves_the_old_file(tmp_path, capsys):
    out = tmp_path / "s.geojson"
    out.write_text("old")
    assert main(["scenario", "paper", "--users", "0", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("gcs: error: users (--users) = 0")
    assert out.read_text() == "old" and len(os.listdir(tmp_path)) == 1


def test_cli_unwritable_output_exits_2_and_leaves_nothing(tmp_path, capsys):
    out = tmp_path / "missing-dir" / "s.geojson"
    assert main(["scenario", "paper", "--out", str(out)]) == 2
    assert "cannot write" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_example_paper_site_is_the_seed_1_scenario_and_loads():
    s = load_site(EXAMPLE)
    fresh = parse_site(paper_scenario(seed=1))
    assert len(s.users) == 40 and len(s.obstacles) == 60
    np.testing.assert_allclose(s.users, fresh.users, atol=1e-3)
    assert (s.home_lat, s.home_lon) == pytest.approx((fresh.home_lat, fresh.home_lon), abs=1e-8)
