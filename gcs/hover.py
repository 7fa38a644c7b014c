"""The plan's coverage model from its configuration: hover formation, r_s as every command shows it.

:func:`swarm_coverage` is what ``gcs site``, ``gcs plan`` and the manifest quote as r_s: the
inscribed radius of the footprint the full service stations serve (gcs/footprint.py) with the
head hovering at its nominal altitude — the head band's layer nearest ``radio.altitude_m``.
``--radius`` (``radio.radius_m``) may only tighten it: beyond the link model it is refused.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .config import PlanConfig
from .errors import ConfigError
from .footprint import FlownCoverage, HoverFormation, hover_formation, nominal_radius_m
from .radio import a2a_range_m, a2g_max_distance_m
from .swarm import Formation, build_formation, head_alt_range_m


def hover_of(cfg: PlanConfig, formation: Formation) -> HoverFormation:
    """Service stations of the configured swarm (C3 with the radio model's r_ij and d_jm)."""
    return hover_formation(formation.offsets_m, formation.a2a_range_m, formation.a2a_margin_m,
                           a2g_max_distance_m(cfg.radio))


def coverage_model(cfg: PlanConfig, hover: HoverFormation, head_alt_m: float, fractions=None,
                   ground=None) -> FlownCoverage:
    """The as-flown coverage model of a plan; ``--radius`` above what the link model serves is refused.
    ``ground`` (over terrain): the ground under the GUs above home's, for their slant distances."""
    r_s = nominal_radius_m(hover, head_alt_m)
    cap = cfg.radio.radius_m
    if cap is not None and cap > r_s + 1e-6:
        raise ConfigError(f"radio.radius_m (--radius) = {cap:g} m is beyond what the link model serves: "
                          f"r_s = {r_s:.1f} m with the head hovering at {head_alt_m:g} m (the tails' A2G discs, "
                          f"d_jm = {hover.d_jm:.1f} m, around stations within r_ij - margin = {hover.reach_m:.1f} m); "
                          "drop --radius, or change the radio parameters")
    return FlownCoverage(hover, r_s if cap is None else float(cap), fractions, cap, ground)


@dataclass(frozen=True)
class SwarmCoverage:
    """r_s as every command shows it: the served footprint of the full hover stations."""

    radius_m: float               # r_s: inscribed radius with the head at head_alt_m (or --radius, below it)
    model_radius_m: float         # what the link model gives there
    head_alt_m: float             # nominal head hover altitude: the planning layer nearest radio.altitude_m
    station_alts_m: tuple[float, ...]   # the serving UAVs' hover altitudes there
    d_jm: float
    reach_m: float                # stations within this of the head (3D): r_ij - margin
    capped: bool                  # --radius given (at or below the model)


def nominal_head_alt_m(cfg: PlanConfig, formation: Formation) -> float:
    """The head band's grid layer nearest ``radio.altitude_m`` (where the plan prefers to hover)."""
    from .grid import _layers
    lo, hi = head_alt_range_m(formation, cfg.grid)
    z = _layers(dataclasses.replace(cfg.grid, alt_min_m=lo, alt_max_m=hi), cfg.grid.cell_m)
    return float(z[int(np.argmin(np.abs(z - cfg.radio.altitude_m)))])


def swarm_coverage(cfg: PlanConfig) -> SwarmCoverage:
    """The swarm's coverage radius r_s at its nominal hover altitude, as the plan will use it.

    ConfigError when ``--radius`` exceeds what the link model serves there.
    """
    formation = build_formation(cfg.swarm, cfg.grid, a2a_range_m(cfg.radio))
    hover = hover_of(cfg, formation)
    head_alt = nominal_head_alt_m(cfg, formation)
    model = coverage_model(cfg, hover, head_alt)
    alts = tuple(float(head_alt + hover.station_m[s, 2]) for s in hover.servers)
    return SwarmCoverage(model.radius_m, nominal_radius_m(hover, head_alt), head_alt, alts, hover.d_jm,
                         hover.reach_m, model.cap_m is not None)
