"""Terrain: a ground-elevation GeoTIFF (metres above mean sea level, any CRS) read with rasterio.

The planner's altitudes stay metres above *home's ground* (``z = 0`` at home);
with a DEM the ground itself is a height field ``g(e, n) = DEM − DEM(home)``:

* :meth:`Terrain.elevation_m` samples the DEM bilinearly between pixel centres
  (any CRS: local metres → lon/lat → the DEM's CRS with pyproj, ``always_xy``);
* :meth:`Terrain.cell_extreme` is the conservative per-cell bound the grid
  needs: the highest (lowest) pixel value whose centre lies within the cell's
  square grown by ``grow_m`` plus one pixel diagonal.  A bilinear surface
  takes its extremes at pixel centres, and every point's value is bounded by
  the four centres around it (all within a pixel diagonal), so the bound
  holds for the nearest-pixel and the bilinear reading alike;
* :func:`attach_terrain` stands every obstacle on its own ground (its top =
  its height + the highest ground under its footprint) and keeps the DEM on
  the site for the grid, the launch spots and the missions.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field

import numpy as np
import shapely

from .errors import InputError
from .trajectory.smooth import sorted_unique

MAX_PIXELS = 50_000_000      # refuse DEMs larger than this (read whole into memory)


class TerrainError(InputError):
    """The DEM cannot be read or does not cover what is flown."""


@dataclass(frozen=True)
class Terrain:
    """A DEM in the site's local frame; elevations (m AMSL) and ground relative to home (m)."""

    path: str
    values: np.ndarray            # (rows, cols) float, NaN where nodata
    centres_m: np.ndarray         # (rows, cols, 2) local east/north of every pixel centre
    pixel_diag_m: float           # largest distance between diagonal pixel neighbours (m)
    home_amsl_m: float            # DEM at home
    _to_dem: pyproj.Transformer = field(repr=False, compare=False)
    _inverse: tuple = field(repr=False, compare=False)   # affine coefficients world → (col, row)
    _frame: object = field(repr=False, compare=False)

    def elevation_m(self, east, north) -> np.ndarray:
        """DEM (m AMSL) at local points, bilinear between pixel centres; TerrainError outside or on nodata."""
        e = np.atleast_1d(np.asarray(east, dtype=float))
        n = np.atleast_1d(np.asarray(north, dtype=float))
        col, row = self.pixel_of(e, n)
        rows, cols = self.values.shape
        c0 = np.clip(np.floor(col).astype(int), 0, max(cols - 2, 0))
        r0 = np.clip(np.floor(row).astype(int), 0, max(rows - 2, 0))
        tc = np.clip(col - c0, 0.0, 1.0) if cols > 1 else np.zeros_like(col)
        tr = np.clip(row - r0, 0.0, 1.0) if rows > 1 else np.zeros_like(row)
        c1, r1 = np.minimum(c0 + 1, cols - 1), np.minimum(r0 + 1, rows - 1)
        v = self.values
        z = ((1 - tr) * ((1 - tc) * v[r0, c0] + tc * v[r0, c1]) + tr * ((1 - tc) * v[r1, c0] + tc * v[r1, c1]))
        outside = (col < -0.5) | (col > cols - 0.5) | (row < -0.5) | (row > rows - 0.5) | ~np.isfinite(z)
        if outside.any():
            k = int(np.flatnonzero(outside)[0])
            lon, lat = self._frame.to_geodetic(e[k:k + 1], n[k:k + 1])
            raise TerrainError(f"{self.path}: the DEM has no elevation at east {e[k]:.1f}, north {n[k]:.1f} m "
                               f"(lon {float(np.atleast_1d(lon)[k]):.7f}, lat {float(np.atleast_1d(lat)[k]):.7f}); "
                               "give a DEM covering the whole flight (area, launch zone and margins)")
        return z

    def pixel_of(self, east, north) -> tuple[np.ndarray, np.ndarray]:
        """(col, row) of local points in pixel-centre units: the bilinear pieces meet where they are integers."""
        lon, lat = self._frame.to_geodetic(np.atleast_1d(east), np.atleast_1d(north))
        x, y = self._to_dem.transform(np.atleast_1d(lon), np.atleast_1d(lat))
        a, b, c, d, e_, f = self._inverse
        return a * x + b * y + c - 0.5, d * x + e_ * y + f - 0.5

    def line_params(self, p, q, step_m: float | None = None) -> np.ndarray:
        """Parameters 0 … 1 along the ground track p → q where it crosses a line joining pixel centres
        (between two, the bilinear ground is one piece: a quadratic along the track), with every
        ≤ ``step_m`` of the track's length and height change when given."""
        p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
        ts = [np.array([0.0, 1.0])]
        if step_m is not None:
            rise = abs(float(q[2] - p[2])) if len(p) > 2 else 0.0
            m = max(1, int(math.ceil(max(math.hypot(*(q - p)[:2]), rise) / step_m)))
            ts.append(np.arange(m + 1) / m)
        if not np.allclose(p[:2], q[:2]):
            col, row = self.pixel_of(np.array([p[0], q[0]]), np.array([p[1], q[1]]))
            for a in (col, row):
                if a[1] != a[0]:
                    lines = np.arange(np.ceil(min(a)), np.floor(max(a)) + 1.0)
                    ts.append((lines - a[0]) / (a[1] - a[0]))
        return sorted_unique(np.clip(np.concatenate(ts), 0.0, 1.0))

    def keeps_band(self, p, q, lo_m: float, hi_m: float, clearance_m: float) -> bool:
        """The straight segment p → q (east, north, up above home's ground) stays ``lo_m`` … ``hi_m`` above
        the ground below each of its points and ``clearance_m`` from the ground around it.

        Per bilinear piece (:meth:`line_params`) the ground lies between the piece's four pixel values;
        the clearance takes the highest pixel within it (+ a pixel diagonal) of the whole ground track.
        False where the DEM has no value."""
        p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
        t = self.line_params(p, q)
        tm = 0.5 * (t[:-1] + t[1:])
        col, row = self.pixel_of(p[0] + tm * (q[0] - p[0]), p[1] + tm * (q[1] - p[1]))
        rows, cols = self.values.shape
        if col.min() < -0.5 or row.min() < -0.5 or col.max() > cols - 0.5 or row.max() > rows - 0.5:
            return False
        c0 = np.clip(np.floor(col).astype(int), 0, max(cols - 2, 0))
        r0 = np.clip(np.floor(row).astype(int), 0, max(rows - 2, 0))
        c1, r1 = np.minimum(c0 + 1, cols - 1), np.minimum(r0 + 1, rows - 1)
        v = np.stack([self.values[r0, c0], self.values[r0, c1], self.values[r1, c0], self.values[r1, c1]])
        if not np.isfinite(v).all():
            return False
        z = p[2] + t * (q[2] - p[2])
        z_lo, z_hi = np.minimum(z[:-1], z[1:]), np.maximum(z[:-1], z[1:])
        top, bottom = v.max(axis=0) - self.home_amsl_m, v.min(axis=0) - self.home_amsl_m
        if np.any(z_lo < top + lo_m - 1e-6) or np.any(z_hi > bottom + hi_m + 1e-6):
            return False
        line = shapely.LineString([p[:2], q[:2]]) if not np.allclose(p[:2], q[:2]) else shapely.Point(p[:2])
        return bool(z.min() >= self.highest_under_m(line.buffer(clearance_m) if clearance_m > 0 else line)
                    + clearance_m - 1e-6)

    def ground_m(self, east, north) -> np.ndarray:
        """Ground relative to home's ground (m), bilinear."""
        return self.elevation_m(east, north) - self.home_amsl_m

    def cell_extreme(self, x0: float, y0: float, nx: int, ny: int, cell_m: float, grow_m: float,
                     highest: bool = True) -> np.ndarray:
        """(nx, ny) highest (or lowest) ground relative to home over each cell grown by ``grow_m``
        (module docstring); TerrainError when a cell has no DEM pixel near it."""
        reach = grow_m + self.pixel_diag_m
        c = self.centres_m.reshape(-1, 2)
        v = self.values.reshape(-1) - self.home_amsl_m
        ok = np.isfinite(v)
        c, v = c[ok], v[ok]
        fill = -np.inf if highest else np.inf
        out = np.full((nx, ny), fill)
        i = np.floor((c[:, 0] - x0) / cell_m).astype(np.int64)
        j = np.floor((c[:, 1] - y0) / cell_m).astype(np.int64)
        r = int(math.ceil(reach / cell_m))
        inside = (i >= -r) & (i < nx + r) & (j >= -r) & (j < ny + r)
        pad = np.full((nx + 2 * r, ny + 2 * r), fill)
        (np.maximum if highest else np.minimum).at(pad, (i[inside] + r, j[inside] + r), v[inside])
        # every cell whose square, grown by `reach`, can hold the pixel centre: a (2r+1)² neighbourhood
        from scipy.ndimage import maximum_filter, minimum_filter
        filt = maximum_filter if highest else minimum_filter
        out = filt(pad, size=2 * r + 1, mode="constant", cval=fill)[r:r + nx, r:r + ny]
        if not np.isfinite(out).all():
            i0, j0 = np.argwhere(~np.isfinite(out))[0]
            raise TerrainError(f"{self.path}: the DEM does not cover the grid cell at east "
                               f"{x0 + (i0 + 0.5) * cell_m:.0f}, north {y0 + (j0 + 0.5) * cell_m:.0f} m; give a "
                               "DEM covering the whole flight (area, launch zone and margins)")
        return out

    def highest_near_m(self, east: float, north: float, radius_m: float) -> float:
        """Highest ground relative to home within ``radius_m`` (+ a pixel diagonal) of a point."""
        d = np.hypot(self.centres_m[..., 0] - east, self.centres_m[..., 1] - north)
        near = (d <= radius_m + self.pixel_diag_m) & np.isfinite(self.values)
        vals = self.values[near]
        g = float(self.ground_m(east, north)[0])
        return max(g, float(vals.max() - self.home_amsl_m)) if vals.size else g

    def highest_under_m(self, footprint) -> float:
        """Highest ground relative to home under a footprint (pixel centres within a pixel diagonal of it)."""
        flat, r = self.centres_m.reshape(-1, 2), self.pixel_diag_m
        x0, y0, x1, y1 = footprint.bounds
        near = np.flatnonzero((flat[:, 0] >= x0 - r) & (flat[:, 0] <= x1 + r) & (flat[:, 1] >= y0 - r)
                              & (flat[:, 1] <= y1 + r) & np.isfinite(self.values.reshape(-1)))
        d = shapely.distance(footprint, shapely.points(flat[near]))
        vals = self.values.reshape(-1)[near[d <= r]]
        c = footprint.representative_point()
        g = float(self.ground_m(c.x, c.y)[0])
        return max(g, float(vals.max() - self.home_amsl_m)) if vals.size else g


