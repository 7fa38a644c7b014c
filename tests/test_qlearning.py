"""QLUTP (Algorithm 2): ε schedules, shaping potential, optimal paths on a maze, rollout check, seeds."""

from __future__ import annotations

import csv
import dataclasses
from collections import deque

import numpy as np
import pytest

from gcs.config import TrajectoryConfig
from gcs.errors import ConfigError, UnreachableError
from gcs.grid import Grid
from gcs.trajectory.qlearning import epsilon_schedule, potential, train_leg

CFG = TrajectoryConfig()


def make_grid(blocked, cell_m: float = 20.0) -> Grid:
    blocked = np.asarray(blocked, dtype=bool)
    z = 120.0 + cell_m * np.arange(blocked.shape[2])
    top = np.where(blocked.any(axis=2), np.inf, -np.inf)
    return Grid(0.0, 0.0, cell_m, z, top, blocked)


def maze() -> Grid:
    """12 × 12 × 2: serpentine walls in layer 0, a roof over most of layer 1 (a few skylights)."""
    b = np.zeros((12, 12, 2), dtype=bool)
    for x in (2, 5, 8):
        b[x, :, 0] = True
    b[2, 11, 0] = b[5, 0, 0] = b[8, 11, 0] = False      # gaps at alternating ends
    b[:, :, 1] = True
    b[0:4, 3:5, 1] = False                              # a shortcut over the first wall
    b[3, 4, 0] = True                                   # ... that ends in a niche
    return make_grid(b)


def bfs_steps(grid: Grid, start, goal) -> int:
    """Reference 6-connected BFS, written independently of the package."""
    free = grid.free
    seen = {tuple(start): 0}
    q = deque([tuple(start)])
    while q:
        c = q.popleft()
        if c == tuple(goal):
            return seen[c]
        for d in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)):
            n = (c[0] + d[0], c[1] + d[1], c[2] + d[2])
            if all(0 <= n[k] < free.shape[k] for k in range(3)) and free[n] and n not in seen:
                seen[n] = seen[c] + 1
                q.append(n)
    return -1


def assert_valid_path(grid: Grid, path, start, goal):
    path = np.asarray(path)
    assert tuple(path[0]) == tuple(start) and tuple(path[-1]) == tuple(goal)
    assert np.all(np.abs(np.diff(path, axis=0)).sum(axis=1) == 1), "every step moves to a face neighbour"
    assert not grid.blocked[tuple(path.T)].any(), "the path never enters a blocked cube"


def test_epsilon_schedules():
    assert np.allclose(epsilon_schedule("qlearning", CFG), 0.1) and len(epsilon_schedule("qlearning", CFG)) == 40
    eps = epsilon_schedule("qlutp", CFG)
    assert eps[:3] == pytest.approx([0.5, 0.45, 0.405])
    assert np.all(np.diff(eps) <= 0) and eps[-1] == pytest.approx(0.01)     # floor ε_min reached
    assert np.all(epsilon_schedule("qlutp*", CFG) == 0.0)
    assert np.all(epsilon_schedule("qlutp-oracle", CFG) == 0.0)
    star = epsilon_schedule("qlutp*", dataclasses.replace(CFG, star_epsilon=0.2), 3)
    assert star == pytest.approx([0.2, 0.18, 0.162])
    with pytest.raises(ConfigError, match="method"):
        epsilon_schedule("sarsa", CFG)


def test_potential_is_the_value_of_a_straight_run():
    g = 0.9
    phi = potential(np.array([0, 1, 2, 3]), g, 20.0)
    assert phi == pytest.approx([0.0, 100.0, -2 + g * 100, -2 - 2 * g + g * g * 100])
    assert potential(np.array([0, 1, 4]), 1.0, 20.0) == pytest.approx([0.0, 100.0, 94.0])


