"""Reading and checking RFC 7946 GeoJSON in WGS 84 degrees, before any projection.

Helpers of :mod:`gcs.site`: each turns one piece of the file (the document, a
feature's role, a position, a ring, a Polygon/MultiPolygon, a height) into
plain numbers or raises a :class:`~gcs.errors.SiteError` whose one-line message
names the file, the feature index (0-based, as in ``features[i]``), what is
wrong and how to fix it.
"""

from __future__ import annotations

import json
import math
import os
import re
from typing import Any

import numpy as np

from .errors import SiteError

ROLES = ("area", "user", "obstacle", "nofly", "home")
POLYGON_ROLES = ("area", "obstacle", "nofly")
POINT_ROLES = ("user", "home")
#: common spellings of a role → the role (compared lower-cased, stripped)
ROLE_ALIASES = {"no-fly": "nofly", "no_fly": "nofly", "no fly": "nofly", "building": "obstacle"}
#: radius (m) of the disc a Point obstacle (a mast, a tree) stands on when it gives no ``radius_m``
DEFAULT_POINT_RADIUS_M = 5.0
#: metres per storey when only OSM ``building:levels`` gives a height
METRES_PER_LEVEL = 3.0
_HEIGHT_RE = re.compile(r"^\s*([+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*(?:m|metres|meters)?\s*$")
_WGS84_CRS = ("crs84", "epsg::4326", "epsg:4326")
_ROLES_TEXT = ", ".join(ROLES) + " (aliases: " + ", ".join(ROLE_ALIASES) + ")"


def read_json(path: str | os.PathLike) -> dict[str, Any]:
    """Read and parse a GeoJSON file (UTF-8); any failure is a SiteError naming the file."""
    source = os.fspath(path)
    try:
        with open(path, "rb") as f:
            text = f.read().decode("utf-8-sig")
    except FileNotFoundError:
        raise SiteError(f"{source}: no such file; give the path of a GeoJSON site") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SiteError(f"{source}: cannot read the file ({exc}); give a UTF-8 GeoJSON file") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise SiteError(f"{source}: not JSON: {exc.msg} at line {exc.lineno} column {exc.colno}; "
                        "the site must be a GeoJSON FeatureCollection") from None
    except RecursionError:
        raise SiteError(f"{source}: not JSON: nested too deeply; "
                        "the site must be a GeoJSON FeatureCollection") from None


def features_of(data: Any, source: str) -> list:
    """The ``features`` list of a FeatureCollection (checks ``type`` and a legacy ``crs``)."""
    kind = data.get("type") if isinstance(data, dict) else type(data).__name__
    if not isinstance(data, dict) or kind != "FeatureCollection":
        hint = (" wrap it as {\"type\": \"FeatureCollection\", \"features\": [...]}"
                if kind in ("Feature", "Polygon", "MultiPolygon", "Point") else "")
        raise SiteError(f"{source}: not a GeoJSON FeatureCollection (top-level type is {kind!r});"
                        f" the site must be a FeatureCollection of features with properties.role{hint}")
    crs = data.get("crs")
    if crs is not None:
        name = str((crs.get("properties") or {}).get("name", "")) if isinstance(crs, dict) else str(crs)
        if not any(tag in name.lower() for tag in _WGS84_CRS):
            raise SiteError(f"{source}: declares crs {name!r}; GeoJSON (RFC 7946) must be WGS 84 "
                            "longitude/latitude degrees: reproject it, e.g. ogr2ogr -t_srs EPSG:4326")
    feats = data.get("features")
    if not isinstance(feats, list):
        raise SiteError(f"{source}: 'features' is {type(feats).__name__}, not a list; "
                        "give the features as a JSON array")
    return feats


