"""The exact flight's cuts of its tour (gcs.trajectory.flown.cut_tour) and its screen of the launch
row's climb columns (gcs.route._columns_clear), issue 14."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs import boundary, swarm
from gcs.config import GridConfig, SwarmConfig
from gcs.errors import SafetyError
from gcs.launch import launch_tolerance_m
from gcs.route import _arm_rows, _columns_clear, _row_along_arms
from gcs.trajectory.anyangle import visibility_graph
from gcs.trajectory.flown import cut_tour, flown_tour, inward_joins, tour_cuts

GRID = GridConfig()
R_IJ = 600.0


def _square_case():
    """A 100 m square zone between the launch spot (west) and an HP (east)."""
    vg = visibility_graph([shapely.box(100.0, -50.0, 200.0, 50.0)])
    return vg, flown_tour(vg, (0.0, 0.0), np.array([[300.0, 0.0]]), 150.0)


def test_cuts_keep_the_head_on_the_tour_and_the_hp_and_the_level():
    vg, tour = _square_case()
    first = np.linalg.norm(tour.track_m[1, :2] - tour.track_m[0, :2])       # spot → the zone's corner
    assert cut_tour(tour, (0.0, 0.0), first + 10.0, 0.0) is None      # a join past the corner would cut it
    assert cut_tour(tour, (0.0, 0.0), tour.length_m / 2 + 5.0, 0.0) is None   # past the HP
    track, hp_vertex = cut_tour(tour, (0.0, 0.0), 80.0, 40.0)
    spot = np.array([0.0, 0.0])
    head = np.vstack([spot, track[:, :2], spot])
    assert np.linalg.norm(np.diff(head, axis=0), axis=1).sum() == pytest.approx(tour.length_m)
    assert np.allclose(track[list(hp_vertex), :2], [[300.0, 0.0]])
    assert np.all(track[:, 2] == 150.0)
    zone = shapely.box(100.0, -50.0, 200.0, 50.0).buffer(-1e-3)
    assert not shapely.LineString(head).intersects(zone)


@settings(max_examples=60, deadline=None)
@given(bearing=st.floats(0.0, 359.0), start=st.tuples(st.floats(-200, 200), st.floats(-200, 200)),
       turn=st.tuples(st.floats(-600, 600), st.floats(-600, 600)))
def test_the_column_screen_passes_every_flight_whose_paths_keep_the_row_spacing(bearing, start, turn):
    """The screen and the full check (gcs.swarm.min_path_separation_m, 3D, whole flights) agree: when no two
    paths come closer than the launch spots stand apart, the screen lets the flight through."""
    cfg = SwarmConfig(tails=4)
    f = swarm.build_formation(cfg, GRID, R_IJ)
    spots = swarm.launch_spots(f, cfg, bearing_deg=bearing)
    track = np.array([[*start, 160.0], [*turn, 160.0], [*(np.asarray(turn) * 0.5 + 300.0), 160.0], [*start, 160.0]])
    if swarm.min_path_separation_m(swarm.swarm_paths(track, f, spots)).distance_m >= cfg.launch_spacing_m - 1e-6:
        assert _columns_clear(track, spots, f)
    if not _columns_clear(track, spots, f):
        assert swarm.min_path_separation_m(swarm.swarm_paths(track, f, spots)).distance_m < cfg.launch_spacing_m


def test_the_column_screen_refuses_a_low_transit_over_a_higher_climb():
    cfg = SwarmConfig(tails=4)
    f = swarm.build_formation(cfg, GRID, R_IJ)
    spots = swarm.launch_spots(f, cfg, bearing_deg=0.0)       # row due north, the head farthest
    out = np.array([[0.0, 400.0, 160.0], [300.0, 700.0, 160.0], [0.0, 400.0, 160.0]])   # beyond the row
    assert not _columns_clear(out, spots, f)
    with pytest.raises(SafetyError, match="paths come"):
        swarm.check_separation(swarm.swarm_paths(out, f, spots), f)
    back = out * [1.0, -1.0, 1.0]                               # the other way: no transit passes a higher spot
    assert _columns_clear(back, spots, f)


def test_inward_joins_put_every_slot_at_the_track_ends_no_farther_out_than_its_own_spot():
    cfg = SwarmConfig(tails=4)
    f = swarm.build_formation(cfg, GRID, R_IJ)
    spots = swarm.launch_spots(f, cfg, bearing_deg=0.0)          # row due north, the head farthest out
    vg = visibility_graph([shapely.box(-50.0, 500.0, 50.0, 600.0)])
    hps = np.array([[-700.0, 300.0], [0.0, 900.0], [700.0, 300.0]])
    tour = flown_tour(vg, spots[0], hps, 160.0)
    joins = inward_joins(vg, tour, spots, f.offsets_m)
    assert joins and [j[0] for j in joins] == sorted(j[0] for j in joins)
    for head_m, order, track, hp_vertex in joins:
        xy = np.vstack([spots[0], track[:, :2], spots[0]])
        assert np.linalg.norm(np.diff(xy, axis=0), axis=1).sum() == pytest.approx(head_m)
        assert head_m >= tour.length_m - 1e-6                     # never shorter than the exact tour
        assert np.allclose(track[list(hp_vertex), :2], hps[list(order)])
        for end in (track[0, :2], track[-1, :2]):
            assert np.all((end + f.offsets_m[:, :2])[:, 1] <= spots[:, 1] + 1e-6)
    assert any(_columns_clear(j[2], spots, f) for j in joins)


def test_the_row_along_the_tours_arms_lets_a_cut_of_the_exact_tour_through_the_screen_and_the_full_check():
    """HPs round the row: the tour leaves the head's spot sideways, so no cut passes with the row pointing
    home (above); laid from the head's spot along the bisector of the tour's departure and return, lower
    UAVs farther, a cut far enough along the tour keeps every path the row spacing apart."""
    cfg = SwarmConfig(tails=4)
    f = swarm.build_formation(cfg, GRID, R_IJ)
    home_row = swarm.launch_spots(f, cfg, bearing_deg=0.0)
    vg = visibility_graph([shapely.box(-50.0, 500.0, 50.0, 600.0)])
    tour = flown_tour(vg, home_row[0], np.array([[-700.0, 300.0], [0.0, 900.0], [700.0, 300.0]]), 160.0)
    spots = _row_along_arms(f, cfg, home_row[0], tour)
    assert np.allclose(spots[0], home_row[0])
    up = f.offsets_m[:, 2]
    out = spots - spots[0]
    assert np.allclose(np.hypot(*out.T), cfg.launch_spacing_m * np.argsort(np.argsort(-up)))   # lowest farthest
    cuts = tour_cuts(tour, (0.0, 40.0, 120.0, 300.0), (0.0, 40.0, 120.0, 300.0))
    assert not any(_columns_clear(track, home_row, f) for track, _ in cuts.values())
    through = [track for track, _ in cuts.values() if _columns_clear(track, spots, f)]
    assert through and (0, 0) not in [ij for ij, (t, _) in cuts.items() if _columns_clear(t, spots, f)]
    for track in through:
        xy = np.vstack([spots[0], track[:, :2], spots[0]])
        assert np.linalg.norm(np.diff(xy, axis=0), axis=1).sum() == pytest.approx(tour.length_m)   # the tour
        paths = swarm.swarm_paths(track, f, spots)
        assert swarm.check_separation(paths, f) >= f.min_separation_m
        open_site = SimpleNamespace(obstacles=[], nofly=[])
        assert launch_tolerance_m(open_site, f, paths, 10.0, 100.0) >= (cfg.launch_spacing_m - f.min_separation_m) / 2


def test_the_rows_along_the_arms_stand_in_the_launch_zone_with_the_head_on_a_radial_rows_spot():
    cfg = SwarmConfig(tails=4)
    f = swarm.build_formation(cfg, GRID, R_IJ)
    radial = [swarm.launch_spots(f, cfg, bearing_deg=b) for b in (0.0, 90.0, 180.0, 270.0)]
    vg = visibility_graph([shapely.box(-50.0, 500.0, 50.0, 600.0)])
    hps = np.array([[-700.0, 300.0], [0.0, 900.0], [700.0, 300.0]])
    reach = boundary.launch_reach_m(f, cfg)
    rows = [row for r in radial for row in _arm_rows(f, cfg, r, lambda head: flown_tour(vg, head, hps, 160.0),
                                                     (reach - (f.size - 1) * cfg.launch_spacing_m, reach))]
    assert rows
    spots_of_radial = np.vstack(radial)
    for spots, tour in rows:
        assert np.all(np.hypot(*spots.T) <= reach + 1e-6)
        assert np.all(np.hypot(*spots.T) >= reach - (f.size - 1) * cfg.launch_spacing_m - 1e-6)
        assert np.min(np.hypot(*(spots_of_radial - spots[0]).T)) < 1e-9
        assert np.allclose(tour.track_m[0, :2], spots[0])


_ZONES = [shapely.box(100.0, -50.0, 200.0, 50.0), shapely.Polygon([(-150, 200), (-50, 260), (-120, 330)]),
          shapely.box(250.0, 150.0, 290.0, 400.0)]


@settings(max_examples=40, deadline=None)
@given(p=st.tuples(st.floats(-400, 500), st.floats(-300, 500)),
       targets=st.lists(st.tuples(st.floats(-400, 500), st.floats(-300, 500)), min_size=1, max_size=5))
def test_the_paths_from_one_point_are_the_shortest_paths_the_whole_graph_gives(p, targets):
    """paths_from (one point's links joined to the targets' precomputed fields) gives the distances of
    shortest_paths (a Dijkstra over the corners and every node), and each path is a polyline of that
    length from the point to its target entering no zone."""
    from gcs.errors import UnreachableError
    from gcs.trajectory.anyangle import paths_from, shortest_paths
    vg = visibility_graph(_ZONES)
    nodes = np.vstack([np.asarray(p)[None], np.asarray(targets)])
    try:
        dist, _paths = shortest_paths(vg, nodes)
    except UnreachableError:
        with pytest.raises(UnreachableError):
            paths_from(visibility_graph(_ZONES), p, targets)
        return
    d, paths = paths_from(visibility_graph(_ZONES), p, targets)
    assert np.allclose(d, dist[0, 1:], rtol=0, atol=1e-9)
    shrunk = [z.buffer(-1e-3) for z in _ZONES]
    for k, path in enumerate(paths):
        assert np.allclose(path[0], p) and np.allclose(path[-1], targets[k])
        assert np.linalg.norm(np.diff(path, axis=0), axis=1).sum() == pytest.approx(d[k], abs=1e-9)
        if len(path) > 1 and np.linalg.norm(path[-1] - path[0]) > 1e-9:
            assert not any(shapely.LineString(path).intersects(z) for z in shrunk)


@settings(max_examples=60, deadline=None)
@given(bearing=st.floats(0.0, 359.0), start=st.tuples(st.floats(-200, 200), st.floats(-200, 200)),
       turn=st.tuples(st.floats(-600, 600), st.floats(-600, 600)))
def test_the_transit_screen_never_refuses_a_flight_the_column_screen_lets_through(bearing, start, turn):
    """_transits_clear (the cuts' transits, screened before the cuts are built) is a necessary part of
    _columns_clear: whatever the full column screen accepts, it accepts."""
    from gcs.route import _row_spacing_m, _transits_clear
    cfg = SwarmConfig(tails=4)
    f = swarm.build_formation(cfg, GRID, R_IJ)
    spots = swarm.launch_spots(f, cfg, bearing_deg=bearing)
    track = np.array([[*start, 160.0], [*turn, 160.0], [*(np.asarray(turn) * 0.5 + 300.0), 160.0]])
    need = _row_spacing_m(spots, f)
    ok = _transits_clear(track[:1, :2], track[-1:, :2], spots, f, need)
    assert ok.shape == (1,)
    if _columns_clear(track, spots, f, need):
        assert ok[0]


@settings(max_examples=40, deadline=None)
@given(start=st.tuples(st.floats(-300, 0), st.floats(-200, 200)),
       hp=st.tuples(st.floats(250, 600), st.floats(-300, 300)),
       cuts=st.lists(st.sampled_from([0.0, 1.0, 40.0, 80.0, 120.0, 160.0, 220.0, 300.0, 5000.0]), min_size=1,
                     max_size=7, unique=True))
def test_the_spans_of_every_cut_at_once_are_those_of_each_cut(start, hp, cuts):
    from gcs.trajectory.flown import TourCuts
    vg = visibility_graph([shapely.box(100.0, -50.0, 200.0, 50.0)])
    tc = TourCuts(flown_tour(vg, start, np.array([hp]), 150.0))
    want = [(i, j, *sp) for i, a in enumerate(cuts) for j, b in enumerate(cuts) if (sp := tc.span(a, b)) is not None]
    ia, ib, a, b = tc.spans(cuts, cuts)
    assert list(zip(ia.tolist(), ib.tolist(), a.tolist(), b.tolist())) == want


def test_the_transit_screen_in_c_decides_as_the_numpy_one(monkeypatch):
    from gcs.route import _row_spacing_m, _transits_clear
    from gcs.trajectory import _native
    if _native.library() is None:
        pytest.skip("no C compiler: the native library cannot be built")
    rng = np.random.default_rng(2)
    seen = []
    for trial in range(80):
        cfg = SwarmConfig(tails=int(rng.integers(1, 6)), shape=str(rng.choice(["ring", "line", "vee"])))
        formation = swarm.build_formation(cfg, GRID, R_IJ)
        spots = swarm.launch_spots(formation, cfg, bearing_deg=float(rng.uniform(0, 360)))
        m = int(rng.integers(1, 50))
        firsts = spots[0] + rng.uniform(-300, 300, (m, 2))
        lasts = spots[0] + rng.uniform(-300, 300, (m, 2))
        if trial % 4 == 0:                              # along the row: the screen's boundary cases
            firsts[: m // 2] = spots[0] + (spots[-1] - spots[0]) * rng.uniform(-2, 2, (m // 2, 1))
        need = _row_spacing_m(spots, formation) * float(rng.choice([0.5, 1.0, 2.0]))
        monkeypatch.delenv("GCS_KERNELS", raising=False)
        got = _transits_clear(firsts, lasts, spots, formation, need)
        monkeypatch.setenv("GCS_KERNELS", "numba")
        want = _transits_clear(firsts, lasts, spots, formation, need)
        assert got.dtype == want.dtype == np.bool_ and np.array_equal(got, want)
        seen += [bool(v) for v in want]
    assert True in seen and False in seen               # both answers were exercised
