"""Ctrl-C (a real SIGINT to a `gcs` subprocess) during `upload` and `fly`, and `gcs abort`, against the mock."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from gcs.cli import main
from sitl_mock import FaultConfig
from sitl_mock.storage import MISSION
from sitl_mock.testing import fleet
from test_fly import _fleets, _urls
from test_link_commands import _plan_dir

ROOT = Path(__file__).resolve().parents[1]


def _gcs(*args: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "gcs", *args], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait(cond, timeout_s: float, what: str) -> None:
    end = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        time.sleep(0.05)


def test_ctrl_c_during_upload_reports_what_each_vehicle_now_holds(tmp_path):
    d = _plan_dir(tmp_path, [1], n=80)                       # 84 items
    with fleet(1, faults=FaultConfig(latency_ms=25)) as f:  # ~50 ms a round trip: the upload takes seconds
        v = f.vehicles[0]
        held = lambda: f.call(lambda: len(v.items[MISSION]))  # noqa: E731
        p = _gcs("upload", str(d), "--connect", f.urls[0], "--force", "--quiet")
        try:
            _wait(lambda: held() >= 8, 60, "the upload to be under way")
            p.send_signal(signal.SIGINT)
            out, err = p.communicate(timeout=30)
        finally:
            p.kill()
        time.sleep(0.3)
        now = held()
    assert p.returncode == 130, err
    assert "gcs upload: interrupted" in err
    mt = re.search(r"sysid 1: upload interrupted — partial mission, (\d+)(?: (?:or|to) (\d+))? of 84 items — "
                   "upload again", err)
    assert mt, err
    lo, hi = int(mt.group(1)), int(mt.group(2) or mt.group(1))
    assert lo <= now <= hi < 84 and hi - lo <= 4            # what the vehicle really holds, within the bounds said
    assert "Traceback" not in err


def test_ctrl_c_during_fly_changes_nothing_in_the_air_then_abort_holds_and_lands(tmp_path, capsys):
    d = _plan_dir(tmp_path, [1, 2], n=3)
    with contextlib.ExitStack() as stack:
        fs = _fleets(stack, [1, 2], speedup=4.0, warmup_s=0.0)
        urls = _urls(fs)
        assert main(["upload", str(d)] + urls + ["--quiet", "--force"]) == 0
        vs = {s: f.vehicles[0] for s, f in fs.items()}
        state = lambda s: fs[s].call(lambda v=vs[s]: (v.armed, v.mode, round(v.pose.alt_m, 3), v.pose.vd))  # noqa: E731
        p = _gcs("fly", str(d), *urls)
        try:
            _wait(lambda: all(state(s)[0] and state(s)[2] > 2.0 for s in vs), 60, "both vehicles to climb")
            before = {s: fs[s].call(lambda v=vs[s]: len(v.events)) for s in vs}
            p.send_signal(signal.SIGINT)
            out, err = p.communicate(timeout=30)
        finally:
            p.kill()
        assert p.returncode == 130, err
        assert "stopped following" in err and "Nothing was sent to the vehicles" in err
        assert f"gcs abort {d} --connect" in err and "--action hold|land|rtl" in err
        time.sleep(0.5)
        for s in vs:                                  # still armed, in AUTO, flying its mission
            armed, mode, alt, _ = state(s)
            assert armed and mode == 3 and alt > 2.0   # COPTER_MODE_AUTO
            assert fs[s].call(lambda v=vs[s]: len(v.events)) == before[s]
        # rtl is refused: the manifest does not say every straight line home is clear
        assert main(["abort", str(d)] + urls + ["--action", "rtl"]) == 2
        assert "does not say every straight line home is clear" in capsys.readouterr().err
        assert all(state(s)[1] == 3 for s in vs)
        assert main(["abort", str(d)] + urls) == 0                      # hold (default): BRAKE
        out = capsys.readouterr().out
        assert "sysid 1: ok: holding at" in out and "sysid 2: ok: holding at" in out
        held = {s: state(s) for s in vs}
        time.sleep(0.5)                                                 # 2 s of simulated time
        for s in vs:
            armed, mode, alt, _ = state(s)
            assert armed and mode == 17 and abs(alt - held[s][2]) < 0.05   # COPTER_MODE_BRAKE, holding
        assert main(["abort", str(d)] + urls + ["--action", "land"]) == 0
        assert "landing where it is" in capsys.readouterr().out
        _wait(lambda: not any(state(s)[0] for s in vs), 60, "both vehicles to land")
        assert all(state(s)[2] == 0.0 and state(s)[1] == 9 for s in vs)  # COPTER_MODE_LAND, on the ground
        assert main(["abort", str(d)] + urls) == 0
        assert capsys.readouterr().out.count("disarmed: left alone") == 2


def test_abort_rtl_where_the_manifest_clears_the_way_home_returns_each_vehicle_and_fly_reports_it(tmp_path, capsys):
    import json
    d = _plan_dir(tmp_path, [1, 2], n=6)
    man = json.loads((d / "manifest.json").read_text())
    man["mission"]["return"] = "rtl"                        # `gcs plan` found every straight line home clear
    (d / "manifest.json").write_text(json.dumps(man))
    with contextlib.ExitStack() as stack:
        fs = _fleets(stack, [1, 2], speedup=4.0, warmup_s=0.0)
        urls = _urls(fs)
        assert main(["upload", str(d)] + urls + ["--quiet", "--force"]) == 0
        vs = {s: f.vehicles[0] for s, f in fs.items()}
        codes = []
        fly = threading.Thread(target=lambda: codes.append(main(["fly", str(d), "--timeout-s", "60"] + urls)))
        fly.start()
        try:
            _wait(lambda: all(fs[s].call(lambda v=vs[s]: v.pose.alt_m) > 10.0 for s in vs), 60, "the climb")
            assert main(["abort", str(d)] + urls + ["--action", "rtl"]) == 0
            assert all(fs[s].call(lambda v=vs[s]: v.mode) == 6 for s in vs)      # COPTER_MODE_RTL
        finally:
            fly.join(90)
        homes = {s: fs[s].call(lambda v=vs[s]: (v.armed, v.pose.alt_m, v.pose.lat, v.pose.lon, v.cfg.home))
                 for s in vs}
    assert codes == [1]                                     # landed, but not every HP was reached
    out = capsys.readouterr().out
    assert out.count("ok: returning home") == 2
    for s, (armed, alt, lat, lon, home) in homes.items():
        assert not armed and alt == 0.0 and abs(lat - home[0]) < 3e-5 and abs(lon - home[1]) < 3e-5
        assert re.search(rf"^\s+{s}\s+\w+\s+0/1 .* landed, 1 HP\(s\) not reached$", out, re.M)
