"""Kinematic flight of a mission: takeoff, straight legs at the mission speed, loiter time, land.

Speeds are the vehicle's parameters (ArduCopter's defaults: WPNAV_SPEED 10 m/s, WPNAV_SPEED_UP 2.5 m/s,
WPNAV_SPEED_DN 1.5 m/s, LAND_SPEED 0.5 m/s below 10 m) unless a DO_CHANGE_SPEED sets the horizontal speed;
a waypoint counts as reached within WPNAV_RADIUS (2 m).  Positions are propagated on a local
flat-earth tangent (good to centimetres over a few kilometres), in simulated seconds
(wall-clock × speedup).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .dialect import mavlink2 as m
from .storage import Item

EARTH_R_M = 6378137.0
SPEED_M_S, UP_M_S, DOWN_M_S, LAND_M_S, RADIUS_M = 10.0, 2.5, 1.5, 0.5, 2.0
RTL_ALT_M = 15.0
_NAV = (m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_SPLINE_WAYPOINT, m.MAV_CMD_NAV_LOITER_TIME,
        m.MAV_CMD_NAV_LOITER_UNLIM, m.MAV_CMD_NAV_LOITER_TURNS, m.MAV_CMD_NAV_TAKEOFF,
        m.MAV_CMD_NAV_LAND, m.MAV_CMD_NAV_RETURN_TO_LAUNCH, m.MAV_CMD_NAV_LOITER_TO_ALT,
        m.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT, m.MAV_CMD_NAV_VTOL_TAKEOFF, m.MAV_CMD_NAV_VTOL_LAND)


@dataclass
class Pose:
    """Position (degrees, metres above home) and velocity (m/s, NED) of the vehicle."""

    lat: float
    lon: float
    alt_m: float
    vn: float = 0.0
    ve: float = 0.0
    vd: float = 0.0


class MissionFlight:
    """Flies ``items`` (seq 0 = home) from ``start_seq``; call :meth:`step` with simulated seconds."""

    def __init__(self, items: list[Item], home: tuple[float, float, float], pose: Pose, start_seq: int = 1,
                 px4: bool = False, *, speed_m_s: float = SPEED_M_S, up_m_s: float = UP_M_S,
                 down_m_s: float = DOWN_M_S, land_m_s: float = LAND_M_S, rtl_alt_m: float = RTL_ALT_M) -> None:
        self.items = items
        self.home = home
        self.pose = pose
        self.seq = max(start_seq, 0 if px4 else 1)
        self.speed_m_s = speed_m_s
        self.up_m_s, self.down_m_s, self.land_m_s, self.rtl_alt_m = up_m_s, down_m_s, land_m_s, rtl_alt_m
        self.hold_left_s: float | None = None
        self.reached: list[int] = []     # MISSION_ITEM_REACHED to report
        self.landed = False
        self.done = False
        self._jumps: dict[int, int] = {}
        self._skip_non_nav()

    # ------------------------------------------------------------------ helpers
    def _skip_non_nav(self) -> None:
        """Run DO_/CONDITION_ items up to the next NAV item (DO_CHANGE_SPEED and DO_JUMP act)."""
        for _ in range(10000):
            if self.seq >= len(self.items):
                self.done = True
                return
            it = self.items[self.seq]
            if it.command in _NAV:
                return
            if it.command == m.MAV_CMD_DO_CHANGE_SPEED and it.param2 > 0:
                self.speed_m_s = float(it.param2)
            if it.command == m.MAV_CMD_DO_JUMP:
                left = self._jumps.setdefault(self.seq, int(it.param2))
                if left != 0 and 0 < int(it.param1) < len(self.items):
                    self._jumps[self.seq] = left - 1
                    self.seq = int(it.param1)
                    continue
            self.seq += 1
        self.done = True

    def _target(self, it: Item) -> tuple[float, float, float]:
        """(lat, lon, alt above home) of a NAV item; 0/0 lat/lon means 'here'."""
        lat, lon = (it.x * 1e-7, it.y * 1e-7) if (it.x or it.y) else (self.pose.lat, self.pose.lon)
        alt = float(it.z)
        if it.frame in (m.MAV_FRAME_GLOBAL, m.MAV_FRAME_GLOBAL_INT):
            alt -= self.home[2]
        if it.command in (m.MAV_CMD_NAV_LAND, m.MAV_CMD_NAV_VTOL_LAND):
            alt = self.pose.alt_m
        if it.command == m.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            lat, lon, alt = self.home[0], self.home[1], max(self.pose.alt_m, self.rtl_alt_m)
        if it.command in (m.MAV_CMD_NAV_TAKEOFF, m.MAV_CMD_NAV_VTOL_TAKEOFF):
            lat, lon = self.pose.lat, self.pose.lon
        return lat, lon, alt

    def _move_to(self, lat: float, lon: float, alt: float, dt: float) -> bool:
        """Move toward a point for ``dt`` s; True once within WPNAV_RADIUS (horizontal) and 0.5 m (vertical)."""
        p = self.pose
        k = math.pi / 180.0 * EARTH_R_M
        dn, de = (lat - p.lat) * k, (lon - p.lon) * k * math.cos(math.radians(p.lat))
        du = alt - p.alt_m
        dist = math.hypot(dn, de)
        step_h = min(dist, self.speed_m_s * dt)
        step_v = max(-self.down_m_s * dt, min(self.up_m_s * dt, du))
        if dist > 1e-9:
            p.lat += dn * step_h / dist / k
            p.lon += de * step_h / dist / (k * math.cos(math.radians(p.lat)))
        p.alt_m += step_v
        p.vn, p.ve = (dn / dist * step_h / dt, de / dist * step_h / dt) if dist > 1e-9 and dt > 0 else (0.0, 0.0)
        p.vd = -step_v / dt if dt > 0 else 0.0
        return dist - step_h <= RADIUS_M and abs(du - step_v) <= 0.5

    def _hold_s(self, it: Item) -> float:
        if it.command == m.MAV_CMD_NAV_LOITER_TIME:
            return max(0.0, float(it.param1))
        if it.command in (m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_SPLINE_WAYPOINT):
            return max(0.0, float(it.param1))
        if it.command == m.MAV_CMD_NAV_LOITER_TURNS:
            radius = abs(float(it.param3)) or 10.0
            return float(it.param1) * 2 * math.pi * radius / self.speed_m_s
        if it.command == m.MAV_CMD_NAV_LOITER_UNLIM:
            return math.inf
        return 0.0

    def _advance(self) -> None:
        self.reached.append(self.seq)
        self.seq += 1
        self.hold_left_s = None
        self._skip_non_nav()

    # ------------------------------------------------------------------ stepping
    def step(self, dt: float) -> None:
        """Advance the flight by ``dt`` simulated seconds (in small sub-steps)."""
        while dt > 1e-9 and not self.done:
            h = min(dt, 0.1)
            dt -= h
            it = self.items[self.seq]
            if self.hold_left_s is not None:
                self.pose.vn = self.pose.ve = self.pose.vd = 0.0
                self.hold_left_s -= h
                if self.hold_left_s <= 0:
                    self._advance()
                continue
            if it.command in (m.MAV_CMD_NAV_LAND, m.MAV_CMD_NAV_VTOL_LAND, m.MAV_CMD_NAV_RETURN_TO_LAUNCH) \
                    and self._landing(it, h):
                self.landed = True
                self._advance()
                self.done = True
                continue
            if it.command in (m.MAV_CMD_NAV_LAND, m.MAV_CMD_NAV_VTOL_LAND, m.MAV_CMD_NAV_RETURN_TO_LAUNCH):
                continue
            if self._move_to(*self._target(it), h):
                self.hold_left_s = self._hold_s(it)
                if self.hold_left_s <= 0:
                    self._advance()

    def _landing(self, it: Item, h: float) -> bool:
        """Fly over the landing point, then descend (LAND_SPEED in the last 10 m); True on touchdown."""
        lat, lon, alt = self._target(it)
        p = self.pose
        k = math.pi / 180.0 * EARTH_R_M
        far = math.hypot((lat - p.lat) * k, (lon - p.lon) * k * math.cos(math.radians(p.lat))) > RADIUS_M
        if far:
            self._move_to(lat, lon, alt, h)
            return False
        rate = self.land_m_s if p.alt_m <= 10.0 else self.down_m_s
        step = min(p.alt_m, rate * h)
        p.alt_m -= step
        p.vn = p.ve = 0.0
        p.vd = step / h if h > 0 else 0.0
        if p.alt_m <= 0.01:
            p.alt_m, p.vd = 0.0, 0.0
            return True
        return False
