"""The review's coverage and link checks, recomputed from the files and the radio model (C3, C5, eq. 7-13).

Nothing here reads the manifest's radius: a GU is served iff the A2G rate
(eq. 10) from some serving UAV's hover position — the ``NAV_LOITER_TIME`` items
of the tails' mission files (the head's when there are no tails) — to the GU on
the ground reaches R_Th (eq. 11), i.e. its slant distance is ≤ d_jm.  The radio
parameters are the manifest's ``radio`` section, overridden by the operator's
(``gcs review --radio KEY=VALUE``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..config import RadioConfig, config_from_mapping
from ..errors import ConfigError
from ..radio import a2a_range_m, a2g_max_distance_m, a2g_rate_bps, received_power_dbm
from ..wording import count
from .load import PlanData


@dataclass(frozen=True)
class Served:
    """Who serves each GU as the files fly it."""

    served: np.ndarray       # (M,) bool
    sysid: np.ndarray        # (M,) sysid of the nearest serving UAV's hover position (0: none)
    slant_m: np.ndarray      # (M,) slant distance to it (m)
    stations: np.ndarray     # (Q, 3) every serving hover position (local m)
    station_sysid: np.ndarray  # (Q,)
    d_jm: float


def radio_config(d: PlanData) -> RadioConfig:
    """The manifest's ``radio`` section over the default :class:`RadioConfig` (the paper's values)."""
    extra = d.manifest.get("radio")
    if not isinstance(extra, dict):
        return RadioConfig()
    names = {f.name for f in dataclasses.fields(RadioConfig)}
    return dataclasses.replace(RadioConfig(), **{k: v for k, v in extra.items() if k in names})


def parse_radio(pairs) -> dict:
    """``["tx_power_dbm=17", ...]`` → a checked {key: value} of RadioConfig (ConfigError names the key)."""
    out = {}
    for text in pairs or ():
        key, sep, value = str(text).partition("=")
        if not sep:
            raise ConfigError(f"--radio {text!r}: expected KEY=VALUE, e.g. --radio threshold_dbm=-55")
        try:
            out[key.strip()] = float(value)
        except ValueError:
            raise ConfigError(f"--radio {text!r}: {value!r} is not a number") from None
    if out:
        config_from_mapping({"radio": out}, source="--radio")       # range and key checks
    return out


def with_floors(d: PlanData, *, clearance_m=None, min_separation_m=None, threshold=None, radio=None) -> PlanData:
    """``d`` with the operator's limits in place of the manifest's (``gcs review --clearance`` …)."""
    m = dict(d.manifest)
    limits = dict(m.get("limits", {}))
    if clearance_m is not None:
        limits["clearance_m"] = float(clearance_m)
    if min_separation_m is not None:
        limits["min_separation_m"] = float(min_separation_m)
    m["limits"] = limits
    if threshold is not None:
        m["coverage"] = dict(m["coverage"], threshold=float(threshold))
    if radio:
        m["radio"] = dict(m.get("radio") or {}, **radio)
        limits["a2a_range_m"] = a2a_range_m(radio_config(dataclasses.replace(d, manifest=m)))
    for key, value in (("clearance_m", clearance_m), ("min_separation_m", min_separation_m), ("threshold", threshold)):
        if value is not None and not (math.isfinite(float(value)) and float(value) >= 0):
            raise ConfigError(f"--{key.replace('_m', '').replace('_', '-')} {value!r}: give a number >= 0")
    return dataclasses.replace(d, manifest=m)


def servers(d: PlanData):
    """The UAVs that serve GUs: the tails, or the head alone."""
    tails = [u for u in d.uavs if u.role == "tail"]
    return tails or [d.uavs[d.head]]


def _all_servers(d: PlanData):
    """The serving UAVs' flights of every sortie: coverage is the plan's, whichever sortie is reviewed."""
    if d.sortie is None:
        return servers(d)
    from .load import read_plan_dir
    out = []
    for k in range(1, d.sortie[1] + 1):
        out += servers(d if k == d.sortie[0] else read_plan_dir(d.directory, k))
    return out


def served_users(d: PlanData) -> Served:
    """Every GU's nearest serving hover position and whether the A2G rate there reaches R_Th."""
    radio = radio_config(d)
    d_jm = a2g_max_distance_m(radio)
    pts, ids = [], []
    for u in _all_servers(d):
        loit = u.nav_m[u.loiter_mask]
        pts.append(loit)
        ids += [u.sysid] * len(loit)
    stations = np.vstack(pts) if pts else np.zeros((0, 3))
    users = d.site.users
    m = len(users)
    if len(stations) == 0:
        return Served(np.zeros(m, bool), np.zeros(m, int), np.full(m, np.inf), stations, np.zeros(0, int), d_jm)
    from ..terrain import users_ground_m
    up = users_ground_m(d.site)            # GUs stand on the ground (over terrain: the DEM's)
    slant = np.sqrt(((stations[:, None, :2] - users[None]) ** 2).sum(axis=2) + (stations[:, None, 2] - up[None]) ** 2)
    best = np.argmin(slant, axis=0)
    dist = slant[best, np.arange(m)]
    ok = np.asarray(a2g_rate_bps(dist, radio)) >= radio.rate_threshold_bps
    sysid = np.where(ok, np.array(ids)[best], 0)
    return Served(ok, sysid, dist, stations, np.array(ids), d_jm)


