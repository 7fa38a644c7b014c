"""Formation kept in time: one pass over the built missions so that every tail reaches each of its
nav points when the head reaches its own (C3 held in flight, not only between nav points of the plan).

Each mission runs on its own clock, and the UAVs on lower stacked levels reach their cruise altitude
sooner and start the route early.  The pass therefore

1. **synchronises the start**: every UAV climbs vertically above its launch spot to its level and
   holds there with ``MAV_CMD_NAV_DELAY`` (param1 = seconds, params 2–4 = −1: no time of day) until
   one common moment, ``start_margin_s`` after the slowest (highest) UAV is expected there; then all
   join their slots together.  Holding above the spots rather than in the slots keeps C3 during the
   climb: the head–tail distance there is at most that at the top of the climb, which the planner
   checks (a slot-holding tail would wait up to r_ij away from a head still climbing at its spot).  NAV_DELAY is a
   mission command of both ArduPilot (Copter holds position) and PX4 (navigator's NAV_CMD_DELAY),
   has no position (MAV_FRAME_MISSION, which PX4 requires) and, unlike NAV_LOITER_TIME, is not
   taken for an HP by ``gcs fly`` or ``gcs review``;
2. **equalises every leg**: the anchors are the nav points from the top of the climb to the point above
   the launch spot before NAV_LAND — every one of them when all UAVs have as many (they correspond one
   to one: the tails' moves out to their service stations at an HP and back are the head's zero-length
   legs there), else the top of the climb, the slot, each HP (NAV_LOITER_TIME, in order) and the return
   point.  Each leg gets a ``MAV_CMD_DO_CHANGE_SPEED`` (where any UAV's speed changes) so that it takes
   every UAV as long as the slowest one at the template's cruise speed — no UAV flies faster than the
   template says; a leg too short to be slowed below ``V_MIN_M_S`` is flown at cruise speed and ended
   with a NAV_DELAY (the head waiting at an HP while the tails move to their stations).  Every UAV gets
   the same items, with its own values.

Times come from a kinematic model of the autopilot (:data:`RATES`): horizontal legs at the mission
speed, climbs and descents at the autopilot's default vertical speeds (ArduCopter WPNAV_SPEED_UP
2.5 m/s, WPNAV_SPEED_DN 1.5 m/s; PX4 MPC_Z_V_AUTO_UP 3 m/s, MPC_Z_V_AUTO_DN 1.5 m/s), a leg taking
the longer of its horizontal time (to within the 2 m waypoint radius, where both autopilots turn to the
next one) and its vertical time; acceleration is neglected (the start margin and the
equal structure of the missions absorb it).  A vehicle configured with other speeds desynchronises:
``gcs fly`` watches the head–tail distances in flight.  The return by RTL is not synchronised.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from ..errors import SafetyError
from .items import Mission, MissionItem, mavlink2
from .templates import MissionTemplate

C = mavlink2
EARTH_R_M = 6378137.0
#: the common start moment comes this long after the slowest UAV is expected at the top of its climb (s)
START_MARGIN_S = 5.0
#: a leg that would have to be flown slower than this is flown at the cruise speed and held at its end
V_MIN_M_S = 1.0


@dataclass(frozen=True)
class Rates:
    """Vertical speeds (m/s) an autopilot flies a mission with by default, and the radius (m) within which it
    takes a waypoint as reached and turns to the next one (ArduCopter WPNAV_RADIUS, PX4 NAV_ACC_RAD)."""

    up_m_s: float
    down_m_s: float
    radius_m: float = 2.0


RATES = {"ardupilot": Rates(2.5, 1.5), "px4": Rates(3.0, 1.5)}
_NAV_POS = frozenset((C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_LOITER_TIME, C.MAV_CMD_NAV_TAKEOFF,
                      C.MAV_CMD_NAV_LAND, C.MAV_CMD_NAV_SPLINE_WAYPOINT))


@dataclass(frozen=True)
class Timing:
    """What the pass decided: the common start moment (s after each mission starts) and the hold and
    section speeds of every UAV (head first), and each UAV's modelled flight time (s)."""

    start_s: float
    holds_s: tuple[float, ...]
    section_s: tuple[float, ...]
    speeds_m_s: tuple[tuple[float, ...], ...]
    flight_s: tuple[float, ...]


def _leg(a: MissionItem, b: MissionItem) -> tuple[float, float]:
    """(horizontal, vertical) metres from nav item a to nav item b (flat earth: metres over kilometres)."""
    k = math.pi / 180.0 * EARTH_R_M
    dn = (b.x - a.x) * 1e-7 * k
    de = (b.y - a.y) * 1e-7 * k * math.cos(math.radians(a.x * 1e-7))
    return math.hypot(dn, de), b.z - a.z


def _leg_s(h: float, dz: float, speed: float, rates: Rates) -> float:
    """A leg's time: the longer of its horizontal part (to within the waypoint radius) and its vertical part."""
    return max(max(h - rates.radius_m, 0.0) / speed, dz / rates.up_m_s if dz > 0 else -dz / rates.down_m_s)


