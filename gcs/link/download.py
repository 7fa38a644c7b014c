"""Mission download: ask for the lowest missing items (a window of them) until every one is held.

Each item is kept once (duplicates dropped, out-of-order answers kept); a request unanswered
within the retransmission timeout is asked again; ``max_retries`` silent rounds in a row fail
with an UploadError naming the item and what the vehicle did instead.  A vehicle still
receiving an upload DENIES the listing and is asked again for up to ``busy_wait_s``.

PX4 answers only the next item or a repeat of the last one and aborts the download on any other
request ("WPM: REJ. CMD: Req. WP was unexpected"), so a PX4 vehicle is read strictly one item at a
time.  Every download ends with a MISSION_ACK, even of an empty mission (and a cancelling one when
it fails): PX4 stays busy for 5 s after an un-ACKed download, refusing uploads and CLEAR_ALL.
"""

from __future__ import annotations

import time

from ..errors import UploadError
from ..mission.items import Home, MissionItem, from_mavlink
from .connection import Link, m
from .transfer import DOWNLOAD_WINDOW, MISSION, TYPE_NAMES, Progress, VehicleBusy, _Rto, ready_vehicle, result_name


def download_mission(link: Link, sysid: int, *, mission_type: int = MISSION, progress: Progress | None = None,
                     busy_wait_s: float = 10.0) -> list[MissionItem]:
    """Read the vehicle's ``mission_type`` items back (every one, de-duplicated, seq order).

    A vehicle still receiving an upload DENIES the listing; it is asked again for up to
    ``busy_wait_s`` (ArduPilot abandons a silent upload after 8 s).
    """
    busy_until = time.monotonic() + busy_wait_s
    restarts = 0
    while True:
        try:
            return _download(link, sysid, mission_type, progress)
        except VehicleBusy:
            if time.monotonic() >= busy_until:
                raise
            time.sleep(0.25)
        except _Aborted:
            restarts += 1           # PX4 took a late duplicate for an out-of-order request: list again
            if restarts > link.config.max_retries:
                raise


class _Aborted(UploadError):
    """PX4 aborted the download (an error ACK to a request it did not expect)."""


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
                    if info.autopilot_name == "px4" and msg.type == m.MAV_MISSION_ERROR:
                        continue    # PX4 aborting the previous listing on a late duplicate request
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
        try:
            got = _read_items(link, sub, info, sysid, mission_type, count, rto, what, progress)
        except UploadError:
            link.send(m.MAVLink_mission_ack_message(sysid, info.compid, m.MAV_MISSION_OPERATION_CANCELLED,
                                                    mission_type))
            raise
        link.send(m.MAVLink_mission_ack_message(sysid, info.compid, m.MAV_MISSION_ACCEPTED, mission_type))
    return [got[i] for i in range(count)]


def _read_items(link: Link, sub, info, sysid: int, mission_type: int, count: int, rto: _Rto, what: str,
                progress: Progress | None) -> dict[int, MissionItem]:
    """Items 0..count-1: a window of requests (one at a time to PX4), the lowest missing first."""
    cfg = link.config
    got: dict[int, MissionItem] = {}
    out: dict[int, float] = {}          # requested, unanswered seq -> when
    window = 1 if info.autopilot_name == "px4" else DOWNLOAD_WINDOW
    stalls, wrong, low = 0, None, 0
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
                cls = _Aborted if info.autopilot_name == "px4" else UploadError   # PX4 ignores all after an abort
                raise cls(f"sysid {sysid}: {what} download failed at item {low} of {count}: {why} "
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
            cls = _Aborted if info.autopilot_name == "px4" else UploadError
            raise cls(f"sysid {sysid}: the vehicle refused {what} item {next(iter(out), low)} of "
                      f"{count}: {result_name(msg.type)} — read it back again")
    return got


def home_position(link: Link, sysid: int, timeout_s: float | None = None) -> Home | None:
    """The vehicle's home from HOME_POSITION (asked with MAV_CMD_REQUEST_MESSAGE), or None if it has none.

    PX4 keeps no home item: HOME_POSITION is where its home is, and it has none before its first
    position fix (it refuses the request, or stays silent).  ``timeout_s`` bounds the wait
    (default: the LinkConfig's heartbeat timeout).
    """
    cfg = link.config
    info = ready_vehicle(link, sysid)
    end = time.monotonic() + (cfg.heartbeat_timeout_s if timeout_s is None else timeout_s)
    with link.subscribe(sysid, ("HOME_POSITION", "COMMAND_ACK")) as sub:
        confirmation = 0
        while time.monotonic() < end:
            link.send(m.MAVLink_command_long_message(sysid, info.compid, m.MAV_CMD_REQUEST_MESSAGE,
                                                     min(confirmation, 255), m.MAVLINK_MSG_ID_HOME_POSITION,
                                                     0, 0, 0, 0, 0, 0))
            confirmation += 1
            wait_until = min(end, time.monotonic() + cfg.timeout_s)
            while (msg := sub.get(wait_until - time.monotonic())) is not None:
                if msg.get_type() == "HOME_POSITION":
                    return Home(msg.latitude, msg.longitude, msg.altitude / 1000.0)
                if msg.command == m.MAV_CMD_REQUEST_MESSAGE and msg.result not in (m.MAV_RESULT_ACCEPTED,
                                                                                  m.MAV_RESULT_IN_PROGRESS):
                    return None
    return None
