"""Radio model, eq. (4)-(13): each equation pinned against arithmetic written out here."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gcs.config import RadioConfig, config_from_mapping
from gcs.errors import ConfigError
from gcs.radio import (LinkBudget, a2a_range_m, a2g_max_distance_m, a2g_rate_bps, link_budget,
                       received_power_dbm, swarm_radius_m, tail_radius_m)

C = 299_792_458.0
RADIO = RadioConfig()


def hand_path_loss_db(d, a=2.0, f=2.4e9):
    return 10 * a * math.log10(4 * math.pi * d * f / C)


def hand_snr_1m(p_dbm=20.0, beta0_db=-60.0, b_hz=1e6, eta_dbm_hz=-174.0):
    p_w = 10 ** ((p_dbm - 30) / 10)
    eta_w_hz = 10 ** ((eta_dbm_hz - 30) / 10)
    return p_w * 10 ** (beta0_db / 10) / (b_hz * eta_w_hz)


def test_received_power_follows_eq5_eq6_by_hand():
    # 100 m at 2.4 GHz, a = 2: P_l = 20·log10(4π·100·2.4e9 / c) ≈ 80.05 dB
    loss = 20 * math.log10(4 * math.pi * 100 * 2.4e9 / C)
    assert loss == pytest.approx(80.052, abs=1e-3)
    assert received_power_dbm(100.0, RADIO) == pytest.approx(20 + 0 + 0 - loss, rel=1e-12)
    radio = dataclasses.replace(RADIO, gain_tx_dbi=3.0, gain_rx_dbi=2.0, path_loss_exponent=2.7,
                                frequency_hz=5.8e9, tx_power_dbm=27.0)
    d = np.array([1.0, 10.0, 250.0])
    want = [27 + 3 + 2 - hand_path_loss_db(x, a=2.7, f=5.8e9) for x in d]
    np.testing.assert_allclose(received_power_dbm(d, radio), want, rtol=1e-12)


def test_received_power_is_a_float_for_scalar_and_array_for_array():
    assert isinstance(received_power_dbm(50.0, RADIO), float)
    assert received_power_dbm(np.ones((2, 3)), RADIO).shape == (2, 3)


def test_a2a_range_follows_eq8_by_hand():
    # 80 dB budget, a = 2 → factor 10^(80/20) = 1e4; c/(4π·2.4e9) ≈ 9.9403e-3 m
    want = C / (4 * math.pi * 2.4e9) * 1e4
    assert want == pytest.approx(99.403, abs=1e-3)
    assert a2a_range_m(RADIO) == pytest.approx(want, rel=1e-12)
    radio = dataclasses.replace(RADIO, path_loss_exponent=3.0, threshold_dbm=-75.0, gain_rx_dbi=5.0)
    want3 = C / (4 * math.pi * 2.4e9) * math.exp(math.log(10) / 30 * (20 + 0 + 5 + 75))
    assert a2a_range_m(radio) == pytest.approx(want3, rel=1e-12)


def test_received_power_at_a2a_range_equals_threshold_eq7():
    for a in (1.5, 2.0, 3.5):
        radio = dataclasses.replace(RADIO, path_loss_exponent=a)
        r = a2a_range_m(radio)
        assert received_power_dbm(r, radio) == pytest.approx(radio.threshold_dbm, abs=1e-9)
        assert received_power_dbm(r * 0.99, radio) > radio.threshold_dbm > received_power_dbm(r * 1.01, radio)


def test_a2g_rate_follows_eq9_eq10_by_hand():
    # 20 dBm = 0.1 W, β0 = 1e-6, B·η = 1e6 · 10^(-20.4) W → SNR at 1 m = 10^7.4
    assert hand_snr_1m() == pytest.approx(10 ** 7.4, rel=1e-12)
    for d in (1.0, 150.0, 427.0, 3000.0):
        want = 1e6 * math.log2(1 + 10 ** 7.4 / d ** 2)
        assert a2g_rate_bps(d, RADIO) == pytest.approx(want, rel=1e-12)
    np.testing.assert_allclose(a2g_rate_bps(np.array([200.0, 400.0]), RADIO),
                               [1e6 * math.log2(1 + 10 ** 7.4 / 200 ** 2),
                                1e6 * math.log2(1 + 10 ** 7.4 / 400 ** 2)], rtol=1e-12)


def test_a2g_max_distance_keeps_the_noise_term_by_hand():
    want = math.sqrt(10 ** 7.4 / (2 ** 7.11 - 1))
    assert a2g_max_distance_m(RADIO) == pytest.approx(want, rel=1e-12)
    # the paper's printed eq. (12), sqrt(P·β0 / (2^{R/B} − 1)) with P in W, is a different (tiny) number
    printed = math.sqrt(0.1 * 1e-6 / (2 ** 7.11 - 1))
    assert abs(a2g_max_distance_m(RADIO) - printed) > 400


@settings(max_examples=60, deadline=None)
@given(p_dbm=st.floats(-10, 40), beta0_db=st.floats(-90, -20), b_hz=st.floats(1e4, 1e8),
       spectral=st.floats(0.01, 20))
def test_rate_at_max_distance_equals_threshold(p_dbm, beta0_db, b_hz, spectral):
    radio = dataclasses.replace(RADIO, gu_power_dbm=p_dbm, beta0_db=beta0_db, bandwidth_hz=b_hz,
                                rate_threshold_bps=spectral * b_hz)
    d = a2g_max_distance_m(radio)
    assert a2g_rate_bps(d, radio) == pytest.approx(radio.rate_threshold_bps, rel=1e-9)


def test_tail_radius_follows_eq13():
    d = math.sqrt(10 ** 7.4 / (2 ** 7.11 - 1))
    assert tail_radius_m(150.0, RADIO) == pytest.approx(math.sqrt(d * d - 150 ** 2), rel=1e-12)
    assert tail_radius_m(0.0, RADIO) == pytest.approx(d, rel=1e-12)
    np.testing.assert_allclose(tail_radius_m(np.array([120.0, 180.0]), RADIO),
                               [math.sqrt(d * d - 120 ** 2), math.sqrt(d * d - 180 ** 2)], rtol=1e-12)


@pytest.mark.parametrize("h", [427.98, 500.0, 1e4])
def test_tail_radius_refuses_altitude_at_or_above_a2g_range(h):
    with pytest.raises(ConfigError, match=r"at or above the A2G range d_jm = 428\.0 m"):
        tail_radius_m(h, RADIO)


def test_tail_radius_refuses_exactly_the_a2g_range_and_names_the_fixes():
    with pytest.raises(ConfigError) as exc:
        swarm_radius_m(a2g_max_distance_m(RADIO), RADIO)
    msg = str(exc.value)
    assert "radio.rate_threshold_bps" in msg and "radio.radius_m" in msg and "\n" not in msg


def test_tail_radius_refuses_negative_altitude():
    with pytest.raises(ConfigError, match="must be a finite value >= 0"):
        tail_radius_m(-1.0, RADIO)


def test_swarm_radius_is_tail_plus_a2a_eq4():
    d = math.sqrt(10 ** 7.4 / (2 ** 7.11 - 1))
    r_ij = C / (4 * math.pi * 2.4e9) * 1e4
    assert swarm_radius_m(130.0, RADIO) == pytest.approx(math.sqrt(d * d - 130 ** 2) + r_ij, rel=1e-12)


def test_default_swarm_radius_at_150m_is_the_papers_500m_within_1_percent():
    assert RADIO.altitude_m == 150.0
    assert swarm_radius_m(150.0, RADIO) == pytest.approx(500.0, rel=0.01)
    assert link_budget(RADIO).swarm_radius_m == pytest.approx(500.0, rel=0.01)


def test_radius_override_wins_at_any_altitude():
    radio = config_from_mapping({"radio": {"radius_m": 320}}).radio
    assert swarm_radius_m(150.0, radio) == 320.0
    assert isinstance(swarm_radius_m(150.0, radio), float)
    np.testing.assert_array_equal(swarm_radius_m(np.array([100.0, 2000.0]), radio), [320.0, 320.0])
    budget = link_budget(radio, altitude_m=2000.0)     # above d_jm: no error when overridden
    assert budget.overridden and budget.swarm_radius_m == 320.0 and math.isnan(budget.tail_radius_m)


def test_link_budget_collects_every_quantity():
    b = link_budget(RADIO, altitude_m=120.0)
    assert isinstance(b, LinkBudget) and not b.overridden and b.altitude_m == 120.0
    assert b.a2a_range_m == pytest.approx(a2a_range_m(RADIO))
    assert b.a2g_max_distance_m == pytest.approx(a2g_max_distance_m(RADIO))
    assert b.tail_radius_m == pytest.approx(math.sqrt(b.a2g_max_distance_m ** 2 - 120 ** 2))
    assert b.swarm_radius_m == pytest.approx(b.tail_radius_m + b.a2a_range_m)
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.altitude_m = 1.0          # type: ignore[misc]
    with pytest.raises(ConfigError):
        link_budget(RADIO, altitude_m=600.0)


def test_impossible_rate_threshold_is_a_config_error():
    radio = dataclasses.replace(RADIO, rate_threshold_bps=1e12, bandwidth_hz=1.0)
    with pytest.raises(ConfigError, match="radio.rate_threshold_bps"):
        a2g_max_distance_m(radio)
