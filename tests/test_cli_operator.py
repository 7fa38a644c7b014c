"""The operator's command line, run as a real process: never lose a file, never show a traceback.

Every case runs ``python -m gcs`` and checks the exit code, exactly one line on stderr with no
traceback, and the filesystem afterwards (the foreign folder untouched, nothing left beside it).
We run as root in CI, so permission bits do not stop us (DAC override): an unwritable place is
simulated with a path under a regular file and with /proc, which refuses new entries even to root.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper_site.geojson"
PLAN_FILES = {"manifest.json", "plan.geojson", "site.geojson"} | {f"uav{i}.{x}" for i in range(1, 6)
                                                                    for x in ("waypoints", "plan")}


def gcs(*args, cwd=None, timeout=300, env=None):
    """Run ``python -m gcs ARGS`` → (exit code, stdout, stderr)."""
    env = dict(os.environ if env is None else env, PYTHONPATH=str(ROOT))
    p = subprocess.run([sys.executable, "-m", "gcs", *map(str, args)], cwd=cwd, env=env, capture_output=True,
                       text=True, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def one_line(err: str, *needles: str) -> str:
    """stderr holds exactly one line, no traceback, mentioning every needle."""
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def tree(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones included) → its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def sites(tmp_path):
    """tmp/mysites/{site.geojson, notes.txt, other.geojson}: a user's folder of sites."""
    d = tmp_path / "mysites"
    d.mkdir()
    shutil.copy(PAPER, d / "site.geojson")
    (d / "notes.txt").write_text("field notes\n")
    (d / "other.geojson").write_text("{}\n")
    return d


@pytest.fixture(scope="module")
def earlier_plan(tmp_path_factory) -> Path:
    """A complete plan of the paper site (seed 1), made once: tests that need an earlier plan copy it."""
    out = tmp_path_factory.mktemp("earlier") / "plan"
    code, _, err = gcs("plan", "--area", PAPER, "--out", out, "--quiet", "--seed", "1")
    assert code == 0, err
    return out


def assert_complete_plan(d: Path) -> None:
    assert {p.name for p in d.iterdir()} == PLAN_FILES
    m = json.loads((d / "manifest.json").read_text())
    assert m["format"].startswith("gcs-plan/")
    for u in m["uavs"]:
        assert (d / u["file"]).stat().st_size > 0 and (d / u["plan_file"]).stat().st_size > 0


# --- --out safety --------------------------------------------------------------------------------------------

def test_out_the_folder_holding_the_site_is_refused_and_left_untouched(sites):
    before = tree(sites.parent)
    for extra in ((), ("--force",)):
        code, out, err = gcs("plan", "--area", sites / "site.geojson", "--out", sites, *extra)
        assert code == 2 and out == ""
        one_line(err, "holds the input", "new folder")
        assert tree(sites.parent) == before


def test_out_a_foreign_folder_is_refused_without_force(sites, tmp_path):
    foreign = tmp_path / "photos"
    foreign.mkdir()
    (foreign / "a.jpg").write_bytes(b"\xff\xd8 not really")
    before = tree(tmp_path)
    code, _, err = gcs("plan", "--area", sites / "site.geojson", "--out", foreign)
    assert code == 2
    one_line(err, "is not an earlier gcs plan", "--force")
    assert tree(tmp_path) == before


def test_out_a_foreign_folder_with_force_is_replaced_and_nothing_is_left_beside_it(sites, tmp_path):
    foreign = tmp_path / "photos"
    foreign.mkdir()
    (foreign / "a.jpg").write_bytes(b"x")
    code, out, err = gcs("plan", "--area", sites / "site.geojson", "--out", foreign, "--force")
    assert code == 0, err
    assert_complete_plan(foreign)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mysites", "photos"]
    assert "replacing a folder that is not ours" in out


def test_out_dot_is_refused_and_nothing_is_left_in_it_or_beside_it(sites):
    before = tree(sites.parent)
    code, _, err = gcs("plan", "--area", "site.geojson", "--out", ".", cwd=sites)
    assert code == 2
    one_line(err, "current folder", "--out plan")
    assert tree(sites.parent) == before


