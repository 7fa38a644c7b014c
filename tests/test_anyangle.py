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
