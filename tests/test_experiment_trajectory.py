"""``gcs experiment trajectory``: the paper's Fig. 5 (tour length of four planners per HP set)."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from gcs.cli import main
from gcs.config import TrajectoryConfig
from gcs.experiments import trajectory as tr
from gcs.grid import Grid


@pytest.fixture(scope="module")
def one_seed(tmp_path_factory):
    out = tmp_path_factory.mktemp("traj")
    assert main(["experiment", "trajectory", "--out", str(out), "--seeds", "1", "--hps-sets", "4", "--quiet"]) == 0
    return out


def _rows(out):
    return list(csv.DictReader((out / "trajectory.csv").read_text().splitlines()))


def test_csv_has_exactly_the_contract_columns_and_the_four_methods(one_seed):
    text = (one_seed / "trajectory.csv").read_text()
    assert text.splitlines()[0] == "method,hps,seed,steps,length_m,reached"
    rows = _rows(one_seed)
    assert [r["method"] for r in rows] == ["qlearning", "qlutp", "qlutp*", "exact"]
    assert {(r["hps"], r["seed"]) for r in rows} == {("4", "0")}
    assert {r["reached"] for r in rows} <= {"true", "false"}
    for r in rows:
        assert int(r["steps"]) >= 0 and float(r["length_m"]) >= 0.0


def test_exact_is_a_lower_bound_and_qlutp_star_matches_it(one_seed):
    rows = {r["method"]: r for r in _rows(one_seed)}
    exact = int(rows["exact"]["steps"])
    assert rows["exact"]["reached"] == "true"
    for method, r in rows.items():
        if r["reached"] == "true":
            assert int(r["steps"]) >= exact, method
    assert rows["qlutp*"]["reached"] == "true"
    assert int(rows["qlutp*"]["steps"]) == exact


def test_smoothing_never_lengthens_a_tour_beyond_its_grid_path(one_seed):
    for r in _rows(one_seed):
        if r["reached"] == "true":
            assert float(r["length_m"]) <= int(r["steps"]) * 20.0 + 1e-6


def test_png_is_written_and_no_temporary_file_is_left(one_seed):
    assert (one_seed / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in one_seed.iterdir()) == ["trajectory.csv", "trajectory.png"]


def test_every_method_flies_the_same_hps_in_the_same_order():
    a, b = tr.paper_tour(0, 4), tr.paper_tour(0, 4)
    assert a.order == b.order and np.array_equal(a.nodes, b.nodes)
    assert a.order[0] == 0 and sorted(a.order) == list(range(5))
    assert a.grid.shape[2] == 4 and a.nodes[0][2] == a.grid.layer_of(tr.HP_ALT_M)
    assert np.all(a.nodes[1:, 2] == a.grid.layer_of(tr.HP_ALT_M))


def test_same_seed_gives_byte_identical_csv(one_seed, tmp_path):
    results, skipped = tr.trajectory_rows(1, (4,))
    assert skipped == []
    tr.write_csv(tmp_path / "again.csv", results)
    assert (tmp_path / "again.csv").read_bytes() == (one_seed / "trajectory.csv").read_bytes()


def _corridor_grid() -> Grid:
    """A 12 × 3 × 1 corridor of free cubes with a wall across, open on the north side only."""
    blocked = np.zeros((12, 3, 1), dtype=bool)
    blocked[6, :2, 0] = True
    top = np.where(blocked[:, :, 0], np.inf, -np.inf)
    for a in (blocked, top):
        a.flags.writeable = False
    return Grid(x0=0.0, y0=0.0, cell_m=20.0, z_m=np.array([150.0]), top_m=top, blocked=blocked)


def test_a_leg_not_learnt_marks_the_tour_not_reached_without_fallback():
    grid = _corridor_grid()
    problem = tr.TourProblem(seed=3, grid=grid, nodes=np.array([[0, 0, 0], [11, 0, 0]]), order=(0, 1))
    cfg = TrajectoryConfig(episodes=1, max_episode_steps=3)
    res = tr.plan_tour(problem, "qlearning", cfg)
    exact = tr.plan_tour(problem, "exact", cfg)
    assert exact.reached and exact.steps == 2 * (11 + 2 + 2)   # up round the wall, down, and back
    assert not res.reached and res.legs == 2 and res.legs_reached < 2
    assert res.row()[-1] == "false"
    star = tr.plan_tour(problem, "qlutp*", TrajectoryConfig(episodes=1))
    assert star.reached and star.steps == exact.steps


def test_summary_counts_reached_tours_and_averages_only_those():
    rs = [tr.TourResult("qlutp", 4, 0, 10, 200.0, False, 5, 1), tr.TourResult("qlutp", 4, 1, 30, 500.0, True, 5, 5),
          tr.TourResult("exact", 4, 0, 20, 300.0, True, 5, 5), tr.TourResult("exact", 4, 1, 30, 500.0, True, 5, 5)]
    by = {s.method: s for s in tr.summarise(rs)}
    assert (by["qlutp"].reached, by["qlutp"].tours, by["qlutp"].mean_steps) == (1, 2, 30.0)
    assert (by["qlutp"].legs_reached, by["qlutp"].legs) == (6, 10)
    assert by["exact"].mean_length_m == 400.0
    assert "qlutp" in tr.format_summary(tr.summarise(rs))


def test_bad_arguments_exit_with_one_error_line(tmp_path, capsys):
    assert main(["experiment", "trajectory", "--out", str(tmp_path / "x"), "--seeds", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("gcs: error: --seeds 0")
    assert not (tmp_path / "x").exists()
    with pytest.raises(SystemExit):
        main(["experiment", "trajectory", "--out", str(tmp_path / "x"), "--hps-sets", "4,x"])