def test_out_inside_the_site_folder_is_written_there_with_its_parents(sites):
    code, out, err = gcs("plan", "--area", "site.geojson", "--out", "plans/today", "--quiet", cwd=sites)
    assert code == 0 and out == "" and err == ""
    assert_complete_plan(sites / "plans" / "today")
    assert sorted(p.name for p in sites.iterdir()) == ["notes.txt", "other.geojson", "plans", "site.geojson"]
    assert os.listdir(sites / "plans") == ["today"]
    for d in (sites / "plans", sites / "plans" / "today"):
        assert stat.S_IMODE(d.stat().st_mode) == 0o755
    for f in (sites / "plans" / "today").iterdir():
        assert stat.S_IMODE(f.stat().st_mode) == 0o644, f


def test_an_earlier_plan_is_replaced_and_nothing_is_left_beside_it(sites, tmp_path, earlier_plan):
    out = tmp_path / "plan"
    shutil.copytree(earlier_plan, out)                      # seed 1
    code, _, err = gcs("plan", "--area", sites / "site.geojson", "--out", out, "--quiet", "--seed", "2")
    assert code == 0, err
    assert_complete_plan(out)
    assert json.loads((out / "manifest.json").read_text())["seed"] == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mysites", "plan"]


@pytest.mark.parametrize("where", ["file/sub", "file/a/b", "/proc/gcs-plan"])
def test_out_where_nothing_can_be_created_exits_2_before_planning(sites, tmp_path, where):
    """The output is checked first: the planning error this site would meet (Υ_Th unreachable) never shows."""
    (tmp_path / "file").write_text("a regular file\n")
    out = where if where.startswith("/") else tmp_path / where
    before = tree(tmp_path)
    code, _, err = gcs("plan", "--area", sites / "site.geojson", "--out", out, "--max-hps", "1", "--threshold", "1")
    assert code == 2
    one_line(err, f"--out {out}")
    assert tree(tmp_path) == before
    assert not Path("/proc/gcs-plan").exists()


def test_out_an_existing_file_exits_2_and_keeps_it(sites):
    code, _, err = gcs("plan", "--area", sites / "site.geojson", "--out", sites / "notes.txt")
    assert code == 2
    one_line(err, "not a folder")
    assert (sites / "notes.txt").read_text() == "field notes\n"


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores permission bits (DAC override); covered by /proc above")
def test_out_under_a_read_only_parent_exits_2_without_leftovers(sites, tmp_path):  # pragma: no cover - non-root
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        code, _, err = gcs("plan", "--area", sites / "site.geojson", "--out", ro / "plan")
        assert code == 2
        one_line(err, "cannot write")
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


@pytest.mark.parametrize("where", ["file/exp", "/proc/gcs-exp"])
def test_experiment_out_where_nothing_can_be_created_fails_before_running(tmp_path, where):
    (tmp_path / "file").write_text("x")
    out = where if where.startswith("/") else tmp_path / where
    t0 = time.monotonic()
    code, _, err = gcs("experiment", "coverage", "--out", out, "--seeds", "20")
    assert code == 2
    one_line(err, f"--out {out}")
    assert time.monotonic() - t0 < 60          # 20 seeds take far longer: it failed before the runs
    assert [p.name for p in tmp_path.iterdir()] == ["file"]


def test_experiment_out_a_foreign_folder_is_refused(sites):
    before = tree(sites.parent)
    code, _, err = gcs("experiment", "convergence", "--out", sites, "--seeds", "1")
    assert code == 2
    one_line(err, "is not an earlier output of gcs experiment convergence", "--force")
    assert tree(sites.parent) == before


