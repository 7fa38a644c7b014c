"""Paper scenarios that once broke the planner: each now gives a plan that passes the independent review.

Seeds 6, 9, 10 and 11 used to fail: a tail's shifted track fell into a cube the head's grid had not
dilated enough (the grid's quantisation), or off the true grid's edge, and seed 7 picked an HP in a
pocket the head could not reach.
"""

import contextlib
import io

import pytest

from gcs.cli import main
from gcs.review import review_plan


@pytest.mark.parametrize("seed", [6, 7, 9, 10, 11])
def test_paper_scenario_plans_and_passes_review(tmp_path, seed):
    site = tmp_path / "site.geojson"
    assert main(["scenario", "paper", "--seed", str(seed), "--users", str(30 + 2 * seed), "--out", str(site),
                 "--quiet"]) == 0
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(["plan", "--quiet", "--area", str(site), "--out", str(tmp_path / "plan")])
    assert rc == 0, err.getvalue()
    review = review_plan(tmp_path / "plan")
    assert review.passed, sorted(review.failed)
