"""Vehicle parameters a plan depends on (ArduCopter, PX4), checked by ``gcs upload`` and ``gcs fly``.

* DISARM_DELAY: 0 (never) or at least :data:`MIN_DISARM_DELAY_S`, so GUIDED -> arm -> AUTO ->
  MISSION_START fits before an armed copter on the ground disarms itself.
* WPNAV_SPEED_UP / WPNAV_SPEED_DN: the climb and descent rates the plan's timing assumed
  (``manifest.mission.climb_rate_m_s`` / ``descent_rate_m_s``; ArduCopter's defaults 2.5 / 1.5 m/s
  for a manifest without them), within 5 %.
* RTL_ALT (AP_Int32, cm), when a UAV's mission ends with RTL: its own return level, the altitude of
  its last nav point before the RTL (floored to the cm).  ArduCopter's RTL climbs to RTL_ALT and never
  descends (``ModeRTL::compute_return_target``), so each UAV flies home at its own stacked level, and a
  failsafe RTL from lower down climbs it back to that level, not to one altitude shared by all.
* The fence, when the plan carries one (its ``.plan`` geoFence and ``manifest uavs[].fence``): the
  polygons are uploaded as MAV_MISSION_TYPE_FENCE, and :func:`fence_settings` are the parameters
  that make ArduCopter enforce them as planned — FENCE_ENABLE 1; FENCE_TYPE 5 (bit 0 the ceiling,
  bit 2 the polygons; no circle, which the inclusion polygon replaces, and no floor, which landing
  would breach); FENCE_ALT_MAX the plan's ``fence.ceiling_m``; FENCE_MARGIN below the plan's
  ``fence.margin_m`` (else ArduCopter acts before the planned flight ends; it also caps the RTL
  altitude at FENCE_ALT_MAX - FENCE_MARGIN); FENCE_ACTION not a straight-line RTL (1, 3) unless the
  manifest says every straight line home is clear (5 = SmartRTL or land).  ``gcs upload`` sets them
  with the fence and reads each back.
* Without a planned fence (a hand-made plan directory) and the fence on: FENCE_ALT_MAX and FENCE_RADIUS
  at least :data:`FENCE_MARGIN_M` beyond the mission, and the same FENCE_ACTION rule.

PX4 (:func:`expected_px4`): COM_DISARM_PRFLT as DISARM_DELAY; MPC_Z_V_AUTO_UP / _DN (m/s) as the
climb and descent rates; RTL_RETURN_ALT (m; Return climbs to it unless higher already) = the return
level; with a planned fence GF_MAX_VER_DIST (m above home, 0 = off) = the ceiling, GF_MAX_HOR_DIST off
or beyond the mission, and GF_ACTION neither none / warning (0, 1: not enforced) nor Return (3) unless
every straight line home is clear (2 = Hold).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import LinkError, SafetyError
from ..link.connection import m
from ..link.params import read_param, set_param

MIN_DISARM_DELAY_S = 5
ARDUCOPTER_RATES = (2.5, 1.5)        # WPNAV_SPEED_UP, WPNAV_SPEED_DN defaults (m/s)
PX4_RATES = (3.0, 1.5)               # MPC_Z_V_AUTO_UP, MPC_Z_V_AUTO_DN defaults (m/s)
FENCE_MARGIN_M = 10.0
ALT_MAX, CIRCLE, POLYGON = 1, 2, 4   # FENCE_TYPE bits (AC_FENCE_TYPE_*)
PLAN_FENCE_TYPE = ALT_MAX | POLYGON
SMARTRTL_OR_LAND = 5                 # FENCE_ACTION
ARDUPILOT_FENCE_MARGIN = 2.0         # FENCE_MARGIN default (m)
_NAV_POS = (m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_LOITER_TIME, m.MAV_CMD_NAV_TAKEOFF, m.MAV_CMD_NAV_LAND)
I8, I32, F = m.MAV_PARAM_TYPE_INT8, m.MAV_PARAM_TYPE_INT32, m.MAV_PARAM_TYPE_REAL32
GF_HOLD, GF_RETURN = 2, 3            # PX4 GF_ACTION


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


def return_level_m(uav) -> float | None:
    """The altitude (m above home) at which a UAV whose mission ends with RTL starts home, else None."""
    items = uav.mission.items
    if not items or items[-1].command != m.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return None
    nav = [it for it in items[:-1] if it.command in _NAV_POS and (it.x or it.y)]
    return float(nav[-1].z) if nav else None


def planned_fence(uav, manifest: dict) -> dict | None:
    """The manifest's ``fence`` entry of a UAV whose plan carries a fence (ceiling and margin), else None."""
    if not uav.mission.fence:
        return None
    for u in manifest.get("uavs", []):
        if u.get("sysid") == uav.sysid and isinstance((u.get("fence") or {}).get("ceiling_m"), (int, float)):
            return u["fence"]
    return None


