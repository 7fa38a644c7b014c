"""Configuration: frozen dataclasses, TOML loading, defaults = the paper's values.

Precedence is defaults < TOML file < command-line flags (docs/cli.md).  Every
field carries its unit in its name and a range; an unknown key or a value out
of range raises :class:`~gcs.errors.ConfigError` naming ``section.key``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .errors import ConfigError


def _spec(default: Any, *, lo: float | None = None, hi: float | None = None,
          choices: tuple | None = None, optional: bool = False, lo_open: bool = False,
          doc: str = "") -> Any:
    """A dataclass field with validation metadata (range, choices, doc)."""
    return field(default=default, metadata={"lo": lo, "hi": hi, "choices": choices,
                                            "optional": optional, "lo_open": lo_open, "doc": doc})


@dataclass(frozen=True)
class GridConfig:
    """Voxel grid, eq. (1)-(2): cube edge Δl, altitude band, obstacle clearance."""

    cell_m: float = _spec(20.0, lo=0.5, hi=1000.0, doc="cube edge Δl (m)")
    alt_min_m: float = _spec(120.0, lo=0.0, hi=10000.0, doc="lowest cruise altitude above home (m)")
    alt_max_m: float = _spec(180.0, lo=0.0, hi=10000.0, doc="highest cruise altitude above home (m)")
    clearance_m: float = _spec(10.0, lo=0.0, hi=1000.0, doc="minimum distance kept from obstacles (m)")
    margin_m: float = _spec(0.0, lo=0.0, hi=100000.0, doc="extra margin around the area's bounding box (m)")
    max_memory_mb: float = _spec(2048.0, lo=1.0, hi=1e6, doc="refuse grids estimated above this (MiB)")


@dataclass(frozen=True)
class RadioConfig:
    """Radio link model, eq. (4)-(13) (see :mod:`gcs.radio`).

    The paper gives r_s = 500 m but not the link parameters; the defaults are
    textbook values, with R_Th chosen to land on the paper's radius:

    * A2A (eq. 5-8): carrier f_c = 2.4 GHz (ISM band), free-space path-loss
      exponent a = 2 (Friis), P_C,T = 20 dBm (100 mW, the 2.4 GHz ISM EIRP
      limit of ETSI EN 300 328), isotropic antennas G_t = G_r = 0 dBi and a
      receive threshold P_0 = -60 dBm: an 80 dB budget, so
      r_ij = v_c/(4π f_c)·10^(80/20) ≈ 99.40 m.
    * A2G (eq. 9-13): GU power P_m,j = 20 dBm, reference channel gain
      β0 = -60 dB at 1 m (the value common in the UAV-communication
      literature), B = 1 MHz, η = -174 dBm/Hz (thermal noise kT at 290 K):
      P·β0/(B·η) = 10^7.4 at 1 m.  R_Th = 7.11 Mbit/s (7.11 bit/s/Hz) gives
      d_jm ≈ 427.97 m, r_j = sqrt(d_jm² − 150²) ≈ 400.82 m at h = 150 m and
      r_s = r_j + r_ij ≈ 500.2 m: the paper's 500 m within 0.05 %.
      (The exact solution is R_Th ≈ 7.1114 Mbit/s.)
    """

    tx_power_dbm: float = _spec(20.0, lo=-50.0, hi=60.0, doc="P_C,T: UAV transmit power (dBm)")
    gain_tx_dbi: float = _spec(0.0, lo=-30.0, hi=40.0, doc="G_t: T-UAV antenna gain (dBi)")
    gain_rx_dbi: float = _spec(0.0, lo=-30.0, hi=40.0, doc="G_r: H-UAV antenna gain (dBi)")
    threshold_dbm: float = _spec(-60.0, lo=-200.0, hi=60.0, doc="P_0: A2A receive threshold (dBm)")
    path_loss_exponent: float = _spec(2.0, lo=0.5, hi=10.0, lo_open=True, doc="a: path-loss exponent")
    frequency_hz: float = _spec(2.4e9, lo=1e6, hi=1e12, doc="f_c: carrier frequency (Hz)")
    gu_power_dbm: float = _spec(20.0, lo=-50.0, hi=60.0, doc="P_m,j: GU transmit power (dBm)")
    beta0_db: float = _spec(-60.0, lo=-200.0, hi=0.0, doc="β0: channel gain at 1 m (dB)")
    bandwidth_hz: float = _spec(1e6, lo=1.0, hi=1e11, doc="B: channel bandwidth (Hz)")
    noise_dbm_hz: float = _spec(-174.0, lo=-250.0, hi=0.0, doc="η: noise power density (dBm/Hz)")
    rate_threshold_bps: float = _spec(7.11e6, lo=1.0, hi=1e12, doc="R_Th: minimum A2G rate (bit/s)")
    altitude_m: float = _spec(150.0, lo=0.0, hi=10000.0, doc="h: swarm altitude for the coverage radius (m)")
    radius_m: float | None = _spec(None, lo=0.0, hi=1e6, lo_open=True, optional=True,
                                   doc="r_s override (m); derived from the link model when unset")


@dataclass(frozen=True)
class DeployConfig:
    """GU clustering and HP selection (Algorithm 1, constraint C5)."""

    threshold: float = _spec(0.9, lo=0.0, hi=1.0, lo_open=True, doc="Υ_Th: required coverage rate")
    hps: int | None = _spec(None, lo=1, hi=1000, optional=True, doc="fixed number of HPs N (default: fewest)")
    max_hps: int = _spec(200, lo=1, hi=1000, doc="largest N a plan may use (the fewest HPs found do not depend on it)")
    method: str = _spec("exact", choices=("kmeans", "greedy", "exact"),
                        doc="HP selection method (kmeans = the paper's Algorithm 1)")
    n_init: int = _spec(10, lo=1, hi=1000, doc="K-means restarts")
    max_iter: int = _spec(300, lo=1, hi=100000, doc="K-means iteration cap MAX_eps")
    users: int | None = _spec(None, lo=1, hi=1000000, optional=True,
                              doc="generate this many GUs (Poisson point process) when the site has none")
    search_radius_m: float | None = _spec(None, lo=0.0, hi=1e6, lo_open=True, optional=True,
                                          doc="how far a blocked K-means HP may be moved (m; default r_s)")
    time_limit_s: float = _spec(30.0, lo=0.0, hi=86400.0, lo_open=True,
                                doc="time budget of the whole HP search (s): coverage matrix, heuristic, bound "
                                    "and exact programme")


@dataclass(frozen=True)
class TrajectoryConfig:
    """Trajectory planning (Algorithm 2, QLUTP).

    ``alpha``, ``gamma`` and the ε fields drive the paper's methods ("qlearning":
    constant ε; "qlutp": ε(ep) = max(ε_min, ε_start·decay^ep)).  The ``star_*``
    fields drive our variant "qlutp*", which learns only from its own transitions
    (see gcs/trajectory/qlearning.py); "qlutp-oracle" is the ablation handed the
    exact distance field (fixed settings, never the default).
    """

    planner: str = _spec("qlutp", choices=("qlutp", "exact"), doc="route planner")
    method: str = _spec("qlutp*", choices=("qlearning", "qlutp", "qlutp*", "qlutp-oracle"),
                        doc="Q-learning variant")
    alpha: float = _spec(0.6, lo=0.0, hi=1.0, lo_open=True, doc="α: learning rate")
    gamma: float = _spec(0.6, lo=0.0, hi=1.0, doc="γ: discount factor")
    episodes: int = _spec(40, lo=1, hi=10000000, doc="episode budget per leg")
    epsilon: float = _spec(0.1, lo=0.0, hi=1.0, doc="ε of constant ε-greedy (qlearning)")
    epsilon_start: float = _spec(0.5, lo=0.0, hi=1.0, doc="ε(0) of the decaying ε(ep)-greedy (qlutp)")
    epsilon_decay: float = _spec(0.9, lo=0.0, hi=1.0, doc="ε(ep) = max(ε_min, ε_start·decay^ep) (qlutp)")
    epsilon_min: float = _spec(0.01, lo=0.0, hi=1.0, doc="floor ε_min of ε(ep) (qlutp)")
    max_episode_steps: int = _spec(0, lo=0, hi=10**9,
                                   doc="truncate an episode after this many steps (0: 4 × free cubes)")
    star_alpha: float = _spec(1.0, lo=0.0, hi=1.0, lo_open=True, doc="α of qlutp* (1 suits deterministic moves)")
    star_gamma: float = _spec(0.999, lo=0.0, hi=1.0, doc="γ of qlutp* (safe: γ^d stays resolvable)")
    star_epsilon: float = _spec(0.0, lo=0.0, hi=1.0, doc="ε*(0) of qlutp*, decays like ε(ep)")
    star_potential: str = _spec("manhattan", choices=("manhattan", "euclidean", "none"),
                                doc="qlutp*: obstacle-blind distance its initial Q values are optimistic from")
    star_planning: int = _spec(100000, lo=0, hi=10**9,
                               doc="qlutp*: prioritised-sweeping backups on its learnt model per real step "
                                   "(0: none)")
    star_ties: str = _spec("heuristic", choices=("heuristic", "random"),
                           doc="qlutp*: break ties of max Q towards the cube nearest the HP, or at random")
    fallback: str = _spec("none", choices=("none", "exact"), doc="what to do when a leg is not learnt")


def _points(dims: int, doc: str) -> Any:
    """An optional field holding a list of [x, y(, z)] number lists (metres), stored as tuples."""
    names = ("east", "north", "up")[:dims]

    def check(where: str, value: Any) -> tuple:
        if not isinstance(value, (list, tuple)) or not value:
            raise ConfigError(f"{where} = {value!r}: expected a list of [{', '.join(names)}] lists (m)")
        out = []
        for k, p in enumerate(value):
            if (not isinstance(p, (list, tuple)) or len(p) != dims
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                               for x in p)):
                raise ConfigError(f"{where}[{k}] = {p!r}: expected [{', '.join(names)}] as finite numbers (m)")
            out.append(tuple(float(x) for x in p))
        return tuple(out)

    return field(default=None, metadata={"lo": None, "hi": None, "choices": None, "optional": True,
                                         "lo_open": False, "doc": doc, "check": check})


@dataclass(frozen=True)
class SwarmConfig:
    """One head (H-UAV) and K tails (T-UAVs), star topology; constraint C3 (eq. 7-8); separation.

    Every UAV cruises on its own level (head on top, tail k at −k·level step) so
    that paths stay apart when the vehicles drift apart in time (gcs/swarm.py).
    """

    tails: int = _spec(4, lo=0, hi=64, doc="K: number of tails (T-UAVs)")
    shape: str = _spec("ring", choices=("ring", "line", "vee", "custom"),
                       doc="formation shape: ring, line (abreast, east-west), vee (arms 45° south) or custom")
    spacing_m: float = _spec(30.0, lo=0.0, hi=10000.0, lo_open=True,
                             doc="ring radius / distance between neighbours on a line or vee arm (m)")
    offsets_m: tuple | None = _points(3, "custom shape: one [east, north, up] offset from the head per tail (m)")
    min_separation_m: float = _spec(10.0, lo=0.0, hi=1000.0, lo_open=True,
                                    doc="least distance between the paths of any two UAVs (m)")
    level_margin_m: float = _spec(2.0, lo=0.0, hi=1000.0,
                                  doc="cruise levels stand min_separation_m plus this apart (m): room for two "
                                      "vehicles' altitude-hold errors of ±1 m each")
    level_step_m: float | None = _spec(None, lo=0.0, hi=1000.0, lo_open=True, optional=True,
                                       doc="vertical step between cruise levels (m; default min_separation_m + "
                                           "level_margin_m; never less)")
    a2a_margin_m: float = _spec(10.0, lo=0.0, hi=10000.0, doc="C3: tails stay within r_ij minus this (m)")
    sysid_base: int = _spec(1, lo=1, hi=255, doc="MAVLink system id of the head; tails take the next ids")
    launch_spacing_m: float = _spec(15.0, lo=0.0, hi=10000.0, lo_open=True,
                                    doc="distance between neighbouring launch spots of the row (m)")
    launch_distance_m: float | None = _spec(None, lo=0.0, hi=100000.0, optional=True,
                                            doc="home to the first launch spot (m; default formation radius "
                                                "+ launch_spacing_m)")
    launch_bearing_deg: float | None = _spec(None, lo=0.0, hi=360.0, optional=True,
                                             doc="bearing of the launch row from home (deg from north; "
                                                 "default: chosen away from the route)")
    launch_spots_m: tuple | None = _points(2, "launch spots as [east, north] from home, head first (m)")


#: ArduPilot's FENCE_MARGIN default (m): the vehicle stops or turns back this far inside its fence
ARDUPILOT_FENCE_MARGIN_M = 2.0


@dataclass(frozen=True)
class FenceConfig:
    """Each UAV's geofence (inclusion polygon, no-fly exclusions, ceiling) and rally point (gcs/fence.py)."""

    margin_m: float = _spec(10.0, lo=5.0, hi=10000.0,
                            doc="every leg stays this far inside the inclusion polygon, outside every exclusion "
                                "and below the ceiling (m; at least 5, ArduPilot's FENCE_MARGIN is 2)")
    ceiling_m: float | None = _spec(None, lo=0.0, hi=100000.0, lo_open=True, optional=True,
                                    doc="altitude ceiling above home (m; default grid.alt_max_m + margin_m)")


