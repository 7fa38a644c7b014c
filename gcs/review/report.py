"""The review report: one self-contained HTML file (inline CSS, SVG and JS; no network, no fonts, no tiles).

Sections: the verdict and the checks, the site map (:func:`~gcs.review.report_svg.map_svg`),
the altitude profile of every track over the obstacles beneath it, a rotatable
3D view (:mod:`gcs.review.report_3d`) and every UAV's mission items with
command names.  :func:`write_report` writes it atomically.
"""

from __future__ import annotations

import html
import math
from pathlib import Path

from ..mission.items import command_name, frame_name
from ..output import write_atomic
from .load import C
from .report_3d import VIEW_JS, scene_json
from .report_svg import COVERED, NOFLY, UNCOVERED, colour, height_colour, map_svg, profile_svg

_CSS = """
* { box-sizing: border-box; }
body { margin: 0; font: 14px/1.4 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif;
       color: #1b1f24; background: #ffffff; }
header { display: flex; align-items: center; gap: 16px; padding: 12px 20px; border-bottom: 1px solid #d0d7de;
         background: #f6f8fa; height: 64px; }
header h1 { font-size: 20px; margin: 0; }
header .meta { color: #57606a; font-size: 12px; }
.badge { display: inline-block; padding: 2px 10px; border-radius: 12px; font-weight: 700; color: #fff; }
.pass { background: #1a7f37; } .fail { background: #cf222e; }
main { padding: 12px 20px; }
.top { display: flex; gap: 20px; align-items: flex-start; }
.mapbox { flex: 0 0 auto; border: 1px solid #d0d7de; background: #fff; }
.side { flex: 1 1 auto; min-width: 0; }
table { border-collapse: collapse; width: 100%; font-size: 13px; }
th, td { text-align: left; padding: 3px 6px; border-bottom: 1px solid #eaeef2; vertical-align: top; }
th { background: #f6f8fa; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.failed td { background: #ffebe9; }
.detail { color: #57606a; font-size: 12px; }
.legend { display: flex; flex-wrap: wrap; gap: 6px 14px; font-size: 12px; margin: 8px 0; }
.sw { display: inline-block; width: 14px; height: 10px; margin-right: 4px; vertical-align: middle;
      border: 1px solid #555; }
.ramp { display: inline-block; width: 90px; height: 10px; vertical-align: middle; border: 1px solid #555; }
h2 { font-size: 16px; margin: 18px 0 6px; }
.items { display: flex; flex-wrap: wrap; gap: 16px; }
.items details { flex: 1 1 560px; }
canvas { border: 1px solid #d0d7de; cursor: grab; }
button { font: inherit; font-size: 12px; }
"""


def _e(v) -> str:
    return html.escape(str(v), quote=True)


def _checks_table(review) -> str:
    rows = []
    for c in review.checks:
        badge = '<span class="badge pass">PASS</span>' if c.passed else '<span class="badge fail">FAIL</span>'
        rows.append(f'<tr class="{"passed" if c.passed else "failed"}" data-check="{_e(c.name)}"><td>{_e(c.name)}'
                    f'</td><td>{badge}</td><td>{_e(c.figure)}<div class="detail">{_e(c.detail)}</div></td></tr>')
    return ('<table id="checks"><thead><tr><th>check</th><th>result</th><th>figure</th></tr></thead><tbody>'
            + "".join(rows) + "</tbody></table>")


def _legend(review) -> str:
    d = review.data
    h_max = max([o.height_m for o in d.site.obstacles] or [0.0])
    ramp = (f'<span class="ramp" style="background: linear-gradient(to right, {height_colour(0, 1)}, '
            f'{height_colour(1, 1)})"></span> obstacles 0–{h_max:g} m')
    items = ['<span><span class="sw" style="background:#eef5e9;border-color:#5b8c3a"></span>area</span>',
             f"<span>{ramp}</span>",
             f'<span><span class="sw" style="background:{NOFLY};opacity:.45"></span>no-fly zone</span>',
             f'<span><span class="sw" style="background:{COVERED};border-radius:7px"></span>GU served (hover: which tail)</span>',
             f'<span><b style="color:{UNCOVERED}">✕</b> GU not served</span>',
             '<span>◯ HP (number = visiting order), dashed circle: r_s</span>',
             '<span><b style="color:#b8860b">★</b> home</span><span>▲ launch spot</span>']
    items += [f'<span><span class="sw" style="background:{colour(i)}"></span>{_e(u.name)}</span>'
              for i, u in enumerate(d.uavs)]
    return '<div class="legend">' + "".join(items) + "</div>"