def _rtl_clear(manifest: dict) -> bool:
    return manifest.get("mission", {}).get("return") == "rtl"


def _action(s: int, values: dict, manifest: dict) -> list[Mismatch]:
    if int(values["FENCE_ACTION"]) in (1, 3) and not _rtl_clear(manifest):
        return [Mismatch(s, "FENCE_ACTION", values["FENCE_ACTION"], SMARTRTL_OR_LAND, I8,
                         "a breach would RTL in a straight line the plan has not cleared; 5 = SmartRTL "
                         "(back along the flown path) or land")]
    return []


def fence_settings(uav, manifest: dict, values: dict[str, float], px4: bool = False) -> list[Mismatch]:
    """The FENCE_* (``px4``: GF_*) parameters that differ from what enforces the UAV's planned fence."""
    fence = planned_fence(uav, manifest)
    if fence is None:
        return []
    if px4:
        return _fence_px4(uav, manifest, values, float(fence["ceiling_m"]))
    s, ceiling = uav.sysid, float(fence["ceiling_m"])
    margin = float(fence.get("margin_m", FENCE_MARGIN_M))
    out = []
    if values["FENCE_ENABLE"] != 1:
        out.append(Mismatch(s, "FENCE_ENABLE", values["FENCE_ENABLE"], 1, I8, "the uploaded fence is not enforced"))
    if int(values["FENCE_TYPE"]) != PLAN_FENCE_TYPE:
        out.append(Mismatch(s, "FENCE_TYPE", values["FENCE_TYPE"], PLAN_FENCE_TYPE, I8,
                            "the plan's ceiling and polygons: bits 0 and 2, no circle, no floor"))
    if abs(values["FENCE_ALT_MAX"] - ceiling) > 0.01:
        out.append(Mismatch(s, "FENCE_ALT_MAX", values["FENCE_ALT_MAX"], ceiling, F,
                            f"the plan's ceiling fence.ceiling_m = {ceiling:g} m"))
    if values["FENCE_MARGIN"] >= margin:
        out.append(Mismatch(s, "FENCE_MARGIN", values["FENCE_MARGIN"], min(ARDUPILOT_FENCE_MARGIN, margin / 2), F,
                            f"below the plan's fence margin {margin:g} m, or the vehicle acts on the fence "
                            "before its planned flight ends"))
    return out + _action(s, values, manifest)


def _common(uav, manifest: dict, values: dict[str, float], px4: bool) -> list[Mismatch]:
    """DISARM_DELAY / COM_DISARM_PRFLT and the vertical speeds, of either autopilot."""
    s, out, mission = uav.sysid, [], manifest.get("mission", {})
    disarm = "COM_DISARM_PRFLT" if px4 else "DISARM_DELAY"
    dd = values[disarm]
    if 0 < dd < MIN_DISARM_DELAY_S:
        out.append(Mismatch(s, disarm, dd, 10, F if px4 else I8, f"0 or at least {MIN_DISARM_DELAY_S} s, or the "
                            "vehicle may disarm between arming and the mission's start"))
    up = float(mission.get("climb_rate_m_s", PX4_RATES[0] if px4 else ARDUCOPTER_RATES[0]))
    dn = float(mission.get("descent_rate_m_s", PX4_RATES[1] if px4 else ARDUCOPTER_RATES[1]))
    scale = 1.0 if px4 else 100.0
    for name, rate in zip(("MPC_Z_V_AUTO_UP", "MPC_Z_V_AUTO_DN") if px4 else ("WPNAV_SPEED_UP", "WPNAV_SPEED_DN"),
                          (up, dn)):
        if abs(values[name] / scale - rate) > 0.05 * rate:
            out.append(Mismatch(s, name, values[name], rate if px4 else round(rate * 100), F,
                                f"the plan's timing assumes {rate:g} m/s"))
    return out


