"""``gcs scenario paper --out FILE``: write the paper's simulation scenario as a site GeoJSON."""

from __future__ import annotations

import argparse
import json

from ..output import write_atomic
from ..wording import count


def add_parser(sub) -> None:
    from ..scenario import DEFAULT_LAT, DEFAULT_LON

    p = sub.add_parser("scenario", help="write a synthetic site GeoJSON (the paper's scenario)",
                       description="Write the paper's Section IV scenario as a site (docs/site-input.md): a "
                                   "2000 m × 2000 m area, GUs from a seeded Poisson point process, seeded "
                                   "random buildings (some above the 120–180 m band, some inside it, most "
                                   "below), one or two no-fly zones and a free home point.")
    p.add_argument("name", choices=["paper"], help="which scenario")
    p.add_argument("--users", type=int, default=40, metavar="M", help="number of GUs (default 40)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of every random step (default 0)")
    p.add_argument("--lat", type=float, default=DEFAULT_LAT, metavar="DEG",
                   help=f"latitude of the area's centre, degrees (default {DEFAULT_LAT:g})")
    p.add_argument("--lon", type=float, default=DEFAULT_LON, metavar="DEG",
                   help=f"longitude of the area's centre, degrees (default {DEFAULT_LON:g})")
    p.add_argument("--buildings", type=int, default=60, metavar="N", help="number of buildings (default 60)")
    p.add_argument("--out", required=True, metavar="FILE", help="GeoJSON file to write")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..scenario import dumps_geojson, paper_scenario
    from ..site import parse_site

    collection = paper_scenario(users=args.users, seed=args.seed, lat=args.lat, lon=args.lon,
                                buildings=args.buildings)
    text = dumps_geojson(collection)
    site = parse_site(json.loads(text), source=args.out)  # what is written must load
    write_atomic(args.out, text)
    if not args.quiet:
        tall = sum(o.height_m > 180.0 for o in site.obstacles)
        band = sum(120.0 <= o.height_m <= 180.0 for o in site.obstacles)
        print(f"wrote {args.out}: area {site.area.area / 1e6:.3f} km², {len(site.users)} users, "
              f"{len(site.obstacles)} buildings ({tall} above 180 m, {band} in 120–180 m), "
              f"{count(len(site.nofly), 'no-fly zone')}, home {site.home_lat:.7f},{site.home_lon:.7f}")
    return 0