def hp_radii_m(d: PlanData) -> list[float]:
    """r_s at each HP of this sortie as the files fly it: the inscribed radius (eq. 13 discs, d_jm from the
    radio model) of the serving UAVs' k-th loiters around the head's k-th loiter."""
    from ..footprint import inscribed_radius_m
    d_jm = a2g_max_distance_m(radio_config(d))
    head = d.uavs[d.head]
    centres = head.nav_m[head.loiter_mask]
    loiters = [u.nav_m[u.loiter_mask] for u in servers(d)]
    out = []
    for k, c in enumerate(centres):
        st = np.array([lo[k] for lo in loiters if k < len(lo)]).reshape(-1, 3)
        out.append(inscribed_radius_m(st - np.array([c[0], c[1], 0.0]), d_jm))
    return out


def check_coverage(d: PlanData, s: Served):
    """C5: Υ = GUs served as flown / GUs ≥ Υ_Th, and the head loiters at every manifest HP in order."""
    from .checks import CheckResult
    th = float(d.manifest["coverage"]["threshold"])
    m = len(s.served)
    count = int(s.served.sum())
    rate = count / m if m else 1.0
    head = d.uavs[d.head]
    loiters = head.nav_m[head.loiter_mask]
    notes = []
    if len(loiters) != len(d.hps_m):
        notes.append(f"the head loiters {count(len(loiters), 'time')} for {count(len(d.hps_m), 'HP')}")
    else:
        off = np.linalg.norm(loiters[:, :2] - d.hps_m[:, :2], axis=1)
        notes += [f"the head's loiter {k + 1} is {off[k]:.1f} m from HP {k + 1}" for k in np.flatnonzero(off > 1.0)]
    hovers_at_hps = not notes
    claimed = d.manifest["coverage"].get("rate")
    overclaims = isinstance(claimed, (int, float)) and claimed > rate + 1e-6
    if overclaims:
        notes.append(f"the manifest claims Υ = {claimed:.3f}, the files serve {rate:.3f}")
    radii = hp_radii_m(d)
    claimed_r = [h.get("radius_m") for h in d.manifest.get("hovering_points", []) if isinstance(h, dict)]
    for k, (got, said) in enumerate(zip(radii, claimed_r)):
        if isinstance(said, (int, float)) and said > got + 0.5:
            notes.append(f"the manifest says HP {k + 1} serves r_s = {said:.1f} m, its tails' loiters give {got:.1f} m")
    ok = rate >= th - 1e-12 and hovers_at_hps and not overclaims
    if d.sortie:
        notes.append(f"the plan's {len(d.plan_hps_m)} HPs over its {d.sortie[1]} sorties; this sortie "
                     f"{d.sortie[0]} hovers at {len(d.hps_m)}")
    who = "tail" if any(u.role == "tail" for u in d.uavs) else "head"
    fig = f"Υ = {rate:.3f} ({count}/{m} GUs within d_jm = {s.d_jm:.1f} m of a {who}'s hover position), need ≥ {th:g}"
    if rate < th - 1e-12:
        notes.insert(0, f"{m - count} GUs are farther than d_jm from every {who} hover position: {count}/{m} = "
                        f"{rate:.3f} < Υ_Th = {th:g}")
    at = (f"; r_s from the files {min(radii):.1f}–{max(radii):.1f} m (inscribed radius of the {who}s' "
          f"served discs around each HP)" if radii else "")
    return CheckResult("coverage", ok, fig, "; ".join(notes + [f"{len(d.hps_m)} HPs, {len(s.stations)} {who} "
                                                                f"hover positions{at}"]))


