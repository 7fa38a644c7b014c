"""Site input (docs/site-input.md): a GeoJSON FeatureCollection → a validated, immutable :class:`Site`.

All geometry is held in the local metric frame of :mod:`gcs.geo` (east, north
metres from home), so antimeridian-split shapes become one shape and every
distance is in metres.

Decisions the contract leaves open:

* a home outside the area is a *warning*, not an error: launch sites are often
  just outside the served region (a road, a field at its edge); the safety
  rules (obstacles, no-fly zones) hold everywhere, so such a site is flyable as
  long as the grid also spans home;
* ``users=N`` together with user features in the file is an error (two sources
  of GUs; the loader will not guess which one is meant);
* every coordinate must lie within :data:`MAX_SITE_RADIUS_M` of home (catches a
  typo'd coordinate that would silently blow the grid up);
* the parts of a MultiPolygon are unioned (an antimeridian-split shape becomes
  one polygon again; overlapping parts are merged);
* invalid obstacle / no-fly footprints are repaired conservatively by default
  (:mod:`gcs.repair`), each repair a warning; ``repair=False`` (``--strict``)
  refuses them; an invalid area is always refused;
* a Point (or MultiPoint) obstacle stands on a disc of ``radius_m``
  (default :data:`gcs.geojson.DEFAULT_POINT_RADIUS_M`); MultiPoint users are
  one GU per point; features with no role and no building tag are skipped,
  counted in one warning.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Point, Polygon
from shapely.geometry.base import BaseGeometry

from . import geojson as gj
from .errors import ConfigError, SiteError
from .geo import LocalFrame, uniform_points
from .repair import conservative_repair

#: no coordinate of a site may be farther than this from home (m)
MAX_SITE_RADIUS_M = 100_000.0
#: snapping grid (m) of the union that rejoins the parts of a split MultiPolygon
_SNAP_M = 1e-6
#: parts closer than this (m) after the snapped union are closed up as one shape
_GAP_M = 1e-3
#: segments per quarter circle of a Point obstacle's disc (the polygon circumscribes the disc)
_DISC_QUAD_SEGS = 16


@dataclass(frozen=True)
class Obstacle:
    """A building, tower or any volume not to be entered: a prism from the ground to ``height_m``."""

    index: int                 # feature index in the source file
    footprint: BaseGeometry    # Polygon / MultiPolygon, local metres
    height_m: float            # top, metres above home's ground (with a DEM: its height + its own ground)
    name: str = ""
    ground_m: float = 0.0      # the ground it stands on, metres above home's ground (gcs/terrain.py)


@dataclass(frozen=True)
class NoFlyZone:
    """Airspace closed at every altitude over ``footprint``."""

    index: int
    footprint: BaseGeometry
    name: str = ""


@dataclass(frozen=True)
class Site:
    """A validated site: area, GUs, obstacles, no-fly zones and home, in local metres."""

    source: str                           # file name (for messages)
    frame: LocalFrame                     # centred on home
    home_lat: float
    home_lon: float
    area: BaseGeometry                    # Polygon / MultiPolygon, local metres
    users: np.ndarray                     # (M, 2) float east, north metres (read-only)
    user_ids: tuple[str, ...]
    obstacles: tuple[Obstacle, ...]
    nofly: tuple[NoFlyZone, ...]
    area_name: str = ""
    warnings: tuple[str, ...] = ()        # e.g. "3 users outside the area were dropped"
    users_generated: bool = False         # True when the GUs come from the seeded PPP (users=N)
    terrain: object = None                # gcs.terrain.Terrain (--dem) or None: flat ground at home's level
    terrain_grow_m: float = 0.0           # planning grid: the ground is read this much around each cell
    terrain_raise_m: float = 0.0          # planning grid: and raised by this (the formation's stack depth)


@dataclass(frozen=True)
class _Raw:
    """One checked feature, still in degrees."""

    index: int
    role: str
    props: dict
    rings: tuple[tuple[np.ndarray, ...], ...] = ()   # polygons → rings (lon, lat), shell first
    pts: tuple[tuple[float, float], ...] = ()        # Point / MultiPoint positions (lon, lat)
    height_m: float = 0.0                            # obstacles
    radius_m: float = 0.0                            # Point obstacles: radius of their disc
    uid: str = ""                                    # users: properties.id, else the Feature's id

    @property
    def where(self) -> str:
        return f"feature {self.index} ({self.role})"


def load_site(path: str | os.PathLike, *, home: tuple[float, float] | None = None,
              users: int | None = None, seed: int = 0, repair: bool = True) -> Site:
    """Read and validate a site GeoJSON file (docs/site-input.md); see :func:`parse_site`."""
    return parse_site(gj.read_json(path), source=os.fspath(path), home=home, users=users, seed=seed,
                      repair=repair)


def parse_site(data: dict, *, source: str = "<site>", home: tuple[float, float] | None = None,
               users: int | None = None, seed: int = 0, repair: bool = True) -> Site:
    """Validate a parsed GeoJSON FeatureCollection and project it to the local frame centred on home.

    ``home`` is ``(lat, lon)`` degrees (``--home``), used when the file has no
    ``home`` feature.  ``users=N`` draws N GUs uniformly in the area (a Poisson
    point process conditioned on N, the paper's GU model of Section IV) with
    ``numpy.random.default_rng(seed)`` when the file has no user features.
    Geometry comes out in metres (east, north) of the aeqd frame of :mod:`gcs.geo`;
    obstacle heights in metres above ground (= above home: flat ground).
    Any problem raises a :class:`SiteError` naming ``source`` and the feature index.
    ``repair=True`` (the default) mends invalid obstacle / no-fly footprints
    (e.g. the self-intersecting outlines found in real building data)
    conservatively, :func:`gcs.repair.conservative_repair`, one warning per
    repair naming the feature; ``repair=False`` refuses them.  An invalid area
    is always an error.
    """
    feats = gj.features_of(data, source)
    checked = [_check_feature(f, i, source) for i, f in enumerate(feats)]
    raws = [x for x in checked if x is not None]
    skipped = [i for i, x in enumerate(checked) if x is None]
    by_role = {r: [x for x in raws if x.role == r] for r in gj.ROLES}
    _check_counts(by_role, source, users)
    warnings: list[str] = []
    if skipped:
        warnings.append(f"{source}: {len(skipped)} feature{'s' if len(skipped) > 1 else ''} with no "
                        f"properties.role and no building tag skipped ({_listed(skipped)})")
    home_lon, home_lat, home_text = _home(by_role["home"], home, source, warnings)
    frame = LocalFrame(home_lat, home_lon)

    shapes, points = _project(raws, frame, source, warnings if repair else None)
    area_raw = by_role["area"][0]
    area = shapes[area_raw.index]
    origin = Point(0.0, 0.0)
    obstacles = tuple(Obstacle(x.index, shapes[x.index], x.height_m, _name(x.props))
                      for x in by_role["obstacle"])
    nofly = tuple(NoFlyZone(x.index, shapes[x.index], _name(x.props)) for x in by_role["nofly"])
    for kind, zones in (("obstacle", obstacles), ("no-fly zone", nofly)):
        for z in zones:
            if z.footprint.intersects(origin):
                raise SiteError(f"{source}: home ({home_text}) lies inside {kind} feature {z.index}"
                                f"{_quoted(z.name)}; move home to a free spot outside it")
    if not area.intersects(origin):
        warnings.append(f"{source}: home ({home_text}) is {area.distance(origin):.1f} m outside the area; "
                        "the swarm takes off and lands outside the covered region")

    user_raws = by_role["user"]
    if user_raws:
        xy = np.concatenate([points[x.index] for x in user_raws]).reshape(-1, 2)
        owner = [x.index for x in user_raws for _ in x.pts]
        all_ids = [x.uid if len(x.pts) == 1 else f"{x.uid}.{k}" for x in user_raws for k in range(len(x.pts))]
        inside = shapely.intersects_xy(area, xy[:, 0], xy[:, 1])
        if not inside.any():
            raise SiteError(f"{source}: all {len(xy)} users lie outside the area (feature "
                            f"{area_raw.index}); check the user points or the area polygon")
        if not inside.all():
            out = sorted({o for o, ok in zip(owner, inside) if not ok})
            warnings.append(f"{source}: {int((~inside).sum())} of {len(xy)} users lie outside the area and "
                            f"were dropped (feature{'s' if len(out) > 1 else ''} {_listed(out)})")
        xy = xy[inside]
        ids = tuple(u for u, ok in zip(all_ids, inside) if ok)
        generated = False
    else:
        xy = uniform_points(area, users, np.random.default_rng(seed))
        ids = tuple(f"ppp{k}" for k in range(users))
        generated = True
    xy = np.ascontiguousarray(xy, dtype=float)
    xy.setflags(write=False)
    return Site(source=source, frame=frame, home_lat=home_lat, home_lon=home_lon, area=area,
                users=xy, user_ids=ids, obstacles=obstacles, nofly=nofly, area_name=_name(area_raw.props),
                warnings=tuple(warnings), users_generated=generated)


def _check_feature(feature, index: int, source: str) -> _Raw | None:
    """Role, properties and degree coordinates of one feature (checks done in :mod:`gcs.geojson`);
    None for a feature to skip (no role, no building tag)."""
    role, props = gj.role_of(feature, f"{source}: feature {index}")
    if role is None:
        return None
    where = f"{source}: feature {index} ({role})"
    geometry = feature.get("geometry")
    if role == "home":
        return _Raw(index, role, props, pts=(gj.point(geometry, where),))
    if role == "user":
        uid = props.get("id", feature.get("id"))
        return _Raw(index, role, props, pts=tuple(gj.points(geometry, where)),
                    uid=f"user{index}" if uid is None else str(uid))
    if role == "obstacle" and isinstance(geometry, dict) and geometry.get("type") in ("Point", "MultiPoint"):
        return _Raw(index, role, props, pts=tuple(gj.points(geometry, where)),
                    height_m=gj.height_m(props, where), radius_m=gj.radius_m(props, where))
    rings = gj.polygons(geometry, where)
    height = gj.height_m(props, where) if role == "obstacle" else 0.0
    return _Raw(index, role, props, rings=tuple(tuple(p) for p in rings), height_m=height)


def _check_counts(by_role: dict, source: str, users: int | None) -> None:
    areas, homes = by_role["area"], by_role["home"]
    if not areas:
        raise SiteError(f"{source}: no feature has role 'area'; add one Polygon or MultiPolygon feature "
                        "with properties.role = \"area\"")
    if len(areas) > 1:
        raise SiteError(f"{source}: {areas[1].where}: a second area (the first is feature "
                        f"{areas[0].index}); merge them into one MultiPolygon feature")
    if len(homes) > 1:
        raise SiteError(f"{source}: {homes[1].where}: a second home point (the first is feature "
                        f"{homes[0].index}); keep only one")
    if users is not None:
        if isinstance(users, bool) or not isinstance(users, (int, np.integer)) or users < 1:
            raise ConfigError(f"users (--users) = {users!r}: give a positive whole number of users")
        if by_role["user"]:
            raise SiteError(f"{source}: has {len(by_role['user'])} user features and users = {users} "
                            "(--users) was also given; drop --users or remove the user features")
    elif not by_role["user"]:
        raise SiteError(f"{source}: no users: add Point features with properties.role = \"user\", "
                        "or pass --users N to generate N users (Poisson point process)")


def _home(homes: list[_Raw], home: tuple[float, float] | None, source: str,
          warnings: list[str]) -> tuple[float, float, str]:
    """(lon, lat, description) of home: the ``home`` feature, else ``home`` = (lat, lon), else an error."""
    if homes:
        lon, lat = homes[0].pts[0]
        if home is not None:
            warnings.append(f"{source}: --home ignored: the file's home point (feature {homes[0].index}) is used")
        return lon, lat, f"feature {homes[0].index}"
    if home is None:
        raise SiteError(f"{source}: no home: add a Point feature with properties.role = \"home\", "
                        "or pass --home LAT,LON")
    try:
        lat, lon = (float(v) for v in home)
    except (TypeError, ValueError):
        raise ConfigError(f"home (--home) = {home!r}: give LAT,LON in degrees") from None
    if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
        raise ConfigError(f"home (--home) = {lat},{lon}: out of range; give LAT,LON with latitude in "
                          "[-90, 90] and longitude in [-180, 180] degrees")
    return lon, lat, f"--home {lat:.7f},{lon:.7f}"


def _project(raws: list[_Raw], frame: LocalFrame, source: str,
             repairs: list[str] | None = None) -> tuple[dict, dict]:
    """Project every coordinate in one pyproj call; build, check and merge the local shapes.

    Returns ({feature index: geometry}, {feature index: (k, 2) east, north}).  With a
    ``repairs`` list, invalid obstacle / no-fly parts are mended and noted there.
    A Point obstacle becomes a polygon circumscribing its disc of ``radius_m``.
    """
    chunks, owners = [], []
    for x in raws:
        for poly in x.rings:
            chunks.extend(poly)
            owners.extend([x.index] * len(poly))
        if x.pts:
            chunks.append(np.array(x.pts, dtype=float))
            owners.append(x.index)
    sizes = np.array([len(c) for c in chunks], dtype=int)
    lonlat = np.concatenate(chunks)
    local = frame.lonlat_to_local(lonlat)
    r = np.hypot(local[:, 0], local[:, 1])
    bad = np.flatnonzero(~(r <= MAX_SITE_RADIUS_M))
    if bad.size:
        k = bad[0]
        owner = owners[int(np.searchsorted(np.cumsum(sizes), k, side="right"))]
        x = next(x for x in raws if x.index == owner)
        dist = "unprojectable" if not math.isfinite(r[k]) else f"{r[k] / 1000:.1f} km from home"
        raise SiteError(f"{source}: {x.where}: position [{lonlat[k, 0]:.7f}, {lonlat[k, 1]:.7f}] is {dist}; "
                        f"every coordinate must lie within {MAX_SITE_RADIUS_M / 1000:g} km of home "
                        "(check the home point and the [longitude, latitude] order)")
    pieces = iter(np.split(local, np.cumsum(sizes)[:-1]))
    shapes, points = {}, {}
    for x in raws:
        if x.pts:
            points[x.index] = next(pieces)
            if x.role == "obstacle":
                grown = x.radius_m / math.cos(math.pi / (4 * _DISC_QUAD_SEGS))
                discs = [Point(*p).buffer(grown, quad_segs=_DISC_QUAD_SEGS) for p in points[x.index]]
                shapes[x.index] = discs[0] if len(discs) == 1 else _merge(discs)
            continue
        parts = []
        for p, poly in enumerate(x.rings):
            rings = [next(pieces) for _ in poly]
            part = Polygon(rings[0], rings[1:])
            at = x.where if len(x.rings) == 1 else f"{x.where}, polygon {p}"
            if repairs is not None and x.role != "area" and not part.is_valid:
                part = _repair(part, f"{source}: {at}", frame, repairs)
            _check_valid(part, f"{source}: {at}", frame)
            parts.append(part)
        shapes[x.index] = parts[0] if len(parts) == 1 else _merge(parts)
    return shapes, points


def _check_valid(part: Polygon, where: str, frame: LocalFrame) -> None:
    reason = shapely.is_valid_reason(part)
    if reason == "Valid Geometry" and part.area > 0:
        return
    if reason == "Valid Geometry":
        raise SiteError(f"{where}: invalid polygon: it has zero area; give at least three distinct corners")
    text = _reason_text(reason, frame)
    if "hole" in reason.lower() or "nested" in reason.lower():
        fix = "every hole must lie inside its own shell: move it or make it a separate polygon"
    elif "self-intersection" in reason.lower():
        fix = "reorder the positions so that edges do not cross (or split it into a MultiPolygon)"
    else:
        fix = "repair it (e.g. QGIS 'Fix geometries' or shapely.make_valid)"
    raise SiteError(f"{where}: invalid polygon: {text}; {fix}")


def _reason_text(reason: str, frame: LocalFrame) -> str:
    """GEOS's "Self-intersection[x y]" (local metres) → "self-intersection at [lon, lat]"."""
    m = re.match(r"^(.*?)\[\s*(\S+)\s+(\S+)\s*\]$", reason)
    if not m:
        return reason.lower()
    lon, lat = frame.to_geodetic(float(m.group(2)), float(m.group(3)))
    return f"{m.group(1).lower()} at [{float(lon):.7f}, {float(lat):.7f}]"


def _repair(part: Polygon, where: str, frame: LocalFrame, repairs: list[str]) -> BaseGeometry:
    """:func:`gcs.repair.conservative_repair`; the note goes to ``repairs``."""
    fixed = conservative_repair(part)
    if fixed is None:
        return part  # nothing to keep: let the check report the original problem
    reason = _reason_text(shapely.is_valid_reason(part), frame)
    repairs.append(f"{where}: invalid polygon ({reason}) repaired conservatively: the footprint flown around "
                   f"is every area any reading of its rings encloses ({fixed.area:.1f} m²; --strict refuses)")
    return fixed


def _merge(parts: list[Polygon]) -> BaseGeometry:
    """Union the parts of a MultiPolygon (RFC 7946 §3.1.9: halves split at ±180° touch in the local frame)."""
    merged = shapely.union_all(parts, grid_size=_SNAP_M)
    pieces = list(getattr(merged, "geoms", [merged]))
    if len(pieces) > 1:
        gaps = shapely.distance(np.array(pieces)[:, None], np.array(pieces)[None, :])
        np.fill_diagonal(gaps, np.inf)
        if (gaps < _GAP_M).any():  # nearly touching: close the hairline gap with a mitred buffer
            grown = shapely.union_all([p.buffer(_GAP_M, join_style="mitre") for p in pieces])
            merged = grown.buffer(-_GAP_M, join_style="mitre")
    return merged


def _listed(indices: list[int]) -> str:
    """"3, 5, 9" (the first ten feature indices, then "…")."""
    return ", ".join(map(str, indices[:10])) + (", …" if len(indices) > 10 else "")


def _name(props: dict) -> str:
    name = props.get("name")
    return "" if name is None else str(name)


def _quoted(name: str) -> str:
    return f" ({name!r})" if name else ""
