"""Reading a plan directory back (docs/output-files.md) and reconstructing what each UAV will fly.

The review trusts only the files ``gcs plan`` wrote: ``manifest.json``, every
``uav<sysid>.waypoints`` (parsed with :func:`~gcs.mission.waypoints.read_waypoints`),
its twin ``uav<sysid>.plan`` (:func:`~gcs.mission.qgc_plan.read_plan`) and the
copy of the site, ``site.geojson``.  From the mission items alone it rebuilds
the flown path of every UAV in the local frame centred on home (east, north,
up metres): on the ground at its launch spot, ``NAV_TAKEOFF`` a vertical climb,
straight legs to every positional nav item, ``NAV_LAND`` a level leg to the
landing spot and a vertical descent to the ground.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import GcsError, MissionFormatError, SiteError
from ..mission.items import Mission, mavlink2, wire_diff
from ..mission.qgc_plan import read_plan
from ..mission.waypoints import read_waypoints
from ..site import Site, load_site
from ..sortie_files import sortie_manifest

C = mavlink2
#: nav commands flying to the item's position (lat/lon 0, 0 = where the vehicle is)
GOTO_COMMANDS = frozenset((C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_LOITER_UNLIM, C.MAV_CMD_NAV_LOITER_TURNS,
                           C.MAV_CMD_NAV_LOITER_TIME, C.MAV_CMD_NAV_LOITER_TO_ALT,
                           C.MAV_CMD_NAV_SPLINE_WAYPOINT))
LOITER_COMMANDS = frozenset((C.MAV_CMD_NAV_LOITER_UNLIM, C.MAV_CMD_NAV_LOITER_TURNS, C.MAV_CMD_NAV_LOITER_TIME,
                             C.MAV_CMD_NAV_LOITER_TO_ALT))
TAKEOFF_COMMANDS = frozenset((C.MAV_CMD_NAV_TAKEOFF, C.MAV_CMD_NAV_VTOL_TAKEOFF))
LAND_COMMANDS = frozenset((C.MAV_CMD_NAV_LAND, C.MAV_CMD_NAV_VTOL_LAND))
_RELATIVE_FRAMES = frozenset((C.MAV_FRAME_GLOBAL_RELATIVE_ALT, C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                              C.MAV_FRAME_GLOBAL_TERRAIN_ALT, C.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT))
_AMSL_FRAMES = frozenset((C.MAV_FRAME_GLOBAL, C.MAV_FRAME_GLOBAL_INT))
_TERRAIN_FRAMES = frozenset((C.MAV_FRAME_GLOBAL_TERRAIN_ALT, C.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT))
_SAME_M = 1e-6


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class UavFlight:
    """One UAV of the plan as its files say it flies (local metres, up = above home)."""

    sysid: int
    role: str                     # "head" or "tail"
    file: str                     # uav<sysid>.waypoints
    plan_file: str                # uav<sysid>.plan
    mission: Mission              # read from the .waypoints file
    plan_diff: tuple[str, ...]    # differences between the .plan and the .waypoints ("" when the same)
    offset_m: np.ndarray          # (3,) manifest slot offset east, north, up
    launch_m: np.ndarray          # (2,) manifest launch spot east, north
    home_m: np.ndarray            # (2,) the mission's home position (ArduPilot item 0), NaN when absent
    manifest_items: int           # item count the manifest states
    nav_m: np.ndarray             # (N, 3) target of every positional nav item, in mission order
    nav_seq: tuple[int, ...]      # item seq of each nav point
    nav_cmd: tuple[int, ...]      # MAV_CMD of each nav point
    dwell_s: np.ndarray           # (N,) NAV_LOITER_TIME param1 per nav point (0 elsewhere)
    path_m: np.ndarray            # (P, 3) whole flight polyline, launch spot on the ground first
    cruise_speed_m_s: float       # the last DO_CHANGE_SPEED of the mission, else the manifest's
    #: every leg at the DO_CHANGE_SPEED in force (else the manifest's speed) + dwell + NAV_DELAY holds (s)
    flight_s: float = math.nan
    plan_fence: tuple = ()        # MAV_MISSION_TYPE_FENCE items of the .plan's geoFence
    plan_rally: tuple = ()        # MAV_MISSION_TYPE_RALLY items of the .plan's rallyPoints

    @property
    def name(self) -> str:
        """``uav<sysid> (role)`` for messages."""
        return f"uav{self.sysid} ({self.role})"

    @property
    def cruise_mask(self) -> np.ndarray:
        """(N,) bool: the nav points between take-off and landing (the cruise items)."""
        n = len(self.nav_cmd)
        cmds = np.array(self.nav_cmd, dtype=int)
        tk = np.flatnonzero(np.isin(cmds, list(TAKEOFF_COMMANDS)))
        ends = LAND_COMMANDS | {C.MAV_CMD_NAV_RETURN_TO_LAUNCH}     # RTL lands at the launch spot too
        ld = np.flatnonzero(np.isin(cmds, list(ends)))
        lo = int(tk[0]) + 1 if tk.size else 0
        hi = int(ld[-1]) if ld.size else n
        m = np.zeros(n, dtype=bool)
        m[lo:hi] = True
        return m & ~np.isin(cmds, list(TAKEOFF_COMMANDS | ends))

    @property
    def loiter_mask(self) -> np.ndarray:
        """(N,) bool: the nav points that are loiters (the HPs)."""
        return np.isin(np.array(self.nav_cmd, dtype=int), list(LOITER_COMMANDS))


@dataclass(frozen=True)
class PlanData:
    """A plan directory read back: manifest, site, the HPs and every UAV's flight (head first)."""

    directory: Path
    manifest: dict
    site: Site
    hps_m: np.ndarray             # (H, 3) manifest HPs in visiting order, local metres (this sortie's)
    uavs: tuple[UavFlight, ...]
    head: int                     # index of the head in ``uavs``
    all_hps_m: np.ndarray | None = None   # every HP of the plan (all sorties); None: ``hps_m``
    sortie: tuple[int, int] | None = None  # (k, of S) when the plan has several sorties

    @property
    def plan_hps_m(self) -> np.ndarray:
        """Every HP of the plan, over all its sorties (the coverage is the plan's)."""
        return self.hps_m if self.all_hps_m is None else self.all_hps_m

    def limit(self, key: str) -> float:
        """``manifest.limits[key]`` as a float."""
        return float(self.manifest["limits"][key])