def _head_tail_distances(d: PlanData):
    """Largest flown head–tail distance (3D, m) at corresponding nav points: (distance, uav, nav index)."""
    head = d.uavs[d.head]
    worst = (0.0, None, -1)
    for u in d.uavs:
        if u is head:
            continue
        n = min(len(u.nav_m), len(head.nav_m))
        if not n:
            continue
        dist = np.linalg.norm(u.nav_m[:n] - head.nav_m[:n], axis=1)
        k = int(np.argmax(dist))
        if dist[k] > worst[0]:
            worst = (float(dist[k]), u, k)
    return worst


def check_a2a(d: PlanData):
    """C3 (eq. 7-8): the i-th nav point of each tail within r_ij (the radio model's) of the head's i-th."""
    from .checks import CheckResult, TOL_M, _where
    from ..mission.items import command_name
    r = a2a_range_m(radio_config(d))
    dist, u, k = _head_tail_distances(d)
    if u is None:
        return CheckResult("a2a_range", True, "no tails", "")
    ok = dist <= r + TOL_M
    detail = (f"largest head–tail distance: {u.name} at nav point {k} (item {u.nav_seq[k]}, "
              f"{command_name(u.nav_cmd[k])}) {_where(u.nav_m[k])}")
    if not ok:
        detail = f"{dist:.1f} m > r_ij = {r:.1f} m: {detail}"
    return CheckResult("a2a_range", ok, f"max {dist:.1f} m, limit r_ij = {r:.1f} m", detail)


def check_link_budget(d: PlanData, s: Served):
    """Eq. (7) at the largest flown head–tail distance: P_r ≥ P_0; eq. (11) at every served GU's real
    slant distance to its tail: R ≥ R_Th (the worst served GU is the figure)."""
    from .checks import CheckResult
    radio = radio_config(d)
    dist, u, _k = _head_tail_distances(d)
    p_r = float(received_power_dbm(max(dist, 1e-9), radio)) if u is not None else math.inf
    ok_a2a = p_r >= radio.threshold_dbm - 1e-3
    if s.served.any():
        worst = int(np.argmax(np.where(s.served, s.slant_m, -np.inf)))
        slant = float(s.slant_m[worst])
        rate = float(a2g_rate_bps(slant, radio))
    else:
        worst, slant, rate = -1, math.nan, math.nan
    ok_a2g = not s.served.any() or rate >= radio.rate_threshold_bps
    a2a = (f"P_r {p_r:.1f} dBm at {dist:.1f} m {'≥' if ok_a2a else '<'} P_0 {radio.threshold_dbm:g} dBm"
           if u is not None else "no tails")
    a2g = (f"R {rate / 1e6:.2f} Mbit/s at slant {slant:.1f} m {'≥' if ok_a2g else '<'} R_Th "
           f"{radio.rate_threshold_bps / 1e6:.2f}" if worst >= 0 else "no GU served")
    detail = (f"A2A at the largest flown head–tail distance ({u.name if u else '-'}); A2G at the farthest served "
              f"GU {worst} (uav{int(s.sysid[worst]) if worst >= 0 else '-'}), d_jm = {s.d_jm:.1f} m")
    return CheckResult("link_budget", ok_a2a and ok_a2g, f"{a2a}; {a2g}", detail)
