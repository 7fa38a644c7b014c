"""Inline SVG figures of the review report: the site map and the altitude profiles.

Pure functions from a :class:`~gcs.review.checks.Review` to SVG text (no
``xmlns``: inline SVG in HTML5 needs none, so the report names no URL at all).
Map coordinates are local metres with north up (SVG y = −north).
"""

from __future__ import annotations

import html
import math

import numpy as np
import shapely

from .geometry import heights_under
from .load import path_length_m, sample_path

#: track colours, head first (no pure red / green: those mark uncovered / covered GUs)
PALETTE = ("#1f77b4", "#ff7f0e", "#9467bd", "#17becf", "#e377c2", "#8c564b", "#bcbd22", "#7f7f7f",
           "#393b79", "#637939")
COVERED, UNCOVERED, NOFLY = "#2e7d32", "#d32f2f", "#d32f2f"
_LOW, _HIGH = np.array([226.0, 216.0, 200.0]), np.array([72.0, 56.0, 50.0])


def colour(i: int) -> str:
    """Track colour of UAV index ``i``."""
    return PALETTE[i % len(PALETTE)]


def height_colour(h: float, h_max: float) -> str:
    """Fill of an obstacle ``h`` metres tall: light (low) to dark (tall) on a linear ramp to ``h_max``."""
    t = 0.0 if h_max <= 0 else min(max(h / h_max, 0.0), 1.0)
    r, g, b = (_LOW + t * (_HIGH - _LOW)).round().astype(int)
    return f"#{r:02x}{g:02x}{b:02x}"


def _f(v: float) -> str:
    return f"{v:.1f}".rstrip("0").rstrip(".") if math.isfinite(v) else "0"


def _ring(coords) -> str:
    c = np.asarray(coords)[:, :2]
    return "M" + " L".join(f"{_f(x)},{_f(-y)}" for x, y in c) + "Z"


def geom_path(geom, tolerance_m: float = 0.0) -> str:
    """SVG path data of a (Multi)Polygon in local metres (holes as sub-paths; use fill-rule evenodd)."""
    if tolerance_m > 0:
        geom = shapely.simplify(geom, tolerance_m, preserve_topology=True)
    parts = getattr(geom, "geoms", [geom])
    out = []
    for p in parts:
        if p.is_empty or p.geom_type != "Polygon":
            continue
        out.append(_ring(p.exterior.coords))
        out.extend(_ring(r.coords) for r in p.interiors)
    return " ".join(out)


def _bounds(review) -> tuple[float, float, float, float]:
    d = review.data
    xs, ys = [], []
    x0, y0, x1, y1 = d.site.area.bounds
    xs += [x0, x1]
    ys += [y0, y1]
    for u in d.uavs:
        xs += [u.path_m[:, 0].min(), u.path_m[:, 0].max()]
        ys += [u.path_m[:, 1].min(), u.path_m[:, 1].max()]
    st, r, _ = _discs(review)
    if len(st):
        xs += [float((st[:, 0] - r).min()), float((st[:, 0] + r).max())]
        ys += [float((st[:, 1] - r).min()), float((st[:, 1] + r).max())]
    xs += [0.0]
    ys += [0.0]
    x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
    pad = 0.03 * max(x1 - x0, y1 - y0, 1.0)
    return x0 - pad, y0 - pad, x1 + pad, y1 + pad


def _discs(review):
    """The serving UAVs' hover positions (Q, 3) and their ground radii sqrt(d_jm² − h²) (Q,), from the files."""
    from .coverage import served_users
    s = served_users(review.data)
    h = s.stations[:, 2] if len(s.stations) else np.zeros(0)
    return s.stations, np.sqrt(np.maximum(s.d_jm ** 2 - h ** 2, 0.0)), s.station_sysid