def role_of(feature: Any, where: str) -> tuple[str | None, dict]:
    """(role, properties) of a feature, aliases resolved (:data:`ROLE_ALIASES`).

    A feature without role but with an OSM ``building`` tag is an obstacle; one
    with neither (an OSM road, say) has role ``None``: the caller skips it.  An
    unrecognised role is an error, since a typo must never make an obstacle vanish.
    """
    if not isinstance(feature, dict) or feature.get("type") != "Feature":
        raise SiteError(f"{where}: not a GeoJSON Feature (needs \"type\": \"Feature\", geometry, properties)")
    props = feature.get("properties")
    if props is None:
        props = {}
    if not isinstance(props, dict):
        raise SiteError(f"{where}: properties is {type(props).__name__}; give a JSON object with a 'role'")
    role = props.get("role")
    if role is None:
        building = props.get("building")
        if building is not None and str(building).lower() != "no":
            return "obstacle", props
        return None, props
    key = role.strip().lower() if isinstance(role, str) else None
    key = ROLE_ALIASES.get(key, key)
    if key not in ROLES:
        raise SiteError(f"{where}: unknown role {role!r}; use one of {_ROLES_TEXT}")
    return key, props


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def position(pos: Any, where: str) -> tuple[float, float]:
    """A GeoJSON position ``[lon, lat(, alt)]`` → (lon, lat) floats, checked finite and in range."""
    if not isinstance(pos, (list, tuple)) or len(pos) < 2:
        raise SiteError(f"{where}: position {_short(pos)} is not [longitude, latitude]")
    lon, lat = pos[0], pos[1]
    for name, v in (("longitude", lon), ("latitude", lat)):
        if not _number(v):
            raise SiteError(f"{where}: {name} {_short(v)} is not a number; give degrees as JSON numbers")
        if not math.isfinite(v):
            raise SiteError(f"{where}: {name} {_short(v)} is not a finite number (NaN/Infinity are not "
                            "valid JSON numbers); give degrees")
    lon, lat = float(lon), float(lat)
    if -180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0:
        return lon, lat
    at = f"position [{lon:g}, {lat:g}]"
    if abs(lon) > 1000.0 or abs(lat) > 1000.0:
        raise SiteError(f"{where}: {at} is out of range and looks like projected metres (UTM, Web "
                        "Mercator…); GeoJSON needs WGS 84 longitude/latitude degrees: reproject it, "
                        "e.g. ogr2ogr -t_srs EPSG:4326")
    if abs(lat) > 90.0 and abs(lat) <= 180.0 and abs(lon) <= 90.0:
        raise SiteError(f"{where}: {at} has latitude {lat:g} beyond ±90 but would be valid swapped; "
                        "GeoJSON order is [longitude, latitude]: swap the two numbers")
    raise SiteError(f"{where}: {at} is out of range; longitude must be in [-180, 180] and latitude "
                    "in [-90, 90] degrees")


def ring(coords: Any, where: str) -> np.ndarray:
    """A linear ring → (n, 2) float array of (lon, lat); at least 4 positions, closed (first == last)."""
    if not isinstance(coords, list):
        raise SiteError(f"{where}: is {type(coords).__name__}, not a list of positions")
    if len(coords) < 4:
        raise SiteError(f"{where}: has {len(coords)} positions; a closed ring needs at least 4 "
                        "(three corners and the first repeated last)")
    arr = np.array([position(p, f"{where}, position {k}") for k, p in enumerate(coords)])
    if not np.array_equal(arr[0], arr[-1]):
        raise SiteError(f"{where}: is not closed: last position [{arr[-1, 0]:.7f}, {arr[-1, 1]:.7f}] "
                        f"differs from the first [{arr[0, 0]:.7f}, {arr[0, 1]:.7f}]; "
                        "repeat the first position at the end")
    return arr


def polygons(geometry: Any, where: str) -> list[list[np.ndarray]]:
    """A Polygon or MultiPolygon → list of polygons, each a list of rings (shell first, then holes)."""
    kind = geometry.get("type") if isinstance(geometry, dict) else None
    if kind not in ("Polygon", "MultiPolygon"):
        raise SiteError(f"{where}: geometry is {_kind(geometry)}; this role needs a Polygon or MultiPolygon")
    coords = geometry.get("coordinates")
    if not isinstance(coords, list) or not coords:
        raise SiteError(f"{where}: {kind} is empty; give at least one ring of 4+ positions")
    polys = [coords] if kind == "Polygon" else coords
    out = []
    for p, poly in enumerate(polys):
        at = where if kind == "Polygon" else f"{where}, polygon {p}"
        if not isinstance(poly, list) or not poly:
            raise SiteError(f"{at}: polygon is empty; give at least one ring of 4+ positions")
        out.append([ring(r, f"{at}, ring {k}") for k, r in enumerate(poly)])
    return out


