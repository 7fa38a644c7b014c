"""Build ``examples/kawasaki_site.geojson`` and ``examples/kawasaki_raw_site.geojson``: sites (docs/site-input.md)
on real buildings of Kawasaki, Japan.

Run from the repository root::

    python examples/make_kawasaki_site.py [--source bd_demo.json] [--out FILE] [--raw-out FILE]

``kawasaki_raw_site.geojson`` holds the buildings *as exported*: every source
feature unchanged (its geometry, invalid footprints included, and its
properties) with ``"role": "building"`` added, then the same area, home,
no-fly zone and users as ``kawasaki_site.geojson``.  ``gcs plan`` repairs its
invalid footprints, one warning each.

Source: pybdshadow's ``example/data/bd_demo.json`` (ni1o1/pybdshadow, commit
e2665ee7, BSD-3-Clause, see NOTICE): 1,374 building footprints, 3–96 m tall
(property ``height``, metres).  What the script makes of it:

* feature *i* of the output is building *i* of ``bd_demo.json`` (role
  ``obstacle``, ``height_m`` = its ``height``, ``pybdshadow_id`` = its ``id``);
  the three self-intersecting footprints (features 8, 638 and 910) are mended
  with :func:`gcs.repair.conservative_repair` (every point any reading of the
  ring encloses), so the file loads without repair (``--strict``);
* the area is the footprints' bounding box (rounded outwards to 1e-8°);
* home is the point 20 m inside the south edge, closest to that edge's middle,
  at least :data:`HOME_CLEARANCE_M` from every building;
* one no-fly zone: a :data:`NOFLY_RADIUS_M` disc over open ground (≥ 70 m from
  every building) as near the area's centre as possible, far from home;
* :data:`N_USERS` GUs drawn uniformly in the area with
  ``numpy.random.default_rng(USER_SEED)``, points inside buildings rejected.

Every coordinate has 8 decimals (1e-8° ≈ 1 mm); same source ⇒ byte-identical
output.  The result is loaded back with :func:`gcs.site.parse_site` (no repair)
and checked before it is written, atomically.  Intended use::

    gcs plan --area examples/kawasaki_site.geojson --alt-min 30 --alt-max 100 --cell 10
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import Point, box, mapping
from shapely.geometry.base import BaseGeometry

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs import geojson as gj                # noqa: E402
from gcs.errors import GcsError, SiteError  # noqa: E402
from gcs.geo import LocalFrame              # noqa: E402
from gcs.output import write_atomic         # noqa: E402
from gcs.repair import conservative_repair  # noqa: E402
from gcs.scenario import dumps_geojson      # noqa: E402
from gcs.site import parse_site             # noqa: E402

SOURCE = ROOT.parent / "shared" / "data" / "buildings" / "bd_demo.json"   # ../shared/data beside the repo
OUT = ROOT / "examples" / "kawasaki_site.geojson"
RAW_OUT = ROOT / "examples" / "kawasaki_raw_site.geojson"
DECIMALS = 8
N_USERS = 50
USER_SEED = 7
HOME_INSET_M = 20.0        # home lies this far inside the south edge
HOME_CLEARANCE_M = 40.0    # required distance from home to every building
NOFLY_RADIUS_M = 60.0
NOFLY_CLEARANCE_M = 70.0   # the no-fly disc's centre keeps this far from every building
NOFLY_MIN_FROM_HOME_M = 1000.0
_STEP_M = 10.0             # spacing of the candidate points searched for home and the no-fly zone
_SLACK_M = 2.0             # extra clearance asked for, so rounding to 1e-8° can never break a limit


def repaired_footprints(features: list, source: str) -> tuple[np.ndarray, list[int]]:
    """Footprints (lon/lat degrees) of the source buildings, invalid ones mended; and the mended indices.

    :func:`gcs.repair.conservative_repair` keeps every point any reading of a
    self-intersecting ring encloses (a footprint may become a MultiPolygon).
    """
    shapes = shapely.from_geojson([json.dumps(f["geometry"]) for f in features])
    mended = [int(i) for i in np.flatnonzero(~shapely.is_valid(shapes))]
    for i in mended:
        fixed = conservative_repair(shapes[i])
        if fixed is None:
            raise SiteError(f"{source}: feature {i}: the ring encloses no area; cannot mend the footprint")
        shapes[i] = fixed
    kinds = {g.geom_type for g in shapes}
    if not kinds <= {"Polygon", "MultiPolygon"}:
        raise SiteError(f"{source}: expected Polygon footprints only, found {sorted(kinds)}")
    return shapes, mended


def outward_bbox(shapes: np.ndarray) -> tuple[float, float, float, float]:
    """Bounding box (lon0, lat0, lon1, lat1) of ``shapes``, degrees, rounded outwards to :data:`DECIMALS`."""
    x0, y0, x1, y1 = shapely.total_bounds(shapes)
    q = 10.0 ** DECIMALS
    return (math.floor(x0 * q) / q, math.floor(y0 * q) / q, math.ceil(x1 * q) / q, math.ceil(y1 * q) / q)


def pick_home(area_m: BaseGeometry, tree: shapely.STRtree, footprints_m: np.ndarray) -> Point:
    """Home (local metres): on the line :data:`HOME_INSET_M` inside the south edge, clear of buildings.

    Candidates every :data:`_STEP_M` along that line; the one nearest the
    edge's middle whose distance to every footprint is ≥ ``HOME_CLEARANCE_M``.
    """
    minx, miny, maxx, _ = area_m.bounds
    xs = np.arange(minx + HOME_INSET_M, maxx - HOME_INSET_M, _STEP_M)
    pts = shapely.points(xs, np.full_like(xs, miny + HOME_INSET_M))
    ok = _clearance(pts, tree, footprints_m) >= HOME_CLEARANCE_M + _SLACK_M
    if not ok.any():
        raise SiteError(f"no point {HOME_INSET_M:g} m inside the south edge is {HOME_CLEARANCE_M:g} m from "
                        "every building; move the home line")
    mid = 0.5 * (minx + maxx)
    order = np.lexsort((xs, np.abs(xs - mid)))          # nearest the middle; ties: the western one
    return pts[next(k for k in order if ok[k])]


def pick_nofly_centre(area_m: BaseGeometry, home: Point, tree: shapely.STRtree,
                      footprints_m: np.ndarray) -> Point:
    """Centre (local metres) of the no-fly disc: open ground nearest the area's centre, far from home.

    Lattice of candidates every :data:`_STEP_M`, keeping those whose disc lies
    inside the area, ≥ ``NOFLY_CLEARANCE_M`` from every footprint and
    ≥ ``NOFLY_MIN_FROM_HOME_M`` from home; the one nearest the area's centre.
    """
    minx, miny, maxx, maxy = area_m.bounds
    pad = NOFLY_RADIUS_M + HOME_INSET_M
    gx, gy = np.meshgrid(np.arange(minx + pad, maxx - pad, _STEP_M), np.arange(miny + pad, maxy - pad, _STEP_M))
    xs, ys = gx.ravel(), gy.ravel()
    pts = shapely.points(xs, ys)
    ok = (np.hypot(xs - home.x, ys - home.y) >= NOFLY_MIN_FROM_HOME_M) & \
         (_clearance(pts, tree, footprints_m) >= NOFLY_CLEARANCE_M)
    if not ok.any():
        raise SiteError("no open ground for the no-fly disc; lower NOFLY_CLEARANCE_M")
    c = area_m.centroid
    d = np.hypot(xs - c.x, ys - c.y)
    order = np.lexsort((xs, ys, d))
    return pts[next(k for k in order if ok[k])]


def draw_users(area_m: BaseGeometry, tree: shapely.STRtree, n: int, seed: int) -> np.ndarray:
    """``n`` GUs (local metres, shape (n, 2)) uniform in ``area_m``, none inside or on a building.

    Rejection sampling from ``numpy.random.default_rng(seed)`` in batches of
    64 over the area's bounding box; the result depends only on the inputs.
    """
    rng = np.random.default_rng(seed)
    minx, miny, maxx, maxy = area_m.bounds
    kept: list[np.ndarray] = []
    have = 0
    while have < n:
        xy = rng.uniform((minx, miny), (maxx, maxy), size=(64, 2))
        pts = shapely.points(xy)
        hit = np.zeros(len(xy), dtype=bool)
        hit[tree.query(pts, predicate="intersects")[0]] = True
        xy = xy[shapely.contains_xy(area_m, xy[:, 0], xy[:, 1]) & ~hit]
        kept.append(xy)
        have += len(xy)
    return np.concatenate(kept)[:n]


def _clearance(pts: np.ndarray, tree: shapely.STRtree, footprints_m: np.ndarray) -> np.ndarray:
    """Distance (m) from each point to its nearest footprint (0 inside one)."""
    idx = tree.query_nearest(pts, all_matches=False)
    d = np.full(len(pts), np.inf)
    d[idx[0]] = shapely.distance(pts[idx[0]], footprints_m[idx[1]])
    return d


def _polygon(geom: BaseGeometry) -> dict:
    """GeoJSON geometry of a Polygon with RFC 7946 ring orientation (shell counter-clockwise)."""
    return mapping(shapely.orient_polygons(geom))


def build_collection(source_data: dict, source: str) -> tuple[dict, list[int]]:
    """The site FeatureCollection (degrees) built from the parsed source; and the mended feature indices."""
    features = gj.features_of(source_data, source)
    footprints, mended = repaired_footprints(features, source)
    lon0, lat0, lon1, lat1 = outward_bbox(footprints)
    area_ll = box(lon0, lat0, lon1, lat1)

    # home is searched in a frame at the box centre, everything after in the frame at home
    guess = LocalFrame(0.5 * (lat0 + lat1), 0.5 * (lon0 + lon1))
    fp_guess = guess.geometry_to_local(footprints)
    home_guess = pick_home(guess.geometry_to_local(area_ll), shapely.STRtree(fp_guess), fp_guess)
    home_lon, home_lat = (round(float(v), DECIMALS) for v in guess.to_geodetic(home_guess.x, home_guess.y))

    frame = LocalFrame(home_lat, home_lon)
    fp_m = frame.geometry_to_local(footprints)
    tree = shapely.STRtree(fp_m)
    area_m = frame.geometry_to_local(area_ll)
    centre = pick_nofly_centre(area_m, Point(0.0, 0.0), tree, fp_m)
    nofly_ll = frame.geometry_to_geodetic(centre.buffer(NOFLY_RADIUS_M, quad_segs=16))
    users_ll = frame.local_to_lonlat(draw_users(area_m, tree, N_USERS, USER_SEED))

    feats = []
    for i, (f, fp) in enumerate(zip(features, footprints)):
        props = f.get("properties") or {}
        feats.append({"type": "Feature",
                      "properties": {"role": "obstacle", "height_m": props["height"], "pybdshadow_id": props["id"]},
                      "geometry": _polygon(fp)})
    feats.append({"type": "Feature", "properties": {"role": "area", "name": "Kawasaki (pybdshadow bd_demo) bbox"},
                  "geometry": _polygon(area_ll)})
    feats.append({"type": "Feature", "properties": {"role": "home"},
                  "geometry": {"type": "Point", "coordinates": [home_lon, home_lat]}})
    feats.append({"type": "Feature", "properties": {"role": "nofly", "name": f"nofly disc {NOFLY_RADIUS_M:g} m"},
                  "geometry": _polygon(nofly_ll)})
    for k, (lon, lat) in enumerate(users_ll):
        feats.append({"type": "Feature", "properties": {"role": "user", "id": f"gu{k + 1:02d}"},
                      "geometry": {"type": "Point", "coordinates": [float(lon), float(lat)]}})
    meta = {"source": "ni1o1/pybdshadow example/data/bd_demo.json @ e2665ee7a6527b9fb0d581bbf7d6dc2914015b02",
            "licence": "BSD-3-Clause (see NOTICE)", "generator": "examples/make_kawasaki_site.py",
            "obstacle_features": f"0-{len(features) - 1} (= bd_demo.json features)",
            "mended_features": mended, "user_seed": USER_SEED}
    return {"type": "FeatureCollection", "gcs:example": meta, "features": feats}, mended


def build_raw_collection(source_data: dict, source: str, site: dict) -> dict:
    """The buildings *as exported* (source features with ``role`` = ``building`` added) + ``site``'s others."""
    features = gj.features_of(source_data, source)
    feats = [{"type": "Feature", "properties": {"role": "building", **(f.get("properties") or {})},
              "geometry": f["geometry"]} for f in features]
    feats += site["features"][len(features):]
    meta = dict(site["gcs:example"], obstacle_features=f"0-{len(features) - 1} (= bd_demo.json features, "
                "as exported: invalid footprints left in)", mended_features=[])
    head = {"type": "FeatureCollection"}
    if "crs" in source_data:
        head["crs"] = source_data["crs"]
    return {**head, "gcs:example": meta, "features": feats}


