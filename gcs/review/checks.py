"""Independent checks of a written plan (issue 7): what will really be flown, read back from the files.

Each check is a pure function of the :class:`~gcs.review.load.PlanData` read
from the directory and returns a frozen :class:`CheckResult` (name, passed,
figure, detail).  Distances are compared with a tolerance of
:data:`TOL_M` = 2 cm: the files quantise positions to 1e-7 degree (about 1 cm)
and altitudes to float32.

=================  ==================================================================================
``files``          every .waypoints has its .plan twin with the same items, home item at the launch spot
``obstacles``      every path (climb and descent columns included), sampled ≤ 2 m, keeps clearance_m
                   from every obstacle prism (3D distance)
``no_fly``         no segment comes closer than clearance_m (horizontally, any altitude) to a no-fly zone
``altitude_band``  every cruise item inside [alt_min_m, alt_max_m]
``a2a_range``      C3: the i-th nav point of every tail within r_ij (radio model) of the head's i-th
``separation``     the whole paths of any two UAVs ≥ min_separation_m apart (exact segment distance)
``coverage``       C5: Υ of the site's GUs served as flown (slant ≤ d_jm from a tail's loiter) ≥ Υ_Th
``link_budget``    eq. (7) at the flown head–tail distances; eq. (11) at every served GU's slant distance
``mission_items``  items per mission ≤ the autopilot's limit
``endurance``      flight distance / cruise speed + dwell ≤ the usable endurance
``way_home``       last item NAV_LAND at the launch spot after a planned return leg
``nav_points``     the same number of nav points, and the same HP loiters, for every UAV
``geofence``       inside each .plan's inclusion polygon, outside its exclusions, under the ceiling, by the
                   fence margin; every no-fly zone fenced; a rally point at each launch spot (fence_check.py)
=================  ==================================================================================

The coverage, A2A and link checks live in :mod:`gcs.review.coverage`.  Operator
floors (``gcs review --clearance --min-separation --threshold --radio``) replace the
manifest's limits before any check runs (:func:`~gcs.review.coverage.with_floors`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from ..errors import ConfigError, SafetyError
from ..mission.items import command_name
from ..mission.templates import load_template
from ..swarm import min_path_separation_m
from .coverage import check_a2a, check_coverage, check_link_budget, radio_config, served_users, with_floors
from .fence_check import check_geofence
from .geometry import GROUND, obstacle_clearance
from .load import LAND_COMMANDS, C, PlanData, path_length_m, read_plan_dir
from ..wording import count

TOL_M = 0.02


@dataclass(frozen=True)
class CheckResult:
    """The outcome of one check: ``figure`` is the number behind it, ``detail`` says where and why."""

    name: str
    passed: bool
    figure: str
    detail: str = ""


@dataclass(frozen=True)
class Review:
    """Every check of a plan directory, and what the report draws (the parsed files, covered GUs)."""

    checks: tuple[CheckResult, ...]
    data: PlanData
    covered: np.ndarray               # (M,) bool: GU served as flown (slant ≤ d_jm from a tail's loiter)
    clearance_m: tuple[float, ...]    # least 3D obstacle clearance per UAV (inf: no obstacle)
    endurance_s: float | None         # usable flight time the endurance check used
    served_by: np.ndarray | None = None   # (M,) sysid of the UAV serving each GU (0: none)

    @property
    def passed(self) -> bool:
        """True when every check passed."""
        return all(c.passed for c in self.checks)

    @property
    def failed(self) -> frozenset[str]:
        """Names of the checks that failed."""
        return frozenset(c.name for c in self.checks if not c.passed)

    def check(self, name: str) -> CheckResult:
        """The check called ``name``."""
        return next(c for c in self.checks if c.name == name)


def _where(p) -> str:
    return f"(east {p[0]:.1f}, north {p[1]:.1f}, up {p[2]:.1f}) m"


def check_files(d: PlanData) -> CheckResult:
    """The .plan of every UAV holds the .waypoints' items; item count and home position match the manifest."""
    bad = []
    for u in d.uavs:
        bad += [f"uav{u.sysid}: {x}" for x in u.plan_diff[:3]]
        if u.manifest_items >= 0 and u.manifest_items != len(u.mission.items):
            bad.append(f"uav{u.sysid}: {len(u.mission.items)} items, the manifest says {u.manifest_items}")
        if np.all(np.isfinite(u.home_m)) and np.hypot(*(u.home_m - u.launch_m)) > 1.0:
            bad.append(f"uav{u.sysid}: home item {np.hypot(*(u.home_m - u.launch_m)):.1f} m from its launch spot")
    files = 2 * len(d.uavs)
    return CheckResult("files", not bad, f"{files} mission files agree" if not bad else count(len(bad), "mismatch"),
                       "; ".join(bad[:6]) or "each .plan holds the same items as its .waypoints")


