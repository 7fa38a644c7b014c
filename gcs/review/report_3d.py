"""The 3D view of the review report: the scene as inline JSON and a small canvas renderer in inline JS.

No library and no network: an orthographic projection with yaw/pitch (drag to
rotate, wheel to zoom, vertical exaggeration buttons), obstacles as extruded
footprints and the tracks as segments, drawn far to near (painter's algorithm).
"""

from __future__ import annotations

import json

import numpy as np

from .report_svg import COVERED, UNCOVERED, colour, height_colour


def _r(a) -> list:
    return np.round(np.asarray(a, dtype=float), 1).tolist()


def _rings(geom) -> list:
    return [_r(np.asarray(p.exterior.coords)[:-1, :2]) for p in getattr(geom, "geoms", [geom])
            if p.geom_type == "Polygon" and not p.is_empty]


def scene(review) -> dict:
    """What the 3D view draws, in local metres (east, north, up), as plain JSON-able data."""
    d = review.data
    h_max = max([o.height_m for o in d.site.obstacles] or [1.0])
    x0, y0, x1, y1 = d.site.area.bounds
    span = max(x1 - x0, y1 - y0, 1.0)
    top = max([float(u.path_m[:, 2].max()) for u in d.uavs] + [1.0])
    return {
        "centre": [(x0 + x1) / 2, (y0 + y1) / 2], "span": span,
        "exaggeration": max(1.0, round(span / (6.0 * top))),
        "area": _rings(d.site.area),
        "obstacles": [{"rings": _rings(o.footprint), "h": round(o.height_m, 1),
                       "c": height_colour(o.height_m, h_max)} for o in d.site.obstacles],
        "nofly": [_rings(z.footprint) for z in d.site.nofly],
        "users": [[*_r(p), bool(c)] for p, c in zip(d.site.users, review.covered)],
        "hps": _r(d.hps_m),
        "tracks": [{"c": colour(i), "name": u.name, "p": _r(u.path_m)} for i, u in enumerate(d.uavs)],
        "colours": {"covered": COVERED, "uncovered": UNCOVERED},
    }


def scene_json(review) -> str:
    """:func:`scene` as JSON safe inside a ``<script type="application/json">`` element."""
    return json.dumps(scene(review), separators=(",", ":")).replace("</", "<\\/")


