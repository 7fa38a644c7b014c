"""Link benchmarks against sitl_mock on loopback (prints its figures; not a test).

    python bench/bench_link.py            # all three figures (a few minutes)
    python bench/bench_link.py --quick    # smaller runs

1. upload (and read-back) time of a 1,000-item mission over TCP loopback;
2. 50 uploads of a 200-item mission under 30 % loss and 10 % duplication in both directions:
   how many verified, and the time against the same 50 uploads lossless;
3. 20 vehicles uploaded at once (200 items each), all read back and verified;
4. upload speed (``--speed``): a 600-item mission uploaded 3 times by gcs and by MAVSDK 4.1's
   ``mission_raw`` against the same mock vehicle, with and without a vehicle's pace (its main loop
   at 400 Hz, as ArduCopter's, and a processing delay): the upload time, the response latency
   the vehicle sees (its MISSION_REQUEST written → the item read) and gcs's own latency (the
   request read off the socket → the item written), each as median / p90 / p99 / max.

The mock keeps ArduPilot's timers (re-request after 1 s, give up after 8 s) and the link uses the
default LinkConfig, so the figures are those a user gets.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import subprocess
import tempfile
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs.config import LinkConfig  # noqa: E402
from gcs.link import connect, download_mission, upload_mission, verify_mission  # noqa: E402
from sitl_mock import FaultConfig, Timing  # noqa: E402
from sitl_mock.testing import fleet, sample_mission  # noqa: E402

ARDUPILOT_TIMING = Timing()        # 1 s re-request, 8 s upload timeout


def upload_and_verify(link, sysid, mission) -> tuple[float, float, bool, int]:
    """(upload s, read-back s, verified, resends) of one upload."""
    t0 = time.perf_counter()
    res = upload_mission(link, sysid, mission.items)
    t1 = time.perf_counter()
    back = download_mission(link, sysid)
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1, verify_mission(mission.items, back, "ardupilot").ok, res.resends


def bench_big_mission(n_items: int, repeats: int) -> None:
    mission = sample_mission(n_items - 4)
    with fleet(max_items=n_items + 100, timing=ARDUPILOT_TIMING) as f, connect(f.urls[0], config=LinkConfig()) as lk:
        runs = [upload_and_verify(lk, 1, mission) for _ in range(repeats)]
    up = statistics.median(r[0] for r in runs)
    down = statistics.median(r[1] for r in runs)
    print(f"[1] {len(mission.items)}-item mission over TCP loopback: upload {up:.3f} s "
          f"({len(mission.items) / up:,.0f} items/s), read-back {down:.3f} s, verified {sum(r[2] for r in runs)}"
          f"/{repeats} (median of {repeats})")


def _many_uploads(total: int, vehicles: int, n_items: int, faults: FaultConfig) -> tuple[float, list]:
    mission = sample_mission(n_items - 4)
    results: list = []
    lock = threading.Lock()
    with fleet(vehicles, faults=faults, timing=ARDUPILOT_TIMING) as f:
        links = [connect(u, config=LinkConfig()) for u in f.urls]

        def worker(i: int) -> None:
            for _ in range(total // vehicles):
                try:
                    r = upload_and_verify(links[i], i + 1, mission)
                except Exception as exc:  # noqa: BLE001 — a failed upload is a figure too
                    r = (float("nan"), float("nan"), False, str(exc))
                with lock:
                    results.append(r)
        t0 = time.perf_counter()
        threads = [threading.Thread(target=worker, args=(i,)) for i in range(vehicles)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        wall = time.perf_counter() - t0
        for lk in links:
            lk.close()
    return wall, results


def bench_lossy(total: int, vehicles: int, n_items: int) -> None:
    lossy = FaultConfig(loss=0.3, duplicate=0.1, seed=1)
    wall0, clean = _many_uploads(total, vehicles, n_items, FaultConfig())
    wall1, noisy = _many_uploads(total, vehicles, n_items, lossy)
    ok0, ok1 = sum(r[2] for r in clean), sum(r[2] for r in noisy)
    up0 = statistics.median(r[0] for r in clean)
    up1 = statistics.median(r[0] for r in noisy if r[2]) if ok1 else float("nan")
    resends = statistics.median(r[3] for r in noisy if r[2]) if ok1 else float("nan")
    print(f"[2] {total} uploads of a {n_items}-item mission ({vehicles} vehicles at a time, each upload read back "
          f"and verified):")
    print(f"    lossless:                        {ok0}/{total} verified, median upload {up0:.3f} s, "
          f"all done in {wall0:.1f} s")
    worst = max(r[0] for r in noisy if r[2]) if ok1 else float("nan")
    down1 = statistics.median(r[1] for r in noisy if r[2]) if ok1 else float("nan")
    print(f"    30 % loss + 10 % duplication:    {ok1}/{total} verified, median upload {up1:.3f} s "
          f"({up1 / up0:.0f}x lossless; slowest {worst:.1f} s; median {resends:.0f} resends), "
          f"median read-back {down1:.2f} s, all done in {wall1:.1f} s")
    for r in noisy:
        if not r[2]:
            print(f"    FAILED: {r[3]}")


def bench_swarm(vehicles: int, n_items: int) -> None:
    wall, results = _many_uploads(vehicles, vehicles, n_items, FaultConfig())
    ok = sum(r[2] for r in results)
    slowest = max(r[0] + r[1] for r in results)
    print(f"[3] {vehicles} vehicles uploaded at once ({n_items} items each): {ok}/{vehicles} verified, "
          f"all uploaded and read back in {wall:.2f} s (slowest vehicle {slowest:.2f} s)")


def _dist_ms(xs) -> str:
    """'median / p90 / p99 / max' of seconds ``xs``, in ms."""
    if not xs:
        return "-"
    q = np.percentile(np.asarray(xs, dtype=float) * 1e3, [50, 90, 99, 100])
    return " / ".join(f"{v:.3f}" for v in q)


@contextlib.contextmanager
def mock_process(n_items: int, pace: dict, stats: dict):
    """``python -m sitl_mock`` in its own process (no GIL shared with the client), one ArduPilot vehicle;
    yields its TCP port; on exit ``stats["waits"]`` holds its request → item waits (s)."""
    with tempfile.TemporaryDirectory() as tmp:
        ports, waits = Path(tmp) / "ports.json", Path(tmp) / "stats.json"
        cmd = [sys.executable, "-m", "sitl_mock", "--vehicles", "1", "--base-port", "0", "--boot-s", "0",
               "--max-items", str(n_items + 100), "--ports-file", str(ports), "--stats-file", str(waits)]
        for key, flag in (("loop_hz", "--loop-hz"), ("processing_ms", "--processing-ms")):
            if key in pace:
                cmd += [flag, str(pace[key])]
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL)
        try:
            end = time.monotonic() + 30
            while not ports.exists():
                if time.monotonic() > end or proc.poll() is not None:
                    raise RuntimeError("sitl_mock did not start")
                time.sleep(0.05)
            yield json.loads(ports.read_text())["vehicles"][0]["port"]
        finally:
            proc.terminate()
            proc.wait(30)
        stats["waits"] = json.loads(waits.read_text())["1"] if waits.exists() else []


def _mavsdk_upload_s(port: int, items, repeats: int) -> list[float] | str:
    """Seconds of ``repeats`` MAVSDK MissionRaw.upload_mission calls (the native 4.x binding), or why not."""
    try:
        import mavsdk
        from mavsdk.plugins.mission_raw import MissionItem as RawItem, MissionRaw, MissionRawResult
    except (ImportError, OSError) as exc:
        return f"MAVSDK not loadable: {exc}"
    mavsdk.log_subscribe(lambda *a: True)
    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"tcpout://127.0.0.1:{port}")
        system = sdk.first_autopilot(5.0)
        if system is None:
            return "MAVSDK found no autopilot"
        mr = MissionRaw(system)
        fields = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3", "param4",
                  "x", "y", "z", "mission_type")
        raw = [RawItem(**{k: getattr(it, k) for k in fields}) for it in items]
        times = []
        for _ in range(repeats):
            done, out = threading.Event(), {}
            t0 = time.perf_counter()
            mr.upload_mission_async(raw, lambda r, *x: (out.update(r=r, t=time.perf_counter()), done.set()))
            if not done.wait(60) or out["r"] != MissionRawResult.SUCCESS:
                return f"MAVSDK upload failed: {out.get('r')}"
            times.append(out["t"] - t0)
        return times
    finally:
        sdk.destroy()
        mavsdk.log_unsubscribe()


def bench_speed(n_items: int, repeats: int) -> None:
    """Section 4 of the module docstring."""
    mission = sample_mission(n_items - 4)
    paces = [("none: answers at once", {}),
             ("main loop 400 Hz (`--loop-hz 400`, ArduCopter's)", {"loop_hz": 400.0}),
             ("400 Hz + 1 ms processing (`--processing-ms 1`)", {"loop_hz": 400.0, "processing_ms": 1.0})]
    print(f"machine: {os.cpu_count()} CPUs, Python {platform.python_version()}; load average before "
          f"{os.getloadavg()[0]:.2f} (1 min)")
    print(f"[4] {len(mission.items)}-item upload over TCP loopback, mock in its own process, {repeats} runs per "
          "client (upload: median, min–max; latencies in ms: median / p90 / p99 / max):\n")
    print("| vehicle pace | client | upload | vehicle-seen wait per item | gcs's own response |")
    print("|---|---|---|---|---|")
    for name, pace in paces:
        gcs_stats, sdk_stats = {}, {}
        with mock_process(n_items, pace, gcs_stats) as port, connect(f"tcp:127.0.0.1:{port}",
                                                                    config=LinkConfig()) as lk:
            runs = [upload_mission(lk, 1, mission.items) for _ in range(repeats)]
        with mock_process(n_items, pace, sdk_stats) as port:
            sdk = _mavsdk_upload_s(port, mission.items, repeats)
        up = [r.elapsed_s for r in runs]
        own = [x for r in runs for x in getattr(r, "response_s", ())]
        print(f"| {name} | gcs | {statistics.median(up):.3f} s ({min(up):.3f}–{max(up):.3f}) | "
              f"{_dist_ms(gcs_stats['waits'])} | {_dist_ms(own)} |")
        if isinstance(sdk, str):
            print(f"| {name} | MAVSDK 4.1 | {sdk} | | |")
        else:
            print(f"| {name} | MAVSDK 4.1 mission_raw | {statistics.median(sdk):.3f} s ({min(sdk):.3f}–{max(sdk):.3f}) | "
                  f"{_dist_ms(sdk_stats['waits'])} | – |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller runs (10 lossy uploads, 5 vehicles)")
    ap.add_argument("--speed", action="store_true", help="only section 4, the upload speed against MAVSDK")
    ap.add_argument("--runs", type=int, default=3, help="section 4: uploads per client and pace (default 3)")
    a = ap.parse_args()
    if a.speed:
        bench_speed(600, a.runs)
        return 0
    if a.quick:
        bench_big_mission(1000, 1)
        bench_lossy(10, 5, 200)
        bench_swarm(5, 200)
    else:
        bench_big_mission(1000, 5)
        bench_lossy(50, 10, 200)
        bench_swarm(20, 200)
        bench_speed(600, a.runs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
