"""Mission upload and download state machines (MAVLink mission protocol, *_INT messages).

Upload follows QGroundControl's PlanManager and MAVSDK's MissionTransfer, and goes further:
MISSION_COUNT is resent until the first request; every MISSION_REQUEST / MISSION_REQUEST_INT is
answered with MISSION_ITEM_INT, even duplicated or out of order; ArduPilot's spurious
INVALID_SEQUENCE (its answer to a duplicated item) is ignored — and, after one of our own
resends, taken as the hint it is (the vehicle already holds that item, so the next one is sent);
the wait before a resend adapts to the measured round trip (TCP's RTO: srtt + 4·rttvar, bounded by
``LinkConfig.min_timeout_s`` .. ``timeout_s``, doubled on each timeout); a transfer fails after
``max_retries`` resends without progress.  A missing final MISSION_ACK is settled by reading the
mission back.  Download asks for the lowest missing item until it holds them all, keeping the
first copy of each.  Every failure is an :class:`~gcs.errors.UploadError` naming the vehicle,
what happened and what it now holds.
"""

from __future__ import annotations

import contextlib
import threading
import time
from typing import Sequence

from ..errors import GcsError, MissionFormatError, UploadError
from ..mission.items import MissionItem, command_name
from .connection import Link, VehicleInfo, m
from .download import download_mission, home_position
from .transfer import (_REQUESTS, FENCE, MISSION, RALLY, TYPE_NAMES, Progress, UploadResult, VehicleBusy, _Rto,
                       ready_vehicle, result_name)

def _check_items(items: Sequence[MissionItem], mission_type: int, sysid: int) -> None:
    for i, it in enumerate(items):
        if it.seq != i or it.mission_type != mission_type:
            raise MissionFormatError(f"sysid {sysid}: item {i} has seq {it.seq} and mission_type {it.mission_type}; "
                              f"a {TYPE_NAMES.get(mission_type, mission_type)} upload needs seq 0..{len(items) - 1} "
                              f"and mission_type {mission_type} (build it with Mission.assemble)")


@contextlib.contextmanager
def _responding(link: Link, sysid: int, fn):
    link.respond(sysid, fn)
    try:
        yield
    finally:
        link.respond(sysid, None)


