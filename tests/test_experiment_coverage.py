"""``gcs experiment coverage``: the paper's Fig. 3 (coverage rate vs number of HPs)."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from gcs.cli import main
from gcs.experiments import coverage as cov


@pytest.fixture(scope="module")
def one_seed(tmp_path_factory):
    out = tmp_path_factory.mktemp("cov")
    assert main(["experiment", "coverage", "--out", str(out), "--seeds", "1", "--quiet"]) == 0
    return out


def test_csv_has_exactly_the_contract_columns_and_one_row_per_run(one_seed):
    text = (one_seed / "coverage.csv").read_text()
    assert text.splitlines()[0] == "method,users,hps,seed,rate"
    rows = list(csv.DictReader(text.splitlines()))
    assert len(rows) == 3 * 5 * 10                      # methods x M x N, one seed
    assert {r["method"] for r in rows} == {"kmeans", "greedy", "exact"}
    assert {int(r["users"]) for r in rows} == {30, 35, 40, 45, 50}
    assert {int(r["hps"]) for r in rows} == set(range(1, 11))
    for r in rows:
        rate, m = float(r["rate"]), int(r["users"])
        assert 0.0 <= rate <= 1.0 and abs(rate * m - round(rate * m)) < 1e-9   # a count of GUs over M


def test_png_and_summary_are_written_and_no_temporary_file_is_left(one_seed):
    assert (one_seed / "coverage.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = list(csv.DictReader((one_seed / "summary.csv").read_text().splitlines()))
    assert tuple(summary[0]) == cov.SUMMARY_COLUMNS
    assert len(summary) == 3 * 6                        # per method: 5 M + "all"
    assert sorted(p.name for p in one_seed.iterdir()) == ["coverage.csv", "coverage.png", "coverage_flown.csv",
                                                          "coverage_flown.png", "summary.csv", "summary_flown.csv"]


def test_exact_is_an_upper_bound_and_reaches_90_percent_with_the_fewest_hps(one_seed):
    rows = list(csv.DictReader((one_seed / "coverage.csv").read_text().splitlines()))
    rate = {(r["method"], r["users"], r["hps"]): float(r["rate"]) for r in rows}
    for (method, m, n), v in rate.items():
        assert v <= rate[("exact", m, n)] + 1e-12
    summary = {(r["method"], r["users"]): r for r in
               csv.DictReader((one_seed / "summary.csv").read_text().splitlines())}
    for method in ("kmeans", "greedy"):
        assert float(summary[(method, "all")]["hps_to_90"]) >= float(summary[("exact", "all")]["hps_to_90"])
    assert summary[("exact", "all")]["exact_hps_to_90"] == summary[("exact", "all")]["hps_to_90"]


def test_same_seeds_give_byte_identical_csv(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        assert main(["experiment", "coverage", "--out", str(out), "--seeds", "1", "--methods", "kmeans", "greedy",
                     "--quiet"]) == 0
    assert (a / "coverage.csv").read_bytes() == (b / "coverage.csv").read_bytes()
    assert {line.split(",")[0] for line in (a / "coverage.csv").read_text().splitlines()[1:]} == {"kmeans", "greedy"}


def test_users_follow_the_seeded_ppp_on_the_paper_square():
    u = cov.paper_users(40, 3)
    assert u.shape == (40, 2) and (u >= 0).all() and (u <= 2000).all()
    assert np.array_equal(u, cov.paper_users(40, 3)) and not np.array_equal(u, cov.paper_users(40, 4))


def test_bad_seed_count_is_a_usage_error(tmp_path, capsys):
    assert main(["experiment", "coverage", "--out", str(tmp_path), "--seeds", "0"]) == 2
    assert "--seeds 0" in capsys.readouterr().err


def _rates(path):
    return {(r["method"], r["users"], r["hps"], r["seed"]): float(r["rate"])
            for r in csv.DictReader(path.read_text().splitlines())}


def test_the_as_flown_model_runs_the_same_instances_and_never_serves_more_than_the_paper_disc(one_seed):
    """Every tail's ground disc lies inside the 500 m disc around its HP (89 m + 411 m at most): with the
    same centroids (kmeans) or the optimum (exact), the served share can only be lower."""
    disc, flown = _rates(one_seed / "coverage.csv"), _rates(one_seed / "coverage_flown.csv")
    assert disc.keys() == flown.keys()
    for key, v in flown.items():
        if key[0] in ("kmeans", "exact"):
            assert v <= disc[key] + 1e-12, key
    assert any(v < disc[k] for k, v in flown.items())          # and the abstraction does overstate it


def test_one_coverage_model_writes_only_its_files(tmp_path):
    out = tmp_path / "disc"
    assert main(["experiment", "coverage", "--out", str(out), "--seeds", "1", "--methods", "greedy",
                 "--coverage-model", "disc", "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["coverage.csv", "coverage.png", "summary.csv"]