def check_obstacles(d: PlanData, clearance) -> CheckResult:
    """Least 3D distance of every UAV's sampled path to every obstacle prism ≥ clearance_m."""
    need = d.limit("clearance_m")
    if not d.site.obstacles and d.site.terrain is None:
        return CheckResult("obstacles", True, "no obstacles in the site", "")
    worst = int(np.argmin([c[0] for c in clearance]))
    dist = clearance[worst][0]
    per = ", ".join(f"uav{u.sysid} {c[0]:.1f} m" for u, c in zip(d.uavs, clearance))
    ok = dist >= need - TOL_M
    detail = f"least clearance per UAV: {per}"
    if not ok:
        u, (dd, p, j) = d.uavs[worst], clearance[worst]
        if j == GROUND:
            detail = f"{u.name} is {dd:.1f} m above the ground (DEM) at {_where(p)}; {detail}"
        else:
            o = d.site.obstacles[j]
            what = "inside" if dd <= 0 else f"{dd:.1f} m from"
            detail = (f"{u.name} is {what} obstacle feature {o.index}{' ' + o.name if o.name else ''} "
                      f"({o.height_m:g} m tall) at {_where(p)}; {detail}")
    return CheckResult("obstacles", ok, f"min {dist:.1f} m (uav{d.uavs[worst].sysid}), need ≥ {need:g} m", detail)


def check_no_fly(d: PlanData) -> CheckResult:
    """Least horizontal distance of every segment (any altitude) to every no-fly zone ≥ clearance_m."""
    need = d.limit("clearance_m")
    if not d.site.nofly:
        return CheckResult("no_fly", True, "no no-fly zones in the site", "")
    zones = shapely.union_all([z.footprint for z in d.site.nofly])
    best = (math.inf, None)
    for u in d.uavs:
        p = u.path_m
        segs = shapely.linestrings(np.stack([p[:-1, :2], p[1:, :2]], axis=1)) if len(p) > 1 else \
            shapely.points(p[:, :2])
        dist = shapely.distance(segs, zones)
        k = int(np.argmin(dist))
        if dist[k] < best[0]:
            best = (float(dist[k]), u, segs[k])
    dist, u, seg = best
    ok = dist >= need - TOL_M
    e, n = np.asarray(shapely.shortest_line(seg, zones).coords)[0]
    detail = "" if ok else (f"{u.name} {'enters' if dist <= 0 else f'comes {dist:.1f} m from'} a no-fly zone "
                            f"at (east {e:.1f}, north {n:.1f}) m")
    return CheckResult("no_fly", ok, f"min {dist:.1f} m (uav{u.sysid}), need ≥ {need:g} m", detail)


def check_altitude(d: PlanData) -> CheckResult:
    """Every cruise item (between take-off and landing) flies inside [alt_min_m, alt_max_m]."""
    lo, hi = d.limit("alt_min_m"), d.limit("alt_max_m")
    alts, bad = [], []
    for u in d.uavs:
        m = u.cruise_mask
        z = u.nav_m[:, 2].copy()
        if d.site.terrain is not None:       # the band is above the ground below each item
            z = z - d.site.terrain.ground_m(u.nav_m[:, 0], u.nav_m[:, 1])
        agl_all, z = z, z[m]
        alts.append(z)
        for i in np.flatnonzero(m):
            a = agl_all[i]
            if a < lo - TOL_M or a > hi + TOL_M:
                bad.append(f"{u.name} item {u.nav_seq[i]} ({command_name(u.nav_cmd[i])}) at {a:.1f} m")
    z = np.concatenate(alts) if alts else np.zeros(0)
    if z.size == 0:
        return CheckResult("altitude_band", False, "no cruise items", "the missions hold no cruise items")
    fig = f"{z.min():.1f}–{z.max():.1f} m in {lo:g}–{hi:g} m"
    return CheckResult("altitude_band", not bad, fig, "; ".join(bad[:5]) + (" …" if len(bad) > 5 else ""))


