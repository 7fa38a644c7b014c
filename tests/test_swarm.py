"""Swarm formation (star topology, C3), stacked levels, launch row and exact path separation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import cdist

from gcs import swarm
from gcs.config import GridConfig, SwarmConfig, config_from_mapping, load_config
from gcs.errors import ConfigError, SafetyError

R_IJ = 99.4          # r_ij of the default radio model (eq. 8)
GRID = GridConfig()  # band 120..180 m


def formation(**kw):
    return swarm.build_formation(SwarmConfig(**kw), GRID, R_IJ)


# --- formation shapes -------------------------------------------------------------------------

@pytest.mark.parametrize("k", [0, 1, 2, 4, 5])
def test_ring_has_k_tails_on_a_circle_of_spacing_around_the_head(k):
    f = formation(tails=k, spacing_m=25.0)
    assert f.offsets_m.shape == (k + 1, 3) and f.size == k + 1
    np.testing.assert_array_equal(f.offsets_m[0], [0, 0, 0])
    np.testing.assert_allclose(np.hypot(*f.offsets_m[1:, :2].T), 25.0)
    assert f.roles == ("head",) + ("tail",) * k and f.shape == "ring"


def test_line_is_abreast_east_west_at_spacing_steps():
    f = formation(shape="line", tails=4, spacing_m=20.0)
    np.testing.assert_allclose(sorted(f.offsets_m[:, 0]), [-40, -20, 0, 20, 40])
    np.testing.assert_allclose(f.offsets_m[:, 1], 0.0)


def test_vee_arms_trail_south_at_45_degrees_with_spacing_between_neighbours():
    f = formation(shape="vee", tails=4, spacing_m=20.0)
    east, north = f.offsets_m[1:, 0], f.offsets_m[1:, 1]
    np.testing.assert_allclose(np.abs(east), -north)           # 45° arms behind the head
    np.testing.assert_allclose(np.hypot(east, north), [20, 20, 40, 40])
    assert (east[0::2] > 0).all() and (east[1::2] < 0).all()   # alternately east and west arm


def test_sysids_start_at_the_base_for_the_head_and_follow_for_tails():
    assert formation(tails=3, sysid_base=11).sysids == (11, 12, 13, 14)
    with pytest.raises(ConfigError, match=r"sysid_base = 250 with 6 tails.*256"):
        formation(tails=6, sysid_base=250, spacing_m=10.0, min_separation_m=5.0)


def test_named_shapes_stack_every_uav_on_its_own_level_below_the_head_a_margin_above_separation():
    f = formation(tails=4)                     # min_separation_m 10 + level_margin_m 2 (the defaults)
    np.testing.assert_allclose(f.offsets_m[:, 2], [0, -12, -24, -36, -48])
    assert swarm.head_alt_range_m(f, GRID) == (168.0, 180.0)
    g = formation(tails=2, level_step_m=25.0)
    np.testing.assert_allclose(g.offsets_m[:, 2], [0, -25, -50])
    h = formation(tails=2, level_margin_m=3.5)
    np.testing.assert_allclose(h.offsets_m[:, 2], [0, -13.5, -27])


def test_levels_exactly_at_the_separation_are_refused_for_want_of_margin():
    with pytest.raises(ConfigError, match=r"level_step_m = 10 m is less than .*10 \+ 2 m"):
        formation(tails=2, level_step_m=10.0)
    with pytest.raises(ConfigError, match=r"cruise 10\.0 m apart vertically .* = 10 \+ 2 m"):
        formation(shape="custom", tails=1, offsets_m=((40, 0, -10),))
    np.testing.assert_allclose(formation(tails=1, level_margin_m=0.0).offsets_m[:, 2], [0, -10])


def test_formation_radius_coverage_altitude_and_tracks():
    f = formation(shape="line", tails=4, spacing_m=20.0)
    assert swarm.formation_radius_m(f) == pytest.approx(40.0)
    assert swarm.coverage_altitude_m(f, 170.0) == 170.0       # the head is the highest UAV
    c = formation(shape="custom", tails=1, offsets_m=((20.0, 0.0, 15.0),))
    assert swarm.coverage_altitude_m(c, 150.0) == 165.0
    head = np.array([[0, 0, 170], [100, 0, 170], [100, 100, 170]], float)
    tracks = swarm.tracks_for(head, f)
    assert len(tracks) == 5
    for t, o in zip(tracks, f.offsets_m):
        np.testing.assert_allclose(t - head, np.broadcast_to(o, head.shape))


# --- refusals with the numbers that break -----------------------------------------------------

def test_tail_beyond_a2a_range_minus_margin_is_refused_with_its_distance():
    with pytest.raises(ConfigError) as exc:
        formation(shape="line", tails=6)         # tail sysid 6 at (90, 0, -60): 108.2 m
    msg = str(exc.value)
    assert "tail sysid 6 is 108.2 m from the head" in msg
    assert "r_ij = 99.4 m minus margin 10 m" in msg


def test_c3_uses_the_3d_distance_and_the_margin():
    ok = formation(shape="custom", tails=1, offsets_m=((85.0, 0.0, -30.0),), a2a_margin_m=5.0)  # 90.1 m
    assert ok.size == 2
    with pytest.raises(ConfigError, match=r"tail sysid 2 is 90\.1 m .* margin 10 m"):
        formation(shape="custom", tails=1, offsets_m=((85.0, 0.0, -30.0),))


def test_slots_closer_than_min_separation_are_refused():
    with pytest.raises(ConfigError, match=r"slots of sysid 2 and 3 are 5\.0 m apart.*min_separation_m = 10"):
        formation(shape="custom", tails=2, offsets_m=((20, 0, -10), (20, 3, -14)))


def test_two_uavs_on_levels_closer_than_separation_are_refused_even_if_far_apart():
    with pytest.raises(ConfigError, match=r"sysid 1 and 2 cruise 0\.0 m apart vertically"):
        formation(shape="custom", tails=1, offsets_m=((40, 0, 0),))
    with pytest.raises(ConfigError, match=r"sysid 2 and 3 cruise 4\.0 m apart vertically"):
        formation(shape="custom", tails=2, offsets_m=((40, 0, -10), (-40, 0, -14)))


def test_levels_that_do_not_fit_the_band_are_refused_with_the_span():
    with pytest.raises(ConfigError, match=r"8 cruise levels .* span 84 m, more than the band .*120\.\.180 m \(60 m\)"):
        formation(tails=7, spacing_m=20.0)          # 7 steps of 10 + 2 m
    narrow = GridConfig(alt_min_m=150.0, alt_max_m=170.0)
    with pytest.raises(ConfigError, match=r"span 30 m"):
        swarm.build_formation(SwarmConfig(tails=3, level_margin_m=0.0), narrow, R_IJ)
    assert swarm.build_formation(SwarmConfig(tails=2, level_margin_m=0.0), narrow, R_IJ).size == 3
    with pytest.raises(ConfigError, match=r"span 24 m"):
        swarm.build_formation(SwarmConfig(tails=2), narrow, R_IJ)


def test_custom_offsets_must_match_tails_and_shape():
    with pytest.raises(ConfigError, match=r"offsets_m has 1 entries but swarm.tails = 2"):
        formation(shape="custom", tails=2, offsets_m=((20, 0, -10),))
    with pytest.raises(ConfigError, match=r"needs swarm.offsets_m"):
        formation(shape="custom", tails=2)
    with pytest.raises(ConfigError, match=r"only used with swarm.shape = 'custom'"):
        formation(shape="ring", tails=1, offsets_m=((20, 0, -10),))


def test_swarm_section_reads_from_toml_and_rejects_bad_keys_by_name(tmp_path):
    p = tmp_path / "plan.toml"
    p.write_text('[swarm]\ntails = 2\nshape = "custom"\noffsets_m = [[20, 0, -10], [-20, 0, -20]]\n'
                 'launch_spots_m = [[0, -50], [15, -50], [30, -50]]\n', encoding="utf-8")
    cfg = load_config(p)
    assert cfg.swarm.offsets_m == ((20.0, 0.0, -10.0), (-20.0, 0.0, -20.0))
    assert cfg.swarm.launch_spots_m[2] == (30.0, -50.0)
    with pytest.raises(ConfigError, match=r"unknown key 'swarm.tail'"):
        config_from_mapping({"swarm": {"tail": 3}})
    with pytest.raises(ConfigError, match=r"swarm.offsets_m\[1\] = \[1, 2\]: expected \[east, north, up\]"):
        config_from_mapping({"swarm": {"offsets_m": [[1, 2, 3], [1, 2]]}})
    with pytest.raises(ConfigError, match=r"swarm.min_separation_m = 0.0 is out of range"):
        config_from_mapping({"swarm": {"min_separation_m": 0}})
    with pytest.raises(ConfigError, match=r"swarm.shape = 'star'"):
        config_from_mapping({"swarm": {"shape": "star"}})


# --- exact path separation ---------------------------------------------------------------------

def test_min_path_separation_known_cases():
    a = np.array([[0, 0, 0], [10, 0, 0]], float)
    crossing = np.array([[5, -5, 3], [5, 5, 3]], float)
    parallel = np.array([[-20, 4, 0], [2, 4, 0]], float)
    point = np.array([[13, 4, 0]], float)
    assert swarm.min_path_separation_m([a, crossing]).distance_m == pytest.approx(3.0)
    assert swarm.min_path_separation_m([a, parallel]).distance_m == pytest.approx(4.0)
    assert swarm.min_path_separation_m([a, point]).distance_m == pytest.approx(5.0)
    sep = swarm.min_path_separation_m([a, crossing, point, parallel])
    assert (sep.distance_m, sep.i, sep.j) == (pytest.approx(3.0), 0, 1)
    np.testing.assert_allclose(sep.where, [[5, 0, 0], [5, 0, 3]], atol=1e-12)
    assert math.isinf(swarm.min_path_separation_m([a]).distance_m)


def _dense(path: np.ndarray, step_m: float) -> np.ndarray:
    if len(path) == 1:
        return path
    pts = [path[:1]]
    for p, q in zip(path[:-1], path[1:]):
        n = max(1, math.ceil(np.linalg.norm(q - p) / step_m))
        pts.append(p + np.linspace(0, 1, n + 1)[1:, None] * (q - p))
    return np.vstack(pts)


coord = st.floats(-20, 20, allow_nan=False, width=32)
polyline = st.lists(st.tuples(coord, coord, coord), min_size=1, max_size=5).map(lambda v: np.array(v, float))


@settings(max_examples=60, deadline=None)
@given(a=polyline, b=polyline)
def test_min_path_separation_matches_dense_brute_force(a, b):
    step = 0.25
    sep = swarm.min_path_separation_m([a, b])
    brute = cdist(_dense(a, step), _dense(b, step)).min()
    assert sep.distance_m <= brute + 1e-9                  # exact is never above any sampled pair
    assert brute <= sep.distance_m + step + 1e-9           # samples lie within step/2 of the closest points
    assert np.linalg.norm(sep.where[0] - sep.where[1]) == pytest.approx(sep.distance_m, abs=1e-9)


# --- launch row, climbs and whole-flight separation ------------------------------------------

def _turning_track(alt_m, start, hps):
    return np.array([[*start, alt_m], *[[e, n, alt_m] for e, n in hps], [*start, alt_m]], float)


@settings(max_examples=25, deadline=None)
@given(shape=st.sampled_from(["ring", "line", "vee"]), k=st.integers(1, 5),
       centre_deg=st.floats(0, 360), data=st.data(),
       start=st.tuples(st.floats(-10, 10), st.floats(-10, 10)))
def test_whole_flights_keep_min_separation_for_turning_routes(shape, k, centre_deg, data, start):
    cfg = SwarmConfig(shape=shape, tails=k, spacing_m=18.0)
    f = swarm.build_formation(cfg, GRID, R_IJ)
    n_hp = data.draw(st.integers(2, 5))
    polar = data.draw(st.lists(st.tuples(st.floats(150, 800), st.floats(-80, 80)), min_size=n_hp, max_size=n_hp))
    hps = [(r * math.sin(math.radians(centre_deg + a)), r * math.cos(math.radians(centre_deg + a)))
           for r, a in polar]
    lo, hi = swarm.head_alt_range_m(f, GRID)
    track = _turning_track(hi, start, hps)
    spots = swarm.launch_spots(f, cfg, head_track=track)
    paths = swarm.swarm_paths(track, f, spots)
    for path, (e, n) in zip(paths, spots):     # each flight starts and ends on the ground at its spot
        np.testing.assert_allclose(path[0], [e, n, 0.0])
        np.testing.assert_allclose(path[-1], [e, n, 0.0])
    assert swarm.check_separation(paths, f) >= cfg.min_separation_m - 1e-6
    assert swarm.min_path_separation_m(paths).distance_m >= cfg.min_separation_m - 1e-6


def test_row_orders_spots_by_level_lowest_nearest_home():
    f = formation(tails=4)
    spots = swarm.launch_spots(f, SwarmConfig(), bearing_deg=90.0)
    np.testing.assert_allclose(spots[:, 1], 0.0, atol=1e-9)
    # head (highest) farthest, the lowest tail nearest: d0 = radius 30 + spacing 15
    np.testing.assert_allclose(spots[:, 0], [105, 90, 75, 60, 45])


def _line_case():
    cfg = SwarmConfig(shape="line", tails=4, spacing_m=20.0)
    f = swarm.build_formation(cfg, GRID, R_IJ)
    track = _turning_track(180.0, (0.0, 0.0), [(0, 400), (-300, 600), (-500, 200)])
    return cfg, f, track


def test_reversed_launch_order_makes_a_low_transit_cross_a_higher_climb_and_is_refused():
    cfg, f, track = _line_case()
    good = swarm.launch_spots(f, cfg, bearing_deg=90.0)      # row due east, lowest level nearest home
    assert swarm.check_separation(swarm.swarm_paths(track, f, good), f) >= 10.0 - 1e-6
    rank = np.argsort(np.argsort(f.offsets_m[:, 2]))          # 0 = lowest level
    d0 = swarm.formation_radius_m(f) + cfg.launch_spacing_m
    rev = np.column_stack([d0 + (f.size - 1 - rank) * cfg.launch_spacing_m, np.zeros(f.size)])
    spots = swarm.launch_spots(f, SwarmConfig(shape="line", tails=4, spacing_m=20.0,
                                              launch_spots_m=tuple(map(tuple, rev))))
    assert spots[0, 0] == pytest.approx(d0)                   # the head now launches nearest home
    with pytest.raises(SafetyError, match=r"paths come 0\.0 m apart, less than swarm.min_separation_m = 10"):
        swarm.check_separation(swarm.swarm_paths(track, f, spots), f)


def test_row_under_the_route_is_refused_and_auto_bearing_avoids_it():
    cfg = SwarmConfig(tails=4)                               # ring: tails due north and south of the head
    f = swarm.build_formation(cfg, GRID, R_IJ)
    track = _turning_track(180.0, (0.0, 0.0), [(0, 400), (-300, 600), (-500, 200)])  # leaves due north
    with pytest.raises(SafetyError, match=r"uav\d \((head|tail)\) and uav\d \((head|tail)\) paths come"):
        swarm.check_separation(swarm.swarm_paths(track, f, swarm.launch_spots(f, cfg, bearing_deg=0.0)), f)
    auto = swarm.best_launch_bearing_deg(f, cfg, track)
    assert 90.0 <= auto <= 270.0
    spots = swarm.launch_spots(f, cfg, head_track=track)
    assert swarm.check_separation(swarm.swarm_paths(track, f, spots), f) >= 10.0 - 1e-6


def test_best_bearing_honours_the_accept_veto():
    cfg, f, track = _line_case()
    only_east = swarm.best_launch_bearing_deg(f, cfg, track,
                                              accept=lambda s: None if (s[:, 0] > 1).all() else "west")
    assert 0.0 < only_east < 180.0
    with pytest.raises(SafetyError, match=r"every candidate bearing was refused — 24 bearings \(e.g. 180°\): "
                                          r"blocked"):
        swarm.best_launch_bearing_deg(f, cfg, track, accept=lambda s: "blocked")


def test_launch_spot_settings_are_checked():
    f = formation(tails=1)
    with pytest.raises(ConfigError, match=r"launch_spacing_m = 5 m is less than swarm.min_separation_m = 10 m"):
        swarm.launch_spots(f, SwarmConfig(tails=1, launch_spacing_m=5.0))
    with pytest.raises(ConfigError, match=r"launch_spots_m has 1 entries for 2 UAVs"):
        swarm.launch_spots(f, SwarmConfig(tails=1, launch_spots_m=((0.0, -40.0),)))
    with pytest.raises(ConfigError, match=r"spots of sysid 1 and 2 are 6\.0 m apart"):
        swarm.launch_spots(f, SwarmConfig(tails=1, launch_spots_m=((0.0, -40.0), (6.0, -40.0))))
    spots = swarm.launch_spots(f, SwarmConfig(tails=1, launch_bearing_deg=270.0, launch_distance_m=50.0))
    np.testing.assert_allclose(spots, [[-65, 0], [-50, 0]], atol=1e-9)


def test_bad_head_track_is_refused():
    with pytest.raises(SafetyError, match=r"head track: expected a non-empty \(N, 3\) array"):
        swarm.tracks_for(np.zeros((3, 2)), formation(tails=1))