class _Upload:
    #: most items sent at once after a timeout (ArduPilot only, see _resend_span)
    BURST = 4

    def __init__(self, link: Link, info: VehicleInfo, items: Sequence[MissionItem], mission_type: int,
                 progress: Progress | None, cancel=None) -> None:
        self.link, self.cfg, self.info = link, link.config, info
        self.cancel = cancel
        self.sysid, self.compid = info.sysid, info.compid
        self.items, self.n, self.type = list(items), len(items), mission_type
        self.what = TYPE_NAMES.get(mission_type, f"type {mission_type}")
        self.progress = progress
        self.rto = _Rto(self.cfg.min_timeout_s, self.cfg.timeout_s, link)
        self.highest = -1          # highest seq the vehicle asked for
        self.spec_max = -1         # highest seq sent unasked (after a hint)
        self.last_req = -1         # the last seq the vehicle asked for
        self.cursor = -1           # the item to resend on a timeout
        self.resends = 0
        self.first_sent: dict[int, float] = {}   # seq (-1: the COUNT) -> when it was first sent
        self.sends: dict[int, int] = {}          # seq (-1: the COUNT) -> how often it was sent
        self.resent_last = False
        self.confirms = 0
        self.sent: set[int] = set()
        self.invalid = 0           # INVALID_SEQUENCE answers since the last progress
        self.n_texts = len(link.texts[self.sysid])
        # every item encoded before the transfer: a request is answered with no per-item work but the pack
        self.msgs = [m.MAVLink_mission_item_int_message(
            self.sysid, self.compid, seq, it.frame, it.command, it.current, it.autocontinue, it.param1,
            it.param2, it.param3, it.param4, it.x, it.y, it.z, self.type) for seq, it in enumerate(self.items)]
        self.lock = threading.Lock()     # the reader thread answers requests while run() keeps the books
        self.response_s: list[float] = []

    # -------------------------------------------------------------- sending
    def _send_count(self) -> None:
        self._note(-1)
        self.link.send(m.MAVLink_mission_count_message(self.sysid, self.compid, self.n, self.type))

    def _note(self, key: int) -> None:
        self.first_sent.setdefault(key, time.monotonic())
        self.sends[key] = self.sends.get(key, 0) + 1

    def _sample(self, seq: int, now: float) -> None:
        """RTT sample from a request for ``seq``: it answers item seq-1 (or the COUNT), if that went out once (Karn)."""
        if self.sends.get(seq - 1) == 1:
            self.rto.sample(now - self.first_sent[seq - 1])

    def _send_item(self, seq: int) -> None:
        with self.lock:
            self.sent.add(seq)
            self._note(seq)
            self.link.send(self.msgs[seq])

    def _answer(self, msg) -> None:
        """On the link's reader thread: answer a request of this transfer the moment it is parsed.

        run() still sees the request (its subscription) and keeps the books, but sends nothing more."""
        if (msg.get_type() in _REQUESTS and getattr(msg, "mission_type", MISSION) == self.type
                and 0 <= msg.seq < self.n):
            t_read = self.link.t_read
            try:
                self._send_item(msg.seq)
            except GcsError:
                return           # the link is gone: run() finds out and says so
            msg.gcs_answered = t_read
            self.response_s.append(time.monotonic() - t_read)

    def _resend_span(self) -> range:
        """Items to send on a timeout: the last one asked for and, to ArduPilot, those after it sent unasked.

        ArduPilot stores any item whose seq it awaits, whether it asked for it or not.  After a
        timeout it awaits one of cursor .. spec_max + 1 (our item was lost, or its request was), so
        sending that span — it grows by one item per silent round, at most BURST — gets it going
        whichever packet was lost, without waiting for its own re-request a second later.
        """
        if self.info.autopilot_name != "ardupilot":
            return range(self.cursor, self.cursor + 1)
        hi = min(self.n - 1, max(self.spec_max, self.cursor) + 1, self.cursor + self.BURST - 1)
        self.spec_max = max(self.spec_max, hi)
        return range(self.cursor, hi + 1)

    # -------------------------------------------------------------- messages
    def _texts(self, grace_s: float = 0.3) -> str:
        """The vehicle's latest STATUSTEXT since the transfer began; an autopilot often sends its reason
        just after the refusing MISSION_ACK, so wait up to ``grace_s`` for one."""
        deadline = time.monotonic() + grace_s
        while len(self.link.texts[self.sysid]) <= self.n_texts and time.monotonic() < deadline:
            time.sleep(0.01)
        new = list(self.link.texts[self.sysid])[self.n_texts:]
        return f' (vehicle says: "{new[-1]}")' if new else ""

    def _held(self, upto: int) -> int:
        """Items 0..k-1 the vehicle surely stored: asked past them, each of them sent (k <= upto)."""
        k = 0
        while k < upto and k in self.sent:
            k += 1
        return k

    def _holds(self, upto: int | None = None) -> str:
        if self.type == FENCE or self.info.autopilot_name == "px4":
            return f"the vehicle keeps its previous {self.what}"
        if upto is not None:
            return f"partial {self.what}, {self._held(upto)} of {self.n} items"
        k = self._held(max(self.highest, 0))
        hi = self._held(self.n)         # items sent from 0 on (asked for or ahead): some may have been stored
        maybe = f" or {hi}" if hi == k + 1 else f" to {hi}" if hi > k + 1 else ""
        return f"partial {self.what}, {k}{maybe} of {self.n} items"

    def _fail(self, text: str) -> UploadError:
        return UploadError(f"sysid {self.sysid}: {text}{self._texts()}")

    def _ack_error(self, result: int) -> UploadError:
        name = result_name(result)
        if result == m.MAV_MISSION_DENIED:
            return self._fail(f"the vehicle DENIED the {self.what} upload: another ground station is transferring "
                              "to it — wait until it finishes (or times out) and upload again")
        if result == m.MAV_MISSION_NO_SPACE:
            return self._fail(f"the vehicle has no room for {self.n} {self.what} items ({name}) — "
                              "shorten the mission or raise the vehicle's capacity")
        if result == m.MAV_MISSION_OPERATION_CANCELLED:
            return self._fail(f"the vehicle cancelled the upload (it waited too long for an item) — "
                              f"{self._holds()} — upload again")
        if self.last_req < 0:
            return self._fail(f"the vehicle refused the {self.n}-item {self.what} before asking for any item "
                              f"({name}) — upload again")
        if self.highest >= self.n - 1:
            kept = f" — {self._holds()}" if self.type == FENCE else ""   # ArduPilot validates a fence whole
            return self._fail(f"the vehicle rejected the {self.what} at the end ({name}){kept} — upload again")
        it = self.items[self.last_req]
        return self._fail(f"the vehicle answered item {self.last_req} ({command_name(it.command)}) with {name} — "
                          f"{self._holds(self.last_req)} — fix that item or upload again")

    # -------------------------------------------------------------- state machine
    def run(self) -> UploadResult:
        types = _REQUESTS + ("MISSION_ACK",)
        t0 = time.monotonic()
        stalls, boot_retry = 0, False
        with self.link.subscribe(self.sysid, types) as sub, _responding(self.link, self.sysid, self._answer):
            self._send_count()
            deadline = time.monotonic() + self.rto.value
            while True:
                if self.cancel is not None and self.cancel.is_set():
                    raise UploadInterrupted(f"sysid {self.sysid}: upload interrupted — {self._holds()} — upload again")
                msg = sub.get(min(deadline - time.monotonic(), 0.1) if self.cancel is not None
                              else deadline - time.monotonic())
                now = time.monotonic()
                if msg is None:
                    if now < deadline:
                        continue
                    stalls += 1
                    final = max(self.highest, self.spec_max) >= self.n - 1   # the last item went out
                    if stalls > (self.cfg.final_ack_retries if final else self.cfg.max_retries):
                        done = self._stalled(final, stalls - 1, t0)
                        if done is not None:
                            return done
                        stalls = 0      # the vehicle is still receiving: carry on
                    self.resends += 1
                    self.rto.backoff()
                    if self.last_req < 0:
                        self._send_count()
                    else:
                        for seq in self._resend_span():
                            self._send_item(seq)
                        self.resent_last = True
                    deadline = now + self.rto.value
                    continue
                if getattr(msg, "mission_type", MISSION) != self.type:
                    continue
                if msg.get_type() in _REQUESTS:
                    seq = msg.seq
                    answered = getattr(msg, "gcs_answered", None)
                    if answered is not None:
                        now = answered       # the round trip ends when the request was read
                    if seq >= self.n:
                        raise self._fail(f"the vehicle asked for item {seq} of a {self.n}-item {self.what} — "
                                         f"{self._holds()} — upload again")
                    if seq > self.highest:
                        self._sample(seq, now)
                        self.highest, stalls, self.invalid = seq, 0, 0
                        self.rto.reset()
                        if self.progress:
                            self.progress(seq, self.n)
                    if answered is None:
                        self._send_item(seq)
                    self.last_req = self.cursor = seq
                    self.resent_last = False
                    deadline = now + self.rto.value
                    continue
                result = msg.type
                if result == m.MAV_MISSION_ACCEPTED:
                    if self.last_req < 0 and self.n > 0:
                        continue  # a late ACK of an earlier transfer: nothing was asked for yet
                    if max(self.highest, self.spec_max) < self.n - 1:
                        raise self._fail(f"the vehicle acknowledged the {self.what} after asking for only "
                                         f"{self.highest + 1} of {self.n} items — {self._holds(self.highest + 1)} "
                                         "— upload again")
                    if self.progress:
                        self.progress(self.n, self.n)
                    return UploadResult(self.sysid, self.type, self.n, time.monotonic() - t0, self.resends,
                                        self.info.autopilot_name, response_s=tuple(self.response_s))
                if result == m.MAV_MISSION_INVALID_SEQUENCE:
                    self.invalid += 1      # ArduPilot's answer to an item it already holds: harmless
                    continue
                if result == m.MAV_MISSION_DENIED and self.last_req >= 0:
                    continue   # it took our COUNT: this answers a listing tried meanwhile (_stalled)
                if result == m.MAV_MISSION_NO_SPACE and self.last_req < 0 and not boot_retry:
                    info = self.link.vehicles.get(self.sysid)
                    if info is not None and info.booting:
                        boot_retry = True
                        self.link.wait_heartbeat(self.sysid, self.cfg.boot_wait_s, ready=True)
                        self._send_count()
                        deadline = time.monotonic() + self.rto.value
                        continue
                raise self._ack_error(result)

    def _stalled(self, final: bool, tries: int, t0: float) -> UploadResult | None:
        if self.last_req < 0:
            raise UploadError(self.link.no_answer(
                self.sysid, f"no MISSION_REQUEST after {tries + 1} MISSION_COUNT ({self.n}-item {self.what} upload)"))
        if not final:
            why = (f"; it answers item {self.last_req} with INVALID_SEQUENCE but asks for no other"
                   if self.invalid else "")
            raise self._fail(f"upload stalled: no progress past item {self.highest} after {tries} resends{why} — "
                             f"{self._holds()} — upload again")
        warning = f"no final MISSION_ACK after {tries} resends of the last item"
        if not self.cfg.confirm_by_download:
            raise self._fail(f"{warning} — read the {self.what} back to check it, or upload again")
        try:
            back = download_mission(self.link, self.sysid, mission_type=self.type, busy_wait_s=0.0)
        except VehicleBusy:
            self.confirms += 1   # it refuses to list: it is still receiving our upload
            if self.confirms <= self.cfg.max_retries:
                return None
            raise self._fail(f"{warning}, and the vehicle still refuses to list its {self.what} — upload again")
        except UploadError as exc:
            raise self._fail(f"{warning}, and reading it back failed: {exc}") from None
        from .verify import verify_mission
        report = verify_mission(self.items, back, self.info.autopilot_name)
        if not report.ok:
            raise self._fail(f"{warning}; the read-back differs: {report.summary()} — upload again")
        return UploadResult(self.sysid, self.type, self.n, time.monotonic() - t0, self.resends,
                            self.info.autopilot_name, (f"{warning}; the read-back confirms all {self.n} items",))


class UploadInterrupted(UploadError):
    """The upload was cancelled (Ctrl-C); the message says what the vehicle now holds."""


def upload_mission(link: Link, sysid: int, items: Sequence[MissionItem], *, mission_type: int = MISSION,
                   progress: Progress | None = None, cancel=None) -> UploadResult:
    """Upload ``items`` (seq 0..n-1; for ArduPilot item 0 is home) to vehicle ``sysid``.

    ``progress(done, total)`` is called as the vehicle asks for items.  Raises UploadError
    (naming the vehicle and what it now holds) or LinkError (no vehicle); once the threading.Event
    ``cancel`` is set, UploadInterrupted saying what the vehicle holds.
    """
    items = list(items)
    _check_items(items, mission_type, sysid)
    return _Upload(link, ready_vehicle(link, sysid), items, mission_type, progress, cancel).run()


__all__ = ["FENCE", "MISSION", "RALLY", "UploadResult", "download_mission", "home_position", "upload_mission"]
