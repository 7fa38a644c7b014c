"""``python -m sitl_mock``: serve N mock vehicles until interrupted."""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

from .dialect import mavlink2 as m
from .faults import FailMode, FaultConfig
from .fleet import Fleet, FleetConfig, plan_spots
from .vehicle import Timing, VehicleConfig


def _prob(text: str) -> float:
    v = float(text)
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"{text!r}: a probability must be between 0 and 1")
    return v


def _key(text: str) -> bytes:
    try:
        key = bytes.fromhex(text.strip())
    except ValueError:
        raise argparse.ArgumentTypeError("--signing-key: expected 64 hexadecimal characters (a 32-byte key)") from None
    if len(key) != 32:
        raise argparse.ArgumentTypeError(f"--signing-key: expected 64 hex characters (32 bytes), got {len(key)} bytes")
    return key


def _home(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(t) for t in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--home: expected LAT,LON,ALT_M (e.g. -35.3632,149.1652,584), got {text!r}") from None
    return lat, lon, alt


def _fail(text: str) -> FailMode:
    try:
        return FailMode.parse(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _result(text: str) -> int:
    name = text if text.startswith("MAV_MISSION_") else f"MAV_MISSION_{text.upper()}"
    if not hasattr(m, name):
        raise argparse.ArgumentTypeError(f"--fail-ack: unknown MAV_MISSION_RESULT {text!r}")
    return getattr(m, name)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sitl_mock",
                                description="Mock ArduPilot/PX4 vehicles speaking MAVLink 2 (mission protocol, "
                                            "faults, signing, kinematic flight).")
    p.add_argument("--vehicles", type=int, default=1, help="number of vehicles (default 1)")
    p.add_argument("--plan", type=Path, metavar="DIR",
                   help="one vehicle per UAV of a `gcs plan` directory, with its sysid, at its launch spot "
                        "(and the plan's autopilot unless --autopilot says otherwise)")
    p.add_argument("--base-port", type=int, default=5760,
                   help="vehicle i listens on base+10·i (default 5760); 0 = free ports, see --ports-file")
    p.add_argument("--sysid-base", type=int, default=1, help="sysid of vehicle 0 (default 1)")
    p.add_argument("--udp", action="store_true", help="listen on UDP instead of TCP (connect with udpout:)")
    p.add_argument("--gcs-udp", type=int, metavar="PORT",
                   help="PX4 layout: every vehicle sends to UDP PORT on --host (PX4 SITL: 14550); one "
                        "`udpin:HOST:PORT` link then sees every vehicle")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--ports-file", type=Path, help="write the chosen ports as JSON here once listening")
    p.add_argument("--max-items", type=int, default=650, help="mission capacity incl. home (default 650)")
    p.add_argument("--autopilot", choices=("ardupilot", "px4"), default=None,
                   help="autopilot to play (default: the plan's, else ardupilot)")
    p.add_argument("--state-dir", type=Path, help="keep missions here across restarts")
    p.add_argument("--home", type=_home, default=VehicleConfig().home, help="LAT,LON,ALT_M of vehicle 0")
    p.add_argument("--loss", type=_prob, default=0.0, help="packet loss probability, each direction")
    p.add_argument("--duplicate", type=_prob, default=0.0, help="packet duplication probability")
    p.add_argument("--reorder", type=_prob, default=0.0, help="probability a packet is held behind the next")
    p.add_argument("--latency-ms", type=float, default=0.0, help="one-way latency added to every packet")
    p.add_argument("--processing-ms", type=float, default=0.0,
                   help="the vehicle handles each incoming packet this long after it arrives (default 0)")
    p.add_argument("--loop-hz", type=float, default=0.0,
                   help="... at the next tick of a main loop at this rate (ArduCopter: 400; default 0: at once)")
    p.add_argument("--stats-file", type=Path,
                   help="on exit, write JSON {sysid: [s, ...]}: every upload's MISSION_REQUEST → item waits")
    p.add_argument("--seed", type=int, default=0, help="seed of the fault generator")
    p.add_argument("--fail", type=_fail, default=FailMode.FailNone,
                   help="QGroundControl MockLink failure mode, e.g. FailWriteRequest1NoResponse")
    p.add_argument("--fail-ack", type=_result, default=m.MAV_MISSION_ERROR,
                   help="MAV_MISSION_RESULT sent by the *ErrorAck modes (default ERROR)")
    p.add_argument("--signing-key", type=_key, help="MAVLink 2 signing key, 64 hex characters")
    p.add_argument("--require-signing", action="store_true", help="ignore unsigned packets (needs --signing-key)")
    p.add_argument("--speedup", type=float, default=1.0,
                   help="simulated time acceleration: flight, warm-up, auto-disarm (default 1)")
    p.add_argument("--boot-s", type=float, default=3.0, help="seconds spent in BOOT (default 3)")
    p.add_argument("--warmup-s", type=float, default=38.0,
                   help="simulated seconds after boot before arming is possible (default 38, as ArduCopter SITL)")
    p.add_argument("--param", metavar="NAME=VALUE", action="append", default=[], type=_param,
                   help="start with this parameter value (repeatable), e.g. DISARM_DELAY=0")
    p.add_argument("--permissive", action="store_true",
                   help="the old mock: telemetry unasked, no warm-up, no auto-disarm, arm in any mode")
    p.add_argument("--upload-timeout-s", type=float, default=8.0, help="vehicle gives up an upload after this")
    p.add_argument("--rerequest-s", type=float, default=1.0, help="vehicle re-requests an item after this")
    return p


def _param(text: str) -> tuple[str, float]:
    try:
        name, value = text.split("=", 1)
        return name.strip().upper(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--param: expected NAME=VALUE (e.g. DISARM_DELAY=10), got {text!r}") from None


def config_from_args(a: argparse.Namespace) -> FleetConfig:
    spots, autopilot = (), a.autopilot or "ardupilot"
    if a.plan is not None:
        try:
            plan_autopilot, spots = plan_spots(a.plan)
        except ValueError as exc:
            raise SystemExit(f"sitl_mock: --plan: {exc}") from None
        autopilot = a.autopilot or plan_autopilot
    params = dict(a.param)
    from .params import ARDUCOPTER_PARAMS, PX4_PARAMS
    table = PX4_PARAMS if autopilot == "px4" else ARDUCOPTER_PARAMS
    unknown = [k for k in params if k not in table]
    if unknown:
        raise SystemExit(f"sitl_mock: --param: unknown parameter {unknown[0]}; known: {', '.join(table)}")
    if a.require_signing and a.signing_key is None:
        raise SystemExit("sitl_mock: --require-signing needs --signing-key HEX")
    if a.vehicles < 1 or not 1 <= a.sysid_base <= 255 - a.vehicles + 1:
        raise SystemExit("sitl_mock: --vehicles must be >= 1 and sysids must stay within 1..255")
    vc = VehicleConfig(autopilot=autopilot, warmup_s=a.warmup_s, params=params, permissive=a.permissive,
                       max_items=a.max_items, home=a.home, boot_s=a.boot_s,
                       speedup=a.speedup, signing_key=a.signing_key, require_signing=a.require_signing,
                       faults=FaultConfig(a.loss, a.duplicate, a.reorder, a.latency_ms, a.seed),
                       fail=a.fail, fail_ack=a.fail_ack, state_dir=a.state_dir,
                       processing_ms=a.processing_ms, loop_hz=a.loop_hz,
                       timing=Timing(rerequest_s=a.rerequest_s, upload_timeout_s=a.upload_timeout_s))
    return FleetConfig(vehicles=len(spots) or a.vehicles, base_port=a.base_port, sysid_base=a.sysid_base,
                       udp=a.udp, host=a.host, vehicle=vc, spots=spots, gcs_udp_port=a.gcs_udp)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    fleet = Fleet(config_from_args(args))
    signal.signal(signal.SIGTERM, lambda *_: fleet.stop())
    try:
        fleet.start()
    except OSError as exc:
        print(f"sitl_mock: cannot listen: {exc} (is another mock or SITL on these ports? try --base-port 0)",
              file=sys.stderr)
        return 1
    if args.ports_file:
        fleet.write_ports_file(args.ports_file)
    for v, url in zip(fleet.vehicles, fleet.urls):
        print(f"sitl_mock: sysid {v.sysid} ({v.autopilot}) on {url}", flush=True)
    try:
        while fleet._thread.is_alive():
            fleet._thread.join(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        fleet.stop()
        if args.stats_file:
            args.stats_file.write_text(json.dumps({v.sysid: v.item_waits_s for v in fleet.vehicles}), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
