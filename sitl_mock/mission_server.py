"""The vehicle side of the MAVLink mission protocol, as ArduPilot's MissionItemProtocol does it.

One :class:`MissionServer` per mission type (mission, fence, rally).  Upload: MISSION_COUNT
starts a transfer (DENIED to any other ground station while it lasts, NO_SPACE above the
capacity or while the vehicle boots); the vehicle asks for each item with MISSION_REQUEST
(ArduPilot) or MISSION_REQUEST_INT (PX4), asks again every second, answers an item of the wrong
sequence with INVALID_SEQUENCE and gives up with OPERATION_CANCELLED after 8 s without an
item.  ArduPilot stores mission and rally items as they arrive (an interrupted upload leaves a
partial mission); fence points and PX4 missions are committed at the end.  Download:
MISSION_REQUEST_LIST → MISSION_COUNT, MISSION_REQUEST(_INT) → MISSION_ITEM(_INT); item 0 of an
ArduPilot mission is home.  A :class:`~sitl_mock.faults.FailMode` bends any step on demand.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

from .dialect import mavlink2 as m
from .faults import FailMode as F
from .px4 import Px4Download, download_frame
from .storage import FENCE, MISSION, RALLY, Item, ardupilot_fence_valid, store_item


@dataclass
class FailState:
    """The failure mode of a vehicle and its one-shot flags (shared by its mission types)."""

    mode: F = F.FailNone
    ack_result: int = m.MAV_MISSION_ERROR
    first_request_list: bool = True
    first_request1: bool = True
    first_count: bool = True


@dataclass
class _Transfer:
    chan: object
    dest: tuple[int, int]
    request_i: int
    request_last: int
    t_receive: float
    t_request: float
    buffer: list = field(default_factory=list)


class MissionServer:
    """Mission protocol of one mission type on one vehicle (``vehicle`` gives storage and I/O)."""

    def __init__(self, vehicle, mission_type: int) -> None:
        self.v = vehicle
        self.type = mission_type
        self.rx: _Transfer | None = None
        self.tx: Px4Download | None = None     # PX4: the download in progress (until ACKed or timed out)

    # ----------------------------------------------------------------- helpers
    @property
    def fail(self) -> F:
        return self.v.fail.mode

    @property
    def _atomic(self) -> bool:
        """Fence points and PX4 missions are committed only when the transfer completes."""
        return self.type == FENCE or self.v.autopilot == "px4"

    def _ack(self, chan, msg_or_dest, result: int) -> None:
        sysid, compid = (msg_or_dest if isinstance(msg_or_dest, tuple)
                         else (msg_or_dest.get_srcSystem(), msg_or_dest.get_srcComponent()))
        self.v.send(chan, m.MAVLink_mission_ack_message(sysid, compid, result, self.type))

    @property
    def _px4(self) -> bool:
        return self.v.autopilot == "px4"

    def busy(self, now: float) -> bool:
        """PX4: a download not yet ACKed keeps the vehicle busy for ``Timing.busy_s`` after its last request."""
        return self.tx is not None and now - self.tx.t_last < self.v.timing.busy_s

    def _end(self) -> None:
        self.rx = None
        self.v.mark_dirty()

    # ----------------------------------------------------------------- upload
    def handle_count(self, msg, chan, now: float) -> None:
        """MISSION_COUNT: start (or restart) an upload of ``msg.count`` items."""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if self.v.booting(now):
            self._ack(chan, msg, m.MAV_MISSION_NO_SPACE)
            return
        if self._px4 and self.busy(now):
            return          # "WPM: IGN MISSION_COUNT: Busy": a download is still waiting for its ACK
        self.tx = None
        if self.rx is not None and src != self.rx.dest:
            self._ack(chan, msg, m.MAV_MISSION_DENIED)
            return
        self.rx = None
        cap = self.v.max_items(self.type)
        if msg.count > cap:
            self._ack(chan, msg, m.MAV_MISSION_NO_SPACE)
            self.v.statustext(chan, m.MAV_SEVERITY_WARNING, f"Only {cap} items are supported")
            return
        if not self._atomic:
            del self.v.items[self.type][msg.count:]
            self.v.mark_dirty()
        if msg.count == 0:
            if self._atomic:
                self.v.items[self.type] = []
            self.v.mission_changed(self.type)
            self._ack(chan, msg, m.MAV_MISSION_ACCEPTED)
            self._end()
            return
        if self.fail == F.FailWriteMissionCountNoResponse:
            return
        if self.fail == F.FailWriteMissionCountFirstResponse and self.v.fail.first_count:
            self.v.fail.first_count = False
            return
        self.v.fail.first_count = True
        buffer = list(self.v.items[self.type]) if self._atomic else []
        self.rx = _Transfer(chan, src, 0, msg.count - 1, now, now, buffer[:msg.count])
        self._request(now)

    def _request(self, now: float) -> None:
        rx = self.rx
        seq = rx.request_i
        rx.t_request = now
        if self.fail == F.FailWriteRequest1NoResponse and seq == 1:
            return
        if ((self.fail == F.FailWriteRequest0IncorrectSequence and seq == 0)
                or (self.fail == F.FailWriteRequest1IncorrectSequence and seq == 1)):
            seq += 1
        if ((self.fail == F.FailWriteRequest0ErrorAck and seq == 0)
                or (self.fail == F.FailWriteRequest1ErrorAck and seq == 1)):
            self._ack(rx.chan, rx.dest, self.v.fail.ack_result)
            self._end()
            return
        cls = m.MAVLink_mission_request_int_message if self.v.autopilot == "px4" else m.MAVLink_mission_request_message
        self.v.send(rx.chan, cls(rx.dest[0], rx.dest[1], seq, self.type))

    def handle_item(self, msg, chan, now: float) -> None:
        """MISSION_ITEM_INT (or the float MISSION_ITEM, converted as ArduPilot does)."""
        rx = self.rx
        if rx is None:
            return  # ArduPilot ignores items outside a transfer (no link to answer on)
        if msg.seq != rx.request_i:
            self._ack(chan, msg, m.MAV_MISSION_INVALID_SEQUENCE)
            return
        if (msg.get_srcSystem(), msg.get_srcComponent()) != rx.dest:
            self._ack(chan, msg, m.MAV_MISSION_DENIED)
            return
        item = Item.from_msg(msg)
        if msg.get_type() == "MISSION_ITEM":
            item = replace(item, x=int(msg.x * 1e7), y=int(msg.y * 1e7))
        result, stored = store_item(self.v.autopilot, item)
        if result == m.MAV_MISSION_ACCEPTED and item.command == m.MAV_CMD_DO_JUMP and self.type == MISSION:
            target = int(item.param1)
            if target == 0 or (target >= len(self.v.items[MISSION]) and target > rx.request_last):
                result = m.MAV_MISSION_ERROR
        if result != m.MAV_MISSION_ACCEPTED:
            self._ack(chan, msg, result)
            self._end()
            return
        target = rx.buffer if self._atomic else self.v.items[self.type]
        if msg.seq < len(target):
            target[msg.seq] = stored
        else:
            target.append(stored)
        if not self._atomic:
            self.v.mark_dirty()
        rx.t_receive = now
        rx.request_i += 1
        if rx.request_i > rx.request_last:
            self._complete(msg, chan)
        elif self.fail == F.FailWriteFinalAckMissingRequests and rx.request_i == 3:
            self._ack(chan, msg, m.MAV_MISSION_ACCEPTED)
            self._end()
        else:
            self._request(now)

    def _complete(self, msg, chan) -> None:
        if self.type == FENCE and self.v.autopilot != "px4" and not ardupilot_fence_valid(
                self.rx.buffer[: self.rx.request_last + 1]):
            self.v.statustext(chan, m.MAV_SEVERITY_WARNING, "Fence validation failed")
            self._ack(chan, msg, m.MAV_MISSION_ERROR)     # the whole upload refused, the old fence kept
            self._end()
            return
        if self._atomic:
            self.v.items[self.type] = self.rx.buffer[: self.rx.request_last + 1]
        self.v.mission_changed(self.type)
        if self.type == MISSION:
            self.v.statustext(chan, m.MAV_SEVERITY_INFO, "Flight plan received")
        if self.fail == F.FailWriteFinalAckErrorAck:
            self._ack(chan, msg, self.v.fail.ack_result)
        elif self.fail != F.FailWriteFinalAckNoResponse:
            self._ack(chan, msg, m.MAV_MISSION_ACCEPTED)
        self._end()

    def tick(self, now: float) -> None:
        """Re-request the awaited item every ``rerequest_s``; cancel after ``upload_timeout_s``."""
        if self.tx is not None and not self.busy(now):
            self.tx = None          # PX4 gives up waiting for the download's ACK
        rx = self.rx
        if rx is None:
            return
        if now - rx.t_receive > self.v.timing.upload_timeout_s:
            name = {MISSION: "Mission", FENCE: "Fence", RALLY: "Rally"}[self.type]
            self.v.statustext(rx.chan, m.MAV_SEVERITY_WARNING, f"{name} upload timeout")
            self._ack(rx.chan, rx.dest, m.MAV_MISSION_OPERATION_CANCELLED)
            self._end()
        elif now - rx.t_request > self.v.timing.rerequest_s:
            self._request(now)

    # ----------------------------------------------------------------- download
    def handle_request_list(self, msg, chan, now: float | None = None) -> None:
        """MISSION_REQUEST_LIST: answer MISSION_COUNT (DENIED during an upload); PX4 (re)starts a download."""
        if self.rx is not None:
            self._ack(chan, msg, m.MAV_MISSION_DENIED)
            return
        if self._px4:
            src = (msg.get_srcSystem(), msg.get_srcComponent())
            now = time.monotonic() if now is None else now
            if self.busy(now) and self.tx.dest != src:
                return
            self.tx = Px4Download(chan, src, len(self.v.items[self.type]), 0, now)
        fs = self.v.fail
        fs.first_request1 = True
        if self.fail == F.FailReadRequestListNoResponse:
            return
        if self.fail == F.FailReadRequestListFirstResponse and fs.first_request_list:
            fs.first_request_list = False
            return
        fs.first_request_list = True
        self.v.send(chan, m.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                          len(self.v.items[self.type]), self.type))

    def handle_request(self, msg, chan) -> None:
        """MISSION_REQUEST_INT (or MISSION_REQUEST): send the stored item ``msg.seq``."""
        if self.rx is not None:
            self._ack(chan, msg, m.MAV_MISSION_DENIED)
            return
        seq, fail, fs = msg.seq, self.fail, self.v.fail
        if self._px4 and not self._px4_request_ok(msg, chan):
            return
        if (fail == F.FailReadRequest0NoResponse and seq == 0) or (fail == F.FailReadRequest1NoResponse and seq == 1):
            return
        if fail == F.FailReadRequest1FirstResponse and seq == 1 and fs.first_request1:
            fs.first_request1 = False
            return
        label = seq
        if ((fail == F.FailReadRequest0IncorrectSequence and seq == 0)
                or (fail == F.FailReadRequest1IncorrectSequence and seq == 1)):
            label = seq + 1
        if (fail == F.FailReadRequest0ErrorAck and label == 0) or (fail == F.FailReadRequest1ErrorAck and label == 1):
            self._ack(chan, msg, fs.ack_result)
            return
        items = self.v.items[self.type]
        ardu_mission = self.type == MISSION and self.v.autopilot != "px4"
        if seq >= len(items) and not (ardu_mission and seq == 0):
            if ardu_mission:  # "try to educate the GCS on the actual size of the mission"
                self.v.send(chan, m.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                                  len(items), MISSION))
                self._ack(chan, msg, m.MAV_MISSION_ERROR)
            else:
                self._ack(chan, msg, m.MAV_MISSION_INVALID_SEQUENCE)
            return
        src = label if label < len(items) else seq
        it = self.v.home_item() if (ardu_mission and src == 0) else items[src]
        cur = 1 if (self.type == MISSION and src == self.v.current_seq) else 0
        it = replace(it, seq=label, current=cur, mission_type=self.type)
        if self._px4:
            it = replace(it, frame=download_frame(it.frame, msg.get_type() == "MISSION_REQUEST_INT"))
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if msg.get_type() == "MISSION_REQUEST":
            out = m.MAVLink_mission_item_message(sysid, compid, it.seq, it.frame, it.command, it.current,
                                                 it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                                                 it.x * 1e-7, it.y * 1e-7, it.z, it.mission_type)
        else:
            out = m.MAVLink_mission_item_int_message(sysid, compid, it.seq, it.frame, it.command, it.current,
                                                     it.autocontinue, it.param1, it.param2, it.param3,
                                                     it.param4, it.x, it.y, it.z, it.mission_type)
        self.v.send(chan, out)

    def _px4_request_ok(self, msg, chan) -> bool:
        """PX4's strict download: only the next seq or a repeat of the last; anything else aborts it."""
        tx, now = self.tx, time.monotonic()
        if tx is None or (msg.get_srcSystem(), msg.get_srcComponent()) != tx.dest:
            return False            # no download in progress: PX4 ignores the request
        if not (tx.accepts(msg.seq) and msg.seq < tx.count):
            self.tx = None          # "WPM: REJ. CMD: Req. WP was unexpected"
            self._ack(chan, msg, m.MAV_MISSION_ERROR)
            return False
        tx.next_seq, tx.t_last = max(tx.next_seq, msg.seq + 1), now
        return True

    def handle_ack(self, msg) -> None:
        """MISSION_ACK from the ground station: it ends a PX4 download."""
        if self.tx is not None and (msg.get_srcSystem(), msg.get_srcComponent()) == self.tx.dest:
            self.tx = None

    def handle_clear_all(self, msg, chan) -> bool | None:
        """MISSION_CLEAR_ALL for this type; False (ACK an error) if it cannot be cleared now, None (PX4 busy:
        ignored, "WPM: IGN CLEAR CMD: Busy")."""
        if self._px4 and self.busy(time.monotonic()):
            return None
        if self.rx is not None or not self.v.can_clear(self.type):
            return False
        self.v.items[self.type] = []
        self.v.mission_changed(self.type)
        self.v.mark_dirty()
        return True