def dumps_raw(collection: dict) -> str:
    """GeoJSON text, one feature per line, numbers as the source wrote them (Python's shortest repr)."""
    head = json.dumps({k: v for k, v in collection.items() if k != "features"}, ensure_ascii=False)
    lines = [json.dumps(f, ensure_ascii=False, allow_nan=False) for f in collection["features"]]
    return head[:-1] + ', "features": [\n' + ",\n".join(lines) + "\n]}\n"


def check_raw(text: str, out: str, mended: list[int]) -> None:
    """The raw site loads with one repair warning per invalid footprint, and ``repair=False`` refuses it."""
    site = parse_site(json.loads(text), source=out)
    repaired = [int(w.split("feature ")[1].split(" ")[0]) for w in site.warnings if "repaired" in w]
    if repaired != [i for i in mended if not _valid_locally(site, json.loads(text), i)] or not repaired:
        raise SiteError(f"{out}: expected repair warnings for invalid footprints, got {site.warnings}")
    try:
        parse_site(json.loads(text), source=out, repair=False)
    except SiteError:
        return
    raise SiteError(f"{out}: loads without repair: no invalid footprint left in")


def _valid_locally(site, data: dict, i: int) -> bool:
    """Whether source feature ``i`` is valid once projected (a tiny self-intersection may vanish)."""
    geom = shapely.from_geojson(json.dumps(data["features"][i]["geometry"]))
    return bool(site.frame.geometry_to_local(geom).is_valid)


