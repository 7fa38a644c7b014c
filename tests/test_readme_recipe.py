"""The README's PX4 mock recipe runs as written (on a free UDP port instead of 14550): plan, mock, upload, fly."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _recipe() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"\*\*Recipe: a PX4 swarm on the mock\*\*.*?```sh\n(.*?)```", text, re.S)
    assert block, "README: the PX4 recipe block is missing"
    return block.group(1)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_readme_px4_recipe_flies_every_vehicle_to_landing(tmp_path):
    script = _recipe()
    assert "--autopilot px4" in script and "14550" in script
    script = script.replace("14550", str(_free_udp_port()))
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    bindir = Path(sys.executable).parent          # `gcs` and `python` of this environment
    env = dict(os.environ, PATH=f"{bindir}{os.pathsep}{os.environ.get('PATH', '')}")
    # the test's own guard: whatever happens, the background mock does not outlive the recipe
    guarded = "trap 'kill $(jobs -p) 2>/dev/null || true' EXIT\n" + script
    proc = subprocess.Popen(["bash", "-e", "-c", guarded], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.communicate()
    assert proc.returncode == 0, out[-2000:] + err[-2000:]
    assert out.count("ok: verified") == 5 and "PX4: returned in its *_INT form" in out
    assert all(f"sysid {s}: landed" in out for s in range(1, 6))
    rows = [line for line in out.splitlines() if re.match(r"\s+\d\s+(head|tail)\s+4/4\s", line)]
    assert len(rows) == 5 and all(line.rstrip().endswith("landed") for line in rows)
