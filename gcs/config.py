"""Configuration: frozen dataclasses, TOML loading, defaults = the paper's values.

Precedence is defaults < TOML file < command-line flags (DESIGN.md §3).  Every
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
    """Radio link model, eq. (4)-(13).

    A2A (eq. 5-8): log-distance path loss at 2.4 GHz, free-space exponent,
    20 dBm transmit power and a -60 dBm receive threshold give r_ij ≈ 99.5 m.
    A2G (eq. 9-13): a GU transmitting 20 dBm over a 1 MHz channel with
    β0 = -60 dB and thermal noise -174 dBm/Hz; the rate threshold R_Th is
    chosen so that r_s = r_j + r_ij = 500 m at h = 150 m (the paper's value).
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
    rate_threshold_bps: float = _spec(7.1e6, lo=1.0, hi=1e12, doc="R_Th: minimum A2G rate (bit/s)")
    altitude_m: float = _spec(150.0, lo=0.0, hi=10000.0, doc="h: swarm altitude for the coverage radius (m)")
    radius_m: float | None = _spec(None, lo=0.0, hi=1e6, lo_open=True, optional=True,
                                   doc="r_s override (m); derived from the link model when unset")


@dataclass(frozen=True)
class DeployConfig:
    """GU clustering and HP selection (Algorithm 1, constraint C5)."""

    threshold: float = _spec(0.9, lo=0.0, hi=1.0, lo_open=True, doc="Υ_Th: required coverage rate")
    hps: int | None = _spec(None, lo=1, hi=1000, optional=True, doc="fixed number of HPs N (default: fewest)")
    max_hps: int = _spec(20, lo=1, hi=1000, doc="largest N tried when searching the fewest HPs")
    method: str = _spec("greedy", choices=("kmeans", "greedy", "exact"), doc="HP selection method")
    n_init: int = _spec(10, lo=1, hi=1000, doc="K-means restarts")
    max_iter: int = _spec(300, lo=1, hi=100000, doc="K-means iteration cap MAX_eps")
    users: int | None = _spec(None, lo=1, hi=1000000, optional=True,
                              doc="generate this many GUs (Poisson point process) when the site has none")


@dataclass(frozen=True)
class TrajectoryConfig:
    """Trajectory planning (Algorithm 2, QLUTP)."""

    planner: str = _spec("qlutp", choices=("qlutp", "exact"), doc="route planner")
    method: str = _spec("qlutp*", choices=("qlearning", "qlutp", "qlutp*"), doc="Q-learning variant")
    alpha: float = _spec(0.6, lo=0.0, hi=1.0, lo_open=True, doc="α: learning rate")
    gamma: float = _spec(0.6, lo=0.0, hi=1.0, doc="γ: discount factor")
    episodes: int = _spec(40, lo=1, hi=10000000, doc="episode budget per leg")
    epsilon: float = _spec(0.1, lo=0.0, hi=1.0, doc="ε of constant ε-greedy (qlearning)")
    fallback: str = _spec("none", choices=("none", "exact"), doc="what to do when a leg is not learnt")


@dataclass(frozen=True)
class PlanConfig:
    """Every parameter of a plan; defaults are the paper's values (Section IV)."""

    seed: int = _spec(0, lo=0, hi=2**32 - 1, doc="seed of every random step")
    grid: GridConfig = field(default_factory=GridConfig)
    radio: RadioConfig = field(default_factory=RadioConfig)
    deploy: DeployConfig = field(default_factory=DeployConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)


_SECTION_CLASSES: dict[str, type] = {
    "grid": GridConfig, "radio": RadioConfig, "deploy": DeployConfig, "trajectory": TrajectoryConfig,
}


def _check_value(where: str, f: dataclasses.Field, value: Any) -> Any:
    """Validate and coerce one value against its field's type and metadata."""
    md = f.metadata
    default = f.default
    if value is None:
        if md.get("optional"):
            return None
        raise ConfigError(f"{where}: a value is required")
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