def load_terrain(path: str | os.PathLike, frame) -> Terrain:
    """Read band 1 of a GeoTIFF DEM (m AMSL) with rasterio and place it in ``frame`` (the site's)."""
    import rasterio
    from pyproj import Transformer          # here: a plan without a DEM needs only gcs._proj's pipelines
    from rasterio.errors import RasterioIOError

    source = os.fspath(path)
    try:
        with rasterio.open(source) as ds:
            if ds.crs is None:
                raise TerrainError(f"{source}: the GeoTIFF has no CRS; give a georeferenced DEM")
            if ds.width * ds.height > MAX_PIXELS:
                raise TerrainError(f"{source}: {ds.width} x {ds.height} pixels is more than {MAX_PIXELS:,}; "
                                   "crop the DEM to the site (gdal_translate -projwin)")
            band = ds.read(1, masked=True).astype(float)
            transform, crs = ds.transform, ds.crs.to_wkt()
    except RasterioIOError as exc:
        raise TerrainError(f"{source}: cannot read the DEM ({exc}); give a GeoTIFF of ground elevation in "
                           "metres above mean sea level") from None
    values = np.ma.filled(band, np.nan)
    rows, cols = values.shape
    cc, rr = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
    x = transform.a * cc + transform.b * rr + transform.c
    y = transform.d * cc + transform.e * rr + transform.f
    to_ll = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    lon, lat = to_ll.transform(x.ravel(), y.ravel())
    centres = frame.lonlat_to_local(np.column_stack([lon, lat])).reshape(rows, cols, 2)
    if not np.isfinite(centres).all():
        raise TerrainError(f"{source}: pixel centres cannot be placed around home; check the DEM's CRS")
    if rows > 1 and cols > 1:
        diag = max(float(np.hypot(*(centres[1:, 1:] - centres[:-1, :-1]).reshape(-1, 2).T).max()),
                   float(np.hypot(*(centres[1:, :-1] - centres[:-1, 1:]).reshape(-1, 2).T).max()))
    else:
        diag = 0.0
    inv = ~transform
    terrain = Terrain(source, values, centres, diag, 0.0, Transformer.from_crs("EPSG:4326", crs, always_xy=True),
                      (inv.a, inv.b, inv.c, inv.d, inv.e, inv.f), frame)
    home = float(terrain.elevation_m(0.0, 0.0)[0])
    return dataclasses.replace(terrain, home_amsl_m=home)