def _bad(directory: Path, what: str) -> MissionFormatError:
    return MissionFormatError(f"{directory}: {what}; give the directory `gcs plan --out DIR` wrote "
                              "(re-run gcs plan if files are missing)")


def _get(d: dict, path: str, directory: Path, kind=(int, float)):
    cur = d
    for key in path.split("."):
        if not isinstance(cur, dict) or key not in cur:
            raise _bad(directory, f"manifest.json has no '{path}'")
        cur = cur[key]
    if kind is not None and (isinstance(cur, bool) or not isinstance(cur, kind)):
        raise _bad(directory, f"manifest.json '{path}' = {cur!r} has the wrong type")
    if isinstance(cur, float) and not math.isfinite(cur):
        raise _bad(directory, f"manifest.json '{path}' = {cur!r} is not finite")
    return cur


def read_manifest(directory: Path) -> dict:
    """``DIR/manifest.json`` parsed and checked for the keys the review reads (MissionFormatError if not)."""
    path = directory / "manifest.json"
    if not directory.is_dir():
        raise _bad(directory, "not a directory")
    try:
        m = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise _bad(directory, "no manifest.json") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _bad(directory, f"manifest.json cannot be read ({exc})") from None
    if not isinstance(m, dict) or not str(m.get("format", "")).startswith("gcs-plan/"):
        raise _bad(directory, "manifest.json is not a gcs plan manifest (format must be 'gcs-plan/1')")
    for key in ("home.lat", "home.lon", "coverage.radius_m", "coverage.threshold", "limits.alt_min_m",
                "limits.alt_max_m", "limits.a2a_range_m", "limits.min_separation_m", "limits.clearance_m",
                "mission.cruise_speed_m_s", "mission.max_items"):
        _get(m, key, directory)
    for key in ("hovering_points", "uavs"):
        _get(m, key, directory, list)
    if not m["uavs"]:
        raise _bad(directory, "manifest.json lists no UAVs")
    roles = [u.get("role") for u in m["uavs"] if isinstance(u, dict)]
    if roles.count("head") != 1 or len(roles) != len(m["uavs"]):
        raise _bad(directory, f"manifest.json must list exactly one UAV with role 'head' (roles: {roles})")
    return m


def _site(directory: Path, m: dict) -> Site:
    path = directory / "site.geojson"
    if not path.is_file():
        raise _bad(directory, "no site.geojson (the copy of the input site)")
    home = (float(m["home"]["lat"]), float(m["home"]["lon"]))
    try:
        site = load_site(path, home=home)
    except SiteError as exc:
        users = m.get("coverage", {}).get("users")
        if "no users" not in str(exc) or not isinstance(users, int):
            raise
        # the plan drew its GUs from the seeded Poisson point process (--users N): draw them again
        site = load_site(path, home=home, users=users, seed=int(m.get("seed", 0)))
    terrain = m.get("terrain")
    if terrain:                 # the plan was made over a DEM, copied into the directory
        from ..terrain import attach_terrain, load_terrain
        dem = directory / str(terrain.get("dem", ""))
        if Path(dem).name != str(terrain.get("dem")) or not dem.is_file():
            raise _bad(directory, f"manifest.json terrain.dem names {terrain.get('dem')!r}, not a file of the directory")
        site = attach_terrain(site, load_terrain(dem, site.frame))
    return site