def _check_boundary(where: str, value: Any) -> str | float:
    """``"area"``, ``"none"`` or a distance in metres >= 0 (a number, or a string holding one)."""
    if isinstance(value, str) and value.strip().lower() in ("area", "none"):
        return value.strip().lower()
    try:
        metres = float(value) if not isinstance(value, bool) else math.nan
    except (TypeError, ValueError):
        metres = math.nan
    if not (math.isfinite(metres) and 0.0 <= metres <= 100000.0):
        raise ConfigError(f"{where} = {value!r}: expected area, none, or metres in [0, 100000] "
                          "(the area grown by that distance)")
    return metres


def _check_path(where: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(f"{where} = {value!r}: expected a file path")
    return value


def _custom(default: Any, check, doc: str) -> Any:
    return field(default=default, metadata={"lo": None, "hi": None, "choices": None, "optional": True,
                                            "lo_open": False, "doc": doc, "check": check})


@dataclass(frozen=True)
class SiteConfig:
    """The world around the site: flight boundary and terrain (gcs/boundary.py, gcs/terrain.py)."""

    boundary: Any = _custom("none", _check_boundary,
                            "flight boundary: none (default: obstacles and no-fly zones only), area (every "
                            "UAV inside the area), or M metres (inside the area grown by M); the launch zone "
                            "around home is always allowed")
    dem: str | None = _custom(None, _check_path, "ground elevation GeoTIFF (metres AMSL, any CRS; path relative "
                                                 "to the working directory)")
    alt_frame: str = _spec("relative", choices=("relative", "terrain"),
                           doc="mission altitude frame: relative (to each UAV's launch spot, frame 3) or "
                               "terrain (MAV_FRAME_GLOBAL_TERRAIN_ALT, above the ground below)")


@dataclass(frozen=True)
class LinkConfig:
    """MAVLink link and mission transfer (gcs upload / download / fly; gcs/link/)."""

    source_system: int = _spec(255, lo=1, hi=255, doc="our MAVLink system id (255: a ground station)")
    source_component: int = _spec(190, lo=1, hi=255, doc="our component id (190: MAV_COMP_ID_MISSIONPLANNER)")
    heartbeat_timeout_s: float = _spec(5.0, lo=0.01, hi=600.0, doc="wait this long for a vehicle's HEARTBEAT (s)")
    boot_wait_s: float = _spec(60.0, lo=0.0, hi=3600.0, doc="wait this long for a booting vehicle's STANDBY (s)")
    timeout_s: float = _spec(1.5, lo=0.001, hi=60.0, doc="longest wait for an answer before resending (s)")
    min_timeout_s: float = _spec(0.02, lo=0.001, hi=60.0, doc="shortest resend wait, on a fast link (s)")
    max_retries: int = _spec(20, lo=0, hi=10000, doc="resends without progress before a transfer fails")
    final_ack_retries: int = _spec(3, lo=0, hi=1000, doc="resends of the last item while awaiting the final ACK")
    confirm_by_download: bool = _spec(True, doc="no final MISSION_ACK: read the mission back to confirm it")
    alt_tolerance_m: float = _spec(0.01, lo=0.0, hi=100.0, doc="verify: largest altitude difference accepted (m)")


@dataclass(frozen=True)
class PlanConfig:
    """Every parameter of a plan; defaults are the paper's values (Section IV)."""

    seed: int = _spec(0, lo=0, hi=2**32 - 1, doc="seed of every random step")
    grid: GridConfig = field(default_factory=GridConfig)
    radio: RadioConfig = field(default_factory=RadioConfig)
    deploy: DeployConfig = field(default_factory=DeployConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    swarm: SwarmConfig = field(default_factory=SwarmConfig)
    fence: FenceConfig = field(default_factory=FenceConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    site: SiteConfig = field(default_factory=SiteConfig)


_SECTION_CLASSES: dict[str, type] = {
    "grid": GridConfig, "radio": RadioConfig, "deploy": DeployConfig, "trajectory": TrajectoryConfig,
    "swarm": SwarmConfig, "fence": FenceConfig, "link": LinkConfig, "site": SiteConfig,
}


def _check_value(where: str, f: dataclasses.Field, value: Any) -> Any:
    """Validate and coerce one value against its field's type and metadata."""
    md = f.metadata
    default = f.default
    if value is None:
        if md.get("optional"):
            return None
        raise ConfigError(f"{where}: a value is required")
    if md.get("check") is not None:
        return md["check"](where, value)
    if isinstance(default, bool):
        kind = bool
    elif md.get("choices"):
        kind = str
    elif isinstance(default, int) or (default is None and "int" in str(f.type)):
        kind = int
    else:
        kind = float
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} = {value!r}: expected true or false")
        return value
    if kind is str:
        if value not in md["choices"]:
            raise ConfigError(f"{where} = {value!r}: expected one of {', '.join(md['choices'])}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where} = {value!r}: expected a number")
    if kind is int:
        if isinstance(value, float) and not value.is_integer():
            raise ConfigError(f"{where} = {value!r}: expected a whole number")
        value = int(value)
    else:
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{where} = {value!r}: expected a finite number")
    lo, hi = md.get("lo"), md.get("hi")
    if lo is not None and (value < lo or (md.get("lo_open") and value <= lo)):
        rel = ">" if md.get("lo_open") else ">="
        raise ConfigError(f"{where} = {value!r} is out of range: it must be {rel} {lo:g}"
                          + (f" and <= {hi:g}" if hi is not None else ""))
    if hi is not None and value > hi:
        raise ConfigError(f"{where} = {value!r} is out of range: it must be <= {hi:g}")
    return value


def _build_section(cls: type, name: str, values: Mapping[str, Any], base: Any) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in values:
        if key not in fields:
            raise ConfigError(f"unknown key '{name}.{key}': known keys of [{name}] are "
                              f"{', '.join(sorted(fields))}")
    changes = {k: _check_value(f"{name}.{k}", fields[k], v) for k, v in values.items()}
    return dataclasses.replace(base, **changes)


def config_from_mapping(data: Mapping[str, Any], base: PlanConfig | None = None,
                        source: str = "config") -> PlanConfig:
    """Apply a nested mapping (``{"grid": {"cell_m": 10}, "seed": 3}``) over ``base``."""
    base = base or PlanConfig()
    changes: dict[str, Any] = {}
    for key, value in data.items():
        if key == "seed":
            seed_field = next(f for f in dataclasses.fields(PlanConfig) if f.name == "seed")
            changes["seed"] = _check_value("seed", seed_field, value)
        elif key in _SECTION_CLASSES:
            if not isinstance(value, Mapping):
                raise ConfigError(f"{source}: '{key}' must be a table [{key}], not {type(value).__name__}")
            changes[key] = _build_section(_SECTION_CLASSES[key], key, value, getattr(base, key))
        else:
            raise ConfigError(f"{source}: unknown key '{key}': known keys are seed, "
                              f"{', '.join(sorted(_SECTION_CLASSES))}")
    return dataclasses.replace(base, **changes)


def load_config(path: str | Path | None, overrides: Mapping[str, Any] | None = None) -> PlanConfig:
    """Defaults < TOML file at ``path`` < ``overrides`` (nested mapping from the flags)."""
    cfg = PlanConfig()
    if path is not None:
        p = Path(path)
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"{p}: config file not found") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{p}: cannot read config file: {exc}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{p}: not valid TOML: {exc}") from None
        cfg = config_from_mapping(data, cfg, source=str(p))
    if overrides:
        cfg = config_from_mapping(overrides, cfg, source="command line")
    check_config(cfg)
    return cfg


def check_config(cfg: PlanConfig) -> None:
    """Cross-field checks, run once all layers are applied."""
    g = cfg.grid
    if g.alt_min_m > g.alt_max_m:
        raise ConfigError(f"grid.alt_min_m = {g.alt_min_m:g} m is above grid.alt_max_m = {g.alt_max_m:g} m: "
                          "give a band with alt_min_m <= alt_max_m (--alt-min / --alt-max)")


def describe(cls: type) -> dict[str, str]:
    """Field name → documentation string (used by ``--help`` and the README)."""
    return {f.name: f.metadata.get("doc", "") for f in dataclasses.fields(cls)}
