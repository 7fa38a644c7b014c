"""What a hovering swarm serves: the union of its tails' A2G discs (paper eq. 9-13, C3, C5).

**One geometric truth.**  A GU is *served* iff some serving UAV, at the position
and altitude where it hovers, is within the A2G slant range d_jm of it (the
rate of eq. 10 at that distance reaches R_Th, eq. 11).  The serving UAVs are
the tails (T-UAVs, the paper's star: the head relays); a swarm without tails
serves from the head.  Everything that counts coverage — HP selection, the
plan's Υ, the manifest, Fig. 3's as-flown model — goes through
:func:`served_matrix`.

**Hover formation.**  The cruise formation keeps the tails close (30 m ring) so
that the head's dilated planning grid stays usable; at an HP each tail moves
out, at its own level, along the straight line from its cruise slot to its
*service station*: evenly spread bearings (tail 1 north, clockwise) at the
largest horizontal radius that keeps it within r_ij − margin of the head in 3D
(C3, eq. 8).  A station whose move would cut an obstacle's clearance or a no-fly
zone is pulled back along that line (fractions :data:`FRACTIONS` of the move; 0
is the cruise slot, clear by construction), and the HP's footprint is that of
the stations actually flown.

The served footprint of an HP is the union of the discs of ground radius
``r_j = sqrt(d_jm² − h_s²)`` (eq. 13) around each station, h_s its altitude; its
*inscribed radius* around the HP (:func:`inscribed_radius_m`) is the r_s every
command shows.  It is smaller than the paper's r_s = r_j + r_ij (eq. 4), which
assumes a tail on the far side of the head at a full r_ij in every direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError
from .trajectory.smooth import segment_cells

#: the plan counts a GU served only this much inside d_jm (m): the files quantise positions to ~1 cm
GUARD_M = 0.05
#: stations keep this much inside r_ij − margin (m), so rounding in the files never breaks C3
C3_SLACK_M = 0.05
#: fractions of the cruise-slot → station move tried at an HP, largest first
FRACTIONS = (1.0, 0.75, 0.5, 0.25, 0.0)
_CHUNK = 1 << 22


def _frozen(a, dtype=float) -> np.ndarray:
    a = np.array(a, dtype=dtype)
    a.setflags(write=False)
    return a


def served_matrix(users_xy: np.ndarray, stations_m: np.ndarray, d_jm: float, users_up_m=None) -> np.ndarray:
    """(P, M) bool: GU m is within slant distance ``d_jm`` of a station of HP p, stations (P, S, 3) m.

    GUs stand on the ground: up = 0, or ``users_up_m`` (M,) over terrain (the ground under each GU
    above home's).  NaN stations serve nobody.
    """
    users = np.asarray(users_xy, dtype=float).reshape(-1, 2)
    up = np.zeros(len(users)) if users_up_m is None else np.asarray(users_up_m, dtype=float).reshape(-1)
    st = np.asarray(stations_m, dtype=float)
    st = st.reshape(-1, st.shape[-2], 3) if st.ndim >= 2 else st.reshape(-1, 1, 3)
    p, s = st.shape[:2]
    d2max = float(d_jm) ** 2
    from .trajectory._native import kernels
    native = kernels() if p and s and users.shape[0] else None
    if native is not None:              # the same sums in C (gcs/trajectory/_served.c)
        return native.served_matrix(st, users, up, d2max)
    out = np.zeros((p, users.shape[0]), dtype=bool)
    step = max(1, _CHUNK // max(users.shape[0] * s, 1))
    for a in range(0, p, step):
        c = st[a:a + step]
        d2 = ((c[:, :, None, 0] - users[None, None, :, 0]) ** 2 + (c[:, :, None, 1] - users[None, None, :, 1]) ** 2
              + (c[:, :, None, 2] - up[None, None, :]) ** 2)
        out[a:a + step] = (d2 <= d2max).any(axis=1)
    return out


def served_by(users_xy: np.ndarray, stations_m: np.ndarray, d_jm: float, users_up_m=None):
    """Who serves each GU: (hp (M,), station (M,), slant_m (M,)) of its nearest station within d_jm.

    ``hp``/``station`` are -1 and ``slant_m`` the least slant distance when nobody serves it;
    ``users_up_m`` as in :func:`served_matrix`.
    """
    users = np.asarray(users_xy, dtype=float).reshape(-1, 2)
    up = np.zeros(len(users)) if users_up_m is None else np.asarray(users_up_m, dtype=float).reshape(-1)
    st = np.asarray(stations_m, dtype=float).reshape(-1, np.asarray(stations_m).shape[-2], 3)
    m = users.shape[0]
    if st.shape[0] == 0 or m == 0:
        return np.full(m, -1), np.full(m, -1), np.full(m, np.inf)
    flat = st.reshape(-1, 3)
    d = np.sqrt(((flat[:, None, :2] - users[None]) ** 2).sum(axis=2) + (flat[:, None, 2] - up[None]) ** 2)
    d = np.where(np.isnan(d), np.inf, d)
    best = np.argmin(d, axis=0)
    slant = d[best, np.arange(m)]
    ok = slant <= d_jm
    hp, station = np.divmod(best, st.shape[1])
    return np.where(ok, hp, -1), np.where(ok, station, -1), slant


def ground_radii_m(stations_up_m: np.ndarray, d_jm: float) -> np.ndarray:
    """Ground radius sqrt(d_jm² − h²) (m) of each station at altitude h, eq. (13); NaN when h ≥ d_jm."""
    h = np.asarray(stations_up_m, dtype=float)
    with np.errstate(invalid="ignore"):
        return np.where(h < d_jm, np.sqrt(np.maximum(d_jm * d_jm - h * h, 0.0)), np.nan)


def inscribed_radius_m(stations_rel_m: np.ndarray, d_jm: float) -> float:
    """Radius (m) of the largest ground disc centred under the HP that the stations serve entirely.

    ``stations_rel_m`` (S, 3): station east/north relative to the HP, up = altitude (m).
    The nearest point of the union's complement lies on its boundary: at the point of
    a circle nearest the HP or at an intersection of two circles, not inside another disc.
    """
    st = np.asarray(stations_rel_m, dtype=float).reshape(-1, 3)
    r = ground_radii_m(st[:, 2], d_jm)
    ok = np.isfinite(r)
    c, r = st[ok, :2], r[ok]
    if len(r) == 0 or not (np.hypot(c[:, 0], c[:, 1]) < r).any():
        return 0.0
    pts = []
    for s in range(len(r)):
        n = math.hypot(*c[s])
        pts.append(c[s] - r[s] * (c[s] / n if n > 0 else np.array([1.0, 0.0])))
        for t in range(s + 1, len(r)):
            pts.extend(_circle_pair(c[s], r[s], c[t], r[t]))
    pts = np.array(pts).reshape(-1, 2)
    inside = (np.hypot(pts[:, None, 0] - c[None, :, 0], pts[:, None, 1] - c[None, :, 1]) < r[None] - 1e-9).any(1)
    boundary = pts[~inside]
    return float(np.hypot(boundary[:, 0], boundary[:, 1]).min()) if len(boundary) else math.inf


def _circle_pair(c1, r1, c2, r2) -> list[np.ndarray]:
    """The (0–2) intersection points of two circles."""
    d = float(np.hypot(*(c2 - c1)))
    if d == 0 or d > r1 + r2 or d < abs(r1 - r2):
        return []
    a = (r1 * r1 - r2 * r2 + d * d) / (2 * d)
    h = math.sqrt(max(r1 * r1 - a * a, 0.0))
    u = (c2 - c1) / d
    mid = c1 + a * u
    perp = np.array([-u[1], u[0]])
    return [mid + h * perp, mid - h * perp]


def circle_intersections(centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """All pairwise intersection points of the circles (C, 2) / (C,) plus their centres, (Q, 2) m.

    The positions from which one station serves GU m form a disc; the positions serving a
    set of GUs are unions of intersections of such discs, whose vertices are pairwise
    intersection points (or, for one disc, its centre): a sufficient candidate set.
    """
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    r = np.asarray(radii, dtype=float).reshape(-1)
    a, b = np.triu_indices(len(c), k=1)
    delta = c[b] - c[a]
    d = np.hypot(delta[:, 0], delta[:, 1])
    near = (d > 0) & (d <= r[a] + r[b]) & (d >= np.abs(r[a] - r[b]))
    a, b, delta, d = a[near], b[near], delta[near], d[near]
    along = (r[a] ** 2 - r[b] ** 2 + d * d) / (2 * d)
    h = np.sqrt(np.maximum(r[a] ** 2 - along ** 2, 0.0))
    u = delta / d[:, None]
    mid = c[a] + along[:, None] * u
    perp = np.stack([-u[:, 1], u[:, 0]], axis=1)
    return np.concatenate([c, mid + h[:, None] * perp, mid - h[:, None] * perp])


# --------------------------------------------------------------------------- hover formation

@dataclass(frozen=True)
class HoverFormation:
    """Cruise slots and service stations of every UAV relative to the head (head first, row 0)."""

    cruise_m: np.ndarray      # (U, 3) cruise offsets east, north, up (m)
    station_m: np.ndarray     # (U, 3) full hover offsets: evenly spread, r_ij − margin from the head (C3)
    servers: tuple[int, ...]  # rows that serve GUs: the tails, or the head alone
    d_jm: float               # A2G slant range (m), eq. (12) with the noise term
    reach_m: float            # largest head–station distance (3D, m): r_ij − margin − slack

    def offsets(self, fractions: np.ndarray) -> np.ndarray:
        """(..., U, 3) offsets for move fractions (..., U): 0 = cruise slot, 1 = full station."""
        f = np.asarray(fractions, dtype=float)[..., None]
        return self.cruise_m + f * (self.station_m - self.cruise_m)


def hover_formation(cruise_offsets_m: np.ndarray, a2a_range_m: float, a2a_margin_m: float, d_jm: float,
                    hover_radius_m: float | None = None) -> HoverFormation:
    """Service stations: tails on evenly spread bearings (tail 1 north, clockwise), each at the largest
    horizontal radius with its 3D distance to the head ≤ r_ij − margin (C3), or ``hover_radius_m`` if smaller.

    Each tail keeps its cruise level (up), so the moves at an HP stay on the levels that keep the
    UAVs apart.  ConfigError if a tail's level alone is beyond r_ij − margin.
    """
    cruise = np.asarray(cruise_offsets_m, dtype=float).reshape(-1, 3)
    k = cruise.shape[0] - 1
    reach = a2a_range_m - a2a_margin_m - C3_SLACK_M
    station = cruise.copy()
    if k:
        up = cruise[1:, 2]
        if np.any(np.abs(up) > reach):
            raise ConfigError(f"a tail cruises {np.abs(up).max():g} m below the head, beyond r_ij − margin = "
                              f"{reach:.1f} m: it cannot hover within the A2A range (C3)")
        rho = np.sqrt(np.maximum(reach * reach - up * up, 0.0))
        if hover_radius_m is not None:
            rho = np.minimum(rho, hover_radius_m)
        ang = 2.0 * np.pi * np.arange(k) / k
        station[1:, 0] = rho * np.sin(ang)
        station[1:, 1] = rho * np.cos(ang)
        station = np.where(np.abs(station) < 1e-9, 0.0, station) + 0.0
    servers = tuple(range(1, k + 1)) if k else (0,)
    return HoverFormation(_frozen(cruise), _frozen(station), servers, float(d_jm), float(reach))


def hover_reach_m(hover: HoverFormation) -> float:
    """Largest horizontal distance (m) of a cruise slot or a station from the head."""
    both = np.vstack([hover.cruise_m, hover.station_m])
    return float(np.max(np.hypot(both[:, 0], both[:, 1])))


def nominal_radius_m(hover: HoverFormation, head_alt_m: float) -> float:
    """r_s: inscribed radius (m) of the full stations' footprint with the head hovering at ``head_alt_m``."""
    st = hover.station_m[list(hover.servers)] + np.array([0.0, 0.0, head_alt_m])
    return inscribed_radius_m(st, hover.d_jm - GUARD_M)


def station_fractions(world, planning, hover: HoverFormation, band_m: tuple[float, float] | None = None) -> np.ndarray:
    """(nx, ny, nz, U) move fraction flown at every cube of ``planning`` (NaN: even the slot is blocked).

    The move of UAV u at the cube is the level segment cruise slot → slot + f·(station − slot);
    the largest f of :data:`FRACTIONS` whose segment passes :func:`segment_is_clear` on ``world``
    is kept.  Exact and vectorised: cube centres are whole cells apart, so one segment's cell
    pattern on ``world``, shifted, is every cube's.  ``band_m``: the altitudes allowed (default the
    world's layer centres; a stacked level may lie above the top one).
    """
    nx, ny, nz = planning.shape
    out = np.full((nx, ny, nz, hover.cruise_m.shape[0]), np.nan)
    top = np.asarray(world.top_m, dtype=float)
    for k in range(nz):
        ref = np.array([planning.x0 + 0.5 * planning.cell_m, planning.y0 + 0.5 * planning.cell_m,
                        float(planning.z_m[k])])
        for u in range(hover.cruise_m.shape[0]):
            for f in reversed(FRACTIONS):          # smallest first: a larger clear move overwrites it
                a = ref + hover.cruise_m[u]
                b = ref + hover.offsets(np.full(hover.cruise_m.shape[0], f))[u]
                ok = _pattern_clear(world, top, planning, a, b, band_m)
                out[:, :, k, u] = np.where(ok, f, out[:, :, k, u])
    return out


def _pattern_clear(world, top: np.ndarray, planning, a, b, band_m=None) -> np.ndarray:
    """(nx, ny) bool of ``planning``: the segment a → b shifted to each cube is clear on ``world``."""
    nx, ny, _ = planning.shape
    if abs(planning.cell_m - world.cell_m) > 1e-9 * world.cell_m:
        raise ConfigError("hover stations: the planning and world grids must share the cube edge")
    cells = segment_cells(world, a, b, band_m)
    if cells is None:
        return np.zeros((nx, ny), dtype=bool)
    ii, jj, z = cells
    pairs = np.column_stack([ii.ravel(), jj.ravel()])
    zz = np.repeat(z, ii.shape[1])
    uniq, inv = np.unique(pairs, axis=0, return_inverse=True)
    zmin, zmax = np.full(len(uniq), np.inf), np.full(len(uniq), -np.inf)
    np.minimum.at(zmin, inv.ravel(), zz)
    np.maximum.at(zmax, inv.ravel(), zz)
    wx, wy = top.shape
    ok = np.ones((nx, ny), dtype=bool)
    for (di, dj), zlow, zhigh in zip(uniq, zmin, zmax):
        # planning cube (i, j) -> world cell (di + i, dj + j); outside the world grid is not clear
        sub = np.zeros((nx, ny), dtype=bool)
        i0, i1 = max(0, -di), min(nx, wx - di)
        j0, j1 = max(0, -dj), min(ny, wy - dj)
        if i0 < i1 and j0 < j1:
            sub[i0:i1, j0:j1] = zlow > top[di + i0:di + i1, dj + j0:dj + j1]
            if world.roof_m is not None:      # over terrain: the move stays under the band's top
                sub[i0:i1, j0:j1] &= zhigh <= world.roof_m[di + i0:di + i1, dj + j0:dj + j1] + 1e-9
        ok &= sub
    return ok


# --------------------------------------------------------------------------- coverage models

@dataclass(frozen=True)
class DiscCoverage:
    """The paper's abstraction (eq. 3-4): a GU is covered within horizontal r_s of the HP.

    Used by Fig. 3's ``--coverage-model disc``; a plan never uses it.
    """

    radius_m: float

    def offsets(self, pos: np.ndarray, cells=None) -> np.ndarray:
        """(P, 1, 3): the HP itself is the only 'station'."""
        return np.zeros((len(pos), 1, 3))

    def covers(self, users_xy, pos, cells=None) -> np.ndarray:
        """(P, M) bool: horizontal distance HP–GU ≤ r_s (1 µm tolerance)."""
        from .deploy_methods import TOL_M
        pos = np.asarray(pos, dtype=float)
        pos = pos.reshape(-1, pos.shape[-1] if pos.ndim > 1 else 2)[:, :2]
        u = np.asarray(users_xy, dtype=float).reshape(-1, 2)
        d2 = (pos[:, None, 0] - u[None, :, 0]) ** 2 + (pos[:, None, 1] - u[None, :, 1]) ** 2
        return d2 <= (self.radius_m + TOL_M) ** 2

    def candidates(self, users_xy, altitude_m: float) -> np.ndarray:
        """GU positions and pairwise r_s-circle intersections (sufficient for discs), (C, 2)."""
        from .deploy_methods import circle_candidates
        return circle_candidates(users_xy, self.radius_m)


@dataclass(frozen=True)
class FlownCoverage:
    """As flown: a GU is served iff a serving UAV's station at the HP is within d_jm (slant) of it.

    ``fractions`` (nx, ny, nz, U) gives the move flown at each cube of the planning grid
    (:func:`station_fractions`; NaN: not an HP); None places every station in full (grid-free).
    ``cap_m`` (``--radius`` below the link model) also requires the GU within that horizontal
    distance of the HP.  ``radius_m`` is r_s (:func:`nominal_radius_m`).
    """

    hover: HoverFormation
    radius_m: float
    fractions: np.ndarray | None = None
    cap_m: float | None = None
    ground: object = None        # over terrain: (east, north) → the ground under GUs above home's (m)

    def offsets(self, pos: np.ndarray, cells=None) -> np.ndarray:
        """(P, U, 3) hover offsets from the HP of every UAV (NaN where the cube cannot be an HP)."""
        n = len(pos)
        if self.fractions is None or cells is None:
            f = np.ones((n, self.hover.cruise_m.shape[0]))
        else:
            c = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
            f = self.fractions[c[:, 0], c[:, 1], c[:, 2]]
        return self.hover.offsets(f)

    def stations(self, pos, cells=None) -> np.ndarray:
        """(P, S, 3) absolute positions of the serving stations at each HP."""
        pos = np.asarray(pos, dtype=float).reshape(-1, 3)
        return pos[:, None, :] + self.offsets(pos, cells)[:, list(self.hover.servers)]

    def covers(self, users_xy, pos, cells=None) -> np.ndarray:
        """(P, M) bool served as flown, :data:`GUARD_M` inside d_jm (and within ``cap_m``)."""
        pos = np.asarray(pos, dtype=float).reshape(-1, 3)
        up = None if self.ground is None else self.ground(*np.asarray(users_xy, dtype=float).reshape(-1, 2).T)
        out = served_matrix(users_xy, self.stations(pos, cells), self.hover.d_jm - GUARD_M, up)
        if self.cap_m is not None:
            out &= DiscCoverage(self.cap_m).covers(users_xy, pos)
        return out

    def candidates(self, users_xy, altitude_m: float) -> np.ndarray:
        """Grid-free HP candidates: the translated service discs' centres and pairwise intersections."""
        u = np.asarray(users_xy, dtype=float).reshape(-1, 2)
        st = self.hover.station_m[list(self.hover.servers)]
        up = np.zeros(len(u)) if self.ground is None else self.ground(u[:, 0], u[:, 1])
        r = ground_radii_m(altitude_m + st[None, :, 2] - up[:, None], self.hover.d_jm - GUARD_M)   # (M, S)
        ok = np.isfinite(r)
        centres = (u[:, None, :] - st[None, :, :2])[ok]
        radii = r[ok]
        return np.concatenate([circle_intersections(centres, radii), u])
