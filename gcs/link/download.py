"""Mission download: ask for the lowest missing items (a window of them) until every one is held.

Each item is kept once (duplicates dropped, out-of-order answers kept); a request unanswered
within the retransmission timeout is asked again; ``max_retries`` silent rounds in a row fail
with an UploadError naming the item and what the vehicle did instead.  A vehicle still
receiving an upload DENIES the listing and is asked again for up to ``busy_wait_s``.
"""

from __future__ import annotations

import time

from ..errors import UploadError
from ..mission.items import MissionItem, from_mavlink
from .connection import Link, m
from .transfer import DOWNLOAD_WINDOW, MISSION, TYPE_NAMES, Progress, VehicleBusy, _Rto, ready_vehicle, result_name


def download_mission(link: Link, sysid: int, *, mission_type: int = MISSION, progress: Progress | None = None,
                     busy_wait_s: float = 10.0) -> list[MissionItem]:
    """Read the vehicle's ``mission_type`` items back (every one, de-duplicated, seq order).

    A vehicle still receiving an upload DENIES the listing; it is asked again for up to
    ``busy_wait_s`` (ArduPilot abandons a silent upload after 8 s).
    """
    busy_until = time.monotonic() + busy_wait_s
    while True:
        try:
            return _download(link, sysid, mission_type, progress)
        except VehicleBusy:
            if time.monotonic() >= busy_until:
                raise
            time.sleep(0.25)


def _download(link: Link, sysid: int, mission_type: int, progress: Progress | None) -> list[MissionItem]:
    cfg = link.config
    info = ready_vehicle(link, sysid)
    what = TYPE_NAMES.get(mission_type, f"type {mission_type}")
    rto = _Rto(cfg.min_timeout_s, cfg.timeout_s, link)
    types = ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ACK")
    with link.subscribe(sysid, types) as sub:
        count, tries = None, 0
        while count is None:
            link.send(m.MAVLink_mission_request_list_message(sysid, info.compid, mission_type))
            t_sent = time.monotonic()
            deadline = t_sent + rto.value
            while count is None:
                msg = sub.get(deadline - time.monotonic())
                if msg is None:
                    break
                if getattr(msg, "mission_type", MISSION) != mission_type:
                    continue
                if msg.get_type() == "MISSION_COUNT":
                    count = msg.count
                    rto.sample(time.monotonic() - t_sent)
                elif msg.get_type() == "MISSION_ACK" and msg.type == m.MAV_MISSION_INVALID_SEQUENCE:
                    continue    # ArduPilot's answer to a stray (duplicated) item of the upload, not to our list
                elif msg.get_type() == "MISSION_ACK" and msg.type != m.MAV_MISSION_ACCEPTED:
                    if msg.type == m.MAV_MISSION_DENIED:
                        raise VehicleBusy(f"sysid {sysid}: the vehicle DENIED listing its {what}: it is receiving "
                                          "an upload (from another ground station?) — try again when it is done")
                    raise UploadError(f"sysid {sysid}: the vehicle refused to list its {what}: "
                                      f"{result_name(msg.type)} — try again")
            if count is None:
                tries += 1
                rto.backoff()
                if tries > cfg.max_retries:
                    raise UploadError(link.no_answer(sysid, f"no MISSION_COUNT after {tries} MISSION_REQUEST_LIST "
                                                            f"({what} download)"))
        got: dict[int, MissionItem] = {}
        out: dict[int, float] = {}          # requested, unanswered seq -> when
        window, stalls, wrong, low = DOWNLOAD_WINDOW, 0, None, 0
        while len(got) < count:
            while low < count and low in got:
                low += 1
            now = time.monotonic()
            for seq in range(low, count):
                if len(out) >= window:
                    break
                if seq not in got and seq not in out:
                    link.send(m.MAVLink_mission_request_int_message(sysid, info.compid, seq, mission_type))
                    out[seq] = now
            msg = sub.get(min(out.values()) + rto.value - time.monotonic())
            if msg is None:                              # the oldest request expired: ask again
                expired = time.monotonic() - rto.value
                out = {k: t for k, t in out.items() if t > expired}
                stalls += 1
                rto.backoff()
                if stalls > cfg.max_retries:
                    why = (f"it answers MISSION_REQUEST_INT {low} with item {wrong}" if wrong is not None
                           else f"no answer to MISSION_REQUEST_INT {low} after {stalls} tries")
                    raise UploadError(f"sysid {sysid}: {what} download failed at item {low} of {count}: {why} "
                                      "— read it back again")
                continue
            if getattr(msg, "mission_type", MISSION) != mission_type:
                continue
            kind = msg.get_type()
            if kind == "MISSION_ITEM_INT" and 0 <= msg.seq < count:
                if list(out) == [low] and msg.seq != low:
                    wrong = msg.seq
                sent = out.pop(msg.seq, None)
                if msg.seq not in got:
                    got[msg.seq] = from_mavlink(msg)
                    if sent is not None and stalls == 0:
                        rto.sample(time.monotonic() - sent)
                    stalls, wrong = 0, None
                    rto.reset()
                    if progress:
                        progress(len(got), count)
            elif kind == "MISSION_ACK" and msg.type != m.MAV_MISSION_ACCEPTED:
                if len(out) > 1:             # which request was refused? ask one at a time to find out
                    window, out = 1, {}
                    continue
                raise UploadError(f"sysid {sysid}: the vehicle refused {what} item {next(iter(out), low)} of "
                                  f"{count}: {result_name(msg.type)} — read it back again")
        link.send(m.MAVLink_mission_ack_message(sysid, info.compid, m.MAV_MISSION_ACCEPTED, mission_type))
    return [got[i] for i in range(count)]