def point(geometry: Any, where: str) -> tuple[float, float]:
    """A Point geometry → (lon, lat)."""
    if not isinstance(geometry, dict) or geometry.get("type") != "Point":
        raise SiteError(f"{where}: geometry is {_kind(geometry)}; this role needs a Point")
    return position(geometry.get("coordinates"), where)


def points(geometry: Any, where: str) -> list[tuple[float, float]]:
    """A Point or MultiPoint geometry → list of (lon, lat) (a QGIS export of users is often a MultiPoint)."""
    kind = geometry.get("type") if isinstance(geometry, dict) else None
    if kind == "Point":
        return [point(geometry, where)]
    if kind != "MultiPoint":
        raise SiteError(f"{where}: geometry is {_kind(geometry)}; this role needs a Point or MultiPoint")
    coords = geometry.get("coordinates")
    if not isinstance(coords, list) or not coords:
        raise SiteError(f"{where}: MultiPoint is empty; give at least one [longitude, latitude] position")
    return [position(p, f"{where}, point {k}") for k, p in enumerate(coords)]


def radius_m(props: dict, where: str) -> float:
    """Radius (m) of a Point obstacle: ``radius_m``, else :data:`DEFAULT_POINT_RADIUS_M`."""
    value = props.get("radius_m")
    if value is None:
        return DEFAULT_POINT_RADIUS_M
    if not _number(value) or not math.isfinite(value) or value <= 0:
        raise SiteError(f"{where}: radius_m = {_short(value)} is not a positive number; give the radius "
                        f"of the obstacle's footprint in metres (default {DEFAULT_POINT_RADIUS_M:g})")
    return float(value)


def height_m(props: dict, where: str) -> float:
    """Obstacle height in metres above ground from ``height_m``, OSM ``height`` or ``building:levels``.

    ``height_m`` / ``height`` may be a number or a string such as "12", "12 m",
    "12.5m"; ``building:levels`` counts storeys of :data:`METRES_PER_LEVEL`.
    The first key present (not null) wins, in that order.
    """
    for key, scale in (("height_m", 1.0), ("height", 1.0), ("building:levels", METRES_PER_LEVEL)):
        value = props.get(key)
        if value is None:
            continue
        unit = "storeys" if scale != 1.0 else "metres above ground"
        if _number(value):
            h = float(value)
        elif isinstance(value, str) and _HEIGHT_RE.match(value) and not (scale != 1.0 and "m" in value):
            h = float(_HEIGHT_RE.match(value).group(1))
        else:
            raise SiteError(f"{where}: {key} = {_short(value)} is not a number; give the height in "
                            f"{unit}, e.g. {key}: 12" + (' or "12 m"' if scale == 1.0 else ""))
        if not math.isfinite(h):
            raise SiteError(f"{where}: {key} = {_short(value)} is not a finite number; give the height in {unit}")
        if h < 0:
            raise SiteError(f"{where}: {key} = {value:g} is negative; give the height in {unit}"
                            if _number(value) else
                            f"{where}: {key} = {value!r} is negative; give the height in {unit}")
        return h * scale
    raise SiteError(f"{where}: has no height; give height_m (metres above ground), "
                    "or OSM height / building:levels")


def _kind(geometry: Any) -> str:
    if geometry is None:
        return "null"
    if isinstance(geometry, dict):
        return repr(geometry.get("type"))
    return type(geometry).__name__


def _short(value: Any) -> str:
    text = json.dumps(value, default=repr)
    return text if len(text) <= 40 else text[:37] + "..."