def test_qlutp_star_learns_the_bfs_optimum_of_a_maze_it_first_wanders_in():
    grid = maze()
    for start, goal in [((0, 0, 0), (11, 0, 0)), ((0, 11, 0), (10, 5, 0)), ((1, 3, 1), (7, 7, 0))]:
        res = train_leg(grid, start, goal, CFG, "qlutp*", seed=0)
        assert res.reached and not res.collided
        assert res.optimal_steps == bfs_steps(grid, start, goal) > 0
        assert res.steps == res.optimal_steps and res.excess_steps == 0
        assert res.steps_per_episode[0] > res.optimal_steps      # it did not know the walls
        assert res.steps_per_episode[-1] == res.optimal_steps
        assert 1 < res.first_optimal_episode <= CFG.episodes
        assert_valid_path(grid, res.path, start, goal)


def serpentine() -> Grid:
    """23 × 16 × 2: seven walls with gaps at alternating ends (127 steps end to end), a dead-end skylight."""
    b = np.zeros((23, 16, 2), dtype=bool)
    for n, x in enumerate(range(2, 22, 3)):
        b[x, :, 0] = True
        b[x, 15 if n % 2 == 0 else 0, 0] = False
    b[:, :, 1] = True
    b[0:2, 5:8, 1] = False
    return make_grid(b)


def test_qlutp_star_is_optimal_beyond_the_reach_of_gamma_0_6():
    grid, start, goal = serpentine(), (0, 0, 0), (22, 15, 0)
    assert bfs_steps(grid, start, goal) == 127
    res = train_leg(grid, start, goal, CFG, "qlutp*", seed=0)
    assert res.reached and res.steps == 127
    assert res.steps_per_episode[0] > 127
    assert_valid_path(grid, res.path, start, goal)
    # the same learner with the paper's γ: the advantage 0.6^d drowns in float64 rounding
    short = train_leg(grid, start, goal, dataclasses.replace(CFG, star_gamma=0.6), "qlutp*", seed=0)
    assert not short.reached
    # and the paper's own settings do not learn it in 40 episodes
    for method in ("qlearning", "qlutp"):
        assert not train_leg(grid, start, goal, CFG, method, seed=0).reached


def test_on_the_u_trap_qlutp_star_first_falls_in_then_flies_the_optimum():
    from gcs.experiments.trap import trap_scenario

    scn = trap_scenario()
    for start, goal in scn.legs:
        optimum = bfs_steps(scn.grid, start, goal)
        res = train_leg(scn.grid, start, goal, CFG, "qlutp*", seed=0)
        assert res.steps_per_episode[0] > optimum                 # it ran into the pocket
        assert res.steps_per_episode[-1] == optimum               # ... and learnt its way round
        assert res.reached and res.steps == optimum
        assert_valid_path(scn.grid, res.path, start, goal)
        # handed the exact distance field, the oracle ablation is optimal from its first episode
        oracle = train_leg(scn.grid, start, goal, CFG, "qlutp-oracle", seed=0)
        assert oracle.first_optimal_episode == 1


def test_qlutp_star_learns_nothing_from_cubes_it_never_touched():
    """Block every free cube the learner never stood on nor bumped into: its record is unchanged.

    A learner handed a distance field, an exact path or a free-cube mask would see the change."""
    from gcs.experiments.trap import trap_scenario

    scn = trap_scenario()
    (start, goal), grid = scn.legs[0], scn.grid
    res = train_leg(grid, start, goal, CFG, "qlutp*", seed=0)
    touched = np.zeros(grid.blocked.size, dtype=bool)
    touched[res.experienced] = True
    blocked = grid.blocked.ravel() | ~touched
    assert blocked.sum() > grid.blocked.sum() + 100           # many cubes change ...
    other = make_grid(blocked.reshape(grid.shape))
    assert bfs_steps(other, start, goal) == res.optimal_steps  # ... but the optimum survives (it was flown)
    again = train_leg(other, start, goal, CFG, "qlutp*", seed=0)
    assert np.array_equal(again.steps_per_episode, res.steps_per_episode)
    assert np.array_equal(again.path, res.path) and again.updates == res.updates
    oracle_a = train_leg(grid, start, goal, CFG, "qlutp-oracle", seed=0)
    oracle_b = train_leg(other, start, goal, CFG, "qlutp-oracle", seed=0)
    assert oracle_a.updates != oracle_b.updates                 # the oracle does see the map