def _fence_px4(uav, manifest: dict, values: dict[str, float], ceiling: float) -> list[Mismatch]:
    s, out = uav.sysid, []
    if abs(values["GF_MAX_VER_DIST"] - ceiling) > 0.01:
        out.append(Mismatch(s, "GF_MAX_VER_DIST", values["GF_MAX_VER_DIST"], ceiling, F,
                            f"the plan's ceiling fence.ceiling_m = {ceiling:g} m"))
    far = _reach(uav)[1]
    if 0 < values["GF_MAX_HOR_DIST"] < far + FENCE_MARGIN_M:
        out.append(Mismatch(s, "GF_MAX_HOR_DIST", values["GF_MAX_HOR_DIST"], 0, F,
                            f"the mission goes {far:.0f} m from home; the inclusion polygon bounds it (0 = off)"))
    action = int(values["GF_ACTION"])
    if action in (0, 1) or (action == GF_RETURN and not _rtl_clear(manifest)):
        why = ("the uploaded fence would not be enforced" if action in (0, 1) else
               "a breach would return in a straight line the plan has not cleared")
        out.append(Mismatch(s, "GF_ACTION", action, GF_HOLD, I32, f"{why}; 2 = Hold"))
    return out


def expected_px4(uav, manifest: dict, values: dict[str, float], *, fence: bool = True) -> list[Mismatch]:
    """As :func:`expected`, for a PX4 vehicle."""
    out = _common(uav, manifest, values, px4=True)
    level = return_level_m(uav)
    if level is not None and abs(values["RTL_RETURN_ALT"] - math.floor(level * 100 + 1e-6) / 100) > 0.01:
        out.append(Mismatch(uav.sysid, "RTL_RETURN_ALT", values["RTL_RETURN_ALT"], math.floor(level * 100 + 1e-6)
                            / 100, F, f"its own return level {level:g} m, so every UAV flies home at its stacked level"))
    return out + (fence_settings(uav, manifest, values, px4=True) if fence else [])


def expected(uav, manifest: dict, values: dict[str, float], *, fence: bool = True) -> list[Mismatch]:
    """The mismatches of one ArduCopter vehicle's ``values`` against what its plan needs (``fence``: with the
    planned fence's settings, which ``gcs upload`` sets itself)."""
    s, out = uav.sysid, _common(uav, manifest, values, px4=False)
    level = return_level_m(uav)
    if level is not None and abs(values["RTL_ALT"] - math.floor(level * 100 + 1e-6)) > 1:
        out.append(Mismatch(s, "RTL_ALT", values["RTL_ALT"], math.floor(level * 100 + 1e-6), I32,
                            f"cm: its own return level {level:g} m, so every UAV flies home at its stacked level"))
    if planned_fence(uav, manifest) is not None:
        return out + (fence_settings(uav, manifest, values) if fence else [])
    if values.get("FENCE_ENABLE", 0) >= 1:
        ftype = int(values["FENCE_TYPE"])
        top, far = _reach(uav)
        if ftype & ALT_MAX and values["FENCE_ALT_MAX"] < top + FENCE_MARGIN_M:
            out.append(Mismatch(s, "FENCE_ALT_MAX", values["FENCE_ALT_MAX"], math.ceil(top + FENCE_MARGIN_M), F,
                                f"the mission climbs to {top:.1f} m"))
        if ftype & CIRCLE and values["FENCE_RADIUS"] < far + FENCE_MARGIN_M:
            out.append(Mismatch(s, "FENCE_RADIUS", values["FENCE_RADIUS"], math.ceil(far + FENCE_MARGIN_M), F,
                                f"the mission goes {far:.0f} m from home"))
        out += _action(s, values, manifest)
    return out


