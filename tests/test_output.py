"""Atomic output: a failure leaves nothing half-written, keeps the previous output, never replaces a foreign folder."""

import json
import os
import stat

import pytest

from gcs.errors import InputError
from gcs.output import reserve_dir, write_atomic


def _plan_marker(d):
    (d / "manifest.json").write_text(json.dumps({"format": "gcs-plan/1"}))


def test_write_atomic_replaces_the_file_and_leaves_no_temporary(tmp_path):
    p = tmp_path / "a.txt"
    write_atomic(p, "one")
    write_atomic(p, "two")
    assert p.read_text() == "two"
    assert [x.name for x in tmp_path.iterdir()] == ["a.txt"]
    assert stat.S_IMODE(p.stat().st_mode) == 0o644


def test_failed_directory_write_keeps_the_previous_plan(tmp_path):
    out = tmp_path / "plan"
    with reserve_dir(out) as d:
        _plan_marker(d)
        (d / "uav1.waypoints").write_text("old")
    with pytest.raises(RuntimeError):
        with reserve_dir(out) as d:
            (d / "uav1.waypoints").write_text("new, half")
            raise RuntimeError("planner failed")
    assert (out / "uav1.waypoints").read_text() == "old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["plan"]


def test_an_earlier_plan_is_replaced_and_nothing_is_left_beside_it(tmp_path):
    out = tmp_path / "plan"
    for text in ("old", "new"):
        with reserve_dir(out) as d:
            _plan_marker(d)
            (d / "uav1.waypoints").write_text(text)
    assert (out / "uav1.waypoints").read_text() == "new"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["plan"]


def test_failed_first_write_leaves_no_directory_and_no_created_parents(tmp_path):
    with pytest.raises(RuntimeError):
        with reserve_dir(tmp_path / "a" / "b" / "plan") as d:
            (d / "x").write_text("x")
            raise RuntimeError
    assert list(tmp_path.iterdir()) == []


def test_missing_parents_are_created_and_modes_are_0755_and_0644(tmp_path):
    out = tmp_path / "a" / "b" / "plan"
    with reserve_dir(out) as d:
        (d / "sub").mkdir()
        (d / "x").write_text("x")
        os.chmod(d / "x", 0o600)
    for p in (tmp_path / "a", tmp_path / "a" / "b", out, out / "sub"):
        assert stat.S_IMODE(p.stat().st_mode) == 0o755, p
    assert stat.S_IMODE((out / "x").stat().st_mode) == 0o644


def test_output_over_a_file_is_refused(tmp_path):
    f = tmp_path / "plan"
    f.write_text("not a dir")
    with pytest.raises(InputError, match="not a folder"):
        reserve_dir(f)
    assert f.read_text() == "not a dir"


def test_a_foreign_folder_is_refused_without_force_and_replaced_with_it(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    with pytest.raises(InputError, match="not an earlier gcs plan.*--force"):
        reserve_dir(out)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["mine"]
    assert (out / "notes.txt").read_text() == "keep me"
    with reserve_dir(out, force=True) as d:
        assert (out / "notes.txt").read_text() == "keep me"       # still there while the new one is written
        _plan_marker(d)
    assert sorted(x.name for x in out.iterdir()) == ["manifest.json"]
    assert sorted(x.name for x in tmp_path.iterdir()) == ["mine"]


def test_an_empty_folder_may_be_used(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    with reserve_dir(out) as d:
        _plan_marker(d)
    assert (out / "manifest.json").exists()


def test_the_current_folder_and_its_parents_are_refused(tmp_path, monkeypatch):
    (tmp_path / "here").mkdir()
    monkeypatch.chdir(tmp_path / "here")
    for out in (".", "..", str(tmp_path)):
        with pytest.raises(InputError, match="current folder"):
            reserve_dir(out)
    assert [x.name for x in tmp_path.iterdir()] == ["here"]
    assert list((tmp_path / "here").iterdir()) == []


def test_a_folder_holding_the_input_is_refused_even_with_force(tmp_path):
    site = tmp_path / "sites" / "site.geojson"
    site.parent.mkdir()
    site.write_text("{}")
    with pytest.raises(InputError, match="holds the input"):
        reserve_dir(tmp_path / "sites", force=True, inputs=[site])
    assert site.read_text() == "{}"


def test_a_plan_may_be_replaced_from_its_own_site_copy(tmp_path):
    out = tmp_path / "plan"
    with reserve_dir(out) as d:
        _plan_marker(d)
        (d / "site.geojson").write_text("{}")
    with reserve_dir(out, inputs=[out / "site.geojson"]) as d:
        _plan_marker(d)
    assert (out / "manifest.json").exists()


def test_a_path_under_a_file_is_refused_before_anything_is_created(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="is a file"):
        reserve_dir(tmp_path / "file" / "sub" / "plan")
    assert [x.name for x in tmp_path.iterdir()] == ["file"]


def test_an_interrupt_during_the_swap_is_held_until_the_new_folder_is_in_place(tmp_path, monkeypatch):
    import signal

    from gcs.interrupts import COMPLETED
    out = tmp_path / "plan"
    with reserve_dir(out) as d:
        _plan_marker(d)
        (d / "uav1.waypoints").write_text("old")
    real_replace = os.replace

    # a test runner started in the background of a non-interactive shell inherits SIGINT ignored:
    # give this process Python's own handler, as an interactive terminal would
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)

    def replace_then_ctrl_c(a, b):
        os.kill(os.getpid(), signal.SIGINT)          # Ctrl-C between the two renames
        real_replace(a, b)
    monkeypatch.setattr(os, "replace", replace_then_ctrl_c)
    try:
        with pytest.raises(KeyboardInterrupt):
            with reserve_dir(out) as d:
                _plan_marker(d)
                (d / "uav1.waypoints").write_text("new")
    finally:
        signal.signal(signal.SIGINT, previous)
    monkeypatch.undo()
    assert (out / "uav1.waypoints").read_text() == "new"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["plan"]
    assert COMPLETED[-1] == str(out)


def test_an_interrupt_inside_a_finaliser_is_raised_again_not_printed(capfd):
    """Ctrl-C landing in a library's ``__del__`` (llvmlite's, in CI) must not print "Exception ignored"."""
    import signal
    import sys
    import time

    from gcs.interrupts import on_sigint, unraisable_hook

    class Finalised:
        def __del__(self):
            raise KeyboardInterrupt     # what on_sigint does when the signal lands here

    previous, previous_hook = signal.signal(signal.SIGINT, on_sigint), sys.unraisablehook
    sys.unraisablehook = unraisable_hook
    try:
        with pytest.raises(KeyboardInterrupt):
            obj = Finalised()
            del obj
            time.sleep(5)              # the re-delivered signal is raised here, in ordinary code
    finally:
        sys.unraisablehook = previous_hook
        signal.signal(signal.SIGINT, previous)
    assert "Exception ignored" not in capfd.readouterr().err
