"""The visibility graph's segment test: one prepared shape answers as a query of every zone would."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import box

from gcs.trajectory.anyangle import exact_clearance_zones, visibility_graph


def test_blocked_segments_are_those_an_strtree_of_the_shrunk_zones_finds():
    rng = np.random.default_rng(3)
    for trial in range(8):
        boxes = [box(x, y, x + w, y + h) for x, y, w, h in
                 zip(rng.uniform(0, 900, 12), rng.uniform(0, 900, 12), rng.uniform(10, 120, 12), rng.uniform(10, 120, 12))]
        vg = visibility_graph(exact_clearance_zones(boxes, 15.0))
        tree = shapely.STRtree([z.buffer(-1e-3) for z in vg.zones])
        a = rng.uniform(-100, 1100, (2000, 2))
        b = np.r_[rng.uniform(-100, 1100, (1000, 2)), vg.points[rng.integers(0, len(vg.points), 1000)]]
        want = np.zeros(len(a), dtype=bool)
        want[tree.query(shapely.linestrings(np.stack([a, b], axis=1)), predicate="intersects")[0]] = True
        assert np.array_equal(vg.blocked(a, b), want)
        assert want.any() and not want.all()
        pts = rng.uniform(-100, 1100, (50, 2))
        assert [vg.inside(p) for p in pts] == [bool(len(tree.query(shapely.points(p), predicate="intersects")))
                                               for p in pts]


def test_a_graph_without_zones_blocks_nothing():
    vg = visibility_graph([])
    assert not vg.blocked(np.zeros((3, 2)), np.ones((3, 2))).any() and not vg.inside([0.0, 0.0])


def test_the_tangent_matrix_is_the_pairwise_tangent_test():
    from gcs.trajectory.anyangle import _tangent_at, _tangent_matrix
    rng = np.random.default_rng(5)
    for _ in range(20):
        n = int(rng.integers(2, 60))
        v, prv, nxt = (np.round(rng.uniform(0, 50, (n, 2)), int(rng.integers(0, 3))) for _ in range(3))
        i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        want = _tangent_at(v[i.ravel()], prv[i.ravel()], nxt[i.ravel()], v[j.ravel()]).reshape(n, n)
        assert np.array_equal(_tangent_matrix(v, prv, nxt), want)