def _hold_s(it: MissionItem) -> float:
    if it.command in (C.MAV_CMD_NAV_LOITER_TIME, C.MAV_CMD_NAV_DELAY, C.MAV_CMD_NAV_WAYPOINT):
        return max(0.0, float(it.param1))
    return 0.0


def timeline(items: Sequence[MissionItem], cruise_m_s: float, rates: Rates) -> list[float]:
    """Modelled time (s after start) at which each item is reached (left, for a hold), per item."""
    t, speed, prev, out = 0.0, cruise_m_s, None, []
    for it in items:
        if it.command == C.MAV_CMD_DO_CHANGE_SPEED and it.param2 > 0:
            speed = float(it.param2)
        elif it.command == C.MAV_CMD_NAV_TAKEOFF:
            t += _leg_s(0.0, it.z, speed, rates)
            prev = it
        elif it.command == C.MAV_CMD_NAV_LAND and prev is not None:     # over the landing point, then down
            t += _leg(prev, it)[0] / speed if (it.x, it.y) != (0, 0) else 0.0
            t += max(prev.z, 0.0) / rates.down_m_s
        elif it.command in _NAV_POS and prev is not None:
            t += _leg_s(*_leg(prev, it), speed, rates)
            prev = it
        t += _hold_s(it)
        out.append(t)
    return out


def _anchors(items: Sequence[MissionItem]) -> list[int]:
    """Indices of the anchors: the top of the climb, the first route point, every NAV_LOITER_TIME and the
    point before NAV_LAND."""
    take = next((i for i, it in enumerate(items) if it.command == C.MAV_CMD_NAV_TAKEOFF), None)
    if take is None:
        return []
    spot = (items[take].x, items[take].y)
    first = next((i for i, it in enumerate(items) if i > take and it.command in _NAV_POS
                  and (it.x, it.y) != spot), None)
    if first is None:
        return []
    top = max(i for i in range(take, first) if items[i].command in _NAV_POS)
    out = [top, first] + [i for i, it in enumerate(items) if i > first and it.command == C.MAV_CMD_NAV_LOITER_TIME]
    land = next((i for i, it in enumerate(items) if it.command == C.MAV_CMD_NAV_LAND), None)
    if land is not None:
        before = max(i for i in range(land) if items[i].command in _NAV_POS)
        if before > out[-1]:
            out.append(before)
    return out


def _section(items, lo: int, hi: int, rates: Rates) -> tuple[tuple[tuple[float, float], ...], float]:
    """What the flight time from anchor ``lo`` (after its hold) to arriving at anchor ``hi`` depends on besides
    the speed: per leg (horizontal metres beyond the waypoint radius, vertical seconds), and the holds."""
    nav = [it for it in items[lo:hi + 1] if it.command in _NAV_POS]
    legs = []
    for a, b in zip(nav, nav[1:]):
        h, dz = _leg(a, b)
        legs.append((max(h - rates.radius_m, 0.0), dz / rates.up_m_s if dz > 0 else -dz / rates.down_m_s))
    return tuple(legs), sum(_hold_s(it) for it in nav[1:-1])


def _section_time(section, speed: float) -> float:
    """:func:`_leg_s` summed over the section's legs at ``speed``, plus its holds."""
    legs, holds = section
    total = 0
    for h, v in legs:
        total += max(h / speed, v)
    return total + holds


def _section_s(items, lo: int, hi: int, speed: float, rates: Rates) -> float:
    """Flight time from anchor ``lo`` (after its hold) to arriving at anchor ``hi`` at ``speed``."""
    return _section_time(_section(items, lo, hi, rates), speed)


def _speed_for(items, lo: int, hi: int, target_s: float, cruise: float, rates: Rates) -> float:
    """The horizontal speed (≤ cruise) at which the section takes ``target_s`` (bisection)."""
    section = _section(items, lo, hi, rates)
    if _section_time(section, cruise) >= target_s - 1e-6:
        return cruise
    a, b = 0.05, cruise
    for _ in range(60):
        mid = 0.5 * (a + b)
        if _section_time(section, mid) > target_s:
            a = mid
        else:
            b = mid
    return b


def _legs(flights: list[list[MissionItem]]) -> list[list[int]]:
    """Anchors of every UAV: each nav point from the top of the climb to the return point when every UAV has
    the same number of them (they correspond one to one, as ``gcs review`` checks), else the coarse anchors."""
    coarse = [_anchors(f) for f in flights]
    if not coarse[0] or any(len(a) != len(coarse[0]) for a in coarse):
        raise SafetyError("formation timing: the UAVs' missions do not have the same anchors (first route point, "
                          f"HPs, return point): {[len(a) for a in coarse]}; cannot keep the formation in time")
    fine = [[i for i in range(a[0], a[-1] + 1) if f[i].command in _NAV_POS] for f, a in zip(flights, coarse)]
    return fine if all(len(a) == len(fine[0]) for a in fine) else coarse