# --- interrupts ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("offset_s", [0.1, 0.3, 0.6, 0.9, 1.2, 1.6, 2.0])
def test_ctrl_c_at_any_moment_gives_one_line_and_a_complete_plan_or_nothing(tmp_path, offset_s):
    out = tmp_path / "plan"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "gcs", "plan", "--area", str(PAPER), "--out", str(out)],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(offset_s)
    p.send_signal(signal.SIGINT)
    stdout, err = p.communicate(timeout=300)
    assert sorted(x.name for x in tmp_path.iterdir()) in ([], ["plan"])     # no temporary left beside it
    if p.returncode == 0:                      # finished before the signal came
        assert_complete_plan(out)
        return
    if p.returncode == -signal.SIGINT and f"{os.sep}gcs{os.sep}" not in err and offset_s <= 0.3:
        # the interpreter itself was still starting (0.02 s idle, 0.1-0.2 s on a loaded machine): no line of
        # ours had run, so nothing of ours can catch it; from gcs/__init__.py's first line on, we do
        assert not out.exists()
        return
    assert p.returncode == 130, err
    line = one_line(err, "gcs: interrupted")
    if out.exists():
        assert_complete_plan(out)
        assert f"{out} was completely written" in line
    else:
        assert "nothing was written" in line


def test_ctrl_c_while_replacing_an_earlier_plan_keeps_a_complete_plan(tmp_path, earlier_plan):
    out = tmp_path / "plan"
    shutil.copytree(earlier_plan, out)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    for offset_s in (0.4, 1.0):
        p = subprocess.Popen([sys.executable, "-m", "gcs", "plan", "--area", str(PAPER), "--out", str(out)],
                             env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(offset_s)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=300)
        assert p.returncode in (0, 130), err
        assert_complete_plan(out)
        assert sorted(x.name for x in tmp_path.iterdir()) == ["plan"]
        if p.returncode == 130:
            one_line(err, "gcs: interrupted")


# --- exit codes, --version, --debug --------------------------------------------------------------------------

def test_version_prints_the_version():
    code, out, err = gcs("--version")
    assert code == 0 and out.strip().startswith("gcs ") and err == ""


@pytest.mark.parametrize("tails", ["6", "7"])
def test_too_many_tails_for_the_formation_is_bad_input(tmp_path, tails):
    code, _, err = gcs("plan", "--area", PAPER, "--out", tmp_path / "plan", "--tails", tails)
    assert code == 2
    one_line(err, "gcs: error:")
    assert list(tmp_path.iterdir()) == []


def test_upload_without_connect_is_bad_input(tmp_path, earlier_plan):
    shutil.copytree(earlier_plan, tmp_path / "plan")
    code, _, err = gcs("upload", tmp_path / "plan")
    assert code == 2
    one_line(err, "--connect")


def test_a_usage_error_is_one_line_with_exit_2():
    code, _, err = gcs("plan", "--area", PAPER)
    assert code == 2
    one_line(err, "--out", "gcs plan --help")


def test_debug_adds_the_traceback_and_keeps_the_exit_code(tmp_path):
    (tmp_path / "file").write_text("x")
    code, _, err = gcs("plan", "--area", PAPER, "--out", tmp_path / "file" / "x", "--debug")
    assert code == 2
    assert "Traceback" in err and err.splitlines()[-1].startswith("gcs: error: --out")


def test_an_unexpected_exception_is_one_line_and_exit_1(tmp_path):
    """A bug of ours (here: a site path that is a folder makes the reader fail oddly) never shows a traceback."""
    code, _, err = gcs("site", tmp_path)
    assert code in (1, 2)
    one_line(err, "gcs: ")


def test_ctrl_c_during_the_final_renames_says_the_plan_is_complete(tmp_path, monkeypatch, capsys):
    from gcs.cli import main
    out = tmp_path / "plan"
    real_replace = os.replace

    def replace_then_ctrl_c(a, b):
        if str(b) == str(out):
            os.kill(os.getpid(), signal.SIGINT)
        real_replace(a, b)
    monkeypatch.setattr(os, "replace", replace_then_ctrl_c)
    assert main(["plan", "--area", str(PAPER), "--out", str(out)]) == 130
    monkeypatch.undo()
    captured = capsys.readouterr()
    one_line(captured.err, f"{out} was completely written")
    assert captured.out == ""                  # no summary after the interrupt
    assert_complete_plan(out)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["plan"]
