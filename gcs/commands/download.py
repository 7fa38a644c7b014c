"""``gcs download --connect URL --sysid N --out FILE.waypoints``: read a vehicle's mission into a file."""

from __future__ import annotations

from pathlib import Path

from ..errors import MissionFormatError
from ..link import download_mission
from ..mission.items import Mission
from ..mission.waypoints import write_waypoints
from ._vehicles import ProgressBars, add_link_flags, link_config, open_links
from ..wording import count


def add_parser(sub) -> None:
    p = sub.add_parser("download", help="read a vehicle's mission into a .waypoints file",
                       description="Read the mission of vehicle SYSID (every item, de-duplicated, with retries) "
                                   "and write it as QGC WPL 110.")
    add_link_flags(p, many=False)
    p.add_argument("--sysid", type=int, required=True, help="the vehicle's MAVLink system id")
    p.add_argument("--out", required=True, metavar="FILE.waypoints", help="where to write the mission")
    p.set_defaults(func=run)


def run(args) -> int:
    out = Path(args.out)
    if out.suffix != ".waypoints":
        raise MissionFormatError(f"--out {out}: the file must end in .waypoints (QGC WPL 110)")
    links = []
    try:
        by_sysid, links = open_links(args, [args.sysid], link_config(args))
        link = by_sysid[args.sysid]
        bars = ProgressBars([args.sysid], args.quiet)
        items = download_mission(link, args.sysid, progress=lambda d, t: bars.update(args.sysid, d, t, "reading"))
        bars.close()
        autopilot = link.vehicles[args.sysid].autopilot_name
    finally:
        for lk in links:
            lk.close()
    autopilot = autopilot if autopilot in ("ardupilot", "px4") else "px4"
    if autopilot == "ardupilot" and not items:
        autopilot = "px4"      # an empty ArduPilot mission has no home item either
    write_waypoints(Mission(tuple(items), autopilot=autopilot), out)
    print(f"sysid {args.sysid}: {count(len(items), 'item')} written to {out}")
    return 0
