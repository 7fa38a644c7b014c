"""Mission templates: how a route becomes MAVLink mission items.

A template (``mission_templates/<name>.toml``) says how each UAV's path is
flown: the take-off altitude, the cruise speed (``MAV_CMD_DO_CHANGE_SPEED``),
the waypoint acceptance radius, the dwell time at each HP
(``MAV_CMD_NAV_LOITER_TIME``), the way home ("planned": a planned
collision-free path then ``MAV_CMD_NAV_LAND``; "rtl": ``MAV_CMD_NAV_RETURN_TO_LAUNCH``,
which the mission builder may use only where the straight line home is clear
at the RTL altitude), where to land, the item ceiling of each autopilot and
the endurance the review checks the flight time against.

Lookup of a name: (a) a path to a ``.toml`` file, (b) the repository's
``mission_templates/`` (next to the package), (c) the package data
``gcs/templates/`` (installed copies; a test keeps both folders identical).
Keys missing from a file take the defaults below (those of ``coverage-hover``);
unknown keys and bad values are refused by name.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from ..errors import ConfigError

DEFAULT_TEMPLATE = "coverage-hover"
AUTOPILOTS = ("ardupilot", "px4")
_REPO_DIR = Path(__file__).resolve().parents[2] / "mission_templates"
_NAME_RE = re.compile(r"^[a-z0-9][a-z0-9_-]*$")


@dataclass(frozen=True)
class MissionTemplate:
    """How a route becomes mission items (one template for every UAV of a plan)."""

    name: str
    description: str = ""
    takeoff_alt_m: float | None = None     # NAV_TAKEOFF altitude; None ("cruise") = the UAV's cruise level
    cruise_speed_m_s: float = 10.0         # DO_CHANGE_SPEED after take-off (ArduCopter WPNAV_SPEED default)
    speed_type: str = "ground"             # DO_CHANGE_SPEED param1: ground or air speed
    acceptance_radius_m: float = 2.0       # NAV_WAYPOINT param2 (ArduCopter WPNAV_RADIUS default 2 m)
    dwell_s: float = 60.0                  # NAV_LOITER_TIME param1 at each HP
    return_mode: str = "planned"           # "planned" (path + NAV_LAND) or "rtl" (where the line home is clear)
    rtl_alt_m: float | None = None         # vehicle RTL altitude (ArduPilot RTL_ALT); None = cruise level
    land_at: str = "launch"                # "launch": own launch spot; "home": the swarm's home (single UAV)
    max_items_ardupilot: int = 650         # including the home item 0 (measured on ArduPilot SITL)
    max_items_px4: int = 500               # PX4 navigation.h NUM_MISSIONS_SUPPORTED on flight controllers
    endurance_s: float | None = None       # flight time the vehicle can sustain, for review (None: unchecked)
    reserve_fraction: float = 0.2          # share of endurance_s kept in reserve
    source: str = field(default="", compare=False)   # where the template was read from

    def max_items(self, autopilot: str) -> int:
        """Item ceiling of ``autopilot`` (ardupilot counts home as item 0; px4 has no home item)."""
        if autopilot not in AUTOPILOTS:
            raise ConfigError(f"autopilot '{autopilot}': expected one of {', '.join(AUTOPILOTS)}")
        return self.max_items_ardupilot if autopilot == "ardupilot" else self.max_items_px4

    @property
    def usable_endurance_s(self) -> float | None:
        """Flight time (s) a mission may take: endurance minus the reserve; None if unset."""
        return None if self.endurance_s is None else self.endurance_s * (1.0 - self.reserve_fraction)


# key → (kind, lo, lo_open, hi, choices); numbers are checked lo <= v <= hi (lo < v if lo_open)
_NUM = "number"
_KEYS: dict[str, tuple] = {
    "description": ("text", None, False, None, None),
    "takeoff_alt_m": ("alt_or_cruise", 0.0, True, 10000.0, None),
    "cruise_speed_m_s": (_NUM, 0.0, True, 100.0, None),
    "speed_type": ("choice", None, False, None, ("ground", "air")),
    "acceptance_radius_m": (_NUM, 0.0, True, 1000.0, None),
    "dwell_s": (_NUM, 0.0, False, 86400.0, None),
    "return_mode": ("choice", None, False, None, ("planned", "rtl")),
    "rtl_alt_m": (_NUM, 0.0, True, 10000.0, None),
    "land_at": ("choice", None, False, None, ("launch", "home")),
    "endurance_s": (_NUM, 0.0, True, 1e6, None),
    "reserve_fraction": (_NUM, 0.0, False, 0.95, None),
}
_MAX_ITEMS_RANGE = (2, 65535)   # MISSION_COUNT is a uint16; a mission needs at least take-off and land


def _number(src: str, key: str, v: Any, lo: float | None, lo_open: bool, hi: float | None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{src}: {key} = {v!r} must be a finite number")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ConfigError(f"{src}: {key} = {v!r} must be {'>' if lo_open else '>='} {lo:g}")
    if hi is not None and v > hi:
        raise ConfigError(f"{src}: {key} = {v!r} must be <= {hi:g}")
    return float(v)


def _value(src: str, key: str, v: Any) -> Any:
    kind, lo, lo_open, hi, choices = _KEYS[key]
    if kind == "text":
        if not isinstance(v, str):
            raise ConfigError(f"{src}: {key} = {v!r} must be a string")
        return v
    if kind == "choice":
        if v not in choices:
            raise ConfigError(f"{src}: {key} = {v!r} must be one of {', '.join(map(repr, choices))}")
        return v
    if kind == "alt_or_cruise" and v == "cruise":
        return None
    if kind == "alt_or_cruise" and isinstance(v, str):
        raise ConfigError(f"{src}: {key} = {v!r} must be a number of metres or \"cruise\"")
    return _number(src, key, v, lo, lo_open, hi)


def template_from_mapping(data: Mapping[str, Any], name: str, source: str = "") -> MissionTemplate:
    """Validate a parsed TOML mapping into a :class:`MissionTemplate` (pure; errors name ``source``)."""
    src = source or f"template '{name}'"
    known = sorted([*_KEYS, "max_items"])
    changes: dict[str, Any] = {}
    for key, v in data.items():
        if key == "max_items":
            if not isinstance(v, Mapping):
                raise ConfigError(f"{src}: max_items must be a table [max_items] with keys "
                                  f"{', '.join(AUTOPILOTS)}")
            for ap, n in v.items():
                if ap not in AUTOPILOTS:
                    raise ConfigError(f"{src}: unknown key 'max_items.{ap}': known autopilots are "
                                      f"{', '.join(AUTOPILOTS)}")
                lo, hi = _MAX_ITEMS_RANGE
                if isinstance(n, bool) or not isinstance(n, int) or not lo <= n <= hi:
                    raise ConfigError(f"{src}: max_items.{ap} = {n!r} must be a whole number in {lo}..{hi}")
                changes[f"max_items_{ap}"] = n
        elif key in _KEYS:
            changes[key] = _value(src, key, v)
        else:
            raise ConfigError(f"{src}: unknown key '{key}': known keys are {', '.join(known)}")
    t = MissionTemplate(name=name, source=source, **changes)
    if t.return_mode == "planned" and "rtl_alt_m" in data:
        raise ConfigError(f"{src}: rtl_alt_m is only used with return_mode = \"rtl\": remove it")
    return t


def parse_template(text: str, name: str, source: str = "") -> MissionTemplate:
    """Parse TOML ``text`` into a :class:`MissionTemplate` named ``name``."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source or name}: not valid TOML: {exc}") from None
    return template_from_mapping(data, name, source)


