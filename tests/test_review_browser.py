"""The review report as a person sees it: rendered by headless Chromium, and opened with no network.

The screenshot test needs Debian's ``chromium`` package (``.ci/run`` installs it);
it is skipped, saying so, where no Chromium is found.
"""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from gcs.cli import main
from gcs.review import review_plan, write_report
from gcs.review.report_svg import colour
from gcs.review.screenshot import find_chromium, screenshot

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper_site.geojson"
#: where the map sits in a 1400 × 1000 screenshot (left column under the header)
MAP_BOX = (slice(110, 880), slice(30, 800))   # rows, columns

needs_chromium = pytest.mark.skipif(find_chromium() is None,
                                    reason="no headless Chromium (apt-get install chromium) to render the report")


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("browser") / "paper"
    assert main(["plan", "--area", str(PAPER), "--out", str(out), "--quiet"]) == 0
    return write_report(review_plan(out))


def _ink(png: Path) -> tuple[float, int]:
    """(share of non-white pixels in the map box, pixels of the head's track colour there)."""
    img = matplotlib.image.imread(png)[..., :3]
    box = img[MAP_BOX]
    ink = float((box.min(axis=2) < 0.85).mean())
    head = np.array([int(colour(0)[k:k + 2], 16) / 255 for k in (1, 3, 5)])
    track = int((np.abs(box - head).max(axis=2) < 0.12).sum())
    return ink, track


@needs_chromium
def test_chromium_draws_the_map(report, tmp_path):
    png = screenshot(report, tmp_path / "shot.png", width_px=1400, height_px=1000)
    img = matplotlib.image.imread(png)
    assert img.shape[:2] == (1000, 1400)
    ink, track = _ink(png)
    assert ink > 0.03, f"map area nearly blank: {ink:.1%} of its pixels drawn"
    assert track > 200, f"the head's track is not drawn ({track} pixels of its colour)"


@needs_chromium
def test_blank_map_is_told_apart(report, tmp_path):
    text = report.read_text()
    blank = tmp_path / "blank.html"
    start = text.index(">", text.index('<svg id="map"')) + 1      # keep the (sized) element, empty it
    blank.write_text(text[:start] + text[text.index("</svg>", start):])
    ink, track = _ink(screenshot(blank, tmp_path / "blank.png"))
    assert ink < 0.03 and track < 200


_RESOURCE = [
    re.compile(r"""\b(?:src|href|xlink:href|action|poster|data|srcset|background)\s*=\s*["']?\s*(?:https?:)?//""",
               re.I),
    re.compile(r"""url\(\s*["']?\s*(?:https?:)?//""", re.I),
    re.compile(r"""@import\s+(?:url\()?\s*["']?\s*(?:https?:)?//""", re.I),
    re.compile(r"""\b(?:fetch|XMLHttpRequest|importScripts|WebSocket|EventSource)\s*\(""", re.I),
]


def remote_resources(text: str) -> list[str]:
    """Every place ``text`` would load something over the network (an SVG xmlns is a name, not a resource)."""
    text = re.sub(r"""\bxmlns(?::\w+)?\s*=\s*["'][^"']*["']""", "", text)
    return [m.group(0) for rx in _RESOURCE for m in rx.finditer(text)]


def test_resource_scanner_finds_what_it_should():
    assert remote_resources('<script src="https://cdn.example/x.js"></script>')
    assert remote_resources("<link href='//fonts.example/css'>")
    assert remote_resources("a { background: url( 'http://tiles.example/1.png') }")
    assert not remote_resources('<svg xmlns="http://www.w3.org/2000/svg"><a href="#map">x</a></svg>')


def test_report_references_no_network_resource(report):
    text = report.read_text()
    assert remote_resources(text) == []
    assert "<script src" not in text and "<link" not in text and "<iframe" not in text.lower()
