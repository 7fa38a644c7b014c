"""The exact flight's cuts of its tour (gcs.trajectory.flown.cut_tour) and its screen of the launch
row's climb columns (gcs.route._columns_clear), issue 14."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs import swarm
from gcs.config import GridConfig, SwarmConfig
from gcs.errors import SafetyError
from gcs.route import _columns_clear
from gcs.trajectory.anyangle import visibility_graph
from gcs.trajectory.flown import flown_tour, cut_tour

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
def test_the_column_screen_never_refuses_a_flight_the_separation_check_accepts(bearing, start, turn):
    cfg = SwarmConfig(tails=4)
    f = swarm.build_formation(cfg, GRID, R_IJ)
    spots = swarm.launch_spots(f, cfg, bearing_deg=bearing)
    track = np.array([[*start, 160.0], [*turn, 160.0], [*(np.asarray(turn) * 0.5 + 300.0), 160.0], [*start, 160.0]])
    try:
        swarm.check_separation(swarm.swarm_paths(track, f, spots), f)
    except SafetyError:
        return
    assert _columns_clear(track, spots, f)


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