def check_separation(d: PlanData) -> CheckResult:
    """Least distance between the whole paths of any two UAVs ≥ min_separation_m (exact segment–segment)."""
    need = d.limit("min_separation_m")
    if len(d.uavs) < 2:
        return CheckResult("separation", True, "one UAV", "")
    sep = min_path_separation_m([u.path_m for u in d.uavs])
    a, b = d.uavs[sep.i], d.uavs[sep.j]
    ok = sep.distance_m >= need - TOL_M
    return CheckResult("separation", ok, f"min {sep.distance_m:.1f} m, need ≥ {need:g} m",
                       f"closest: {a.name} at {_where(sep.where[0])} and {b.name} at {_where(sep.where[1])}")


def check_items(d: PlanData) -> CheckResult:
    """Items per mission ≤ the autopilot's limit (manifest mission.max_items)."""
    limit = int(d.manifest["mission"]["max_items"])
    counts = [len(u.mission.items) for u in d.uavs]
    bad = [f"{u.name} holds {n}" for u, n in zip(d.uavs, counts) if n > limit]
    ap = d.manifest["mission"].get("autopilot", "ardupilot")
    return CheckResult("mission_items", not bad, f"max {max(counts)} of {limit} ({ap})", "; ".join(bad))


def default_endurance_s(d: PlanData) -> tuple[float | None, str]:
    """Usable endurance (s) the manifest records (else its mission template's), and where it came from."""
    mission = d.manifest["mission"]
    name = str(mission.get("template", ""))
    if "endurance_s" in mission and mission["endurance_s"] is None:
        return None, f"template {name!r} sets no endurance_s"
    if isinstance(mission.get("endurance_s"), (int, float)):
        reserve = float(mission.get("reserve_fraction") or 0.0)
        return (float(mission["endurance_s"]) * (1.0 - reserve),
                f"manifest: template {name} {mission['endurance_s']:g} s less {100 * reserve:g} % reserve")
    try:
        t = load_template(name)
    except ConfigError as exc:
        return None, f"template {name!r} not found ({exc})"
    if t.usable_endurance_s is None:
        return None, f"template {name!r} sets no endurance_s"
    return t.usable_endurance_s, f"template {name}: {t.endurance_s:g} s less {100 * t.reserve_fraction:g} % reserve"


def check_endurance(d: PlanData, endurance_s: float | None) -> tuple[CheckResult, float | None]:
    """Flight time = each leg's length / the speed in force + dwell at each loiter + the start hold ≤ the usable
    endurance (s).

    The energy figure is the share of the usable endurance (battery) a flight uses.
    """
    if endurance_s is None:
        endurance_s, source = default_endurance_s(d)
    else:
        source = "--endurance-s"
    dist = [path_length_m(u.path_m) for u in d.uavs]
    times = [u.flight_s if math.isfinite(u.flight_s) else L / u.cruise_speed_m_s + float(u.dwell_s.sum())
             for L, u in zip(dist, d.uavs)]
    k = int(np.argmax(times))
    per = ", ".join(f"uav{u.sysid} {L / 1000:.2f} km {t / 60:.1f} min" for u, L, t in zip(d.uavs, dist, times))
    if endurance_s is None:
        return CheckResult("endurance", False, f"max {times[k] / 60:.1f} min, endurance unknown",
                           f"{source}: give --endurance-s S; {per}"), None
    share = times[k] / endurance_s
    fig = f"max {times[k] / 60:.1f} of {endurance_s / 60:.1f} min ({100 * share:.0f} % energy)"
    return CheckResult("endurance", times[k] <= endurance_s, fig, f"{source}; {per}"), endurance_s


def check_way_home(d: PlanData) -> CheckResult:
    """Each mission ends with NAV_LAND at its launch spot after a planned return leg, or with RTL
    (a straight line home at the UAV's level, whose clearance the obstacle and no-fly checks sample)."""
    bad, landed = [], 0
    for u in d.uavs:
        items = u.mission.flight_items
        rtl = bool(items) and items[-1].command == C.MAV_CMD_NAV_RETURN_TO_LAUNCH
        if not items or (items[-1].command not in LAND_COMMANDS and not rtl):
            last = command_name(items[-1].command) if items else "nothing"
            bad.append(f"{u.name} ends with {last}, not NAV_LAND or RETURN_TO_LAUNCH")
            continue
        mine = []
        if any(it.command == C.MAV_CMD_NAV_RETURN_TO_LAUNCH for it in items[:-1]):
            mine.append(f"{u.name} has a RETURN_TO_LAUNCH before its end")
        if rtl:
            landed += not mine
            bad += mine
            continue
        end = u.nav_m[-1]
        off = float(np.hypot(*(end[:2] - u.launch_m)))
        if off > 1.0:
            mine.append(f"{u.name} lands {off:.1f} m from its launch spot")
        loiter = np.flatnonzero(u.loiter_mask)
        before = u.nav_m[-2] if len(u.nav_m) > 1 else None
        if loiter.size and loiter[-1] >= len(u.nav_m) - 2:
            mine.append(f"{u.name} has no return leg after its last HP")
        elif before is not None and np.hypot(*(before[:2] - end[:2])) > 1.0:
            mine.append(f"{u.name} lands from {np.hypot(*(before[:2] - end[:2])):.0f} m away instead of "
                        "descending above its spot at the end of the planned return")
        landed += not mine
        bad += mine
    legs = d.manifest.get("route", {}).get("legs")
    if isinstance(legs, list) and legs and isinstance(legs[-1], dict) and legs[-1].get("to") != 0:
        bad.append("the route's last leg does not return home (manifest route.legs)")
    fig = f"{landed}/{len(d.uavs)} land at their launch spot (planned return or clear RTL)"
    return CheckResult("way_home", not bad, fig, "; ".join(bad[:5]))


