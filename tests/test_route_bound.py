"""The head's flown route is within 2 % of the physical bound, recomputed here with our own geometry.

The bound: the shortest closed planar tour from the head's launch spot through the HPs around every
footprint standing within the clearance of the swarm's lowest cruise level and every no-fly zone,
grown by R + clearance (R: the formation radius), with the best HP order.  Everything is read from
the written files (manifest.json, site.geojson, the head's .waypoints) and computed with json, pyproj,
shapely, scipy and numpy only — none of the planner's code.
"""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
import shapely
from pyproj import Transformer
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import shape

from gcs.cli import main

NAV = {16, 19}                   # MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_TIME: the cruise points


def _frame(home):
    return Transformer.from_crs("EPSG:4326", f"+proj=aeqd +lat_0={home['lat']} +lon_0={home['lon']} +units=m",
                                always_xy=True)


def _flown_planar_m(out, man, to_local) -> float:
    head = next(u for u in man["uavs"] if u["role"] == "head")
    lines = (out / head["file"]).read_text().splitlines()[1:]
    pts = [to_local.transform(float(c[9]), float(c[8])) for c in (ln.split("\t") for ln in lines)
           if int(c[0]) > 0 and int(c[3]) in NAV]
    spot = to_local.transform(head["launch"]["lon"], head["launch"]["lat"])
    xy = np.array([spot, *pts, spot])
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def _convex_corners(poly):
    """(V, 3, 2): every convex corner of the polygon (free side outside) with its two neighbours."""
    out = []
    poly = shapely.geometry.polygon.orient(poly, 1.0)
    for r, ring in enumerate([poly.exterior, *poly.interiors]):
        c = np.asarray(ring.coords)[:-1]
        p, q = np.roll(c, 1, axis=0), np.roll(c, -1, axis=0)
        a, b = c - p, q - c
        turn = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        keep = turn > 1e-9 if r == 0 else turn < -1e-9
        out.append(np.stack([c[keep], p[keep], q[keep]], axis=1))
    return np.vstack(out) if out else np.zeros((0, 3, 2))


def _tangent(corner, other):
    """Whether the line from each corner (V, 3, 2) to ``other`` (V, 2) leaves both its neighbours on one side:
    a shortest path bends only at such corners, along such lines (the reduced visibility graph)."""
    v, prv, nxt = corner[:, 0], corner[:, 1], corner[:, 2]

    def side(x):
        return np.sign((other[:, 0] - v[:, 0]) * (x[:, 1] - v[:, 1]) - (other[:, 1] - v[:, 1]) * (x[:, 0] - v[:, 0]))
    return side(prv) * side(nxt) >= 0


def bound_m(out) -> float:
    """Our own physical lower bound for the plan written in ``out``."""
    man = json.loads((out / "manifest.json").read_text())
    to_local = _frame(man["home"])
    site = json.loads((out / "site.geojson").read_text())
    clearance = man["limits"]["clearance_m"]
    lowest = min(u["cruise_alt_m"] for u in man["uavs"])
    radius = max(math.hypot(u["offset_m"]["east"], u["offset_m"]["north"]) for u in man["uavs"])
    blocking = []
    for f in site["features"]:
        role = f["properties"].get("role")
        if role not in ("obstacle", "nofly"):
            continue
        if role == "obstacle" and float(f["properties"]["height_m"]) + clearance <= lowest:
            continue
        g = shapely.transform(shape(f["geometry"]), lambda xy: np.column_stack(to_local.transform(xy[:, 0], xy[:, 1])))
        blocking.append(g)
    # inscribed buffer (vertices on the circle): smaller than the true offset, so still a lower bound
    zones = shapely.union_all([g.buffer(radius + clearance, quad_segs=6) for g in blocking]) if blocking else None
    polys = [] if zones is None else [g for g in getattr(zones, "geoms", [zones]) if g.geom_type == "Polygon"]
    corners = np.vstack([_convex_corners(p) for p in polys]) if polys else np.zeros((0, 3, 2))
    head = next(u for u in man["uavs"] if u["role"] == "head")
    nodes = np.array([to_local.transform(head["launch"]["lon"], head["launch"]["lat"])] +
                     [to_local.transform(h["lon"], h["lat"]) for h in man["hovering_points"]])
    k = len(corners)
    pts = np.vstack([corners[:, 0], nodes])
    i, j = np.triu_indices(len(pts), 1)
    # corner-corner pairs tangent at both ends, corner-node pairs tangent at the corner, every node-node pair
    ok = np.ones(len(i), dtype=bool)
    c = i < k
    ok[c] &= _tangent(corners[i[c]], pts[j[c]])
    c = j < k
    ok[c] &= _tangent(corners[j[c]], pts[i[c]])
    i, j = i[ok], j[ok]
    inner = [p.buffer(-1e-3) for p in polys]
    tree = shapely.STRtree(inner) if inner else None
    segs = shapely.linestrings(np.stack([pts[i], pts[j]], axis=1))
    free = np.ones(len(i), dtype=bool)
    if tree is not None:
        free[tree.query(segs, predicate="intersects")[0]] = False
    w = np.hypot(*(pts[i] - pts[j]).T)
    g = csr_matrix((w[free], (i[free], j[free])), shape=(len(pts), len(pts)))
    d = dijkstra(g, directed=False, indices=np.arange(k, len(pts)))[:, k:]
    n = len(nodes) - 1
    return min(d[0, p[0]] + sum(d[a, b] for a, b in zip(p, p[1:])) + d[p[-1], 0]
               for p in itertools.permutations(range(1, n + 1)))


