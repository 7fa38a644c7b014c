"""Synthetic ground-elevation GeoTIFFs for the terrain tests (written with rasterio in a tmp dir), and the
helpers of the tests that build sites in metres around (35 N, 139 E)."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path
from typing import Callable

import numpy as np
import rasterio
import shapely
from pyproj import CRS, Transformer
from rasterio.transform import from_origin

from gcs.cli import main

LAT0, LON0 = 35.0, 139.0
AEQD = CRS.from_proj4(f"+proj=aeqd +lat_0={LAT0} +lon_0={LON0} +datum=WGS84 +units=m +no_defs")
_TO_LL = Transformer.from_crs(AEQD, "EPSG:4326", always_xy=True)


def run(*argv: str) -> tuple[int, str, str]:
    """``gcs argv…`` in-process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(list(argv))
    return rc, out.getvalue(), err.getvalue()


def ll(geom):
    """A shapely geometry in aeqd metres around (35 N, 139 E) → lon/lat degrees."""
    return shapely.transform(geom, lambda xy: np.column_stack(_TO_LL.transform(xy[:, 0], xy[:, 1])))


def write_dem(path: Path, height: Callable[[np.ndarray, np.ndarray], np.ndarray], *, crs: str = "EPSG:32654",
              half_m: float = 3500.0, pixel_m: float = 10.0) -> Path:
    """A GeoTIFF in ``crs`` whose elevation (m AMSL) at a pixel centre is ``height(east, north)``, with
    east/north the aeqd metres around (35 N, 139 E); it covers ±``half_m`` around that point."""
    to_crs = Transformer.from_crs(AEQD, crs, always_xy=True)
    from_crs = Transformer.from_crs(crs, AEQD, always_xy=True)
    xs, ys = to_crs.transform(np.array([-half_m, half_m, half_m, -half_m]), np.array([-half_m, -half_m, half_m, half_m]))
    x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()
    if CRS.from_user_input(crs).is_geographic:
        step = pixel_m / 111_000.0
    else:
        step = pixel_m
    cols, rows = int(np.ceil((x1 - x0) / step)), int(np.ceil((y1 - y0) / step))
    transform = from_origin(x0, y1, step, step)
    cc, rr = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
    x, y = transform.c + cc * step, transform.f - rr * step
    e, n = from_crs.transform(x.ravel(), y.ravel())
    z = np.asarray(height(np.asarray(e), np.asarray(n)), dtype="float32").reshape(rows, cols)
    with rasterio.open(path, "w", driver="GTiff", width=cols, height=rows, count=1, dtype="float32",
                       crs=crs, transform=transform, nodata=-9999.0) as ds:
        ds.write(z, 1)
    return path


def ridge(base_m: float = 200.0, top_m: float = 80.0, east_m: float = 1000.0, width_m: float = 200.0):
    """A north–south ridge ``top_m`` above ``base_m`` along east = ``east_m`` (Gaussian cross-section)."""
    return lambda e, n: base_m + top_m * np.exp(-((e - east_m) / width_m) ** 2)


def slope(base_m: float = 100.0, grade: float = 0.05):
    """Ground rising ``grade`` metres per metre towards the north-east."""
    return lambda e, n: base_m + grade * (e + n) / np.sqrt(2.0)


def hill(base_m: float = 50.0, top_m: float = 60.0, centre=(1000.0, 1000.0), radius_m: float = 400.0):
    return lambda e, n: base_m + top_m * np.exp(-(((e - centre[0]) ** 2 + (n - centre[1]) ** 2) / radius_m ** 2))


def sample_dem(path: Path, lonlat: np.ndarray) -> np.ndarray:
    """DEM values (nearest pixel) at (lon, lat) points, read with rasterio directly."""
    with rasterio.open(path) as ds:
        tf = Transformer.from_crs("EPSG:4326", ds.crs, always_xy=True)
        x, y = tf.transform(lonlat[:, 0], lonlat[:, 1])
        return np.array([v[0] for v in ds.sample(zip(x, y))], dtype=float)


def dem_max_within(path: Path, lonlat_centre, radius_m: float) -> float:
    """Highest DEM pixel whose centre lies within ``radius_m`` (+ one pixel diagonal) of a point."""
    with rasterio.open(path) as ds:
        z = ds.read(1)
        rows, cols = z.shape
        cc, rr = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
        x = ds.transform.c + cc * ds.transform.a
        y = ds.transform.f + rr * ds.transform.e
        tf = Transformer.from_crs("EPSG:4326", ds.crs, always_xy=True)
        px, py = tf.transform(*lonlat_centre)
        diag = float(np.hypot(ds.transform.a, ds.transform.e))
        near = np.hypot(x - px, y - py) <= radius_m + diag
        return float(z[near].max())
