"""Shared by ``gcs upload`` / ``download`` / ``fly``: link flags, the plan's UAVs, sysid → link, progress lines."""

from __future__ import annotations

import dataclasses
import json
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from ..config import LinkConfig, load_config
from ..errors import InputError, LinkError, MissionFormatError
from ..link import Link, connect, discover, load_key
from ..mission.items import Mission
from ..mission.qgc_plan import read_plan
from ..mission.waypoints import read_waypoints
from ..sortie_files import sortie_manifest


def add_link_flags(p, *, many: bool = True) -> None:
    """--connect (repeatable), --map SYSID=URL, --signing-key FILE, --config, --quiet."""
    p.add_argument("--connect", metavar="URL", action="append", default=[],
                   help="tcp:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT or /dev/ttyUSB0:57600"
                        + (" (repeat for several links)" if many else ""))
    if many:
        p.add_argument("--map", metavar="SYSID=URL", action="append", default=[],
                       help="talk to SYSID on URL (instead of finding it by its HEARTBEAT)")
    p.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key, 64 hex characters "
                                                         "(default: $GCS_SIGNING_KEY; none: unsigned)")
    p.add_argument("--config", metavar="FILE.toml", help="TOML configuration; its [link] section applies")
    p.add_argument("--quiet", action="store_true", help="no progress output")


def link_config(args) -> LinkConfig:
    return load_config(getattr(args, "config", None)).link


@dataclass(frozen=True)
class PlannedUav:
    """One UAV of a plan directory: its sysid, role and mission (its .waypoints; fence and rally from its .plan)."""

    sysid: int
    role: str
    file: Path
    mission: Mission


def add_sortie_flag(p, what: str) -> None:
    """--sortie K: which sortie of a plan split into several (required then)."""
    p.add_argument("--sortie", type=int, default=None, metavar="K",
                   help=f"{what} sortie K of a plan split into sorties (its uav<sysid>_s<K>.waypoints); "
                        "required for such a plan")


