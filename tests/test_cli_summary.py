"""What gcs prints is the truth: which planner made each leg, the warnings in --json, the launch spots, counts
in good English, and repeated notes folded to one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from pyproj import Geod

from gcs.cli import main
from gcs.commands._vehicles import fold_notes
from gcs.wording import count
from sitl_mock.testing import fleet

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper_site.geojson"


def _plan(capsys, tmp_path, *flags, name="plan"):
    out = tmp_path / name
    assert main(["plan", "--area", str(PAPER), "--out", str(out), *flags]) == 0
    return out, capsys.readouterr()


def _manifest(out):
    return json.loads((out / "manifest.json").read_text())


def test_the_summary_says_the_exact_fallback_made_the_legs_qlearning_did_not_learn(tmp_path, capsys):
    out, cap = _plan(capsys, tmp_path, "--method", "qlearning", "--fallback", "exact")
    legs = _manifest(out)["route"]["legs"]
    n_fallback = sum(leg["fallback"] for leg in legs)
    assert n_fallback > 0                                     # 40 episodes of plain Q-learning learn few legs
    route = next(line for line in cap.out.splitlines() if line.startswith("route"))
    assert f"{count(n_fallback, 'leg')} exact fallback (qlearning did not learn" in route
    assert "qlutp/qlearning" not in cap.out
    _, cap = _plan(capsys, tmp_path, "--method", "qlearning", "--fallback", "exact", "--json", name="j")
    s = json.loads(cap.out)
    assert s["legs"] == {"learnt": len(legs) - n_fallback, "exact": 0, "fallback": n_fallback}


def test_the_summary_of_the_exact_planner_names_no_learner(tmp_path, capsys):
    out, cap = _plan(capsys, tmp_path, "--planner", "exact")
    n = len(_manifest(out)["route"]["legs"])
    assert f"{count(n, 'leg')} exact shortest paths (--planner exact)" in cap.out
    assert "qlutp" not in cap.out


def test_the_summary_prints_each_uav_launch_spot_as_written_in_the_manifest(tmp_path, capsys):
    out, cap = _plan(capsys, tmp_path)
    m = _manifest(out)
    geod = Geod(ellps="WGS84")
    lines = cap.out.splitlines()
    for u in m["uavs"]:
        line = next(x for x in lines if x.strip().startswith(f"uav{u['sysid']} ("))
        assert f"{u['launch']['lat']:.7f}, {u['launch']['lon']:.7f}" in line
        # the printed offset from home is the geodesic one, recomputed here
        az, _, dist = geod.inv(m["home"]["lon"], m["home"]["lat"], u["launch"]["lon"], u["launch"]["lat"])
        words = line.split()
        east = float(words[words.index("east,") - 2] if "east," in words else -float(words[words.index("west,") - 2]))
        north_i = words.index("north") if "north" in words else words.index("south")
        north = float(words[north_i - 2]) * (1 if words[north_i] == "north" else -1)
        assert abs((east ** 2 + north ** 2) ** 0.5 - dist) < 0.2


def test_plan_json_carries_the_site_warnings(tmp_path, capsys):
    doc = json.loads(PAPER.read_text())
    doc["features"].append({"type": "Feature", "properties": {"role": "user"},
                            "geometry": {"type": "Point", "coordinates": [139.03, 35.0]}})   # 3 km east, outside
    site = tmp_path / "site.geojson"
    site.write_text(json.dumps(doc))
    assert main(["plan", "--area", str(site), "--out", str(tmp_path / "plan"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert any("outside the area" in w for w in s["warnings"])
    assert main(["site", str(site), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["warnings"] == [w for w in s["warnings"] if "outside" in w]
    assert [x["sysid"] for x in s["launch"]] == [1, 2, 3, 4, 5]


def test_review_says_1_mismatch(tmp_path, capsys):
    out, _ = _plan(capsys, tmp_path)
    m = _manifest(out)
    m["uavs"][0]["items"] += 1
    (out / "manifest.json").write_text(json.dumps(m))
    assert main(["review", str(out), "--no-html"]) == 1
    text = capsys.readouterr().out
    assert "1 mismatch" in text and "1 mismatches" not in text


@pytest.mark.parametrize("n,word,text", [(1, "mismatch", "1 mismatch"), (2, "mismatch", "2 mismatches"),
                                         (1, "leg", "1 leg"), (0, "leg", "0 legs"), (3, "entry", "3 entries")])
def test_counts_are_grammatical(n, word, text):
    assert count(n, word) == text


def test_repeated_notes_fold_to_one_line_per_kind():
    notes = [(1, "kept: home"), (2, "kept: home"), (3, "kept: home"), (2, "slow link")]
    assert fold_notes(notes, 3) == ["all 3 vehicles: kept: home", "sysid 2: slow link"]


def test_upload_prints_the_autopilot_rewrites_once_for_all_vehicles(tmp_path, capsys):
    out, _ = _plan(capsys, tmp_path, "--tails", "1", "--quiet")
    m = _manifest(out)
    with fleet(1, sysid_base=1, home=(m["uavs"][0]["launch"]["lat"], m["uavs"][0]["launch"]["lon"], 0.0)) as a, \
            fleet(1, sysid_base=2, home=(m["uavs"][1]["launch"]["lat"], m["uavs"][1]["launch"]["lon"], 0.0)) as b:
        assert main(["upload", str(out), "--connect", a.urls[0], "--connect", b.urls[0]]) == 0
    text = capsys.readouterr().out
    assert text.count("kept as ardupilot stores them") == 1
    assert "all 2 vehicles: kept as ardupilot stores them" in text


def test_a_missing_heartbeat_is_reported_once_for_every_silent_vehicle(tmp_path, capsys):
    out, _ = _plan(capsys, tmp_path, "--quiet")
    cfg = tmp_path / "link.toml"
    cfg.write_text("[link]\nheartbeat_timeout_s = 0.5\n")
    with fleet(1) as f:
        assert main(["upload", str(out), "--connect", f.urls[0], "--config", str(cfg), "--force"]) == 1
    err = capsys.readouterr().err.splitlines()
    line = [x for x in err if x.startswith("gcs: error:")]
    assert len(line) == 1 and line[0].count("HEARTBEAT") == 1
    assert "sysids 2, 3, 4, 5: no HEARTBEAT within 0.5 s" in line[0]
