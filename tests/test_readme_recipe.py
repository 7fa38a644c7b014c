"""The README's mock recipes run as written: plan, start the mock from the plan, upload, fly to landing.

Each ``<!-- mock-recipe:NAME -->`` shell block of README.md is run line by line, with two substitutions
only: the demo directory goes under tmp_path, and the mock listens on free ports (``--base-port 0
--ports-file``, never fixed ports in tests) which replace the recipe's 5760 + 10·i in the gcs lines.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"<!-- mock-recipe:(\w+) -->\n```sh\n(.*?)```", re.S)
RECIPES = BLOCK.findall((ROOT / "README.md").read_text(encoding="utf-8"))
URL = re.compile(r"^(tcp|udpout):127\.0\.0\.1:(\d+)$")
ENV = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")


def test_the_readme_has_an_ardupilot_mock_recipe():
    assert "ardupilot" in [name for name, _ in RECIPES]


@pytest.mark.parametrize("name,script", RECIPES, ids=[n for n, _ in RECIPES])
def test_the_readme_mock_recipe_flies_the_plan_to_landing(name, script, tmp_path):
    demo, ports = tmp_path / "demo", tmp_path / "ports.json"
    mock, urls, outputs = None, [], []
    try:
        for line in script.strip().splitlines():
            words = shlex.split(line.replace("/tmp/gcs_demo", str(demo)))
            if words == ["kill", "%1"]:                     # what the shell's `kill` sends: SIGTERM
                mock.send_signal(signal.SIGTERM)
                assert mock.wait(20) == 0, "the mock did not stop on SIGTERM"
                mock = None
                continue
            if words[-1] == "&":
                assert words[:3] == ["python", "-m", "sitl_mock"] and mock is None
                cmd = [sys.executable] + words[1:-1] + ["--base-port", "0", "--ports-file", str(ports)]
                mock = subprocess.Popen(cmd, cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
                end = time.monotonic() + 30
                while not ports.exists():
                    assert time.monotonic() < end and mock.poll() is None, "the mock did not start"
                    time.sleep(0.05)
                urls = [v["url"] for v in json.loads(ports.read_text())["vehicles"]]
                continue
            assert words[0] == "gcs", line
            args = []
            for w in words[1:]:
                mt = URL.match(w)
                args.append(urls[(int(mt.group(2)) - 5760) // 10] if mt else w)
            run = subprocess.run([sys.executable, "-m", "gcs"] + args, cwd=ROOT, env=ENV, capture_output=True,
                                 text=True, timeout=600)
            assert run.returncode == 0, f"{line}\n{run.stdout}\n{run.stderr}"
            outputs.append((words[1], run.stdout))
    finally:
        if mock is not None and mock.poll() is None:
            mock.kill()
            mock.wait(10)
    manifest = json.loads((demo / "manifest.json").read_text())
    sysids = [u["sysid"] for u in manifest["uavs"]]
    n_hps = len(manifest["hovering_points"])
    fly = [out for cmd, out in outputs if cmd == "fly"][-1]
    table = fly[fly.rindex("sysid  role"):].splitlines()[1:1 + len(sysids)]
    for s, row in zip(sysids, table):
        cols = row.split()
        assert cols[0] == str(s) and cols[2] == f"{n_hps}/{n_hps}" and cols[-1] == "landed", row
    assert all(f"sysid {s}: landed" in fly for s in sysids)