def read_plan_uavs(directory: str | Path, sortie: int | None = None) -> tuple[str, list[PlannedUav]]:
    """(autopilot, UAVs) of a ``gcs plan`` output directory (manifest.json + uav<sysid>.waypoints),
    of sortie ``sortie`` (1-based) for a plan split into several."""
    d = Path(directory)
    try:
        m = json.loads((d / "manifest.json").read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MissionFormatError(f"{d}: no manifest.json — give a directory written by `gcs plan --out DIR`") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MissionFormatError(f"{d}/manifest.json cannot be read: {exc}") from None
    m = sortie_manifest(m, sortie, d)
    autopilot = str(m.get("mission", {}).get("autopilot", "ardupilot"))
    uavs = []
    for u in m.get("uavs", []):
        try:
            sysid, file, role = int(u["sysid"]), str(u["file"]), str(u.get("role", "tail"))
        except (KeyError, TypeError, ValueError):
            raise MissionFormatError(f"{d}/manifest.json: uav entry {u!r} needs 'sysid' and 'file'") from None
        if Path(file).name != file:
            raise MissionFormatError(f"{d}/manifest.json: uav {sysid} file {file!r} must be a file of the directory")
        mission = read_waypoints(d / file, autopilot=autopilot)
        plan_file = u.get("plan_file")
        if isinstance(plan_file, str) and Path(plan_file).name == plan_file and (d / plan_file).is_file():
            fenced = read_plan(d / plan_file, autopilot=autopilot)        # its geofence and rally points
            mission = dataclasses.replace(mission, fence=fenced.fence, rally=fenced.rally)
        uavs.append(PlannedUav(sysid, role, d / file, mission))
    if not uavs:
        raise MissionFormatError(f"{d}/manifest.json lists no UAVs")
    return autopilot, uavs


def links_given(args) -> None:
    """InputError (exit 2) unless a --connect or --map URL was given."""
    if not args.connect and not getattr(args, "map", []):
        raise InputError("no link given: add --connect URL (e.g. --connect tcp:127.0.0.1:5760)")


def open_links(args, wanted: list[int], cfg: LinkConfig, *, missing_ok: bool = False
               ) -> tuple[dict[int, Link], list[Link]]:
    """Connect every --connect / --map URL and find each wanted sysid (→ its link); LinkError if one is missing
    (``missing_ok``: only those found are returned, if any)."""
    key = load_key(args.signing_key)
    mapped: dict[int, str] = {}
    for text in getattr(args, "map", []):
        try:
            s, url = text.split("=", 1)
            mapped[int(s)] = url
        except ValueError:
            raise MissionFormatError(f"--map {text!r}: expected SYSID=URL, e.g. 3=tcp:127.0.0.1:5780") from None
    urls = list(dict.fromkeys(list(args.connect) + list(mapped.values())))
    links_given(args)
    links: dict[str, Link] = {}
    try:
        for url in urls:
            links[url] = connect(url, signing_key=key, config=cfg)
        end = time.monotonic() + cfg.heartbeat_timeout_s
        found: dict[int, Link] = {s: links[u] for s, u in mapped.items()}
        while time.monotonic() < end and not all(s in found for s in wanted):
            for lk in links.values():
                for s in discover(lk, 0.05):
                    found.setdefault(s, lk)
        missing = [s for s in wanted if s not in found]
        if missing and not (missing_ok and len(missing) < len(wanted)):
            lk = next(iter(links.values()))
            why = [(s, lk.no_answer(s, f"no HEARTBEAT within {cfg.heartbeat_timeout_s:g} s")
                    .replace(f" on {lk.url}", f" on {', '.join(urls)}").removeprefix(f"sysid {s}: ")) for s in missing]
            raise LinkError("; ".join(fold_notes(why, len(wanted), name_all=False)))
    except BaseException:
        for lk in links.values():
            lk.close()
        raise
    return {s: found[s] for s in wanted if s in found}, list(links.values())


def fold_notes(notes: list[tuple[int, str]], vehicles: int, name_all: bool = True) -> list[str]:
    """``[(sysid, text), …]`` → one line per distinct text, naming the vehicles it applies to (in first-seen order)."""
    groups: dict[str, list[int]] = {}
    for sysid, text in notes:
        if sysid not in groups.setdefault(text, []):
            groups[text].append(sysid)
    lines = []
    for text, sysids in groups.items():
        who = (f"all {vehicles} vehicles" if name_all and len(sysids) == vehicles > 1 else
               f"sysid {sysids[0]}" if len(sysids) == 1 else f"sysids {', '.join(map(str, sysids))}")
        lines.append(f"{who}: {text}")
    return lines


class ProgressBars:
    """One progress line per vehicle, redrawn in place on a terminal (nothing when quiet or not a TTY)."""

    def __init__(self, sysids: list[int], quiet: bool, stream=None) -> None:
        self.stream = stream or sys.stderr
        self.on = not quiet and self.stream.isatty()
        self.state = {s: (0, 0, "waiting") for s in sysids}
        self.lock = threading.Lock()
        self._drawn = False
        self._t = 0.0

    def update(self, sysid: int, done: int, total: int, note: str = "", force: bool = False) -> None:
        with self.lock:
            self.state[sysid] = (done, total, note)
            now = time.monotonic()
            if self.on and (force or now - self._t > 0.1):
                self._t = now
                self._draw()

    def _draw(self) -> None:
        out = []
        if self._drawn:
            out.append(f"\x1b[{len(self.state)}F")
        for s, (done, total, note) in self.state.items():
            frac = done / total if total else 0.0
            bar = "#" * int(frac * 30)
            out.append(f"\x1b[2K sysid {s:3d} [{bar:<30}] {done:4d}/{total:<4d} {note}\n")
        self.stream.write("".join(out))
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        with self.lock:
            if self.on:
                self._draw()


_AUTOPILOT_NAMES = {"ardupilot": "ArduPilot", "px4": "PX4", "generic": "a generic autopilot"}


def check_autopilots(autopilot: str, uavs: list[PlannedUav], by_sysid: dict[int, Link]) -> None:
    """Refuse (LinkError) any vehicle whose HEARTBEAT names another autopilot than the plan's ``--autopilot``.

    The layouts differ (ArduPilot's item 0 is home, PX4 has none): a PX4-layout mission "verifies" on
    an ArduPilot vehicle after the vehicle took its take-off for its home item.
    """
    wrong = []
    for u in uavs:
        have = by_sysid[u.sysid].vehicles[u.sysid].autopilot_name
        if have != autopilot:
            wrong.append(f"sysid {u.sysid}: the vehicle's HEARTBEAT says {_AUTOPILOT_NAMES.get(have, have)} but the "
                         f"plan is for {_AUTOPILOT_NAMES.get(autopilot, autopilot)} (--autopilot {autopilot})")
    if wrong:
        raise LinkError("; ".join(wrong) + f" — re-plan with --autopilot {'px4' if autopilot != 'px4' else 'ardupilot'}"
                        " or connect the right vehicles; nothing was sent")


def link_args(args) -> list[str]:
    """The --connect / --map flags of ``args``, as a command line to repeat them (e.g. for `gcs abort`)."""
    out = [f"--connect {u}" for u in getattr(args, "connect", [])]
    out += [f"--map {t}" for t in getattr(args, "map", [])]
    if getattr(args, "signing_key", None):
        out.append(f"--signing-key {args.signing_key}")
    return out
