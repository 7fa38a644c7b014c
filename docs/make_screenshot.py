"""Make docs/review.png, the README's picture of `gcs review`, with the project's own code.

    python docs/make_screenshot.py [--out docs/review.png] [--height 1000]

Plans the paper's example site (examples/paper_site.geojson) into a temporary
folder with `gcs plan`, reviews it (`gcs review`), and renders the HTML report
in headless Chromium (gcs.review.screenshot, the same function the browser test
uses).  Needs Debian's chromium package.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs.cli import main as gcs_main  # noqa: E402
from gcs.review.screenshot import screenshot  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(ROOT / "docs" / "review.png"), help="PNG to write")
    p.add_argument("--site", default=str(ROOT / "examples" / "paper_site.geojson"), help="site to plan")
    p.add_argument("--width", type=int, default=1400)
    p.add_argument("--height", type=int, default=1000)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="gcs-shot-") as tmp:
        plan = Path(tmp) / Path(args.site).stem
        if gcs_main(["plan", "--area", args.site, "--out", str(plan), "--quiet"]) != 0:
            return 1
        html = plan / "review.html"
        code = gcs_main(["review", str(plan), "--out", str(html)])
        png = screenshot(html, args.out, width_px=args.width, height_px=args.height)
    print(f"wrote {png}")
    return code


if __name__ == "__main__":
    sys.exit(main())
