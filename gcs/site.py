"""Site input (DESIGN.md §2): a GeoJSON FeatureCollection → a validated, immutable :class:`Site`.

All geometry is held in the local metric frame of :mod:`gcs.geo` (east, north
metres from home), so antimeridian-split shapes become one shape and every
distance is in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely.geometry.base import BaseGeometry

from .geo import LocalFrame


@dataclass(frozen=True)
class Obstacle:
    """A building, tower or any volume not to be entered: a prism from the ground to ``height_m``."""

    index: int                 # feature index in the source file
    footprint: BaseGeometry    # Polygon / MultiPolygon, local metres
    height_m: float            # metres above home
    name: str = ""


@dataclass(frozen=True)
class NoFlyZone:
    """Airspace closed at every altitude over ``footprint``."""

    index: int
    footprint: BaseGeometry
    name: str = ""


@dataclass(frozen=True)
class Site:
    """A validated site: area, GUs, obstacles, no-fly zones and home, in local metres."""

    source: str                           # file name (for messages)
    frame: LocalFrame                     # centred on home
    home_lat: float
    home_lon: float
    area: BaseGeometry                    # Polygon / MultiPolygon, local metres
    users: np.ndarray                     # (M, 2) float east, north metres (read-only)
    user_ids: tuple[str, ...]
    obstacles: tuple[Obstacle, ...]
    nofly: tuple[NoFlyZone, ...]
    area_name: str = ""
    warnings: tuple[str, ...] = ()        # e.g. "3 users outside the area were dropped"
