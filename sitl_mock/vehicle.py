"""One mock vehicle: HEARTBEAT, BOOT → STANDBY → ACTIVE, mission servers, commands, flight, state file."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

from .copter import MODES as COPTER_MODES, Copter
from .dialect import SignatureChecker, mavlink2 as m, signing_now
from .faults import FaultConfig, FailMode
from .flight import MissionFlight, Pose
from .mission_server import FailState, MissionServer
from .params import ParamTable
from .storage import FENCE, MISSION, RALLY, Item, home_item, load_state, save_state
from .streams import PERMISSIVE_RATES_HZ, PX4_DEFAULT_RATES_HZ, LinkStreams, telemetry
from .warmup import PREARM_PERIOD_S, Warmup
from . import px4
PX4_AUTO_MISSION = px4.AUTO_MISSION   # main mode AUTO, sub mode MISSION
_TYPES = {MISSION: "mission", FENCE: "fence", RALLY: "rally"}


@dataclass(frozen=True)
class Timing:
    """Protocol timers (wall-clock seconds): ArduPilot re-requests after 1 s, cancels after 8 s."""

    rerequest_s: float = 1.0
    upload_timeout_s: float = 8.0
    heartbeat_s: float = 1.0
    position_s: float = 0.25       # GLOBAL_POSITION_INT period when ``permissive`` streams it unasked
    busy_s: float = 5.0            # PX4: a download not ACKed keeps the vehicle busy this long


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
    #: simulated seconds after boot before arming is possible (ArduCopter SITL: ~38 s)
    warmup_s: float = 38.0
    #: parameter values other than ArduCopter's defaults (sitl_mock/params.py)
    params: dict = field(default_factory=dict)
    #: the mock's old ways: telemetry unasked, no warm-up, no auto-disarm, arm in any mode, AUTO + arm flies
    permissive: bool = False
    #: PX4: simulated seconds until home is known (HOME_POSITION); math.inf = never (no GPS fix)
    home_s: float = 1.0
    #: a real vehicle's pace: each incoming packet is handled this long after it arrives (ms) ...
    processing_ms: float = 0.0
    #: ... at the next tick of its main loop (Hz; 0: at once).  ArduCopter's loop runs at 400 Hz.
    loop_hz: float = 0.0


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
        self.item_waits_s: list[float] = []   # MISSION_REQUEST written → its item read (transport.Channel)
        self.dirty = False
        self.armed = False
        self.mode = COPTER_MODES["STABILIZE"] if self.autopilot != "px4" else px4.HOLD
        self.current_seq = 0 if self.autopilot == "px4" else 1
        self.pose = Pose(*cfg.home[:2], 0.0)
        self.flight: MissionFlight | None = None      # the mission, once started (AUTO)
        self.override: MissionFlight | None = None    # LAND / RTL flown outside the mission
        self.reached_log: list[int] = []
        #: (simulated s since boot, event): "armed", "mission start", "disarmed: <why>" — for tests
        self.events: list[tuple[float, str]] = []
        self.params = ParamTable.ardupilot(cfg.params, px4=self.autopilot == "px4")
        #: the streams of a link after each of its requests (for tests)
        self.stream_requests: list[list[str]] = []
        self.copter = Copter(self)
        self.sim_t = 0.0                  # simulated seconds since boot
        self._t_last = self.t0
        self._ground_since: float | None = None
        self._prearm_t = PREARM_PERIOD_S / 2   # ArduCopter's first pre-arm report comes after half a period
        self._warm_announced = False
        self._t_hb = self._t_flush = -math.inf
        self.received = 0

    # ------------------------------------------------------------------ storage glue
    def _home_e7(self) -> tuple[int, int, float]:
        lat, lon, alt = self.cfg.home
        return round(lat * 1e7), round(lon * 1e7), alt

    def home_item(self) -> Item:
        return home_item(*self._home_e7())

    def max_items(self, t: int) -> int:
        return {MISSION: self.cfg.max_items, FENCE: self.cfg.max_fence, RALLY: self.cfg.max_rally}[t]

    def booting(self, now: float) -> bool:
        return now - self.t0 < self.cfg.boot_s

    def mark_dirty(self) -> None:
        self.dirty = True

    def mission_changed(self, t: int) -> None:
        if t == MISSION and self.flight is None:
            self.current_seq = 0 if self.autopilot == "px4" else 1

    def home_known(self) -> bool:
        """PX4 has a home (HOME_POSITION) only once its estimator has a position; ArduPilot: always here."""
        return self.autopilot != "px4" or self.sim_t >= self.cfg.home_s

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
        """A ground station connected: greet it with a HEARTBEAT at once (then at 1 Hz); no streams yet."""
        rates = ({**PERMISSIVE_RATES_HZ, "GLOBAL_POSITION_INT": 1.0 / self.timing.position_s} if self.cfg.permissive
                 else PX4_DEFAULT_RATES_HZ if self.autopilot == "px4" else {})
        chan.streams = LinkStreams.with_rates(rates)
        self.channels.append(chan)
        chan.send(self._heartbeat(time.monotonic()))

    def broadcast(self, msg) -> None:
        for chan in list(self.channels):
            chan.send(msg)

    def statustext(self, chan, severity: int, text: str) -> None:
        if self.autopilot == "px4":
            return      # PX4 reports through EVENT messages (not in this dialect)
        msg = m.MAVLink_statustext_message(severity, text.encode()[:50])
        self.broadcast(msg) if chan is None else self.send(chan, msg)

    def log_event(self, what: str) -> None:
        self.events.append((self.sim_t, what))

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
        if self.params.handle(msg, chan.send, self.broadcast):
            return
        if kind == "REQUEST_DATA_STREAM":
            chan.streams.request_data_stream(msg.req_stream_id, msg.req_message_rate, msg.start_stop)
            self.stream_requests.append(sorted(chan.streams.intervals))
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
            self._set_mode(msg.custom_mode, chan)

    # ------------------------------------------------------------------ state
    @property
    def airborne(self) -> bool:
        return self.pose.alt_m > 0.05

    def warmup(self) -> Warmup:
        """The sensors' warm-up; PX4's lasts until arming is possible (measured 5–7 s, :data:`px4.ARM_READY_S`)."""
        total = px4.ARM_READY_S if self.autopilot == "px4" else self.cfg.warmup_s
        return Warmup(0.0 if self.cfg.permissive else total, self.sim_t)

    def flight_rates(self) -> dict:
        """Speeds of the kinematic flight from the parameters (cm -> m)."""
        return self.params.flight_rates()

    def set_armed(self, armed: bool, text: str) -> None:
        """Arm or disarm (with ArduPilot's STATUSTEXT); disarming ends any flight."""
        if armed == self.armed:
            return
        self.armed = armed
        self._ground_since = self.sim_t if armed else None
        self.log_event("armed" if armed else f"disarmed: {text}")
        if self.autopilot != "px4":
            self.statustext(None, m.MAV_SEVERITY_INFO, text)
        if not armed:
            self.override = None
            if self.flight is not None and not self.flight.done:
                self.flight = None         # an interrupted mission (a finished one stays COMPLETE)
            self.pose.vn = self.pose.ve = self.pose.vd = 0.0

    def disarm(self, why: str = "Disarming motors") -> None:
        """Disarm now, wherever the vehicle is (a test's emergency motor stop; the pose stays where it was)."""
        self.set_armed(False, why)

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

    def _set_mode(self, custom_mode: int, chan=None) -> bool:
        if self.autopilot != "px4":
            return self.copter.set_mode(int(custom_mode), chan)
        self.mode = int(custom_mode)
        self._maybe_start()
        return True

    def _auto(self) -> bool:
        return self.mode == (PX4_AUTO_MISSION if self.autopilot == "px4" else COPTER_MODES["AUTO"])

    def _command(self, msg, chan) -> None:
        c, A = msg.command, m.MAV_RESULT_ACCEPTED
        now = time.monotonic()
        if c == m.MAV_CMD_SET_MESSAGE_INTERVAL:
            ok = chan.streams.set_message_interval(msg.param1, msg.param2)
            self.stream_requests.append(sorted(chan.streams.intervals))
            self._ack_cmd(chan, msg, A if ok else m.MAV_RESULT_DENIED)
            return
        if self.autopilot != "px4":
            result = self.copter.command(msg, chan, now)
            if result is not None:
                self._ack_cmd(chan, msg, result)
                return
        if c == m.MAV_CMD_COMPONENT_ARM_DISARM:          # PX4 (sitl_mock/px4 behaviours: issue 15 point 3)
            if msg.param1 >= 0.5:
                if self.booting(now) or not self.warmup().done:
                    self._ack_cmd(chan, msg, m.MAV_RESULT_TEMPORARILY_REJECTED)   # "heading estimate not stable"
                    return
                self.set_armed(True, "")
                self._maybe_start()
            else:
                if self.flight is not None and not self.flight.landed and self.pose.alt_m > 0.1 \
                        and msg.param2 != 21196:
                    self._ack_cmd(chan, msg, m.MAV_RESULT_DENIED)
                    return
                self.set_armed(False, "")
            self._ack_cmd(chan, msg, A)
        elif c == m.MAV_CMD_DO_SET_MODE:           # PX4: param1 custom-mode flag, param2 main, param3 sub mode
            result, mode = px4.set_mode_result(msg.param1, msg.param2, msg.param3)
            self._ack_cmd(chan, msg, result)
            if mode is not None:
                self._set_mode(mode)
        elif c == m.MAV_CMD_MISSION_START:
            if int(msg.param1) > 0:
                self.current_seq = int(msg.param1)
            self.mode = PX4_AUTO_MISSION
            self._maybe_start(force=True)
            self._ack_cmd(chan, msg, A)
        elif c == m.MAV_CMD_DO_SET_MISSION_CURRENT:
            self._ack_cmd(chan, msg, A if self._set_current(int(msg.param1)) else m.MAV_RESULT_DENIED)
        elif c == m.MAV_CMD_REQUEST_MESSAGE:
            wanted = int(msg.param1)
            if wanted == m.MAVLINK_MSG_ID_HOME_POSITION and not self.home_known():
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
        """PX4: start the mission when armed in AUTO.MISSION (or on MISSION_START)."""
        if not (self.armed and self._auto()) or (self.flight is not None and not force):
            return
        self.flight = MissionFlight(self.items[MISSION], self.cfg.home, self.pose, self.current_seq,
                                    **self.flight_rates())
        self.log_event("mission start")

    # ------------------------------------------------------------------ messages
    def _heartbeat(self, now: float):
        if self.autopilot != "px4":
            return m.MAVLink_heartbeat_message(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                               self.copter.heartbeat_base_mode(), self.mode,
                                               self.copter.system_status(now), 3)
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        status = (m.MAV_STATE_BOOT if self.booting(now) else
                  m.MAV_STATE_ACTIVE if self.armed else m.MAV_STATE_STANDBY)
        return m.MAVLink_heartbeat_message(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, base, self.mode, status, 3)

    def _mission_current(self):
        n = len(self.items[MISSION])
        state = (m.MISSION_STATE_NO_MISSION if n <= (0 if self.autopilot == "px4" else 1) else
                 m.MISSION_STATE_COMPLETE if (self.flight is not None and self.flight.done) else
                 m.MISSION_STATE_ACTIVE if self.flight is not None else m.MISSION_STATE_NOT_STARTED)
        total = n if self.autopilot == "px4" else max(n - 1, 0)
        return m.MAVLink_mission_current_message(self.current_seq, total, state, 1 if self._auto() else 0)

    def _home_position(self):
        lat, lon, alt = self._home_e7()
        return m.MAVLink_home_position_message(lat, lon, round(alt * 1000), 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)

    def _autopilot_version(self):
        return m.MAVLink_autopilot_version_message(
            m.MAV_PROTOCOL_CAPABILITY_MISSION_INT | m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | m.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | m.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY,
            0x040500FF, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.sysid, [0] * 18)

    # ------------------------------------------------------------------ periodic
    def _fly(self, dt: float) -> None:
        """Advance the mission (AUTO) or the mode's own flight (LAND, RTL); hold otherwise."""
        flying = self.override if self.override is not None else (self.flight if self._auto() else None)
        if flying is None or flying.done:
            self.pose.vn = self.pose.ve = self.pose.vd = 0.0
            return
        before = flying.seq
        flying.step(dt)
        if flying is self.flight:
            for seq in flying.reached:
                self.reached_log.append(seq)
                self.broadcast(m.MAVLink_mission_item_reached_message(seq))
            self.current_seq = min(flying.seq, max(len(self.items[MISSION]) - 1, 0))
            if flying.seq != before and self.cfg.permissive:
                self.broadcast(self._mission_current())
        flying.reached.clear()
        if flying.done and flying.landed:
            self.set_armed(False, "Disarming motors")

    def _ground_checks(self) -> None:
        """Auto-disarm (ArduCopter DISARM_DELAY, PX4 COM_DISARM_PRFLT s armed on the ground) and the warm-up's
        messages."""
        if self.cfg.permissive:
            return
        running = self._auto() and self.flight is not None and not self.flight.done
        delay = self.params.disarm_delay_s()
        if not self.armed or self.airborne or running:
            self._ground_since = None
        elif self._ground_since is None:
            self._ground_since = self.sim_t
        elif 0 < delay <= self.sim_t - self._ground_since:
            self.set_armed(False, "Disarming motors")
        if self.autopilot == "px4":
            return
        w = self.warmup()
        if not w.done and not self.armed and self.sim_t >= self._prearm_t:
            self._prearm_t += PREARM_PERIOD_S
            self.statustext(None, m.MAV_SEVERITY_CRITICAL, f"PreArm: {w.prearm_failure()}")
        if w.done and not self._warm_announced:
            self._warm_announced = True
            self.statustext(None, m.MAV_SEVERITY_INFO, "EKF3 IMU0 is using GPS")

    def tick(self, now: float) -> None:
        """Timers: mission protocol, heartbeat (1 Hz), flight, requested telemetry, state file."""
        dt = max(0.0, now - self._t_last) * self.cfg.speedup
        self._t_last = now
        if not self.booting(now):
            self.sim_t += dt
        for srv in self.servers.values():
            srv.tick(now)
        if now - self._t_hb >= self.timing.heartbeat_s:
            self._t_hb = now
            self.broadcast(self._heartbeat(now))
        if self.armed:
            self._fly(dt)
        self._ground_checks()
        for chan in list(self.channels):
            for name in chan.streams.take_due(now):
                msg = telemetry(self, name, now)
                if msg is not None:
                    chan.send(msg)
        if now - self._t_flush >= 0.5:
            self._t_flush = now
            self.flush()