def _scale_bar(x0: float, y1: float, span: float, unit: float) -> str:
    nice = [10, 20, 50, 100, 200, 250, 500, 1000, 2000, 5000, 10000]
    length = max([n for n in nice if n <= span / 5] or [nice[0]])
    fs = unit * 4.4                                 # ≈ 12 px
    x, y = x0 + unit * 4, -y1 + unit * 4 + fs * 1.4  # top-left corner of the map (y1 = max north)
    label = f"{length / 1000:g} km" if length >= 1000 else f"{length} m"
    return (f'<g class="scale"><rect x="{_f(x - unit * 2)}" y="{_f(y - fs * 1.4)}" '
            f'width="{_f(length + fs * 3.2)}" height="{_f(fs * 1.9)}" fill="#fff" fill-opacity="0.85"/>'
            f'<path d="M{_f(x)},{_f(y)} h{_f(length)}" stroke="#000" stroke-width="3" '
            f'vector-effect="non-scaling-stroke"/>'
            f'<text x="{_f(x)}" y="{_f(y - unit * 1.5)}" font-size="{_f(fs)}">{label}</text>'
            f'<text x="{_f(x + length + unit * 3)}" y="{_f(y)}" font-size="{_f(fs * 1.2)}" '
            f'font-weight="bold">N↑</text></g>')


def map_svg(review, width_px: int = 820) -> str:
    """The site map: area, obstacles by height, no-fly zones, GUs, HPs with r_s circles, tracks, home, launch."""
    d = review.data
    x0, y0, x1, y1 = _bounds(review)
    w, h = x1 - x0, y1 - y0
    span = max(w, h)
    unit = span / 300.0                      # one "map unit" for marker sizes (≈ 3 px at 820 px)
    height_px = int(round(width_px * h / w)) if w >= h else width_px
    width_px = width_px if w >= h else int(round(width_px * w / h))
    out = [f'<svg id="map" class="map" viewBox="{_f(x0)} {_f(-y1)} {_f(w)} {_f(h)}" width="{width_px}" '
           f'height="{height_px}" role="img" aria-label="site map">',
           f'<rect x="{_f(x0)}" y="{_f(-y1)}" width="{_f(w)}" height="{_f(h)}" fill="#ffffff"/>',
           f'<path d="{geom_path(d.site.area)}" fill="#eef5e9" stroke="#5b8c3a" stroke-width="1.5" '
           'fill-rule="evenodd" vector-effect="non-scaling-stroke"><title>area</title></path>']
    h_max = max([o.height_m for o in d.site.obstacles] or [1.0])
    out.append('<g class="obstacles">')
    for o in d.site.obstacles:
        out.append(f'<path d="{geom_path(o.footprint, unit / 3)}" fill="{height_colour(o.height_m, h_max)}" '
                   f'fill-rule="evenodd" stroke="#3b2f2f" stroke-width="0.4" vector-effect="non-scaling-stroke">'
                   f'<title>obstacle feature {o.index}{html.escape(" " + o.name) if o.name else ""}: '
                   f'{o.height_m:g} m</title></path>')
    out.append('</g><g class="nofly">')
    for z in d.site.nofly:
        out.append(f'<path d="{geom_path(z.footprint)}" fill="{NOFLY}" fill-opacity="0.18" stroke="{NOFLY}" '
                   f'stroke-width="1.5" stroke-dasharray="6 3" fill-rule="evenodd" '
                   f'vector-effect="non-scaling-stroke"><title>no-fly zone {z.index}</title></path>')
    out.append('</g><g class="coverage">')
    for p, rj, sysid in zip(*_discs(review)):
        out.append(f'<circle cx="{_f(p[0])}" cy="{_f(-p[1])}" r="{_f(rj)}" fill="#1f77b4" fill-opacity="0.03" '
                   f'stroke="#1f4e79" stroke-width="0.6" stroke-dasharray="4 3" vector-effect="non-scaling-stroke">'
                   f'<title>uav{sysid} hovering at {p[2]:.0f} m serves {rj:.0f} m around it (d_jm slant)</title>'
                   '</circle>')
    out.append('</g><g class="users">')
    by = review.served_by if review.served_by is not None else np.zeros(len(d.site.users), dtype=int)
    for m, ((x, y), ok, sysid) in enumerate(zip(d.site.users, review.covered, by)):
        if ok:
            out.append(f'<circle cx="{_f(x)}" cy="{_f(-y)}" r="{_f(unit * 1.3)}" fill="{COVERED}">'
                       f'<title>GU {m}: served by uav{int(sysid)}</title></circle>')
        else:
            a = unit * 1.6
            out.append(f'<path d="M{_f(x - a)},{_f(-y - a)} l{_f(2 * a)},{_f(2 * a)} m0,{_f(-2 * a)} '
                       f'l{_f(-2 * a)},{_f(2 * a)}" stroke="{UNCOVERED}" stroke-width="2.5" '
                       f'vector-effect="non-scaling-stroke"><title>GU {m}: not served</title></path>')
    out.append('</g><g class="tracks">')
    for i, u in enumerate(d.uavs):
        pts = " ".join(f"{_f(x)},{_f(-y)}" for x, y in u.path_m[:, :2])
        out.append(f'<polyline points="{pts}" fill="none" stroke="{colour(i)}" stroke-width="2" '
                   f'stroke-linejoin="round" vector-effect="non-scaling-stroke"><title>{html.escape(u.name)}'
                   f'</title></polyline>')
        x, y = u.launch_m
        a = unit * 2.2
        out.append(f'<path d="M{_f(x)},{_f(-y - a)} l{_f(a)},{_f(1.8 * a)} h{_f(-2 * a)}Z" fill="{colour(i)}" '
                   f'stroke="#000" stroke-width="0.8" vector-effect="non-scaling-stroke">'
                   f'<title>launch spot of {html.escape(u.name)}</title></path>')
    out.append('</g><g class="hps">')
    for k, p in enumerate(d.hps_m):
        out.append(f'<circle cx="{_f(p[0])}" cy="{_f(-p[1])}" r="{_f(unit * 3)}" fill="#fff" stroke="#000" '
                   f'stroke-width="1.5" vector-effect="non-scaling-stroke"/><text x="{_f(p[0])}" '
                   f'y="{_f(-p[1] + unit * 1.3)}" font-size="{_f(unit * 3.6)}" text-anchor="middle">{k + 1}</text>')
    a = unit * 3.5
    star = " ".join(f"{_f(a * (1 if j % 2 == 0 else 0.45) * math.sin(j * math.pi / 5))},"
                    f"{_f(-a * (1 if j % 2 == 0 else 0.45) * math.cos(j * math.pi / 5))}" for j in range(10))
    out.append(f'</g><polygon class="home" points="{star}" fill="#ffd600" stroke="#000" stroke-width="1" '
               'vector-effect="non-scaling-stroke"><title>home</title></polygon>')
    out.append(_scale_bar(x0, y1, span, unit))
    out.append("</svg>")
    return "".join(out)