def _items_tables(review) -> str:
    out = []
    for i, u in enumerate(review.data.uavs):
        rows = []
        for it in u.mission.items:
            pos = it.frame != C.MAV_FRAME_MISSION
            lat = f"{it.lat_deg:.7f}" if pos else ""
            lon = f"{it.lon_deg:.7f}" if pos else ""
            alt = f"{it.z:.1f}" if pos else ""
            params = "".join(f'<td class="num">{"" if math.isnan(p) else f"{p:g}"}</td>' for p in it.params)
            rows.append(f'<tr><td class="num">{it.seq}</td><td>{_e(command_name(it.command))}</td>'
                        f'<td>{_e(frame_name(it.frame))}</td>{params}<td class="num">{lat}</td>'
                        f'<td class="num">{lon}</td><td class="num">{alt}</td></tr>')
        open_ = " open" if len(u.mission.items) <= 60 else ""
        out.append(f'<details{open_}><summary style="color:{colour(i)};font-weight:700">{_e(u.name)} — '
                   f'{_e(u.file)}, {len(u.mission.items)} items, cruise {u.cruise_speed_m_s:g} m/s</summary>'
                   '<table class="mission"><thead><tr><th>seq</th><th>command</th><th>frame</th><th>p1</th>'
                   '<th>p2</th><th>p3</th><th>p4</th><th>lat</th><th>lon</th><th>alt m</th></tr></thead><tbody>'
                   + "".join(rows) + "</tbody></table></details>")
    return '<div class="items">' + "".join(out) + "</div>"


def build_html(review) -> str:
    """The whole report as one HTML5 document (text); every value escaped, nothing fetched."""
    d = review.data
    m = d.manifest
    verdict = ('<span class="badge pass">PASS</span>' if review.passed else
               f'<span class="badge fail">FAIL</span> <span>{len(review.failed)} of {len(review.checks)} checks '
               f'failed: {_e(", ".join(c.name for c in review.checks if not c.passed))}</span>')
    cov = m["coverage"]
    at = f" with the head at {cov['radius_altitude_m']:g} m" if "radius_altitude_m" in cov else ""
    sortie = f'sortie {d.sortie[0]} of {d.sortie[1]} · ' if d.sortie else ""
    meta = (f'{sortie}{_e(d.site.area_name or Path(d.site.source).name)} · home {m["home"]["lat"]:.6f}, '
            f'{m["home"]["lon"]:.6f} · {len(d.uavs)} UAVs, {len(d.hps_m)} HPs · plan\'s r_s {cov["radius_m"]:.1f} m{at} · '
            f'template {_e(m["mission"].get("template", "?"))} ({_e(m["mission"].get("autopilot", "?"))}) · '
            f'{_e(m.get("generator", ""))}')
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>gcs review — {_e(d.directory.name)}</title>
<style>{_CSS}</style></head>
<body>
<header><h1>gcs review — {_e(d.directory.name)}</h1>{verdict}<div class="meta">{meta}</div></header>
<main>
<div class="top">
<div class="mapbox">{map_svg(review)}</div>
<div class="side"><h2 style="margin-top:0">Checks</h2>{_checks_table(review)}{_legend(review)}</div>
</div>
<h2>Altitude profiles</h2>
{profile_svg(review)}
<h2>3D view</h2>
<div><button data-ex="1">×1</button> <button data-ex="3">×3</button> <button data-ex="5">×5</button>
<button data-ex="0">auto</button></div>
<canvas id="view3d" width="1240" height="720"></canvas>
<h2>Mission items</h2>
{_items_tables(review)}
</main>
<script type="application/json" id="scene-data">{scene_json(review)}</script>
<script>{VIEW_JS}</script>
</body></html>
"""


def write_report(review, path: str | Path | None = None) -> Path:
    """Write the report of ``review`` to ``path`` atomically (default ``DIR/review.html``,
    ``DIR/review_s<k>.html`` for sortie k of a plan of several); returns the path."""
    if path is None:
        d = review.data
        path = d.directory / (f"review_s{d.sortie[0]}.html" if d.sortie else "review.html")
    return write_atomic(path, build_html(review))
