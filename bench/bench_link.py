"""Link benchmarks against sitl_mock on loopback (prints its figures; not a test).

    python bench/bench_link.py            # all three figures (a few minutes)
    python bench/bench_link.py --quick    # smaller runs

1. upload (and read-back) time of a 1,000-item mission over TCP loopback;
2. 50 uploads of a 200-item mission under 30 % loss and 10 % duplication in both directions:
   how many verified, and the time against the same 50 uploads lossless;
3. 20 vehicles uploaded at once (200 items each), all read back and verified.

The mock keeps ArduPilot's timers (re-request after 1 s, give up after 8 s) and the link uses the
default LinkConfig, so the figures are those a user gets.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller runs (10 lossy uploads, 5 vehicles)")
    a = ap.parse_args()
    if a.quick:
        bench_big_mission(1000, 1)
        bench_lossy(10, 5, 200)
        bench_swarm(5, 200)
    else:
        bench_big_mission(1000, 5)
        bench_lossy(50, 10, 200)
        bench_swarm(20, 200)
    return 0


if __name__ == "__main__":
    sys.exit(main())