def _steps(dist: np.ndarray, g: np.ndarray) -> list[tuple[float, float]]:
    """Vertices of the step outline of heights ``g`` sampled at ``dist`` (only where the height changes)."""
    out = [(float(dist[0]), float(g[0]))]
    for i in np.flatnonzero(np.diff(g) != 0) + 1:
        out += [(float(dist[i]), float(g[i - 1])), (float(dist[i]), float(g[i]))]
    out.append((float(dist[-1]), float(g[-1])))
    return out


def _nice_step(top: float, ticks: int = 5) -> float:
    for step in (1, 2, 5, 10, 20, 25, 50, 100, 200, 250, 500, 1000, 2000, 5000):
        if top / step <= ticks:
            return float(step)
    return 10000.0


def profile_svg(review, width_px: int = 1240, panel_px: int = 150) -> str:
    """Altitude against distance flown for each UAV, with the obstacle heights beneath its track and the band."""
    d = review.data
    lo, hi = d.limit("alt_min_m"), d.limit("alt_max_m")
    samples = [sample_path(u.path_m, 2.0) for u in d.uavs]
    unders = [heights_under(d.site, s[:, :2]) for s in samples]
    length = max(path_length_m(u.path_m) for u in d.uavs) or 1.0
    top = max([hi] + [float(s[:, 2].max()) for s in samples] + [float(g.max()) for g in unders]) * 1.1
    # with a DEM the ground may lie below home's: the panels start at the lowest ground or point
    bottom = min([0.0] + [float(s[:, 2].min()) for s in samples] + [float(g.min()) for g in unders])
    left, right, gap = 56, 12, 40
    plot_w = width_px - left - right
    total_h = len(d.uavs) * (panel_px + gap) + 24
    out = [f'<svg id="profile" class="profile" width="{width_px}" height="{total_h}" role="img" '
           'aria-label="altitude profiles">']
    for i, (u, s, g) in enumerate(zip(d.uavs, samples, unders)):
        y0 = i * (panel_px + gap) + 22

        def sx(v):
            return left + plot_w * v / length

        def sy(v):
            return y0 + panel_px * (1.0 - (v - bottom) / (top - bottom))
        dist = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(s, axis=0), axis=1))]
        vdist = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(u.path_m, axis=0), axis=1))]
        clear = review.clearance_m[i]
        out.append(f'<text x="{left}" y="{y0 - 6}" font-size="13" font-weight="bold" fill="{colour(i)}">'
                   f'{html.escape(u.name)}</text><text x="{left + 140}" y="{y0 - 6}" font-size="12">'
                   f'{vdist[-1] / 1000:.2f} km flown, least obstacle clearance '
                   f'{"∞" if not math.isfinite(clear) else f"{clear:.1f} m"}</text>')
        out.append(f'<rect x="{left}" y="{y0}" width="{plot_w}" height="{panel_px}" fill="#fff" stroke="#999"/>')
        ground = " ".join(f"{sx(a):.1f},{sy(b):.1f}" for a, b in _steps(dist, g))
        out.append(f'<polygon points="{sx(0):.1f},{sy(bottom):.1f} {ground} {sx(dist[-1]):.1f},{sy(bottom):.1f}" '
                   f'fill="#8d7b6a" fill-opacity="0.85"><title>the ground and the obstacle heights beneath the '
                   f'track</title></polygon>')
        bands = () if d.site.terrain is None else ((lo, "alt_min"), (hi, "alt_max"))
        earth = d.site.terrain.ground_m(s[:, 0], s[:, 1]) if bands else None
        for v, name in bands:                  # over a DEM the band follows the ground
            line = " ".join(f"{sx(a):.1f},{sy(b + v):.1f}" for a, b in zip(dist, earth))
            out.append(f'<polyline points="{line}" fill="none" stroke="#2e7d32" stroke-dasharray="5 4">'
                       f'<title>{name} {v:g} m above the ground</title></polyline>')
        for v, name in () if bands else ((lo, "alt_min"), (hi, "alt_max")):
            out.append(f'<line x1="{left}" x2="{left + plot_w}" y1="{sy(v):.1f}" y2="{sy(v):.1f}" stroke="#2e7d32" '
                       f'stroke-dasharray="5 4"/><text x="{left + plot_w - 4}" y="{sy(v) - 3:.1f}" font-size="10" '
                       f'text-anchor="end" fill="#2e7d32">{name} {v:g} m</text>')
        track = " ".join(f"{sx(a):.1f},{sy(b):.1f}" for a, b in zip(vdist, u.path_m[:, 2]))
        out.append(f'<polyline points="{track}" fill="none" stroke="{colour(i)}" stroke-width="2"/>')
        step = _nice_step(top)
        for v in np.arange(step * math.floor(bottom / step), top, step):
            out.append(f'<text x="{left - 4}" y="{sy(v) + 4:.1f}" font-size="10" text-anchor="end">{v:g}</text>')
        for k in np.arange(0.0, length / 1000 + 1e-9, _tick_km(length)):
            out.append(f'<text x="{sx(k * 1000):.1f}" y="{y0 + panel_px + 12}" font-size="10" '
                       f'text-anchor="middle">{k:g}</text>')
    out.append(f'<text x="{left + plot_w / 2:.0f}" y="{total_h - 4}" font-size="11" text-anchor="middle">'
               "distance flown (km); altitude above home's ground (m)</text></svg>")
    return "".join(out)


def _tick_km(length_m: float) -> float:
    for step in (0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50):
        if length_m / 1000 / step <= 12:
            return float(step)
    return 100.0
