"""``gcs upload DIR --connect URL …``: upload each UAV's mission, read it back, verify it, print a table."""

from __future__ import annotations

import sys
import threading
import time

from ..errors import GcsError, UploadError
from ..link import FENCE, RALLY, download_mission, upload_mission, verify_mission
from ..link.mission_protocol import UploadInterrupted
from ._vehicles import (ProgressBars, add_link_flags, add_sortie_flag, check_autopilots, fold_notes, link_config,
                        links_given, open_links,
                        read_plan_uavs)


def add_parser(sub) -> None:
    p = sub.add_parser("upload", help="upload a plan to its vehicles, read it back and verify it",
                       description="Upload uav<sysid>.waypoints of a plan directory to the vehicle with that "
                                   "sysid (all at once), then the geofence and rally points of its .plan, read "
                                   "every mission, fence and rally list back and compare every field. Exit 0 "
                                   "only if every vehicle holds exactly its mission (fields the autopilot is "
                                   "known to rewrite are accepted and listed).")
    p.add_argument("dir", metavar="DIR", help="a folder written by gcs plan --out DIR")
    p.add_argument("--force", action="store_true",
                   help="upload even if gcs review DIR fails (not recommended: fix the plan instead)")
    p.add_argument("--set-params", action="store_true",
                   help="set the vehicle parameters the plan needs (then read them back) instead of refusing "
                        "before anything is sent; the fence's own parameters are always set with the fence")
    add_link_flags(p)
    add_sortie_flag(p, "upload")
    p.set_defaults(func=run)


def rewrite_summary(rewrites) -> str:
    """'home (item 0); NAV_WAYPOINT param2 ×8 (ArduPilot: not stored); …' — the rewrites grouped, in a fixed
    order (home, take-off, then by command and field) so that vehicles with the same rewrites print one line
    whatever the order of their items."""
    groups: dict[tuple[str, str], list] = {}
    for d in rewrites:
        groups.setdefault(("home", "") if d.field == "home" else (f"{d.command} {d.field}", d.why), []).append(d)
    parts = []
    for (what, why), ds in sorted(groups.items(), key=lambda g: (g[0][0] != "home",
                                                                  not g[0][0].startswith("NAV_TAKEOFF"), g[0])):
        if what == "home":
            parts.append("item 0 is its home")
            continue
        parts.append(f"{what}{f' ×{len(ds)}' if len(ds) > 1 else ''}{f' ({why})' if why else ''}")
    return "; ".join(parts)


def upload_one(link, uav, bars: ProgressBars, cancel: threading.Event | None = None, manifest: dict | None = None
               ) -> dict:
    """Upload, read back and verify one UAV; a row of the table (never raises a GcsError)."""
    row = {"sysid": uav.sysid, "role": uav.role, "url": link.url, "items": len(uav.mission.items),
           "upload_s": None, "status": "", "ok": False, "notes": []}
    items = uav.mission.items
    t0 = time.monotonic()
    try:
        res = upload_mission(link, uav.sysid, items, cancel=cancel,
                             progress=lambda done, total: bars.update(uav.sysid, done, total, "uploading"))
        row["upload_s"] = time.monotonic() - t0
        row["notes"] = list(dict.fromkeys(res.warnings))
        upload_error = None
    except UploadInterrupted as exc:
        row["status"] = str(exc)
        return row
    except UploadError as exc:
        upload_error = str(exc)
    except GcsError as exc:
        row["status"] = str(exc)
        bars.update(uav.sysid, 0, len(items), "failed", force=True)
        return row
    bars.update(uav.sysid, len(items), len(items), "reading back", force=True)
    if cancel is not None and cancel.is_set():
        row["status"] = (f"sysid {uav.sysid}: interrupted after the upload, before the read-back — it holds the "
                         f"{len(items)}-item mission, not verified: upload again (or gcs download to check)")
        return row
    try:
        back = download_mission(link, uav.sysid)
    except GcsError as exc:
        row["status"] = upload_error or f"sysid {uav.sysid}: read-back failed: {exc}"
        bars.update(uav.sysid, 0, len(items), "failed", force=True)
        return row
    report = verify_mission(items, back, link.vehicles[uav.sysid].autopilot_name,
                            alt_tolerance_m=link.config.alt_tolerance_m)
    row["ok"] = report.ok
    row["status"] = f"sysid {uav.sysid}: {report.summary()}"
    if upload_error and not report.ok:
        row["status"] = f"{row['status']} ({upload_error.removeprefix(f'sysid {uav.sysid}: ')})"
    if report.rewrites:
        row["rewrites"] = rewrite_summary(report.rewrites)
    if report.ok:
        extra = _upload_fence_rally(link, uav, manifest or {})
        if extra.startswith("FAILED"):
            row["ok"], row["status"] = False, f"sysid {uav.sysid}: {extra.removeprefix('FAILED: ')}"
        elif extra:
            row["status"] += f"; {extra}"
    bars.update(uav.sysid, len(back), len(items), "verified" if row["ok"] else "FAILED", force=True)
    return row


