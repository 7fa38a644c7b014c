"""``gcs review DIR``: check a written plan independently, print the checks, write the HTML report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("review", help="check a plan directory and write its HTML report",
                       description="Read the files gcs plan wrote (not the planner's memory), check obstacles, "
                                   "no-fly zones, the band, A2A range (C3), separation, coverage (C5), the link "
                                   "budget, item limits, endurance, the way home and the formation; print the "
                                   "checks and write a self-contained HTML report. Exit 1 if a check fails.")
    p.add_argument("dir", metavar="DIR", help="plan directory written by gcs plan --out DIR")
    p.add_argument("--out", metavar="FILE.html", default=None, help="report file (default DIR/review.html)")
    p.add_argument("--endurance-s", dest="endurance_s", type=float, default=None, metavar="S",
                   help="usable flight time in seconds, reserve deducted (default: the mission template's "
                        "endurance_s less its reserve)")
    p.add_argument("--sortie", type=int, default=None, metavar="K",
                   help="review sortie K only of a plan split into sorties (default: every sortie, one table "
                        "and one report DIR/review_s<k>.html each)")
    p.add_argument("--no-html", action="store_true", help="print the checks only, write no report")
    p.add_argument("--clearance", type=float, default=None, metavar="M",
                   help="obstacle / no-fly clearance to require, metres (overrides the manifest's limit)")
    p.add_argument("--min-separation", dest="min_separation", type=float, default=None, metavar="M",
                   help="least distance between two UAVs' paths to require, metres (overrides the manifest)")
    p.add_argument("--threshold", type=float, default=None, metavar="F",
                   help="coverage rate Υ_Th to require, 0-1 (overrides the manifest)")
    p.add_argument("--radio", action="append", default=[], metavar="KEY=VALUE",
                   help="radio parameter of [radio] (e.g. threshold_dbm=-55, rate_threshold_bps=8e6), "
                        "over the manifest's; repeat for several")
    p.set_defaults(func=run)


def format_table(review) -> str:
    """The checks as an aligned text table: check, PASS/FAIL, figure; then the details of failed checks."""
    rows = [(c.name, "PASS" if c.passed else "FAIL", c.figure) for c in review.checks]
    w0 = max(len("check"), *(len(r[0]) for r in rows))
    lines = [f"{'check':<{w0}}  result  figure", f"{'-' * w0}  ------  {'-' * 40}"]
    lines += [f"{a:<{w0}}  {b:<6}  {c}" for a, b, c in rows]
    for c in review.checks:
        if not c.passed and c.detail:
            lines.append(f"  {c.name}: {c.detail}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from ..review import review_plan, write_report
    from ..review.coverage import parse_radio
    from ..review.load import read_manifest
    from ..sortie_files import sortie_count

    radio = parse_radio(args.radio)
    n = sortie_count(read_manifest(Path(args.dir)))
    which = [args.sortie] if args.sortie is not None or n == 1 else list(range(1, n + 1))
    passed = True
    for k in which:
        review = review_plan(args.dir, endurance_s=args.endurance_s, sortie=k, clearance_m=args.clearance,
                             min_separation_m=args.min_separation, threshold=args.threshold, radio=radio)
        if len(which) > 1:
            print(f"sortie {k} of {n}")
        print(format_table(review))
        if not args.no_html:
            out = args.out
            if out is not None and len(which) > 1:
                out = str(Path(out).with_name(f"{Path(out).stem}_s{k}{Path(out).suffix}"))
            path = write_report(review, out)
            print(f"report         {path}")
        failed = len(review.failed)
        print(f"review         {'PASS' if review.passed else 'FAIL'}: {len(review.checks) - failed} of "
              f"{len(review.checks)} checks passed{f' (sortie {k} of {n})' if n > 1 else ''}")
        passed = passed and review.passed
    sys.stdout.flush()
    return 0 if passed else 1
