"""Vehicle parameters a plan depends on (ArduCopter), checked before flight; ``--set-params`` sets them.

* DISARM_DELAY: 0 (never) or at least :data:`MIN_DISARM_DELAY_S`, so GUIDED -> arm -> AUTO ->
  MISSION_START fits before an armed copter on the ground disarms itself.
* WPNAV_SPEED_UP / WPNAV_SPEED_DN: the climb and descent rates the plan's timing assumes
  (``manifest.mission.climb_rate_m_s`` / ``descent_rate_m_s``; ArduCopter's defaults 2.5 / 1.5 m/s
  when the manifest states none), within 5 %.
* RTL_ALT, when the missions end with RTL: at most the lowest cruise level, so RTL returns every UAV
  at its own level (a higher RTL_ALT climbs them all to one altitude first: separation lost).
* FENCE_ENABLE / FENCE_TYPE / FENCE_ACTION: with the fence on, its maximum altitude (bit 0) above
  the highest planned altitude and its circle (bit 1) around every planned point; the breach action
  not a straight-line RTL (1, 3) unless the manifest says every straight line home is clear.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import LinkError, SafetyError
from ..link.connection import m
from ..link.params import read_param, set_param

MIN_DISARM_DELAY_S = 5
ARDUCOPTER_RATES = (2.5, 1.5)        # WPNAV_SPEED_UP, WPNAV_SPEED_DN defaults (m/s)
FENCE_MARGIN_M = 10.0
_NAV_POS = (m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_LOITER_TIME, m.MAV_CMD_NAV_TAKEOFF, m.MAV_CMD_NAV_LAND)
I8, I16, F = m.MAV_PARAM_TYPE_INT8, m.MAV_PARAM_TYPE_INT16, m.MAV_PARAM_TYPE_REAL32


@dataclass(frozen=True)
class Mismatch:
    """A parameter whose value the plan cannot fly with, what it should be, and why."""

    sysid: int
    name: str
    value: float
    want: float
    kind: int
    why: str

    def __str__(self) -> str:
        return f"sysid {self.sysid}: {self.name} = {self.value:g}, needs {self.want:g} ({self.why})"


def _reach(uav) -> tuple[float, float]:
    """(highest altitude above home, farthest horizontal distance from home) of a UAV's mission, metres."""
    from pyproj import Geod
    home = uav.mission.home
    pts = [it for it in uav.mission.items[1:] if it.command in _NAV_POS and (it.x or it.y)]
    top = max((float(it.z) for it in pts), default=0.0)
    if home is None or not pts:
        return top, 0.0
    g = Geod(ellps="WGS84")
    far = max(g.inv(home.lon_deg, home.lat_deg, it.y / 1e7, it.x / 1e7)[2] for it in pts)
    return top, float(far)


def expected(uav, manifest: dict, values: dict[str, float]) -> list[Mismatch]:
    """The mismatches of one ArduCopter vehicle's ``values`` against what its plan needs."""
    s, out, mission = uav.sysid, [], manifest.get("mission", {})
    dd = values["DISARM_DELAY"]
    if 0 < dd < MIN_DISARM_DELAY_S:
        out.append(Mismatch(s, "DISARM_DELAY", dd, 10, I8, f"0 or at least {MIN_DISARM_DELAY_S} s, or the copter "
                            "may disarm between arming and MISSION_START"))
    up = float(mission.get("climb_rate_m_s", ARDUCOPTER_RATES[0]))
    dn = float(mission.get("descent_rate_m_s", ARDUCOPTER_RATES[1]))
    for name, rate in (("WPNAV_SPEED_UP", up), ("WPNAV_SPEED_DN", dn)):
        if abs(values[name] / 100.0 - rate) > 0.05 * rate:
            out.append(Mismatch(s, name, values[name], round(rate * 100), F,
                                f"the plan's timing assumes {rate:g} m/s"))
    levels = [float(u.get("cruise_alt_m", math.inf)) for u in manifest.get("uavs", [])] or [math.inf]
    rtl = mission.get("return") == "rtl"
    if rtl and "RTL_ALT" in values and values["RTL_ALT"] / 100.0 > min(levels) + 1e-6:
        want = 1500 if min(levels) >= 15 else 0
        out.append(Mismatch(s, "RTL_ALT", values["RTL_ALT"], want, I16, f"at most the lowest cruise level "
                            f"{min(levels):g} m, or RTL climbs every UAV to one altitude"))
    if values.get("FENCE_ENABLE", 0) >= 1:
        ftype = int(values["FENCE_TYPE"])
        top, far = _reach(uav)
        if ftype & 1 and values["FENCE_ALT_MAX"] < top + FENCE_MARGIN_M:
            out.append(Mismatch(s, "FENCE_ALT_MAX", values["FENCE_ALT_MAX"], math.ceil(top + FENCE_MARGIN_M), F,
                                f"the mission climbs to {top:.1f} m"))
        if ftype & 2 and values["FENCE_RADIUS"] < far + FENCE_MARGIN_M:
            out.append(Mismatch(s, "FENCE_RADIUS", values["FENCE_RADIUS"], math.ceil(far + FENCE_MARGIN_M), F,
                                f"the mission goes {far:.0f} m from home"))
        if int(values["FENCE_ACTION"]) in (1, 3) and not rtl:
            out.append(Mismatch(s, "FENCE_ACTION", values["FENCE_ACTION"], 5, I8,
                                "a breach would RTL in a straight line the plan has not cleared; 5 = SmartRTL "
                                "(back along the flown path) or land"))
    return out


NAMES = ("DISARM_DELAY", "WPNAV_SPEED_UP", "WPNAV_SPEED_DN", "FENCE_ENABLE")
FENCE_NAMES = ("FENCE_TYPE", "FENCE_ACTION", "FENCE_ALT_MAX", "FENCE_RADIUS")


def read_values(link, sysid: int, rtl: bool) -> dict[str, float]:
    values = {n: read_param(link, sysid, n) for n in NAMES + (("RTL_ALT",) if rtl else ())}
    if values["FENCE_ENABLE"] >= 1:
        values.update({n: read_param(link, sysid, n) for n in FENCE_NAMES})
    return values


def check_params(manifest: dict, uavs, by_sysid, *, set_them: bool, say=None) -> None:
    """Read each ArduPilot vehicle's parameters; refuse (SafetyError) on a mismatch unless ``set_them``."""
    rtl = manifest.get("mission", {}).get("return") == "rtl"
    found: list[Mismatch] = []
    for u in uavs:
        link = by_sysid[u.sysid]
        if link.vehicles[u.sysid].autopilot_name != "ardupilot":
            continue
        found += expected(u, manifest, read_values(link, u.sysid, rtl))
    if not found:
        return
    if not set_them:
        raise SafetyError("vehicle parameters the plan cannot fly with: " + "; ".join(map(str, found))
                          + " — set them, or run again with --set-params")
    for mm in found:
        link = by_sysid[mm.sysid]
        set_param(link, mm.sysid, mm.name, mm.want, mm.kind)
        back = read_param(link, mm.sysid, mm.name)
        if abs(back - mm.want) > 1e-3 * max(1.0, abs(mm.want)):
            raise LinkError(f"sysid {mm.sysid}: set {mm.name} to {mm.want:g} but it reads back {back:g}")
        if say:
            say(f"sysid {mm.sysid}: {mm.name} set {mm.value:g} -> {back:g} (read back)")
