"""Mission items of one UAV from its flight path and the mission template (docs/output-files.md).

What a mission flies: take off vertically at the UAV's own launch spot to its
cruise level, set the cruise speed, join its formation slot, follow the head's
route shifted by its offset (``NAV_WAYPOINT``); at every HP fly from the slot to
its service station (gcs/footprint.py), hover there ``dwell_s``
(``NAV_LOITER_TIME``) and fly back to the slot (``NAV_WAYPOINT``s; the head's
station is the HP); fly the planned path back above its launch spot and land
there (``NAV_LAND``).  Every nav item is in MAV_FRAME_GLOBAL_RELATIVE_ALT.
"""

from __future__ import annotations

import numpy as np

from ..errors import SafetyError
from ..geo import LocalFrame
from .items import Home, Mission, MissionItem, mavlink2
from .templates import MissionTemplate

FRAME = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT
SPEED_TYPE = {"air": 0, "ground": 1}    # DO_CHANGE_SPEED param1 (MAVLink SPEED_TYPE)


def _nav(frame: LocalFrame, command: int, e: float, n: float, alt_m: float, *params: float,
         frame_id: int = FRAME) -> MissionItem:
    lon, lat = frame.to_geodetic(e, n)
    return MissionItem.nav(command, float(lat), float(lon), float(alt_m), *params, frame=frame_id)


def build_mission(frame: LocalFrame, spot_m, track_m: np.ndarray, hp_vertices, template: MissionTemplate,
                  autopilot: str, *, uav: str = "uav", rtl: bool = False, rtl_from: int | None = None,
                  frame_id: int = FRAME, spot_alts_m: tuple[float, float] | None = None,
                  home_alt_m: float = 0.0) -> Mission:
    """Items of one UAV: ``spot_m`` (east, north) launch spot, ``track_m`` (T, 3) its cruise track.

    ``hp_vertices`` are the indices in ``track_m`` of the HPs (loiter there).
    With ``rtl`` the mission ends with ``NAV_RETURN_TO_LAUNCH`` right after the
    last HP (the caller has checked that the straight line home is clear), or after track
    vertex ``rtl_from`` when given (e.g. back in the cruise slot after the last hover move);
    otherwise it flies the planned return and lands with ``NAV_LAND``.
    ``frame_id`` is the nav items' frame (MAV_FRAME_GLOBAL_TERRAIN_ALT for ``--alt-frame terrain``:
    ``track_m``'s altitudes are then above the ground below each point), ``spot_alts_m`` the
    take-off and return levels above the launch spot when they differ from the track's first and
    last altitudes, ``home_alt_m`` the launch spot's elevation (m AMSL) written as home.
    Raises SafetyError when the mission exceeds the autopilot's item limit.
    """
    e0, n0 = (float(v) for v in spot_m)
    track = np.asarray(track_m, dtype=float)
    hp = set(int(v) for v in hp_vertices)
    cruise_in, cruise_out = ((float(track[0, 2]), float(track[-1, 2])) if spot_alts_m is None
                             else (float(spot_alts_m[0]), float(spot_alts_m[1])))
    take = cruise_in if template.takeoff_alt_m is None else min(template.takeoff_alt_m, cruise_in)
    items = [_nav(frame, mavlink2.MAV_CMD_NAV_TAKEOFF, e0, n0, take, frame_id=frame_id)]
    if take < cruise_in:
        items.append(_nav(frame, mavlink2.MAV_CMD_NAV_WAYPOINT, e0, n0, cruise_in, 0.0,
                          template.acceptance_radius_m, frame_id=frame_id))
    items.append(MissionItem.cmd(mavlink2.MAV_CMD_DO_CHANGE_SPEED, SPEED_TYPE[template.speed_type],
                                 template.cruise_speed_m_s, -1.0, 0.0))
    last = (max(hp) if rtl_from is None else int(rtl_from)) if (rtl and hp) else len(track) - 1
    for v, (e, n, u) in enumerate(track[:last + 1]):
        if v in hp:
            items.append(_nav(frame, mavlink2.MAV_CMD_NAV_LOITER_TIME, e, n, u, template.dwell_s, frame_id=frame_id))
        else:
            items.append(_nav(frame, mavlink2.MAV_CMD_NAV_WAYPOINT, e, n, u, 0.0, template.acceptance_radius_m,
                              frame_id=frame_id))
    if rtl:
        items.append(MissionItem.cmd(mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH))
    else:
        items.append(_nav(frame, mavlink2.MAV_CMD_NAV_WAYPOINT, e0, n0, cruise_out, 0.0,
                          template.acceptance_radius_m, frame_id=frame_id))
        items.append(_nav(frame, mavlink2.MAV_CMD_NAV_LAND, e0, n0, 0.0, frame_id=frame_id))
    lon, lat = frame.to_geodetic(e0, n0)
    mission = Mission.assemble(items, autopilot=autopilot, home=Home.from_deg(float(lat), float(lon), float(home_alt_m)),
                               cruise_speed_m_s=template.cruise_speed_m_s)
    limit = template.max_items(autopilot)
    if len(mission.items) > limit:
        raise SafetyError(f"{uav}: the mission has {len(mission.items)} items, more than the {limit} "
                          f"{autopilot} holds (template {template.name} [max_items]); use fewer HPs or a "
                          "coarser --cell")
    return mission
