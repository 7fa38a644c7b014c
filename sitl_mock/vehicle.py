"""One mock vehicle: HEARTBEAT, BOOT → STANDBY → ACTIVE, mission servers, commands, flight, state file."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

from .dialect import SignatureChecker, mavlink2 as m, signing_now
from .faults import FaultConfig, FailMode
from .flight import MissionFlight, Pose
from .mission_server import FailState, MissionServer
from . import px4
from .storage import FENCE, MISSION, RALLY, Item, home_item, load_state, save_state

#: ArduCopter flight modes (custom_mode) the mock knows
COPTER_MODES = {name: getattr(m, f"COPTER_MODE_{name}") for name in ("STABILIZE", "AUTO", "GUIDED", "LOITER",
                                                                      "RTL", "LAND")}
PX4_AUTO_MISSION = px4.AUTO_MISSION   # main mode AUTO, sub mode MISSION
_TYPES = {MISSION: "mission", FENCE: "fence", RALLY: "rally"}


@dataclass(frozen=True)
class Timing:
    """Protocol timers (wall-clock seconds): ArduPilot re-requests after 1 s, cancels after 8 s."""

    rerequest_s: float = 1.0
    upload_timeout_s: float = 8.0
    heartbeat_s: float = 1.0
    position_s: float = 0.25
    busy_s: float = 5.0          # PX4: a download not ACKed keeps the vehicle busy this long


@dataclass(frozen=True)
class VehicleConfig:
    """Everything one mock vehicle is configured with."""

    sysid: int = 1
    autopilot: str = "ardupilot"
    max_items: int = 650
    max_fence: int = 100
    max_rally: int = 10
    home: tuple[float, float, float] = (-35.363261, 149.165230, 584.0)   # ArduPilot SITL's default (CMAC)
    boot_s: float = 0.0
    speedup: float = 1.0
    signing_key: bytes | None = None
    require_signing: bool = False
    faults: FaultConfig = field(default_factory=FaultConfig)
    fail: FailMode = FailMode.FailNone
    fail_ack: int = m.MAV_MISSION_ERROR
    state_dir: Path | None = None
    timing: Timing = field(default_factory=Timing)
    #: PX4: simulated seconds until home is known (HOME_POSITION); math.inf = never (no GPS fix)
    home_s: float = 1.0


class Vehicle:
    """A mock autopilot; the transport calls :meth:`receive` and :meth:`tick`, and gives it channels."""

    def __init__(self, cfg: VehicleConfig) -> None:
        self.cfg = cfg
        self.sysid, self.autopilot, self.timing = cfg.sysid, cfg.autopilot, cfg.timing
        self.fail = FailState(cfg.fail, cfg.fail_ack)
        self.checker = SignatureChecker(cfg.signing_key, cfg.require_signing) if cfg.signing_key else None
        self._sign_ts = signing_now()
        self.t0 = time.monotonic()
        self.items: dict[int, list[Item]] = {MISSION: [], FENCE: [], RALLY: []}
        if self.autopilot != "px4":
            self.items[MISSION] = [home_item(*self._home_e7())]
        self._state_path = cfg.state_dir / f"vehicle{cfg.sysid}.json" if cfg.state_dir else None
        if self._state_path:
            for t, name in _TYPES.items():
                saved = load_state(self._state_path).get(name)
                if saved is not None:
                    self.items[t] = saved
        self.servers = {t: MissionServer(self, t) for t in _TYPES}
        self.channels: list = []
        self.dirty = False
        self.armed = False
        self.mode = COPTER_MODES["STABILIZE"] if self.autopilot != "px4" else px4.HOLD
        self._t_armed = -math.inf
        self.current_seq = 0 if self.autopilot == "px4" else 1
        self.pose = Pose(*cfg.home[:2], 0.0)
        self.flight: MissionFlight | None = None
        self.reached_log: list[int] = []
        self._t_hb = self._t_pos = self._t_flush = -math.inf
        self._t_sim = None
        self.received = 0

    # ------------------------------------------------------------------ storage glue
    def _home_e7(self) -> tuple[int, int, float]:
        lat, lon, alt = self.cfg.home
        return round(lat * 1e7), round(lon * 1e7), alt

    def home_item(self) -> Item:
        return home_item(*self._home_e7())

    def max_items(self, t: int) -> int:
        return {MISSION: self.cfg.max_items, FENCE: self.cfg.max_fence, RALLY: self.cfg.max_rally}[t]

    def sim_s(self, now: float) -> float:
        """Simulated seconds since start (wall-clock × speedup)."""
        return (now - self.t0) * self.cfg.speedup

    def home_known(self, now: float) -> bool:
        return self.autopilot != "px4" or self.sim_s(now) >= self.cfg.home_s

    def booting(self, now: float) -> bool:
        return now - self.t0 < self.cfg.boot_s

    def mark_dirty(self) -> None:
        self.dirty = True

    def mission_changed(self, t: int) -> None:
        if t == MISSION and self.flight is None:
            self.current_seq = 0 if self.autopilot == "px4" else 1

    def can_clear(self, t: int) -> bool:
        return not (t == MISSION and self.flight is not None and not self.flight.done)

    def flush(self) -> None:
        """Write the state file if anything changed."""
        if self._state_path and self.dirty:
            save_state(self._state_path, {name: self.items[t] for t, name in _TYPES.items()})
        self.dirty = False

    # ------------------------------------------------------------------ I/O
    def next_sign_timestamp(self) -> int:
        self._sign_ts = max(self._sign_ts + 1, signing_now())
        return self._sign_ts

    def send(self, chan, msg) -> None:
        chan.send(msg)

    def attach(self, chan) -> None:
        """A ground station connected: greet it with a HEARTBEAT at once (then at 1 Hz)."""
        self.channels.append(chan)
        chan.send(self._heartbeat(time.monotonic()))

    def broadcast(self, msg) -> None:
        for chan in list(self.channels):
            chan.send(msg)

    def statustext(self, chan, severity: int, text: str) -> None:
        if self.autopilot == "px4":
            return      # PX4 reports through EVENT messages (not in this dialect)
        self.send(chan, m.MAVLink_statustext_message(severity, text.encode()[:50]))

    def receive(self, msg, chan) -> None:
        """Handle one incoming message (already through the fault layer)."""
        if msg.get_type() == "BAD_DATA":
            return
        if self.checker is not None and not self.checker.accept(msg):
            return
        self.received += 1
        now = time.monotonic()
        kind = msg.get_type()
        target = getattr(msg, "target_system", None)
        if target not in (None, 0, self.sysid):
            return
        mtype = getattr(msg, "mission_type", MISSION)
        if kind.startswith("MISSION_") and kind not in ("MISSION_SET_CURRENT", "MISSION_ACK", "MISSION_CLEAR_ALL") \
                and mtype not in self.servers:
            self.send(chan, m.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                          m.MAV_MISSION_UNSUPPORTED, mtype))
            return
        srv = self.servers.get(mtype)
        if kind == "MISSION_COUNT":
            srv.handle_count(msg, chan, now)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            srv.handle_item(msg, chan, now)
        elif kind == "MISSION_REQUEST_LIST":
            srv.handle_request_list(msg, chan)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            srv.handle_request(msg, chan)
        elif kind == "MISSION_ACK":
            if srv is not None:
                srv.handle_ack(msg)
        elif kind == "MISSION_CLEAR_ALL":
            types = list(self.servers) if mtype == m.MAV_MISSION_TYPE_ALL else [mtype]
            answers = [self.servers[t].handle_clear_all(msg, chan) for t in types if t in self.servers]
            if None in answers:
                return      # PX4 busy with a download: ignored
            ok = all(answers)
            self.send(chan, m.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                          m.MAV_MISSION_ACCEPTED if ok else m.MAV_MISSION_ERROR,
                                                          mtype))
        elif kind == "MISSION_SET_CURRENT":
            self._set_current(msg.seq)
        elif kind == "COMMAND_LONG":
            self._command(msg, chan)
        elif kind == "SET_MODE":
            self._set_mode(msg.custom_mode)

    # ------------------------------------------------------------------ commands
    def _ack_cmd(self, chan, msg, result: int) -> None:
        self.send(chan, m.MAVLink_command_ack_message(msg.command, result, 0, 0,
                                                      msg.get_srcSystem(), msg.get_srcComponent()))

    def _set_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.items[MISSION]):
            return False
        self.current_seq = seq
        if self.flight is not None:
            self.flight.seq, self.flight.hold_left_s = seq, None
        self.broadcast(self._mission_current())
        return True

    def _set_mode(self, custom_mode: int) -> None:
        self.mode = int(custom_mode)
        self._maybe_start()

    def _auto(self) -> bool:
        return self.mode == (PX4_AUTO_MISSION if self.autopilot == "px4" else COPTER_MODES["AUTO"])

    def _command(self, msg, chan) -> None:
        c, A = msg.command, m.MAV_RESULT_ACCEPTED
        now = time.monotonic()
        if c == m.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 >= 0.5:
                if self.booting(now) or (self.autopilot == "px4" and self.sim_s(now) < px4.ARM_READY_S):
                    self._ack_cmd(chan, msg, m.MAV_RESULT_TEMPORARILY_REJECTED)   # "heading estimate not stable"
                    return
                if not self.armed:
                    self._t_armed = now
                self.armed = True
                self._maybe_start()
            else:
                if self.flight is not None and not self.flight.landed and self.pose.alt_m > 0.1 \
                        and msg.param2 != 21196:
                    self._ack_cmd(chan, msg, m.MAV_RESULT_DENIED)
                    return
                self.armed, self.flight = False, None
            self._ack_cmd(chan, msg, A)
        elif c == m.MAV_CMD_DO_SET_MODE:
            if self.autopilot == "px4":
                result, mode = px4.set_mode_result(msg.param1, msg.param2, msg.param3)
                self._ack_cmd(chan, msg, result)
                if mode is not None:
                    self._set_mode(mode)
                return
            self._set_mode(int(msg.param2))
            self._ack_cmd(chan, msg, A)
        elif c == m.MAV_CMD_MISSION_START:
            if int(msg.param1) > 0:
                self.current_seq = int(msg.param1)
            self.mode = PX4_AUTO_MISSION if self.autopilot == "px4" else COPTER_MODES["AUTO"]
            self._maybe_start(force=True)
            self._ack_cmd(chan, msg, A)
        elif c == m.MAV_CMD_DO_SET_MISSION_CURRENT:
            self._ack_cmd(chan, msg, A if self._set_current(int(msg.param1)) else m.MAV_RESULT_DENIED)
        elif c == m.MAV_CMD_REQUEST_MESSAGE:
            wanted = int(msg.param1)
            if wanted == m.MAVLINK_MSG_ID_HOME_POSITION and not self.home_known(now):
                self._ack_cmd(chan, msg, m.MAV_RESULT_FAILED)      # no home before the first position fix
                return
            self._ack_cmd(chan, msg, A)
            if wanted == m.MAVLINK_MSG_ID_HOME_POSITION:
                self.send(chan, self._home_position())
            elif wanted == m.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                self.send(chan, self._autopilot_version())
        else:
            self._ack_cmd(chan, msg, m.MAV_RESULT_UNSUPPORTED)

    def _maybe_start(self, force: bool = False) -> None:
        """Start the mission when armed in AUTO (or on MISSION_START)."""
        if not (self.armed and self._auto()) or (self.flight is not None and not force):
            return
        start = self.current_seq
        self.flight = MissionFlight(self.items[MISSION], self.cfg.home, self.pose, start,
                                    px4=self.autopilot == "px4")
        self._t_sim = time.monotonic()

    # ------------------------------------------------------------------ periodic
    def _heartbeat(self, now: float):
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        status = (m.MAV_STATE_BOOT if self.booting(now) else
                  m.MAV_STATE_ACTIVE if self.armed else m.MAV_STATE_STANDBY)
        ap = m.MAV_AUTOPILOT_PX4 if self.autopilot == "px4" else m.MAV_AUTOPILOT_ARDUPILOTMEGA
        return m.MAVLink_heartbeat_message(m.MAV_TYPE_QUADROTOR, ap, base, self.mode, status, 3)

    def _mission_current(self):
        n = len(self.items[MISSION])
        state = (m.MISSION_STATE_NO_MISSION if n <= (0 if self.autopilot == "px4" else 1) else
                 m.MISSION_STATE_COMPLETE if (self.flight is not None and self.flight.done) else
                 m.MISSION_STATE_ACTIVE if self.flight is not None else m.MISSION_STATE_NOT_STARTED)
        total = n if self.autopilot == "px4" else max(n - 1, 0)
        return m.MAVLink_mission_current_message(self.current_seq, total, state, 1 if self._auto() else 0)

    def _position(self, now: float):
        p, home_alt = self.pose, self.cfg.home[2]
        hdg = int(math.degrees(math.atan2(p.ve, p.vn)) % 360 * 100) if (p.vn or p.ve) else 65535
        return m.MAVLink_global_position_int_message(
            int((now - self.t0) * 1000) & 0xFFFFFFFF, round(p.lat * 1e7), round(p.lon * 1e7),
            round((p.alt_m + home_alt) * 1000), round(p.alt_m * 1000),
            round(p.vn * 100), round(p.ve * 100), round(p.vd * 100), hdg)

    def _home_position(self):
        lat, lon, alt = self._home_e7()
        return m.MAVLink_home_position_message(lat, lon, round(alt * 1000), 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)

    def _autopilot_version(self):
        return m.MAVLink_autopilot_version_message(
            m.MAV_PROTOCOL_CAPABILITY_MISSION_INT | m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | m.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | m.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY,
            0x040500FF, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.sysid, [0] * 18)

    def tick(self, now: float) -> None:
        """Timers: mission protocol, heartbeat (1 Hz), flight, telemetry, state file."""
        for srv in self.servers.values():
            srv.tick(now)
        if now - self._t_hb >= self.timing.heartbeat_s:
            self._t_hb = now
            self.broadcast(self._heartbeat(now))
            self.broadcast(self._mission_current())
        if self.flight is not None and not self.flight.done and self.armed:
            dt = (now - self._t_sim) * self.cfg.speedup
            self._t_sim = now
            before = self.flight.seq
            self.flight.step(dt)
            for seq in self.flight.reached:
                self.reached_log.append(seq)
                self.broadcast(m.MAVLink_mission_item_reached_message(seq))
            self.flight.reached.clear()
            self.current_seq = min(self.flight.seq, max(len(self.items[MISSION]) - 1, 0))
            if self.flight.seq != before:
                self.broadcast(self._mission_current())
            if self.flight.done and self.flight.landed:
                self.armed = False
                self.broadcast(self._mission_current())
        if (self.autopilot == "px4" and self.armed and self.flight is None
                and (now - self._t_armed) * self.cfg.speedup >= px4.DISARM_PREFLIGHT_S):
            self.armed = False      # COM_DISARM_PRFLT: armed but never took off
        if now - self._t_pos >= self.timing.position_s:
            self._t_pos = now
            self.broadcast(self._position(now))
        if now - self._t_flush >= 0.5:
            self._t_flush = now
            self.flush()
