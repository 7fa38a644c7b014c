"""Atomic output: a failure leaves nothing half-written and keeps the previous output."""

import pytest

from gcs.errors import InputError
from gcs.output import atomic_directory, write_atomic


def test_write_atomic_replaces_the_file_and_leaves_no_temporary(tmp_path):
    p = tmp_path / "a.txt"
    write_atomic(p, "one")
    write_atomic(p, "two")
    assert p.read_text() == "two"
    assert [x.name for x in tmp_path.iterdir()] == ["a.txt"]


def test_failed_directory_write_keeps_the_previous_output(tmp_path):
    out = tmp_path / "plan"
    with atomic_directory(out) as d:
        (d / "uav1.waypoints").write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_directory(out) as d:
            (d / "uav1.waypoints").write_text("new, half")
            raise RuntimeError("planner failed")
    assert (out / "uav1.waypoints").read_text() == "old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["plan"]


def test_failed_first_write_leaves_no_directory(tmp_path):
    with pytest.raises(RuntimeError):
        with atomic_directory(tmp_path / "plan") as d:
            (d / "x").write_text("x")
            raise RuntimeError
    assert list(tmp_path.iterdir()) == []


def test_output_over_a_file_is_refused(tmp_path):
    f = tmp_path / "plan"
    f.write_text("not a dir")
    with pytest.raises(InputError, match="not a directory"):
        with atomic_directory(f):
            pass
