"""``gcs site``: both examples validate and print their summary; bad input exits 2 on one line."""

from __future__ import annotations

import copy
import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import shared_data
import shapely
from shapely.geometry import Point

from gcs.cli import main
from gcs.site import load_site

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper_site.geojson"
KAWASAKI = ROOT / "examples" / "kawasaki_site.geojson"
GENERATOR = ROOT / "examples" / "make_kawasaki_site.py"
BD_DEMO = shared_data.SHARED / "buildings" / "bd_demo.json"
KAWASAKI_FLAGS = ["--alt-min", "30", "--alt-max", "100", "--cell", "10"]
SUMMARY_KEYS = {"site", "home", "area_km2", "users", "obstacles", "tallest_obstacle", "nofly_zones",
                "grid", "radio", "warnings"}


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _assert_one_line_error(code: int, err: str, *needles: str) -> None:
    assert code == 2
    assert err.startswith("gcs: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, err


@pytest.fixture
def paper_doc():
    return json.loads(PAPER.read_text(encoding="utf-8"))


def _write(tmp_path: Path, doc) -> Path:
    path = tmp_path / "site.geojson"
    path.write_text(json.dumps(doc) if not isinstance(doc, str) else doc, encoding="utf-8")
    return path


# --- the two examples -------------------------------------------------------------------------

@pytest.mark.parametrize("site, flags, users, obstacles, nofly", [
    (PAPER, [], 40, 60, 2),
    (KAWASAKI, KAWASAKI_FLAGS, 50, 1374, 1),
])
def test_site_summary_of_each_example_exits_0_with_every_line(capsys, site, flags, users, obstacles, nofly):
    code, out, err = _run(capsys, "site", str(site), *flags)
    assert code == 0 and err == ""
    lines = {line.split()[0]: line for line in out.splitlines()}
    assert {"site", "home", "area", "users", "obstacles", "no-fly", "grid", "radio", "coverage"} <= set(lines)
    assert lines["users"].split()[-1] == str(users)
    assert lines["obstacles"].split()[1] == str(obstacles)
    assert lines["no-fly"].split()[-1] == str(nofly)
    assert "km²" in lines["area"] and "cubes of" in lines["grid"] and "r_s" in lines["coverage"]
    assert "warning" not in out


def test_kawasaki_summary_uses_the_flags_band_and_cell(capsys):
    code, out, _ = _run(capsys, "site", str(KAWASAKI), *KAWASAKI_FLAGS)
    grid = next(line for line in out.splitlines() if line.startswith("grid"))
    assert code == 0
    assert "cubes of 10 m" in grid and "band 30–100 m" in grid
    assert grid.split()[5] == "8"                      # 30, 40, …, 100 m: eight layers


@pytest.mark.parametrize("site, flags", [(PAPER, []), (KAWASAKI, KAWASAKI_FLAGS)])
def test_json_summary_is_valid_json_with_the_expected_keys(capsys, site, flags):
    code, out, _ = _run(capsys, "site", str(site), "--json", *flags)
    assert code == 0
    s = json.loads(out)
    assert SUMMARY_KEYS <= set(s)
    assert {"cell_m", "shape", "alt_min_m", "alt_max_m", "memory_mib"} <= set(s["grid"])
    assert {"a2a_range_m", "tail_radius_m", "swarm_radius_m"} <= set(s["radio"])
    assert {"lat", "lon"} == set(s["home"]) and s["warnings"] == []
    nx, ny, nz = s["grid"]["shape"]
    assert nx > 0 and ny > 0 and nz >= 1 and s["users"] > 0 and s["area_km2"] > 0


def test_module_entry_point_runs_the_site_command():
    proc = subprocess.run([sys.executable, "-m", "gcs", "site", str(KAWASAKI), *KAWASAKI_FLAGS],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "obstacles     1374" in proc.stdout and "users (GUs)   50" in proc.stdout


def test_module_entry_point_reports_a_bad_site_without_traceback(tmp_path):
    bad = _write(tmp_path, "{not json")
    proc = subprocess.run([sys.executable, "-m", "gcs", "site", str(bad)],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    _assert_one_line_error(proc.returncode, proc.stderr, str(bad), "not JSON")
    assert proc.stdout == ""


# --- malformed sites and bad flags ------------------------------------------------------------

def test_not_json_exits_2_naming_the_file(tmp_path, capsys):
    bad = _write(tmp_path, '{"type": "FeatureCollection", "features": [')
    code, out, err = _run(capsys, "site", str(bad))
    _assert_one_line_error(code, err, str(bad), "not JSON")
    assert out == ""


def test_negative_height_exits_2_naming_the_feature(tmp_path, capsys, paper_doc):
    doc = copy.deepcopy(paper_doc)
    k = next(i for i, f in enumerate(doc["features"]) if f["properties"]["role"] == "obstacle")
    doc["features"][k]["properties"]["height_m"] = -12
    code, _, err = _run(capsys, "site", str(_write(tmp_path, doc)))
    _assert_one_line_error(code, err, f"feature {k} (obstacle)", "height_m = -12 is negative")


def test_site_without_area_exits_2_saying_so(tmp_path, capsys, paper_doc):
    doc = copy.deepcopy(paper_doc)
    doc["features"] = [f for f in doc["features"] if f["properties"]["role"] != "area"]
    code, _, err = _run(capsys, "site", str(_write(tmp_path, doc)))
    _assert_one_line_error(code, err, "no feature has role 'area'")


def test_missing_file_exits_2(tmp_path, capsys):
    code, _, err = _run(capsys, "site", str(tmp_path / "nope.geojson"))
    _assert_one_line_error(code, err, "nope.geojson", "no such file")


@pytest.mark.parametrize("flag, value", [("--cell", "-5"), ("--threshold", "2"), ("--alt-min", "-1")])
def test_out_of_range_flag_exits_2_naming_the_flag(capsys, flag, value):
    code, out, err = _run(capsys, "site", str(PAPER), flag, value)
    _assert_one_line_error(code, err, f"({flag})", "out of range")
    assert out == ""


def test_unparsable_flag_value_exits_2_naming_the_flag(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["site", str(PAPER), "--cell", "abc"])
    assert exc.value.code == 2
    assert "argument --cell: invalid float value: 'abc'" in capsys.readouterr().err


def test_debug_shows_the_traceback_of_a_user_error_and_keeps_the_exit_code(tmp_path, paper_doc, capsys):
    doc = copy.deepcopy(paper_doc)
    doc["features"] = [f for f in doc["features"] if f["properties"]["role"] != "area"]
    for argv in (["--debug", "site", str(_write(tmp_path, doc))], ["site", str(_write(tmp_path, doc)), "--debug"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "Traceback" in err and "SiteError" in err
        assert err.splitlines()[-1].startswith("gcs: error: ") and "role 'area'" in err.splitlines()[-1]


def test_scenario_into_a_missing_folder_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "DIR" / "x.geojson"
    code, stdout, err = _run(capsys, "scenario", "paper", "--out", str(out))
    _assert_one_line_error(code, err, str(out), "cannot write")
    assert stdout == "" and list(tmp_path.iterdir()) == []


# --- the committed Kawasaki example -----------------------------------------------------------

@pytest.fixture(scope="module")
def kawasaki():
    return load_site(KAWASAKI, repair=False)   # the committed file must be valid as it is


def test_kawasaki_example_loads_without_repair_or_warnings(kawasaki):
    heights = np.array([o.height_m for o in kawasaki.obstacles])
    assert len(kawasaki.obstacles) == 1374 and kawasaki.warnings == ()
    assert heights.min() == 3.0 and heights.max() == 96.0
    assert len(kawasaki.users) == 50 and not kawasaki.users_generated
    assert all(o.footprint.is_valid for o in kawasaki.obstacles)


def test_kawasaki_home_is_free_and_users_are_outside_buildings(kawasaki):
    fps = np.array([o.footprint for o in kawasaki.obstacles], dtype=object)
    assert shapely.distance(Point(0.0, 0.0), fps).min() >= 40.0
    assert kawasaki.area.contains(Point(0.0, 0.0))
    hits = shapely.STRtree(fps).query(shapely.points(kawasaki.users), predicate="intersects")
    assert hits.size == 0
    zone = kawasaki.nofly[0].footprint
    assert kawasaki.area.contains(zone) and zone.distance(Point(0.0, 0.0)) > 500.0
    assert zone.area == pytest.approx(np.pi * 60.0 ** 2, rel=0.01)


def test_kawasaki_coordinates_have_8_decimals():
    text = KAWASAKI.read_text(encoding="utf-8")
    decimals = {len(m) for m in re.findall(r"-?\d+\.(\d+)", text)}
    assert decimals == {8}
    assert text.count("\n") == 1 + 1374 + 3 + 50 + 1    # header, one line per feature, closing "]}"


@shared_data.needs_shared(BD_DEMO)
def test_generator_rebuilds_the_committed_file_byte_for_byte(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("make_kawasaki_site", GENERATOR)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = tmp_path / "k.geojson"
    assert module.main(["--source", str(BD_DEMO), "--out", str(out), "--raw-out", str(tmp_path / "raw.geojson")]) == 0
    assert "mended footprints [8, 638, 910]" in capsys.readouterr().out
    assert (tmp_path / "raw.geojson").read_bytes() == (ROOT / "examples" / "kawasaki_raw_site.geojson").read_bytes()
    assert out.read_bytes() == KAWASAKI.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k.geojson", "raw.geojson"]


def test_hp_method_and_q_learning_method_flags_do_not_collide(tmp_path, capsys):
    """--hp-method (deploy.method) and --method (trajectory.method) are separate settings."""
    out = tmp_path / "plan"
    assert main(["plan", "--quiet", "--area", "examples/paper_site.geojson", "--out", str(out),
                 "--hp-method", "kmeans", "--method", "qlutp*"]) == 0
    import json
    man = json.loads((out / "manifest.json").read_text())
    assert man["coverage"]["method"] == "kmeans" and man["route"]["method"] == "qlutp*"
