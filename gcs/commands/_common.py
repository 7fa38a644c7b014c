"""Flags shared by the subcommands: the site and configuration flags (docs/cli.md), --out and --force."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..config import PlanConfig, load_config
from ..errors import ConfigError

#: flag → (section, key, type, help); flags override the TOML file, which overrides the defaults
PLAN_FLAGS: tuple[tuple[str, str | None, str, type, str], ...] = (
    ("--seed", None, "seed", int, "seed of every random step (default 0)"),
    ("--cell", "grid", "cell_m", float, "cube edge Δl in metres (default 20)"),
    ("--alt-min", "grid", "alt_min_m", float, "lowest cruise altitude above home, metres (default 120)"),
    ("--alt-max", "grid", "alt_max_m", float, "highest cruise altitude above home, metres (default 180)"),
    ("--clearance", "grid", "clearance_m", float, "distance kept from obstacles, metres (default 10)"),
    ("--radius", "radio", "radius_m", float, "swarm coverage radius r_s in metres (default: from the link model)"),
    ("--threshold", "deploy", "threshold", float, "required coverage rate Υ_Th, 0-1 (default 0.9)"),
    ("--hps", "deploy", "hps", int, "use N hovering points (kmeans: N clusters; greedy/exact: at most N, an HP "
                                    "adding no GU is not flown; default: the fewest reaching Υ_Th)"),
    ("--max-hps", "deploy", "max_hps", int, "largest number of HPs a plan may use (default 200; the fewest found do not "
                                              "depend on it)"),
    ("--hp-method", "deploy", "method", str, "HP selection: exact (default, fewest HPs), greedy, or kmeans "
                                             "(the paper's Algorithm 1)"),
    ("--users", "deploy", "users", int, "generate N GUs (seeded Poisson point process) when the site has none"),
)


_METAVARS = {"seed": "S", "threshold": "F", "hps": "N", "max_hps": "N", "users": "N", "tails": "K",
             "episodes": "E", "boundary": "area|M|none", "dem": "FILE.tif", "alt_frame": "relative|terrain"}


#: ``--dem`` of ``gcs site`` and ``gcs plan`` (the ``[site] dem`` key)
DEM_FLAG = ("--dem", "site", "dem", str, "ground elevation GeoTIFF, metres above mean sea level, any CRS: the band "
                                         "and the clearance are then above the ground (default: flat ground at "
                                         "home's level)")


def add_config_flags(p: argparse.ArgumentParser, flags=PLAN_FLAGS) -> None:
    """Add ``--config`` and the per-parameter flags to a subparser."""
    p.add_argument("--config", metavar="FILE.toml", help="TOML configuration (flags override it)")
    for flag, section, key, kind, text in flags:
        p.add_argument(flag, dest=f"cfg_{section or 'top'}_{key}", type=kind, default=None, help=text,
                       metavar=_METAVARS.get(key, key.split("_")[-1].upper() if kind is not str else "NAME"))
    p.add_argument("--home", metavar="LAT,LON", type=parse_latlon, default=None,
                   help="home (launch) point when the site has no 'home' feature")


def add_out_flags(p: argparse.ArgumentParser, ours: str, before: str) -> None:
    """``--out DIR`` and ``--force``: the rules of gcs.output.reserve_dir (docs/output-files.md)."""
    p.add_argument("--out", required=True, metavar="DIR",
                   help=f"output folder, created with its missing parents and checked before {before}; it may "
                        f"replace only {ours} (atomically), never the current folder or the input's folder")
    p.add_argument("--force", action="store_true",
                   help=f"replace --out even if it is not {ours}: its contents stay until the new output is in "
                        "place, then are deleted")


def add_site_flags(p: argparse.ArgumentParser) -> None:
    """Flags of how the site file is read (``gcs site``, ``gcs plan``)."""
    p.add_argument("--strict", action="store_true",
                   help="refuse invalid obstacle / no-fly footprints instead of repairing them (default: "
                        "repair conservatively, one warning per feature)")


def parse_latlon(text: str) -> tuple[float, float]:
    """``"35.5,139.7"`` → (35.5, 139.7); argparse type for ``--home``."""
    try:
        lat_s, lon_s = text.split(",")
        lat, lon = float(lat_s), float(lon_s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON in degrees (e.g. 35.53,139.70), got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"{text!r} is out of range: latitude -90..90, longitude -180..180")
    return lat, lon


def config_from_args(args: argparse.Namespace, flags=PLAN_FLAGS) -> PlanConfig:
    """Defaults < ``--config`` file < flags."""
    overrides: dict[str, Any] = {}
    for flag, section, key, _kind, _text in flags:
        value = getattr(args, f"cfg_{section or 'top'}_{key}", None)
        if value is None:
            continue
        if section is None:
            overrides[key] = value
        else:
            overrides.setdefault(section, {})[key] = value
    try:
        return load_config(getattr(args, "config", None), overrides)
    except ConfigError as exc:
        # name the flag rather than the key when the flag was the source
        raise ConfigError(_flagify(str(exc), flags)) from None


def _flagify(message: str, flags) -> str:
    """Mention the flag beside the config key an error names (``grid.cell_m (--cell) = -1 ...``)."""
    for flag, section, key, _kind, _text in flags:
        dotted = f"{section}.{key}" if section else key
        if message.startswith(dotted + " "):
            return f"{dotted} ({flag}){message[len(dotted):]}"
    return message


def is_tty() -> bool:
    return sys.stderr.isatty()