def check(text: str, out: str, n_buildings: int) -> str:
    """Load ``text`` as the loader will (no repair) and check the promises; a one-line summary."""
    site = parse_site(json.loads(text), source=out)
    fps = np.array([o.footprint for o in site.obstacles], dtype=object)
    home_gap = float(shapely.distance(Point(0.0, 0.0), fps).min())
    inside = shapely.STRtree(fps).query(shapely.points(site.users), predicate="intersects")[0]
    zone = site.nofly[0].footprint
    problems = [msg for bad, msg in (
        (site.warnings, f"loader warnings: {site.warnings}"),
        (len(site.obstacles) != n_buildings, f"{len(site.obstacles)} obstacles, expected {n_buildings}"),
        (len(site.users) != N_USERS, f"{len(site.users)} users, expected {N_USERS}"),
        (home_gap < HOME_CLEARANCE_M, f"home only {home_gap:.1f} m from a building"),
        (inside.size, f"users {sorted(set(inside.tolist()))} inside buildings"),
        (not site.area.contains(zone), "the no-fly zone leaves the area"),
    ) if bad]
    if problems:
        raise SiteError(f"{out}: generated site fails its checks: " + "; ".join(problems))
    c = zone.centroid
    return (f"area {site.area.area / 1e6:.3f} km², {len(site.obstacles)} buildings "
            f"({min(o.height_m for o in site.obstacles):g}–{max(o.height_m for o in site.obstacles):g} m), "
            f"{len(site.users)} users, home {site.home_lat:.8f},{site.home_lon:.8f} ({home_gap:.1f} m from the "
            f"nearest building), no-fly disc r {NOFLY_RADIUS_M:g} m at {math.hypot(c.x, c.y):.0f} m from home")


