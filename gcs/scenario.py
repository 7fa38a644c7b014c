"""Synthetic sites: the paper's simulation scenario (Section IV) as a GeoJSON site (docs/site-input.md).

The paper simulates a 2,000 m × 2,000 m × 200 m space with GUs from a Poisson
point process (PPP), a 120–180 m flight band and obstacles.  It gives no
building layout, so :func:`paper_scenario` draws one, seeded: rectangular
footprints 20–80 m a side at random orientations, most buildings below the
band (< 120 m), some reaching into it (120–180 m) and some above it (> 180 m,
to be flown around); one or two small circular no-fly zones; a home point in
the area at least :data:`HOME_CLEARANCE_M` from every obstacle and no-fly zone.
Everything is drawn in a local frame centred on (lat, lon) and written in
degrees with :data:`DECIMALS` decimals (1e-9° ≈ 0.1 mm).
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import shapely
from shapely.geometry import Point, box
from shapely.geometry.polygon import orient
from shapely import affinity

from .errors import ConfigError
from .geo import LocalFrame, uniform_points

DEFAULT_LAT = 35.0
DEFAULT_LON = 139.0
SIDE_M = 2000.0
HOME_CLEARANCE_M = 30.0
DECIMALS = 9
#: (low, high) heights in metres of the three building classes and their shares of the buildings
LOW_M, BAND_M, TALL_M = (8.0, 115.0), (125.0, 175.0), (185.0, 260.0)
BAND_SHARE, TALL_SHARE = 0.2, 0.1
FOOTPRINT_M = (20.0, 80.0)
NOFLY_RADIUS_M = (60.0, 120.0)
_GAP_M = 10.0       # free space kept between generated shapes
_MARGIN_M = 20.0    # shapes keep this far inside the area's edge


def paper_scenario(*, users: int = 40, seed: int = 0, lat: float = DEFAULT_LAT, lon: float = DEFAULT_LON,
                   buildings: int = 60, side_m: float = SIDE_M) -> dict:
    """The paper's scenario (Section IV) as a GeoJSON FeatureCollection dict, degrees, seeded.

    A ``side_m`` square area centred on (lat, lon), ``users`` GUs drawn
    uniformly in it (PPP conditioned on its count), ``buildings`` obstacles,
    one or two no-fly zones and a free home point.  Same arguments ⇒ same dict.
    """
    _check_args(users, seed, lat, lon, buildings, side_m)
    rng = np.random.default_rng(seed)
    frame = LocalFrame(lat, lon)
    half = side_m / 2.0
    area = box(-half, -half, half, half)
    inner = box(-half + _MARGIN_M, -half + _MARGIN_M, half - _MARGIN_M, half - _MARGIN_M)
    heights = _heights(buildings, rng)
    footprints = _place(inner, buildings, rng, _rectangle)
    n_nofly = int(rng.integers(1, 3))
    zones = _place(inner, n_nofly, rng, _circle, avoid=footprints)
    gus = uniform_points(area, users, rng)
    home = _home(inner, footprints + zones, rng)

    # Project from the frame centred on home, the one the site is read in: a square drawn in the
    # centre's frame is rotated there by the meridian convergence (~1e-4 rad over 1 km at 35°),
    # which would widen its bounding box by ~10 cm and add a grid column.
    home_ll = frame.local_to_lonlat(np.array([home]))[0]
    home_frame = LocalFrame(float(home_ll[1]), float(home_ll[0]))
    hx, hy = home
    shapes = shapely.transform(np.array([area, *zones, *footprints], dtype=object), lambda c: c - (hx, hy))
    lonlat_shapes = home_frame.geometry_to_geodetic(shapes)
    gus_ll = home_frame.local_to_lonlat(np.asarray(gus) - (hx, hy))

    feats = [_feature({"role": "area", "name": f"paper scenario {side_m:g} m × {side_m:g} m"},
                      _polygon_json(lonlat_shapes[0])),
             _feature({"role": "home"}, {"type": "Point", "coordinates": [*home_ll]})]
    for k, z in enumerate(lonlat_shapes[1:1 + n_nofly]):
        feats.append(_feature({"role": "nofly", "name": f"nofly{k + 1}"}, _polygon_json(z)))
    for k, (b, h) in enumerate(zip(lonlat_shapes[1 + n_nofly:], heights)):
        feats.append(_feature({"role": "obstacle", "name": f"b{k + 1:03d}", "height_m": round(float(h), 1)},
                              _polygon_json(b)))
    for k, p in enumerate(gus_ll):
        feats.append(_feature({"role": "user", "id": f"gu{k + 1:03d}"}, {"type": "Point", "coordinates": [*p]}))
    return {"type": "FeatureCollection",
            "gcs:scenario": {"name": "paper", "seed": seed, "users": users, "buildings": buildings,
                             "side_m": side_m, "centre": {"lat": lat, "lon": lon}},
            "features": feats}


def dumps_geojson(collection: dict, decimals: int = DECIMALS) -> str:
    """GeoJSON text with one feature per line and every coordinate written with ``decimals`` decimals."""
    def coords(c):
        if isinstance(c, (list, tuple)):
            return [coords(v) for v in c]
        return f"@@{float(c):.{decimals}f}@@"

    def one(obj) -> str:
        text = json.dumps(obj, ensure_ascii=False, allow_nan=False)
        return re.sub(r'"@@(-?[0-9.]+)@@"', r"\1", text)

    head = {k: v for k, v in collection.items() if k != "features"}
    lines = []
    for f in collection["features"]:
        g = dict(f["geometry"], coordinates=coords(f["geometry"]["coordinates"]))
        lines.append(one(dict(f, geometry=g)))
    return one(head)[:-1] + ', "features": [\n' + ",\n".join(lines) + "\n]}\n"


def _check_args(users, seed, lat, lon, buildings, side_m) -> None:
    checks = (
        ("users (--users)", users, isinstance(users, int) and 1 <= users <= 1_000_000, "a whole number 1–1000000"),
        ("seed (--seed)", seed, isinstance(seed, int) and 0 <= seed < 2**32, "a whole number 0–4294967295"),
        ("lat (--lat)", lat, math.isfinite(lat) and -84.0 <= lat <= 84.0, "degrees in [-84, 84]"),
        ("lon (--lon)", lon, math.isfinite(lon) and -180.0 <= lon <= 180.0, "degrees in [-180, 180]"),
        ("buildings (--buildings)", buildings, isinstance(buildings, int) and 3 <= buildings <= 400,
         "a whole number 3–400"),
        ("side_m", side_m, math.isfinite(side_m) and 500.0 <= side_m <= 20000.0, "metres in [500, 20000]"),
    )
    for name, value, ok, want in checks:
        if not ok:
            raise ConfigError(f"{name} = {value!r} is out of range; give {want}")


def _heights(n: int, rng: np.random.Generator) -> np.ndarray:
    """Heights (m) of n buildings: ≥ 1 above the band, ≥ 1 inside it, the rest (most) below it."""
    n_tall = max(1, round(TALL_SHARE * n))
    n_band = max(1, round(BAND_SHARE * n))
    classes = rng.permutation(np.repeat([0, 1, 2], [n - n_tall - n_band, n_band, n_tall]))
    lo = np.array([LOW_M[0], BAND_M[0], TALL_M[0]])[classes]
    hi = np.array([LOW_M[1], BAND_M[1], TALL_M[1]])[classes]
    return rng.uniform(lo, hi)


def _rectangle(rng: np.random.Generator, centre) -> shapely.Polygon:
    w, d = rng.uniform(*FOOTPRINT_M, size=2)
    rect = box(-w / 2, -d / 2, w / 2, d / 2)
    return affinity.translate(affinity.rotate(rect, rng.uniform(0.0, 90.0), origin=(0, 0)), *centre)


def _circle(rng: np.random.Generator, centre) -> shapely.Polygon:
    return Point(centre).buffer(rng.uniform(*NOFLY_RADIUS_M), quad_segs=8)


def _place(inner, n: int, rng: np.random.Generator, make, avoid=()) -> list:
    """n shapes from ``make`` inside ``inner``, each at least _GAP_M from the others and from ``avoid``."""
    placed: list = []
    taken = list(avoid)
    minx, miny, maxx, maxy = inner.bounds
    for _ in range(n):
        for _attempt in range(500):
            shape = orient(make(rng, rng.uniform((minx, miny), (maxx, maxy))), 1.0)
            if inner.contains(shape) and not any(shape.distance(t) < _GAP_M for t in taken):
                placed.append(shape)
                taken.append(shape)
                break
        else:
            raise ConfigError(f"cannot place {n} shapes without overlaps in the area; ask for fewer buildings")
    return placed


def _home(inner, blocked: list, rng: np.random.Generator) -> tuple[float, float]:
    """A random point of ``inner`` at least HOME_CLEARANCE_M from every blocked shape."""
    union = shapely.union_all(blocked)
    for _ in range(100):
        xy = uniform_points(inner, 64, rng)
        ok = shapely.distance(union, shapely.points(xy)) >= HOME_CLEARANCE_M
        if ok.any():
            return tuple(float(v) for v in xy[np.argmax(ok)])
    raise ConfigError("no free home point in the area; ask for fewer buildings")  # pragma: no cover


def _polygon_json(poly) -> dict:
    rings = [poly.exterior, *poly.interiors]
    return {"type": "Polygon", "coordinates": [[list(c) for c in r.coords] for r in rings]}


def _feature(props: dict, geometry: dict) -> dict:
    return {"type": "Feature", "properties": props, "geometry": geometry}
