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


def test_an_hp_that_no_sortie_within_the_usable_endurance_can_serve_is_refused(tmp_path, capsys):
    short = tmp_path / "short.toml"   # longer flights are split into sorties (test_plan_sorties.py)
    short.write_text('description = "a small quad"\nendurance_s = 120.0\nreserve_fraction = 0.25\n')
    out = tmp_path / "plan"
    assert main(["plan", "--quiet", "--area", "examples/paper_site.geojson", "--template", str(short),
                 "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "alone takes" in err and "more than the usable endurance 1.5 min" in err and err.count("\n") == 1
    assert not out.exists()


def test_a_plan_whose_stacked_levels_meet_on_a_level_change_is_flown_on_one_level_and_passes_review(
        tmp_path, monkeypatch):
    """Scenario 1 with a vee of 3 tails: the head's grid track changes level, which brings two stacked
    paths together, so the plan falls back to one cruise level and first tries the same HPs there
    (gcs.plan._same_hps_one_level: that path once died with a NameError, seen by bench/sweep_plans.py)."""
    import gcs.plan
    calls = []
    real = gcs.plan._same_hps_one_level
    monkeypatch.setattr(gcs.plan, "_same_hps_one_level", lambda *a, **k: calls.append(1) or real(*a, **k))
    site = tmp_path / "site.geojson"
    assert main(["scenario", "paper", "--seed", "1", "--users", "40", "--out", str(site), "--quiet"]) == 0
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(["plan", "--quiet", "--area", str(site), "--out", str(tmp_path / "plan"), "--formation", "vee",
                   "--tails", "3"])
    assert rc == 0, err.getvalue()
    assert calls, "the one-level fallback was not taken: pick another scenario for this test"
    review = review_plan(tmp_path / "plan")
    assert review.passed, sorted(review.failed)