def main(argv: list[str] | None = None) -> int:
    """Build, check and write the site; exit code 0, or 2 with a one-line error."""
    p = argparse.ArgumentParser(description="Build examples/kawasaki_site.geojson from pybdshadow's bd_demo.json.")
    p.add_argument("--source", type=Path, default=SOURCE,
                   help="pybdshadow's bd_demo.json (default: ../shared/data/buildings/bd_demo.json beside the repo)")
    p.add_argument("--out", type=Path, default=OUT, help=f"site GeoJSON to write (default {OUT.relative_to(ROOT)})")
    p.add_argument("--raw-out", type=Path, default=RAW_OUT,
                   help=f"the as-exported site to write (default {RAW_OUT.relative_to(ROOT)})")
    args = p.parse_args(argv)
    try:
        source_data = gj.read_json(args.source)
        collection, mended = build_collection(source_data, str(args.source))
        text = dumps_geojson(collection, decimals=DECIMALS)
        summary = check(text, str(args.out), len(collection["features"]) - 3 - N_USERS)
        raw = dumps_raw(build_raw_collection(source_data, str(args.source), collection))
        check_raw(raw, str(args.raw_out), mended)
        write_atomic(args.out, text)
        write_atomic(args.raw_out, raw)
    except GcsError as exc:
        print(f"make_kawasaki_site: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}: {summary}; mended footprints {mended} conservatively (gcs.repair)")
    print(f"wrote {args.raw_out}: the same site with the {len(mended)} invalid footprints left in")
    return 0


if __name__ == "__main__":
    sys.exit(main())