def synchronise(missions: Sequence[Mission], template: MissionTemplate, autopilot: str, *,
                start_margin_s: float = START_MARGIN_S) -> tuple[tuple[Mission, ...], Timing]:
    """The missions (head first) with the synchronised start and per-leg speeds (module docstring)."""
    rates, cruise = RATES[autopilot], template.cruise_speed_m_s
    flights = [list(m.flight_items) for m in missions]
    anchors = _legs(flights)
    arrive = [timeline(f, cruise, rates)[a[0]] for f, a in zip(flights, anchors)]
    start = math.ceil(max(arrive) + start_margin_s)
    holds = [round(start - t, 1) for t in arrive]
    n_leg = len(anchors[0]) - 1

    def dwell(f, a, k):             # the hold at the leg's first anchor (its own, after the start)
        return _hold_s(f[a[k]]) if k > 0 else 0.0
    leg_s = [max(dwell(f, a, k) + _section_s(f, a[k], a[k + 1], cruise, rates) for f, a in zip(flights, anchors))
             for k in range(n_leg)]
    speeds, ends = [], []           # per UAV and leg: speed, and the hold at the leg's end (a leg too short to slow)
    for f, a in zip(flights, anchors):
        v_u, end_u = [], []
        for k in range(n_leg):
            target = leg_s[k] - dwell(f, a, k)
            v = _speed_for(f, a[k], a[k + 1], target, cruise, rates)
            end = 0.0
            if v < V_MIN_M_S:
                v, end = cruise, target - _section_s(f, a[k], a[k + 1], cruise, rates)
            v_u.append(round(v, 3))
            end_u.append(round(end, 1))
        speeds.append(v_u)
        ends.append(end_u)
    # the same items for every UAV (only their values differ): a speed where any UAV's changes, a hold at a
    # leg's end where any UAV needs one
    new_speed = [k == 0 or any(v[k] != v[k - 1] for v in speeds) for k in range(n_leg)]
    end_hold = [any(e[k] > 0.05 for e in ends) for k in range(n_leg)]
    out, flight_s = [], []
    for m, f, a, hold, v, end in zip(missions, flights, anchors, holds, speeds, ends):
        body: list[MissionItem] = []
        pending = None                  # the leg's speed, set just before its first nav item
        where = {i: k for k, i in enumerate(a)}
        for i, it in enumerate(f):
            if pending is not None and it.command in _NAV_POS:
                body.append(pending)
                pending = None
            body.append(it)
            k = where.get(i)
            if k is None:
                continue
            if k == 0:
                body.append(MissionItem.cmd(C.MAV_CMD_NAV_DELAY, hold, -1.0, -1.0, -1.0))
            elif end_hold[k - 1]:
                body.append(MissionItem.cmd(C.MAV_CMD_NAV_DELAY, end[k - 1], -1.0, -1.0, -1.0))
            if k < n_leg and new_speed[k]:
                pending = MissionItem.cmd(C.MAV_CMD_DO_CHANGE_SPEED, _speed_type(f), v[k], -1.0, 0.0)
        flight_s.append(timeline(body, cruise, rates)[-1])
        new = Mission.assemble(body, autopilot=m.autopilot, home=m.home, cruise_speed_m_s=m.cruise_speed_m_s,
                               vehicle_type=m.vehicle_type, hover_speed_m_s=m.hover_speed_m_s,
                               fence=m.fence, rally=m.rally)
        limit = template.max_items(autopilot)
        if len(new.items) > limit:
            raise SafetyError(f"formation timing: a mission has {len(new.items)} items once synchronised, more than "
                              f"the {limit} {autopilot} holds; use fewer HPs or a coarser --cell")
        out.append(new)
    return tuple(out), Timing(float(start), tuple(holds), tuple(leg_s), tuple(tuple(v) for v in speeds),
                              tuple(flight_s))


def unsynchronised(missions: Sequence[Mission], template: MissionTemplate, autopilot: str
                   ) -> tuple[tuple[Mission, ...], Timing]:
    """The missions as built, each on its own clock, with their modelled flight times (for comparison)."""
    rates = RATES[autopilot]
    flight_s = tuple(timeline(list(m.flight_items), template.cruise_speed_m_s, rates)[-1] for m in missions)
    return tuple(missions), Timing(0.0, (0.0,) * len(missions), (), (), flight_s)


def _speed_type(items: Sequence[MissionItem]) -> float:
    """DO_CHANGE_SPEED param1 (speed type) of the mission's own speed item (ground speed if none)."""
    first = next((it for it in items if it.command == C.MAV_CMD_DO_CHANGE_SPEED), None)
    return float(first.param1) if first is not None else 1.0


__all__ = ["RATES", "START_MARGIN_S", "Rates", "Timing", "synchronise", "timeline", "unsynchronised"]