def attach_terrain(site, terrain: Terrain):
    """The site with its obstacles standing on their own ground (top above home's ground) and the DEM."""
    obstacles = tuple(dataclasses.replace(o, height_m=o.height_m + terrain.highest_under_m(o.footprint),
                                          ground_m=terrain.highest_under_m(o.footprint))
                      for o in site.obstacles)
    return dataclasses.replace(site, obstacles=obstacles, terrain=terrain)


def with_dem(site, cfg):
    """The site over ``cfg.site.dem`` (``--dem``) when one is given, else the site unchanged."""
    if cfg.site.dem is None:
        return site
    return attach_terrain(site, load_terrain(cfg.site.dem, site.frame))


def users_ground_m(site) -> np.ndarray:
    """(M,) ground under every GU relative to home's ground (zeros on flat ground)."""
    users = np.asarray(site.users, dtype=float).reshape(-1, 2)
    if site.terrain is None or len(users) == 0:
        return np.zeros(len(users))
    return site.terrain.ground_m(users[:, 0], users[:, 1])


def spot_ground_m(site, spots_m) -> np.ndarray:
    """(K+1,) ground of each launch spot relative to home's ground (zeros on flat ground)."""
    spots = np.asarray(spots_m, dtype=float).reshape(-1, 2)
    if site.terrain is None:
        return np.zeros(len(spots))
    return site.terrain.ground_m(spots[:, 0], spots[:, 1])