def check_nav_points(d: PlanData) -> CheckResult:
    """Every UAV has the same number of nav points, loiters at the same places in it with the same dwell."""
    head = d.uavs[d.head]
    counts = [len(u.nav_m) for u in d.uavs]
    bad = []
    for u in d.uavs:
        if len(u.nav_m) != len(head.nav_m):
            bad.append(f"{u.name} has {len(u.nav_m)} nav points, the head {len(head.nav_m)}")
        elif not np.array_equal(u.loiter_mask, head.loiter_mask):
            bad.append(f"{u.name} loiters at other nav points than the head")
        elif not np.allclose(u.dwell_s, head.dwell_s, atol=1e-3):
            bad.append(f"{u.name} dwells other times than the head")
    hp = int(head.loiter_mask.sum())
    if hp != len(d.hps_m):
        bad.append(f"{hp} HP loiters for {len(d.hps_m)} HPs in the manifest")
    fig = f"{min(counts)}–{max(counts)} nav points, {hp} HP loiters" if min(counts) != max(counts) else \
        f"{counts[0]} nav points, {hp} HP loiters each"
    return CheckResult("nav_points", not bad, fig, "; ".join(bad[:5]))


def run_checks(d: PlanData, *, endurance_s: float | None = None, **floors) -> Review:
    """Every check on a :class:`PlanData` already read (pure); ``floors``: see :func:`review_plan`."""
    if endurance_s is not None and not (math.isfinite(endurance_s) and endurance_s > 0):
        raise ConfigError(f"--endurance-s {endurance_s!r}: give a positive number of seconds")
    d = with_floors(d, **floors)
    clearance = obstacle_clearance(d)
    served = served_users(d)
    endurance, used = check_endurance(d, endurance_s)
    checks = (check_files(d), check_obstacles(d, clearance), check_no_fly(d), check_altitude(d), check_a2a(d),
              check_separation(d), check_coverage(d, served), check_link_budget(d, served), check_items(d),
              endurance, check_way_home(d), check_nav_points(d), check_geofence(d))
    return Review(checks, d, served.served, tuple(c[0] for c in clearance), used, served.sysid)


def review_plan(directory: str | Path, *, endurance_s: float | None = None, sortie: int | None = None,
                **floors) -> Review:
    """Read the plan directory ``gcs plan`` wrote and run every check (MissionFormatError if malformed).

    ``endurance_s`` is the usable flight time (s, reserve already deducted);
    default: the mission template's ``usable_endurance_s``.  ``sortie`` (1-based)
    picks one sortie of a plan split into several.  Operator floors override the
    manifest: ``clearance_m``, ``min_separation_m``, ``threshold`` (Υ_Th), ``radio`` ({key: value}).
    """
    return run_checks(read_plan_dir(directory, sortie), endurance_s=endurance_s, **floors)


def refuse_if_failed(directory: str | Path, *, endurance_s: float | None = None,
                     sortie: int | None = None) -> Review:
    """Review ``directory``; raise :class:`~gcs.errors.SafetyError` naming the failed checks (for ``gcs upload``)."""
    r = review_plan(directory, endurance_s=endurance_s, sortie=sortie)
    if not r.passed:
        names = ", ".join(sorted(r.failed))
        which = f" --sortie {sortie}" if sortie is not None else ""
        raise SafetyError(f"{directory}: the plan{f' (sortie {sortie})' if sortie else ''} fails its review "
                          f"({names}); run `gcs review {directory}{which}` for the figures, fix the plan, or pass "
                          "--force to upload anyway")
    return r


__all__ = ["CheckResult", "Review", "review_plan", "refuse_if_failed", "run_checks", "radio_config", "TOL_M"]
