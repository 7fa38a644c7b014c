"""Head–tail distance in a mock flight of the paper plan, with and without the formation timing pass.

    python bench/formation_timing.py

Plans examples/paper_site.geojson for ArduPilot and PX4, flies every UAV together on sitl_mock's
kinematics (simulated time, 0.5 s samples) and prints, per autopilot and per tail, the largest 3D
distance to the head while airborne and the share of airborne samples beyond r_ij.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path
from unittest import mock

import numpy as np
from pyproj import Geod

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gcs.flights  # noqa: E402
from gcs.cli import main  # noqa: E402
from gcs.commands._vehicles import read_plan_uavs  # noqa: E402
from gcs.mission.timing import unsynchronised  # noqa: E402
from sitl_mock.testing import fly_in_sim  # noqa: E402

R_IJ_M = 99.4


def measure(out: Path, autopilot: str) -> list[tuple[int, float, float]]:
    ap, uavs = read_plan_uavs(out)
    _t, pos = fly_in_sim([u.mission for u in uavs], ap)
    g, head, rows = Geod(ellps="WGS84"), pos[0], []
    for u, tail in zip(uavs[1:], pos[1:]):
        h = np.asarray(g.inv(head[:, 1], head[:, 0], tail[:, 1], tail[:, 0])[2])
        d = np.hypot(h, head[:, 2] - tail[:, 2])
        air = (head[:, 2] > 0.5) | (tail[:, 2] > 0.5)
        rows.append((u.sysid, float(d[air].max()), float(((d > R_IJ_M) & air).sum() / air.sum())))
    return rows


def main_() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        for synced in (False, True):
            for autopilot in ("ardupilot", "px4"):
                out = Path(tmp) / f"{autopilot}-{synced}"
                patch = (mock.patch.object(gcs.flights, "synchronise", unsynchronised) if not synced
                         else mock.patch.object(gcs.flights, "synchronise", gcs.flights.synchronise))
                with patch:
                    assert main(["plan", "--quiet", "--area", "examples/paper_site.geojson", "--autopilot",
                                 autopilot, "--out", str(out)]) == 0
                for sysid, dmax, share in measure(out, autopilot):
                    print(f"{'timing pass' if synced else 'no timing  '}  {autopilot:<9}  sysid {sysid}  "
                          f"max head–tail {dmax:6.1f} m  beyond r_ij {100 * share:5.1f} % of airborne time")


if __name__ == "__main__":
    main_()
