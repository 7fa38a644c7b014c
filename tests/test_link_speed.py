"""The upload answers each request from the link's reader thread, and the mock can keep a real vehicle's
pace (issue 12, point 3).  Speed itself is measured by bench/bench_link.py --speed, not asserted here."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from gcs.link import connect, download_mission, upload_mission, verify_mission
from sitl_mock.__main__ import build_parser, config_from_args
from sitl_mock.testing import fleet, sample_mission

ROOT = Path(__file__).resolve().parents[1]


def test_every_request_is_answered_from_the_reader_thread_and_timed():
    mission = sample_mission(30)
    with fleet() as f, connect(f.urls[0]) as lk:
        res = upload_mission(lk, 1, mission.items)
        back = download_mission(lk, 1)
        waits = list(f.vehicle(1).item_waits_s)
    assert verify_mission(mission.items, back, "ardupilot").ok
    assert len(res.response_s) >= len(mission.items)                  # one per request (re-requests too)
    assert all(0 <= s < 60 for s in res.response_s)
    assert len(waits) == len(mission.items)                           # the vehicle timed every item it asked for


def test_a_paced_vehicle_handles_each_item_on_its_main_loop_tick_and_the_upload_still_verifies():
    mission = sample_mission(8)                                       # 12 items
    with fleet(loop_hz=25.0, processing_ms=5.0) as f, connect(f.urls[0]) as lk:
        t0 = time.monotonic()
        upload_mission(lk, 1, mission.items)
        took = time.monotonic() - t0
        assert verify_mission(mission.items, download_mission(lk, 1), "ardupilot").ok
    # each of the 12 items (and the COUNT) waits at least the 5 ms processing: a lower bound, never flaky
    assert took >= 13 * 0.005


def test_the_command_line_takes_the_pace_and_writes_the_waits_on_exit(tmp_path):
    a = build_parser().parse_args(["--loop-hz", "400", "--processing-ms", "1.5"])
    vc = config_from_args(a).vehicle
    assert (vc.loop_hz, vc.processing_ms) == (400.0, 1.5)
    ports, stats = tmp_path / "ports.json", tmp_path / "stats.json"
    proc = subprocess.Popen([sys.executable, "-m", "sitl_mock", "--base-port", "0", "--boot-s", "0", "--loop-hz",
                             "400", "--ports-file", str(ports), "--stats-file", str(stats)], cwd=ROOT,
                            stdout=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 60
        while not ports.exists() and time.monotonic() < end and proc.poll() is None:
            time.sleep(0.05)
        url = json.loads(ports.read_text())["vehicles"][0]["url"]
        mission = sample_mission(3)
        with connect(url) as lk:
            upload_mission(lk, 1, mission.items)
    finally:
        proc.terminate()
        proc.wait(60)
    waits = json.loads(stats.read_text())["1"]
    assert len(waits) == len(mission.items) and all(0 <= w < 60 for w in waits)