def _upload_fence_rally(link, uav, manifest: dict) -> str:
    """Upload the UAV's geofence and rally points, read each back and verify it, then set the parameters that
    make the vehicle enforce the fence (:func:`~gcs.commands._params.set_fence_params`): 'fence 33 and rally 1
    items verified; set FENCE_ENABLE 0 -> 1, …', '' when it has none, or 'FAILED: …' naming what the vehicle
    refused or holds."""
    from ._params import set_fence_params
    done, fence_set = [], []
    autopilot = link.vehicles[uav.sysid].autopilot_name
    for kind, what, items in ((FENCE, "fence", uav.mission.fence), (RALLY, "rally", uav.mission.rally)):
        if not items:
            continue
        try:
            upload_mission(link, uav.sysid, items, mission_type=kind)
            back = download_mission(link, uav.sysid, mission_type=kind)
        except GcsError as exc:
            return f"FAILED: {what}: {str(exc).removeprefix(f'sysid {uav.sysid}: ')}"
        report = verify_mission(items, back, autopilot, alt_tolerance_m=link.config.alt_tolerance_m)
        if not report.ok:
            return f"FAILED: {what}: {report.summary()}"
        done.append(f"{what} {len(items)}")
        if kind == FENCE:
            try:
                fence_set = set_fence_params(link, uav, manifest)
            except GcsError as exc:
                return (f"FAILED: fence parameters: {str(exc).removeprefix(f'sysid {uav.sysid}: ')} — the fence is "
                        "on board but not enforced as planned")
    text = f"{' and '.join(done)} items verified" if done else ""
    return text + (f"; set {', '.join(fence_set)} (read back)" if fence_set else "")


def run(args) -> int:
    from ..review import refuse_if_failed

    links_given(args)                       # before the review: a missing --connect is bad input (exit 2)
    if args.force:
        print("warning: --force: uploading without the review gate", file=sys.stderr)
    else:
        refuse_if_failed(args.dir, sortie=args.sortie)   # SafetyError naming the failed checks
    from ._params import check_params
    from .fly import _manifest
    autopilot, uavs = read_plan_uavs(args.dir, args.sortie)
    manifest = _manifest(args.dir, args.sortie)
    cfg = link_config(args)
    by_sysid, links = open_links(args, [u.sysid for u in uavs], cfg)
    try:
        check_autopilots(autopilot, uavs, by_sysid)
        check_params(manifest, uavs, by_sysid, set_them=args.set_params, say=None if args.quiet else print,
                     fence=False)          # the fence's own parameters are set with the fence
    except GcsError:
        for lk in links:
            lk.close()
        raise
    bars = ProgressBars([u.sysid for u in uavs], args.quiet)
    rows: dict[int, dict] = {}
    cancel = threading.Event()
    finished = {u.sysid: threading.Event() for u in uavs}
    try:
        def work(u):
            try:
                rows[u.sysid] = upload_one(by_sysid[u.sysid], u, bars, cancel, manifest)
            finally:
                finished[u.sysid].set()
        threads = [threading.Thread(target=work, args=(u,), name=f"upload {u.sysid}", daemon=True) for u in uavs]
        for t in threads:
            t.start()
        try:
            # wait on events, not Thread.join: a join interrupted by Ctrl-C can leave the thread looking dead
            while not all(e.wait(0.1) for e in finished.values()):
                pass
        except KeyboardInterrupt:
            cancel.set()
            return _interrupted(uavs, rows, finished, bars)
    finally:
        bars.close()
        for lk in links:
            lk.close()
    print(f"{'sysid':>5}  {'role':<4}  {'items':>5}  {'upload':>7}  {'link':<24}  result")
    for u in uavs:
        r = rows[u.sysid]
        up = f"{r['upload_s']:.2f} s" if r["upload_s"] is not None else "-"
        print(f"{u.sysid:>5}  {u.role:<4}  {r['items']:>5}  {up:>7}  {r['url']:<24}  "
              f"{'ok' if r['ok'] else 'FAILED'}: {r['status'].removeprefix(f'sysid {u.sysid}: ')}")
    notes = [(u.sysid, f"note: {note}") for u in uavs for note in rows[u.sysid]["notes"]]
    if not args.quiet:
        notes += [(u.sysid, f"kept as {autopilot} stores them: {rows[u.sysid]['rewrites']}")
                  for u in uavs if rows[u.sysid]["ok"] and rows[u.sysid].get("rewrites")]
    for line in fold_notes(notes, len(uavs)):
        print(line)
    failed = [rows[u.sysid]["status"] for u in uavs if not rows[u.sysid]["ok"]]
    for text in failed:
        print(f"gcs: error: {text}", file=sys.stderr, flush=True)
    return 1 if failed else 0


def _interrupted(uavs, rows: dict, finished: dict, bars: ProgressBars) -> int:
    """Ctrl-C: let each upload stop where it is, then say per vehicle what it now holds (exit 130)."""
    end = time.monotonic() + 5.0
    for e in finished.values():
        e.wait(max(0.0, end - time.monotonic()))
    print("gcs upload: interrupted — what each vehicle now holds:", file=sys.stderr)
    for u in uavs:
        r = rows.get(u.sysid)
        if r is None:
            done, total, note = bars.state.get(u.sysid, (0, 0, ""))
            text = f"sysid {u.sysid}: still {note or 'busy'} ({done}/{total}) when interrupted — upload again"
        elif r["ok"]:
            text = f"sysid {u.sysid}: complete mission, verified"
        else:
            text = r["status"]
        print(f"  {text}", file=sys.stderr)
    sys.stderr.flush()
    return 130