def _xy(site: Site, lat: float, lon: float) -> np.ndarray:
    e, n = site.frame.to_local(lon, lat)
    return np.array([float(e), float(n)])


def _alt(item, home_alt_m: float, base_m: float = 0.0, site=None, xy=None) -> float:
    """Item altitude as metres above home's ground: AMSL frames less the home item's altitude, relative
    frames plus the UAV's launch-spot ground ``base_m``, terrain frames plus the DEM's ground at ``xy``."""
    if item.frame in _AMSL_FRAMES:
        return float(item.z) - home_alt_m + base_m
    if item.frame in _TERRAIN_FRAMES and site is not None and site.terrain is not None:
        return float(item.z) + float(site.terrain.ground_m(xy[0], xy[1])[0])
    return float(item.z) + base_m


def flown_path(mission: Mission, site: Site, launch_m: np.ndarray, base_m: float = 0.0):
    """Reconstruct a UAV's flight from its items → (path (P, 3), nav (N, 3), nav seqs, nav cmds, dwell (N,), speed,
    timing), ``timing`` = (legs ((length m, speed in force m/s or NaN), …), hold s of NAV_DELAY items).

    Ground at ``launch_m`` → ``NAV_TAKEOFF``: vertical climb to its altitude (then
    to its lat/lon if given) → each waypoint/loiter: a straight leg →
    ``NAV_LAND``: level leg to its lat/lon (0, 0: where it is), vertical descent
    to the ground; ``NAV_RETURN_TO_LAUNCH`` lands the same way at the launch spot.
    Altitudes in MAV_FRAME_GLOBAL are taken relative to the home item.  Up is above home's
    ground: ``base_m`` is the launch spot's ground (with a DEM), added to relative altitudes;
    terrain-frame altitudes are added to the DEM's ground at the item.  Items
    after a landing are not flown.  ``speed`` is the last DO_CHANGE_SPEED (m/s) or NaN.
    """
    home_alt = mission.home.alt_m if mission.home is not None and math.isfinite(mission.home.alt_m) else 0.0
    cur = np.array([launch_m[0], launch_m[1], base_m])
    pts, nav, seqs, cmds, dwell = [cur.copy()], [], [], [], []
    speed = math.nan
    legs, holds = [], 0.0

    def goto(p):
        nonlocal cur
        legs.append((float(np.linalg.norm(np.asarray(p, dtype=float) - cur)), speed))
        cur = np.asarray(p, dtype=float)
        pts.append(cur.copy())

    def target_xy(it):
        return cur[:2].copy() if it.x == 0 and it.y == 0 else _xy(site, it.lat_deg, it.lon_deg)

    for it in mission.flight_items:
        c = it.command
        if c == C.MAV_CMD_DO_CHANGE_SPEED:            # not a nav point
            speed = float(it.param2) if it.param2 > 0 else speed
            continue
        if c == C.MAV_CMD_NAV_DELAY:                  # a hold where it is (gcs/mission/timing.py): not a nav point
            holds += max(0.0, float(it.param1))
            continue
        if c in TAKEOFF_COMMANDS:
            goto([cur[0], cur[1], _alt(it, home_alt, base_m, site, cur[:2])])
            xy = target_xy(it)
            if np.hypot(*(xy - cur[:2])) > _SAME_M:
                goto([xy[0], xy[1], cur[2]])
        elif c in GOTO_COMMANDS:
            xy = target_xy(it)
            goto([xy[0], xy[1], _alt(it, home_alt, base_m, site, xy)])
        elif c in LAND_COMMANDS or c == C.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            xy = launch_m if c == C.MAV_CMD_NAV_RETURN_TO_LAUNCH else target_xy(it)
            goto([xy[0], xy[1], cur[2]])
            goto([xy[0], xy[1], base_m])
        else:
            continue
        nav.append(cur.copy())
        seqs.append(it.seq)
        cmds.append(c)
        dwell.append(float(it.param1) if c == C.MAV_CMD_NAV_LOITER_TIME else 0.0)
        if c in LAND_COMMANDS or c == C.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            break
    path = np.array(pts)
    keep = np.r_[True, np.any(np.abs(np.diff(path, axis=0)) > _SAME_M, axis=1)]
    return (_frozen(path[keep]), _frozen(np.array(nav).reshape(-1, 3)), tuple(seqs), tuple(cmds),
            _frozen(dwell), speed, (tuple(legs), holds))