def test_rollout_check_flags_a_policy_that_does_not_reach():
    grid = maze()
    cfg = dataclasses.replace(CFG, episodes=1, max_episode_steps=3)
    for method in ("qlearning", "qlutp"):
        res = train_leg(grid, (11, 0, 0), (0, 0, 0), cfg, method, seed=1)
        assert not res.reached and res.excess_steps is None
        assert tuple(res.path[0]) == (11, 0, 0) and tuple(res.path[-1]) != (0, 0, 0)
        assert res.steps_per_episode.tolist() == [3]


def test_paper_settings_learn_a_short_open_leg():
    grid = make_grid(np.zeros((6, 6, 1), dtype=bool))
    res = train_leg(grid, (0, 0, 0), (3, 2, 0), dataclasses.replace(CFG, episodes=300), "qlutp", seed=2)
    assert res.reached and res.steps == 5
    # Q-learning without planning does exactly one update per step
    assert res.updates == int(res.steps_per_episode.sum())


def test_same_seed_same_result_and_seed_matters():
    grid = maze()
    cfg = dataclasses.replace(CFG, episodes=5)
    a = train_leg(grid, (0, 0, 0), (11, 11, 0), cfg, "qlearning", seed=4)
    b = train_leg(grid, (0, 0, 0), (11, 11, 0), cfg, "qlearning", seed=4)
    c = train_leg(grid, (0, 0, 0), (11, 11, 0), cfg, "qlearning", seed=5)
    assert np.array_equal(a.steps_per_episode, b.steps_per_episode) and np.array_equal(a.path, b.path)
    assert a.updates == b.updates
    assert not np.array_equal(a.steps_per_episode, c.steps_per_episode)


def test_progress_and_recorded_trace():
    calls = []
    cfg = dataclasses.replace(CFG, episodes=4)
    res = train_leg(maze(), (0, 0, 0), (4, 4, 0), cfg, "qlutp", seed=0, record_steps=True,
                    progress=lambda done, total: calls.append((done, total)))
    assert calls == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert len(res.trace) == res.steps_per_episode.sum() and res.trace[0] == 0
    assert not res.path.flags.writeable


def test_unreachable_hp_and_bad_method_are_reported():
    b = np.zeros((5, 5, 1), dtype=bool)
    b[3, :, 0] = True
    with pytest.raises(UnreachableError, match="cannot be reached"):
        train_leg(make_grid(b), (0, 0, 0), (4, 4, 0), CFG, "qlutp*", seed=0)
    with pytest.raises(ConfigError, match="method"):
        train_leg(make_grid(b), (0, 0, 0), (1, 1, 0), CFG, "dqn", seed=0)


def test_leg_to_the_same_cube_is_trivial():
    res = train_leg(maze(), (0, 0, 0), (0, 0, 0), CFG, "qlutp*", seed=0)
    assert res.reached and res.steps == 0 and res.episodes == 0


def test_convergence_experiment_writes_csv_and_png(tmp_path):
    import argparse

    from gcs.experiments import convergence

    parser = argparse.ArgumentParser()
    convergence.add_parser(parser.add_subparsers())
    args = parser.parse_args(["convergence", "--out", str(tmp_path), "--seeds", "1", "--episodes", "2",
                              "--quiet"])
    assert args.func(args) == 0
    with open(tmp_path / "convergence.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["method", "seed", "leg", "episode", "steps"]
    assert {r[0] for r in rows[1:]} == {"exact", "qlearning", "qlutp", "qlutp*"}
    assert len(rows) == 1 + 7 + 3 * 7 * 2 and all(int(r[4]) > 0 for r in rows[1:])
    exact = {int(r[2]): int(r[4]) for r in rows[1:] if r[0] == "exact"}
    assert sorted(exact) == list(range(7)) and all(r[3] == "0" for r in rows[1:] if r[0] == "exact")
    assert {r[3] for r in rows[1:] if r[0] != "exact"} == {"1", "2"}
    # no learnt episode is shorter than the optimum it is checked against
    assert all(int(r[4]) >= exact[int(r[2])] for r in rows[1:] if r[0] != "exact")
    assert (tmp_path / "convergence.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["convergence.csv", "convergence.png"]
