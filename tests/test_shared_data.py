"""CI runs the shared-data tests: under CI=true a missing ../shared/data is a failure, never a skip."""

from pathlib import Path

import shared_data

MISSING = Path("/nonexistent/shared/data")


def _skips(mark) -> bool:
    return bool(mark.mark.args[0])


def test_outside_ci_a_missing_shared_folder_skips(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    assert _skips(shared_data.needs_shared(MISSING))


def test_under_ci_a_missing_shared_folder_is_not_skipped(monkeypatch):
    monkeypatch.setenv("CI", "true")
    assert not _skips(shared_data.needs_shared(MISSING))


def test_a_present_shared_folder_never_skips(monkeypatch, tmp_path):
    monkeypatch.delenv("CI", raising=False)
    assert not _skips(shared_data.needs_shared(tmp_path))


def test_the_examples_and_benches_name_no_machine_specific_path():
    root = Path(__file__).resolve().parents[1]
    for p in [*root.glob("examples/*.py"), *root.glob("bench/*.py"), *root.glob("tests/*.py")]:
        if p.name != "test_shared_data.py":
            assert "/work/" not in p.read_text(encoding="utf-8"), p