def _plan_diff(wp: Mission, plan_path: Path) -> tuple[tuple[str, ...], Mission | None]:
    """(differences between the .waypoints and the .plan, the .plan's mission or None if unreadable)."""
    try:
        other = read_plan(plan_path, autopilot=wp.autopilot)
    except GcsError as exc:
        return (str(exc),), None
    if len(other.items) != len(wp.items):
        return (f"{plan_path.name} holds {len(other.items)} items, the .waypoints {len(wp.items)}",), other
    out = []
    for a, b in zip(wp.items, other.items):
        for d in wire_diff(a, b):
            out.append(f"{plan_path.name} item {a.seq}: {d}")
    return tuple(out), other


def _uav(directory: Path, u: dict, m: dict, site: Site, autopilot: str) -> UavFlight:
    try:
        sysid = int(u["sysid"])
        file, plan_file = str(u["file"]), str(u["plan_file"])
        off = np.array([float(u["offset_m"][k]) for k in ("east", "north", "up")])
        launch = _xy(site, float(u["launch"]["lat"]), float(u["launch"]["lon"]))
        items = int(u.get("items", -1))
    except (KeyError, TypeError, ValueError) as exc:
        raise _bad(directory, f"manifest.json uav entry {u!r} lacks or mangles {exc}") from None
    for f in (file, plan_file):
        if Path(f).name != f or not (directory / f).is_file():
            raise _bad(directory, f"manifest.json names {f!r} for uav{sysid}, which is not a file of the directory")
    mission = read_waypoints(directory / file, autopilot=autopilot)
    home = (_xy(site, mission.home.lat_deg, mission.home.lon_deg) if mission.home is not None
            else np.full(2, np.nan))
    base = float(u["launch"].get("ground_above_home_m", 0.0)) if site.terrain is not None else 0.0
    path, nav, seqs, cmds, dwell, speed, (legs, holds) = flown_path(mission, site, launch, base)
    default = float(m["mission"]["cruise_speed_m_s"])
    if not math.isfinite(speed):
        speed = default
    flight_s = sum(L / (v if math.isfinite(v) else default) for L, v in legs) + holds + float(np.sum(dwell))
    diff, plan = _plan_diff(mission, directory / plan_file)
    return UavFlight(sysid, str(u.get("role")), file, plan_file, mission, diff,
                     _frozen(off), _frozen(launch), _frozen(home), items, nav, seqs, cmds, dwell, path, speed,
                     flight_s, plan.fence if plan is not None else (), plan.rally if plan is not None else ())


def _hps(directory: Path, site: Site, points) -> np.ndarray:
    try:
        return np.array([[*_xy(site, float(h["lat"]), float(h["lon"])), float(h["alt_m"])]
                         for h in points]).reshape(-1, 3)
    except (KeyError, TypeError, ValueError):
        raise _bad(directory, "manifest.json hovering_points must be [{lat, lon, alt_m}, ...]") from None


def read_plan_dir(directory: str | Path, sortie: int | None = None) -> PlanData:
    """Read a ``gcs plan`` output directory into a :class:`PlanData` (MissionFormatError, exit 2, if malformed).

    ``sortie`` (1-based) picks one sortie of a plan split into several (required then;
    :func:`gcs.sortie_files.sortie_manifest`)."""
    directory = Path(directory)
    m = sortie_manifest(read_manifest(directory), sortie, directory)
    site = _site(directory, m)
    autopilot = str(m.get("mission", {}).get("autopilot", "ardupilot"))
    if autopilot not in ("ardupilot", "px4"):
        raise _bad(directory, f"manifest.json mission.autopilot = {autopilot!r} (expected ardupilot or px4)")
    uavs = tuple(_uav(directory, u, m, site, autopilot) for u in m["uavs"])
    hps = _hps(directory, site, m["hovering_points"])
    every = _hps(directory, site, m["all_hovering_points"]) if "all_hovering_points" in m else None
    head = next(i for i, u in enumerate(uavs) if u.role == "head")
    where = (int(m["sortie"]["index"]), int(m["sortie"]["of"])) if "sortie" in m else None
    return PlanData(directory, m, site, _frozen(hps), uavs, head,
                    None if every is None else _frozen(every), where)


def path_length_m(path: np.ndarray) -> float:
    """Length (m) of a polyline (P, 3)."""
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def sample_path(path: np.ndarray, step_m: float = 2.0) -> np.ndarray:
    """Points along every segment of ``path`` (P, 3), no two consecutive more than ``step_m`` apart (m)."""
    p = np.asarray(path, dtype=float)
    if len(p) < 2:
        return p.copy()
    seg = np.diff(p, axis=0)
    n = np.maximum(1, np.ceil(np.linalg.norm(seg, axis=1) / step_m).astype(int))
    t = np.concatenate([np.arange(k) / k for k in n])
    base = np.repeat(np.arange(len(seg)), n)
    return np.vstack([p[base] + t[:, None] * seg[base], p[-1:]])