VIEW_JS = r"""
(function () {
  var D = JSON.parse(document.getElementById('scene-data').textContent);
  var cv = document.getElementById('view3d'), ctx = cv.getContext('2d');
  var W = cv.width, H = cv.height, yaw = -0.5, pitch = 0.75, zoom = 1.0, ex = D.exaggeration;
  var cx = D.centre[0], cy = D.centre[1];
  function P(x, y, z) {
    var dx = x - cx, dy = y - cy, c = Math.cos(yaw), s = Math.sin(yaw);
    var xr = dx * c - dy * s, yr = dx * s + dy * c, zz = z * ex;
    var up = yr * Math.sin(pitch) + zz * Math.cos(pitch);
    var depth = yr * Math.cos(pitch) - zz * Math.sin(pitch);
    var k = 0.9 * Math.min(W, H) / D.span * zoom;
    return [W / 2 + xr * k, H / 2 - up * k, depth];
  }
  function shade(hex, f) {
    var n = parseInt(hex.slice(1), 16), r = (n >> 16) & 255, g = (n >> 8) & 255, b = n & 255;
    return 'rgb(' + Math.round(r * f) + ',' + Math.round(g * f) + ',' + Math.round(b * f) + ')';
  }
  function poly(pts, fill, stroke) {
    ctx.beginPath();
    for (var i = 0; i < pts.length; i++) { if (i) ctx.lineTo(pts[i][0], pts[i][1]); else ctx.moveTo(pts[i][0], pts[i][1]); }
    ctx.closePath();
    if (fill) { ctx.fillStyle = fill; ctx.fill(); }
    if (stroke) { ctx.strokeStyle = stroke; ctx.lineWidth = 0.6; ctx.stroke(); }
  }
  function draw() {
    ctx.fillStyle = '#f7f9fc'; ctx.fillRect(0, 0, W, H);
    D.area.forEach(function (r) { poly(r.map(function (p) { return P(p[0], p[1], 0); }), '#e3efd9', '#5b8c3a'); });
    D.nofly.forEach(function (z) { z.forEach(function (r) {
      poly(r.map(function (p) { return P(p[0], p[1], 0); }), 'rgba(211,47,47,0.25)', '#d32f2f'); }); });
    D.users.forEach(function (u) {
      var q = P(u[0], u[1], 0); ctx.fillStyle = u[2] ? D.colours.covered : D.colours.uncovered;
      ctx.fillRect(q[0] - 2, q[1] - 2, 4, 4); });
    var faces = [], lx = Math.cos(yaw + 0.8), ly = Math.sin(yaw + 0.8);
    D.obstacles.forEach(function (o) { o.rings.forEach(function (r) {
      var roof = [], dsum = 0;
      for (var i = 0; i < r.length; i++) {
        var a = r[i], b = r[(i + 1) % r.length];
        var q = [P(a[0], a[1], 0), P(b[0], b[1], 0), P(b[0], b[1], o.h), P(a[0], a[1], o.h)];
        var nx = b[1] - a[1], ny = a[0] - b[0], nl = Math.hypot(nx, ny) || 1;
        var f = 0.55 + 0.35 * Math.abs((nx * lx + ny * ly) / nl);
        faces.push({d: (q[0][2] + q[1][2] + q[2][2] + q[3][2]) / 4, pts: q, fill: shade(o.c, f)});
        roof.push(q[3]); dsum += q[3][2];
      }
      faces.push({d: dsum / r.length - 0.01, pts: roof, fill: o.c, stroke: '#3b2f2f'});
    }); });
    D.tracks.forEach(function (t) {
      for (var i = 1; i < t.p.length; i++) {
        var a = P(t.p[i - 1][0], t.p[i - 1][1], t.p[i - 1][2]), b = P(t.p[i][0], t.p[i][1], t.p[i][2]);
        faces.push({d: Math.min(a[2], b[2]), line: [a, b], c: t.c});
      }
    });
    faces.sort(function (a, b) { return b.d - a.d; });
    faces.forEach(function (f) {
      if (f.line) {
        ctx.beginPath(); ctx.moveTo(f.line[0][0], f.line[0][1]); ctx.lineTo(f.line[1][0], f.line[1][1]);
        ctx.strokeStyle = f.c; ctx.lineWidth = 2.2; ctx.stroke();
      } else { poly(f.pts, f.fill, f.stroke); }
    });
    D.hps.forEach(function (h, k) {
      var g = P(h[0], h[1], 0), q = P(h[0], h[1], h[2]);
      ctx.setLineDash([3, 3]); ctx.strokeStyle = '#555'; ctx.lineWidth = 1;
      ctx.beginPath(); ctx.moveTo(g[0], g[1]); ctx.lineTo(q[0], q[1]); ctx.stroke(); ctx.setLineDash([]);
      ctx.fillStyle = '#fff'; ctx.strokeStyle = '#000'; ctx.beginPath(); ctx.arc(q[0], q[1], 6, 0, 7); ctx.fill(); ctx.stroke();
      ctx.fillStyle = '#000'; ctx.font = '10px sans-serif'; ctx.textAlign = 'center'; ctx.fillText(k + 1, q[0], q[1] + 3.5);
    });
    ctx.fillStyle = '#333'; ctx.font = '12px sans-serif'; ctx.textAlign = 'left';
    ctx.fillText('vertical exaggeration ×' + ex + ' · drag to rotate · wheel to zoom', 10, H - 10);
  }
  var drag = null;
  cv.addEventListener('mousedown', function (e) { drag = [e.clientX, e.clientY, yaw, pitch]; });
  window.addEventListener('mouseup', function () { drag = null; });
  window.addEventListener('mousemove', function (e) {
    if (!drag) return;
    yaw = drag[2] + (e.clientX - drag[0]) * 0.01;
    pitch = Math.max(0.05, Math.min(1.55, drag[3] + (e.clientY - drag[1]) * 0.01));
    draw();
  });
  cv.addEventListener('wheel', function (e) {
    e.preventDefault(); zoom *= e.deltaY < 0 ? 1.15 : 1 / 1.15; draw(); }, {passive: false});
  document.querySelectorAll('button[data-ex]').forEach(function (b) {
    b.addEventListener('click', function () { ex = parseFloat(b.getAttribute('data-ex')) || D.exaggeration; draw(); });
  });
  draw();
})();
"""