def _plan(tmp_path, name, *args):
    out = tmp_path / name
    assert main(["plan", *args, "--out", str(out), "--quiet"]) == 0
    man = json.loads((out / "manifest.json").read_text())
    return out, man


def _ratio(out, man) -> float:
    return _flown_planar_m(out, man, _frame(man["home"])) / bound_m(out)


def test_the_paper_example_flies_above_the_bound_and_within_2_percent_of_it(tmp_path):
    out, man = _plan(tmp_path, "paper", "--area", "examples/paper_site.geojson")
    ratio = _ratio(out, man)
    assert 1.0 - 1e-6 <= ratio <= 1.02, ratio
    assert man["route"]["flown"] == "exact"


def test_the_kawasaki_example_flies_within_2_percent_of_the_bound(tmp_path):
    out, man = _plan(tmp_path, "kawasaki", "--area", "examples/kawasaki_site.geojson",
                     "--config", "examples/kawasaki.toml")
    ratio = _ratio(out, man)
    assert 1.0 - 1e-6 <= ratio <= 1.02, ratio
    assert man["route"]["flown"] == "exact"


@pytest.mark.parametrize("seed", [5, 17])
def test_random_paper_scenarios_fly_above_the_bound_and_within_2_percent_of_it(tmp_path, seed):
    """Never below the bound (it is one), within 2 %: two of the three scenarios that flew farthest from it
    (1.04 x); bench/bench_route_bound.py prints all 20."""
    ratio, man = _scenario_ratio(tmp_path, seed)
    assert 1.0 - 1e-6 <= ratio <= 1.02, ratio
    assert man["route"]["flown"] == "exact"


def test_the_scenario_whose_hps_ring_the_row_flies_within_2_percent(tmp_path):
    """Seed 11: for every row bearing the tour leaves the head's spot and comes back to it at 90-120 degrees
    from the row's inward direction, so with the row pointing home a track starting on the tour would fly
    the lower UAVs' transits past the higher ones' climbs (launch tolerance 0.0 m instead of 2.5 m), and
    joins to the row's inner side cost 2.2 %.  The row laid from the head's spot along the tour's
    departure and return (lower UAVs farther) lets a cut of the exact tour through with 2.5 m kept."""
    ratio, man = _scenario_ratio(tmp_path, 11)
    assert 1.0 - 1e-6 <= ratio <= 1.02, ratio
    assert man["route"]["flown"] == "exact" and man["limits"]["launch_tolerance_m"] >= 2.5


def _scenario_ratio(tmp_path, seed):
    site = tmp_path / f"s{seed}.geojson"
    assert main(["scenario", "paper", "--users", "40", "--seed", str(seed), "--out", str(site)]) == 0
    out, man = _plan(tmp_path, f"p{seed}", "--area", str(site))
    return _ratio(out, man), man