NAMES = ("DISARM_DELAY", "WPNAV_SPEED_UP", "WPNAV_SPEED_DN", "FENCE_ENABLE")
FENCE_NAMES = ("FENCE_TYPE", "FENCE_ACTION", "FENCE_ALT_MAX", "FENCE_RADIUS", "FENCE_MARGIN")
PX4_NAMES = ("COM_DISARM_PRFLT", "MPC_Z_V_AUTO_UP", "MPC_Z_V_AUTO_DN")
PX4_FENCE_NAMES = ("GF_ACTION", "GF_MAX_VER_DIST", "GF_MAX_HOR_DIST")


def _px4(link, uav) -> bool:
    return link.vehicles[uav.sysid].autopilot_name == "px4"


def read_values(link, uav, manifest: dict) -> dict[str, float]:
    """The parameters :func:`expected` (or :func:`expected_px4`) looks at, read from the vehicle."""
    rtl = return_level_m(uav) is not None
    if _px4(link, uav):
        names = PX4_NAMES + (("RTL_RETURN_ALT",) if rtl else ())
        names += PX4_FENCE_NAMES if planned_fence(uav, manifest) is not None else ()
        return {n: read_param(link, uav.sysid, n) for n in names}
    values = {n: read_param(link, uav.sysid, n) for n in NAMES + (("RTL_ALT",) if rtl else ())}
    if values["FENCE_ENABLE"] >= 1 or planned_fence(uav, manifest) is not None:
        values.update({n: read_param(link, uav.sysid, n) for n in FENCE_NAMES})
    return values


def apply(link, found: list[Mismatch], say=None) -> list[str]:
    """Set each mismatched parameter and read it back; LinkError naming one that does not stick."""
    done = []
    for mm in found:
        set_param(link, mm.sysid, mm.name, mm.want, mm.kind)
        back = read_param(link, mm.sysid, mm.name)
        if abs(back - mm.want) > 1e-3 * max(1.0, abs(mm.want)):
            raise LinkError(f"sysid {mm.sysid}: set {mm.name} to {mm.want:g} but the vehicle holds {back:g} "
                            f"({mm.why})")
        done.append(f"{mm.name} {mm.value:g} -> {back:g}")
        if say:
            say(f"sysid {mm.sysid}: {mm.name} set {mm.value:g} -> {back:g} (read back)")
    return done


def check_params(manifest: dict, uavs, by_sysid, *, set_them: bool, say=None, fence: bool = True) -> None:
    """Read each ArduPilot vehicle's parameters; refuse (SafetyError) on a mismatch unless ``set_them``
    (``fence`` False: leave the planned fence's settings to the fence upload)."""
    found: list[Mismatch] = []
    for u in uavs:
        link = by_sysid[u.sysid]
        if link.vehicles[u.sysid].autopilot_name not in ("ardupilot", "px4"):
            continue
        check = expected_px4 if _px4(link, u) else expected
        found += check(u, manifest, read_values(link, u, manifest), fence=fence)
    if not found:
        return
    if not set_them:
        raise SafetyError("vehicle parameters the plan cannot fly with: " + "; ".join(map(str, found))
                          + " — set them, or run again with --set-params")
    for mm in found:
        apply(by_sysid[mm.sysid], [mm], say)


def set_fence_params(link, uav, manifest: dict) -> list[str]:
    """After the fence upload: set the parameters that make the vehicle enforce the planned fence, read each
    back ('FENCE_ALT_MAX 100 -> 60', …); LinkError naming one the vehicle does not take."""
    if link.vehicles[uav.sysid].autopilot_name not in ("ardupilot", "px4") or planned_fence(uav, manifest) is None:
        return []
    return apply(link, fence_settings(uav, manifest, read_values(link, uav, manifest), px4=_px4(link, uav)))