def grounded(paths, ground_m) -> list[np.ndarray]:
    """Each UAV's whole flight with its first and last point (take-off, touch-down) on its spot's ground."""
    out = []
    for path, g in zip(paths, ground_m):
        p = np.array(path, dtype=float)
        p[0, 2] = p[-1, 2] = float(g)
        p.setflags(write=False)
        out.append(p)
    return out


def mission_altitudes(site, track_m: np.ndarray, ground_m: float, alt_frame: str):
    """(track with the altitudes written, (take-off, return) levels at the spot, spot elevation m AMSL).

    ``relative``: above the UAV's own launch spot (frame 3), i.e. planner altitude − the spot's
    ground, so that the stacked levels keep their separation whatever each spot's elevation;
    ``terrain``: above the ground below each point (MAV_FRAME_GLOBAL_TERRAIN_ALT).
    """
    track = np.array(track_m, dtype=float)
    at_spot = (float(track[0, 2] - ground_m), float(track[-1, 2] - ground_m))
    if alt_frame == "terrain":
        track[:, 2] -= site.terrain.ground_m(track[:, 0], track[:, 1])
    else:
        track[:, 2] -= ground_m
    home = 0.0 if site.terrain is None else float(ground_m + site.terrain.home_amsl_m)
    return track, at_spot, home


def uav_mission(site, cfg, spot, ground_m, track, hp_vertices, template, autopilot, uav, rtl, rtl_from=None):
    """One UAV's mission, altitudes relative to its own launch spot (or above terrain, gcs/terrain.py)."""
    from .mission.build import FRAME, build_mission, mavlink2

    written, at_spot, home_alt = mission_altitudes(site, track, ground_m, cfg.site.alt_frame)
    frame_id = FRAME
    if cfg.site.alt_frame == "terrain":     # checked as flown by gcs/terrain_follow.py
        frame_id = mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT
    return build_mission(site.frame, spot, written, hp_vertices, template, autopilot, uav=uav, rtl=rtl,
                         rtl_from=rtl_from, frame_id=frame_id, spot_alts_m=at_spot, home_alt_m=home_alt)