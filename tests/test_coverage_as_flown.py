"""Acceptance (issue 11): the swarm serves, as flown, the GUs its plan says it serves.

Own geometry only — json, pyproj, numpy and plain text parsing; none of gcs's coverage,
radio, review or mission-reading code: the site's GUs are read from the written
``site.geojson``, projected with our own azimuthal-equidistant frame on the manifest's home,
the tails' hover positions are the ``NAV_LOITER_TIME`` (command 19) rows of their
``.waypoints`` files, and d_jm is eq. (10) solved for d from the manifest's radio
parameters.  A GU is served iff some tail loiter is within d_jm (slant) of it.

Plans are made in-process through the public API (``gcs.cli.main``), writing their files;
the test reads only those files.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from pyproj import Transformer

from gcs.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper_site.geojson"
LOITER_TIME = 19          # MAV_CMD_NAV_LOITER_TIME in the QGC WPL 110 text
# Issue 11's acceptance set: the default plan of every paper scenario 1-20, and k-means and greedy on 1-5.
# (`python bench/sweep_coverage_as_flown.py` runs the same 30 plans and ranks their margins.)
SEEDS = tuple(range(1, 21))
METHOD_SEEDS = tuple(range(1, 6))


def d_jm_m(radio: dict) -> float:
    """Eq. (10) solved for d: the slant distance at which the A2G rate equals R_Th."""
    p_w = 10 ** ((radio["gu_power_dbm"] - 30) / 10)
    noise_w = 10 ** ((radio["noise_dbm_hz"] - 30) / 10) * radio["bandwidth_hz"]
    return math.sqrt(p_w * 10 ** (radio["beta0_db"] / 10)
                     / (noise_w * (2 ** (radio["rate_threshold_bps"] / radio["bandwidth_hz"]) - 1)))


def frame(man: dict) -> Transformer:
    lat, lon = man["home"]["lat"], man["home"]["lon"]
    return Transformer.from_crs("EPSG:4326", f"+proj=aeqd +lat_0={lat} +lon_0={lon} +ellps=WGS84 +units=m",
                                always_xy=True)


def users_m(out: Path, tr: Transformer) -> np.ndarray:
    site = json.loads((out / "site.geojson").read_text())
    pts = [f["geometry"]["coordinates"] for f in site["features"]
           if (f.get("properties") or {}).get("role") == "user"]
    e, n = tr.transform([p[0] for p in pts], [p[1] for p in pts])
    return np.column_stack([e, n])


def loiters_m(path: Path, tr: Transformer) -> np.ndarray:
    """(east, north, alt) of every LOITER_TIME row of a QGC WPL 110 file (relative altitudes)."""
    rows = [line.split("\t") for line in path.read_text().splitlines()[1:] if line.strip()]
    pts = [(float(r[9]), float(r[8]), float(r[10])) for r in rows if int(r[3]) == LOITER_TIME]
    e, n = tr.transform([p[0] for p in pts], [p[1] for p in pts])
    return np.column_stack([e, n, [p[2] for p in pts]])


def served_as_flown(out: Path) -> tuple[int, int, dict]:
    man = json.loads((out / "manifest.json").read_text())
    tr = frame(man)
    users = users_m(out, tr)
    tails = [u for u in man["uavs"] if u["role"] == "tail"]
    st = np.vstack([loiters_m(out / u["file"], tr) for u in tails])
    slant = np.sqrt(((users[:, None, :] - st[None, :, :2]) ** 2).sum(axis=2) + st[None, :, 2] ** 2)
    return int((slant.min(axis=1) <= d_jm_m(man["radio"])).sum()), len(users), man


def plan(tmp: Path, site: Path, *flags: str) -> Path:
    out = tmp / "plan"
    assert main(["plan", "--area", str(site), "--out", str(out), "--quiet", *flags]) == 0
    return out


def scenario(tmp: Path, seed: int) -> Path:
    site = tmp / f"paper-{seed}.geojson"
    assert main(["scenario", "paper", "--users", "40", "--seed", str(seed), "--out", str(site), "--quiet"]) == 0
    return site


def assert_serves_the_threshold(out: Path) -> None:
    served, m, man = served_as_flown(out)
    th = man["coverage"]["threshold"]
    assert served / m >= th, f"{out}: served as flown {served}/{m} = {served / m:.3f} < {th}"
    assert man["coverage"]["covered"] <= served          # never claims more than the files serve


def test_the_default_plan_of_the_paper_site_serves_the_threshold_as_flown(tmp_path):
    assert_serves_the_threshold(plan(tmp_path, PAPER))


@pytest.mark.parametrize("seed", SEEDS)
def test_the_default_plan_of_each_paper_scenario_serves_the_threshold_as_flown(tmp_path, seed):
    assert_serves_the_threshold(plan(tmp_path, scenario(tmp_path, seed)))


@pytest.mark.parametrize("method", ["kmeans", "greedy"])
@pytest.mark.parametrize("seed", METHOD_SEEDS)
def test_kmeans_and_greedy_plans_serve_the_threshold_as_flown(tmp_path, seed, method):
    assert_serves_the_threshold(plan(tmp_path, scenario(tmp_path, seed), "--hp-method", method))


def test_a_threshold_the_swarm_cannot_serve_is_a_clear_refusal(tmp_path, capsys):
    out = tmp_path / "plan"
    code = main(["plan", "--area", str(PAPER), "--out", str(out), "--quiet", "--max-hps", "1"])
    err = capsys.readouterr().err
    assert code == 1 and not out.exists()
    assert "no N <= 1 HPs reaches Υ_Th = 0.9" in err and "served as flown" in err and "\n" not in err.strip()