def _package_dir():
    return resources.files("gcs").joinpath("templates")


def list_templates() -> tuple[str, ...]:
    """Names of the templates found in the repository folder and in the package data, sorted."""
    names = set()
    if _REPO_DIR.is_dir():
        names.update(p.stem for p in _REPO_DIR.glob("*.toml"))
    pkg = _package_dir()
    if pkg.is_dir():
        names.update(p.name[:-5] for p in pkg.iterdir() if p.name.endswith(".toml"))
    return tuple(sorted(names))


def load_template(name_or_path: str | Path = DEFAULT_TEMPLATE) -> MissionTemplate:
    """Read a template by name (repository folder, then package data) or from a ``.toml`` path."""
    s = str(name_or_path)
    if isinstance(name_or_path, Path) or s.endswith(".toml") or "/" in s or "\\" in s:
        p = Path(s)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError(f"{p}: mission template file not found") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{p}: cannot read mission template: {exc}") from None
        stem = p.name[:-5] if p.name.endswith(".toml") else p.name
        return parse_template(text, stem, str(p))
    if not _NAME_RE.match(s):
        raise ConfigError(f"mission template name {s!r}: use lower-case letters, digits, '-' and '_', "
                          "or give a path to a .toml file")
    repo_file = _REPO_DIR / f"{s}.toml"
    if repo_file.is_file():
        return parse_template(repo_file.read_text(encoding="utf-8"), s, str(repo_file))
    pkg_file = _package_dir().joinpath(f"{s}.toml")
    if pkg_file.is_file():
        return parse_template(pkg_file.read_text(encoding="utf-8"), s, f"gcs/templates/{s}.toml")
    raise ConfigError(f"unknown mission template '{s}' (--template): available are "
                      f"{', '.join(list_templates()) or 'none'}, or give a path to a .toml file")


def override_template(template: MissionTemplate, changes: Mapping[str, Any], source: str = "flags") -> MissionTemplate:
    """``template`` with the given keys replaced, each validated as in a template file (ConfigError names it)."""
    import dataclasses
    checked = {}
    for key, v in changes.items():
        if v is None:
            continue
        if key not in _KEYS:
            raise ConfigError(f"{source}: unknown template key '{key}'")
        checked[key] = _value(f"{source} (template {template.name})", key, v)
    return dataclasses.replace(template, **checked) if checked else template


def template_fields() -> dict[str, str]:
    """TOML key → type/range summary, for ``--help`` and the README."""
    out = {}
    for key, (kind, lo, lo_open, hi, choices) in _KEYS.items():
        if choices:
            out[key] = " | ".join(choices)
        elif kind == "text":
            out[key] = "string"
        else:
            rng = f"{'>' if lo_open else '>='} {lo:g}, <= {hi:g}"
            out[key] = rng + (' or "cruise"' if kind == "alt_or_cruise" else "")
    out["max_items"] = f"table: {', '.join(AUTOPILOTS)} = whole numbers {_MAX_ITEMS_RANGE[0]}..{_MAX_ITEMS_RANGE[1]}"
    return out


__all__ = ["MissionTemplate", "DEFAULT_TEMPLATE", "AUTOPILOTS", "load_template", "parse_template",
           "template_from_mapping", "list_templates", "template_fields", "override_template"]
