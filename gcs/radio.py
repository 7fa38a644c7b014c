"""Radio link model of the swarm, paper Section II.C, eq. (4)-(13).

Two links fix the swarm's coverage radius ``r_s = r_j + r_ij`` (eq. 4):

* **A2A** (H-UAV ↔ T-UAV, eq. 5-8): log-distance path loss
  ``P_l(d) = 10·a·log10(4π·d·f_c / v_c)`` (dB); the link holds while the
  received power ``P_C,T + G_t + G_r − P_l(d)`` is at least ``P_0``, which
  bounds the head-tail distance by ``r_ij`` (eq. 8).
* **A2G** (T-UAV ↔ GU, eq. 9-13): line-of-sight channel gain ``β0 / d²`` and
  Shannon rate ``R = B·log2(1 + P·β0 / (d²·B·η))``; the rate must reach
  ``R_Th`` (eq. 11), which bounds the slant range by ``d_jm`` and the ground
  radius of one T-UAV at altitude ``h`` by ``r_j = sqrt(d_jm² − h²)``.

Power quantities are in dBm (``*_dbm``), gains in dB/dBi, and are turned into
watts only where the formula is linear (eq. 10, 12).  Every function accepts
scalars or numpy arrays and returns a ``float`` for scalar input.

The paper's eq. (12) as printed, ``d = sqrt(P·β0 / (2^{R/B} − 1))``, drops the
noise term ``B·η`` of eq. (10); :func:`a2g_max_distance_m` keeps it, so that
the rate at ``d_jm`` is exactly ``R_Th``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import RadioConfig
from .errors import ConfigError

SPEED_OF_LIGHT_M_S = 299_792_458.0   # v_c (m/s), exact by SI definition


def _out(x):
    """A 0-d result as a Python float, arrays unchanged."""
    x = np.asarray(x, dtype=float)
    return float(x) if x.ndim == 0 else x


def dbm_to_w(p_dbm):
    """Power in dBm → watts: ``10^((p − 30) / 10)``."""
    return _out(np.power(10.0, (np.asarray(p_dbm, dtype=float) - 30.0) / 10.0))


def db_to_linear(x_db):
    """Power ratio in dB → linear: ``10^(x / 10)``."""
    return _out(np.power(10.0, np.asarray(x_db, dtype=float) / 10.0))


def path_loss_db(distance_m, radio: RadioConfig):
    """Large-scale fading P_l(d) = 10·a·log10(4π·d·f_c / v_c) in dB, eq. (6); ``d`` in metres."""
    d = np.asarray(distance_m, dtype=float)
    with np.errstate(divide="ignore"):
        loss = 10.0 * radio.path_loss_exponent * np.log10(
            4.0 * math.pi * d * radio.frequency_hz / SPEED_OF_LIGHT_M_S)
    return _out(loss)


def received_power_dbm(distance_m, radio: RadioConfig):
    """Power received by the H-UAV from a T-UAV ``distance_m`` metres away (dBm), eq. (5)-(6).

    ``P_r,H = P_C,T + G_t + G_r − P_l(d)``; +inf at d = 0.
    """
    p = (radio.tx_power_dbm + radio.gain_tx_dbi + radio.gain_rx_dbi
         - np.asarray(path_loss_db(distance_m, radio)))
    return _out(p)


def a2a_range_m(radio: RadioConfig) -> float:
    """Largest H-UAV/T-UAV distance r_ij (m) keeping P_r,H ≥ P_0, eq. (7)-(8).

    ``r_ij = v_c / (4π·f_c) · exp(ln(10) / (10·a) · (P_C,T + G_t + G_r − P_0))``.
    """
    budget_db = radio.tx_power_dbm + radio.gain_tx_dbi + radio.gain_rx_dbi - radio.threshold_dbm
    return (SPEED_OF_LIGHT_M_S / (4.0 * math.pi * radio.frequency_hz)
            * math.exp(math.log(10.0) / (10.0 * radio.path_loss_exponent) * budget_db))


def _snr_at_1m(radio: RadioConfig) -> float:
    """P_m,j·β0 / (B·η): the A2G signal-to-noise ratio at 1 m (linear), from eq. (9)-(10)."""
    noise_w = dbm_to_w(radio.noise_dbm_hz) * radio.bandwidth_hz
    return dbm_to_w(radio.gu_power_dbm) * db_to_linear(radio.beta0_db) / noise_w


def a2g_rate_bps(distance_m, radio: RadioConfig):
    """A2G transmission rate R_j,m (bit/s) of a GU at slant distance ``distance_m`` (m), eq. (9)-(10).

    ``R = B·log2(1 + P_m,j·β0 / (d²·B·η))`` with the LoS gain ``β0/d²`` of eq. (9);
    +inf at d = 0.
    """
    d = np.asarray(distance_m, dtype=float)
    with np.errstate(divide="ignore"):
        snr = _snr_at_1m(radio) / (d * d)
    return _out(radio.bandwidth_hz * np.log2(1.0 + snr))


def a2g_max_distance_m(radio: RadioConfig) -> float:
    """Maximum T-UAV/GU slant distance d_jm (m) with R_j,m ≥ R_Th, eq. (10)-(12).

    ``d_jm = sqrt(P_m,j·β0 / (B·η·(2^{R_Th/B} − 1)))`` in linear units: eq. (10)
    solved for d.  (The paper's printed eq. (12) omits the ``B·η`` factor.)
    """
    try:
        spectral = math.expm1(radio.rate_threshold_bps / radio.bandwidth_hz * math.log(2.0))
    except OverflowError:
        spectral = math.inf
    if not math.isfinite(spectral):
        raise ConfigError(f"radio.rate_threshold_bps = {radio.rate_threshold_bps:g} bit/s is far above "
                          f"what radio.bandwidth_hz = {radio.bandwidth_hz:g} Hz can carry: lower the rate "
                          "threshold or widen the bandwidth")
    return math.sqrt(_snr_at_1m(radio) / spectral)


def tail_radius_m(altitude_m, radio: RadioConfig):
    """Ground coverage radius r_j (m) of one T-UAV flying at ``altitude_m`` (m), eq. (13).

    ``r_j = sqrt(d_jm² − h²)``.  Raises :class:`ConfigError` when h ≥ d_jm (the
    T-UAV would reach no ground user) or h < 0.
    """
    h = np.asarray(altitude_m, dtype=float)
    d = a2g_max_distance_m(radio)
    if np.any(h < 0) or not np.all(np.isfinite(h)):
        raise ConfigError(f"altitude {np.min(h):g} m: the swarm altitude h must be a finite value >= 0 m "
                          "(radio.altitude_m / --alt-min, --alt-max)")
    if np.any(h >= d):
        raise ConfigError(
            f"altitude {np.max(h):g} m is at or above the A2G range d_jm = {d:.1f} m (eq. 12): a T-UAV "
            "that high reaches no ground user at radio.rate_threshold_bps = "
            f"{radio.rate_threshold_bps:g} bit/s; fly lower, raise radio.gu_power_dbm, lower "
            "radio.rate_threshold_bps, or give the coverage radius directly (radio.radius_m / --radius)")
    return _out(np.sqrt(d * d - h * h))


def swarm_radius_m(altitude_m, radio: RadioConfig):
    """Coverage radius r_s = r_j + r_ij (m) of a swarm at ``altitude_m`` (m), eq. (4).

    ``radio.radius_m``, when set, overrides the link model (returned for every
    altitude, without checking it against eq. 13).
    """
    if radio.radius_m is not None:
        h = np.asarray(altitude_m, dtype=float)
        return _out(np.full(h.shape, float(radio.radius_m)))
    return _out(np.asarray(tail_radius_m(altitude_m, radio)) + a2a_range_m(radio))


@dataclass(frozen=True)
class LinkBudget:
    """The radio model evaluated at one altitude (all lengths in metres)."""

    a2a_range_m: float          # r_ij, eq. (8)
    a2g_max_distance_m: float   # d_jm, eq. (12) with the noise term
    tail_radius_m: float        # r_j, eq. (13); NaN if h >= d_jm (only possible when overridden)
    swarm_radius_m: float       # r_s, eq. (4), or radio.radius_m when overridden
    altitude_m: float           # h
    overridden: bool            # True when r_s comes from radio.radius_m


def link_budget(radio: RadioConfig, altitude_m: float | None = None) -> LinkBudget:
    """Evaluate eq. (4)-(13) at ``altitude_m`` (default ``radio.altitude_m``) into a :class:`LinkBudget`."""
    h = float(radio.altitude_m if altitude_m is None else altitude_m)
    r_ij = a2a_range_m(radio)
    d_jm = a2g_max_distance_m(radio)
    overridden = radio.radius_m is not None
    if overridden and not 0.0 <= h < d_jm:
        r_j = math.nan
    else:
        r_j = float(tail_radius_m(h, radio))
    r_s = float(radio.radius_m) if overridden else r_j + r_ij
    return LinkBudget(a2a_range_m=r_ij, a2g_max_distance_m=d_jm, tail_radius_m=r_j,
                      swarm_radius_m=r_s, altitude_m=h, overridden=overridden)
