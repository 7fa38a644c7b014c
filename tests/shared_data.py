"""The tests that read ../shared/data (real mission files, source buildings).

Outside that layout (a fresh clone alone) they skip. Under ``CI=true`` they never skip: CI has the
folder, so a missing one is a failure there, not a silent skip (issue 10).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


def in_ci() -> bool:
    return os.environ.get("CI", "").lower() == "true"


def needs_shared(path: Path):
    """Skip unless ``path`` exists — except under CI=true, where the test runs and fails if it is missing."""
    return pytest.mark.skipif(not path.exists() and not in_ci(),
                              reason=f"{path} absent (outside the ../shared/data layout; never skipped under CI=true)")
