"""A PNG of an HTML file rendered by headless Chromium (Debian's ``chromium`` package).

Used by the browser test of the review report and by ``docs/make_screenshot.py``
(the README's ``docs/review.png``).  Chromium runs with a throw-away profile,
no sandbox (CI runs as root), and every background network feature off.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from ..errors import GcsError, InputError

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


class BrowserMissing(GcsError):
    """No headless Chromium on this machine."""


def find_chromium() -> str | None:
    """Path of a Chromium executable: $GCS_CHROMIUM, /usr/bin/chromium, then the PATH; None when absent."""
    env = os.environ.get("GCS_CHROMIUM")
    if env and Path(env).is_file():
        return env
    if Path("/usr/bin/chromium").is_file():
        return "/usr/bin/chromium"
    for name in CANDIDATES:
        found = shutil.which(name)
        if found:
            return found
    return None


def screenshot(html_path: str | Path, png_path: str | Path, *, width_px: int = 1400, height_px: int = 1000,
               timeout_s: float = 90.0) -> Path:
    """Render ``html_path`` in headless Chromium at ``width_px`` × ``height_px`` and write ``png_path``.

    Raises :class:`BrowserMissing` without Chromium and :class:`GcsError` when it
    fails or writes no PNG.  The PNG is written beside its target and renamed.
    """
    exe = find_chromium()
    if exe is None:
        raise BrowserMissing("no Chromium found (install Debian's chromium package, or set GCS_CHROMIUM)")
    html_path = Path(html_path).resolve()
    if not html_path.is_file():
        raise InputError(f"{html_path}: no such HTML file to render")
    png_path = Path(png_path)
    with tempfile.TemporaryDirectory(prefix="gcs-chromium-") as tmp:
        out = Path(tmp) / "shot.png"
        cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               "--disable-extensions", "--hide-scrollbars", "--mute-audio", f"--user-data-dir={tmp}/profile",
               f"--screenshot={out}", f"--window-size={width_px},{height_px}", html_path.as_uri()]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, check=False)
        except subprocess.TimeoutExpired:
            raise GcsError(f"chromium did not finish rendering {html_path} within {timeout_s:g} s") from None
        if not out.is_file():
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
            raise GcsError(f"chromium wrote no screenshot of {html_path} (exit {proc.returncode}): "
                           + " | ".join(tail))
        png_path.parent.mkdir(parents=True, exist_ok=True)
        tmp_png = png_path.with_name(f".{png_path.name}.tmp")
        shutil.copyfile(out, tmp_png)
        os.replace(tmp_png, png_path)
    return png_path
