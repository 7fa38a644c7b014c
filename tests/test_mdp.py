"""The trajectory MDP (Section III.B): rewards of eq. (14), collisions, bounds, Gymnasium contract."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gcs.errors import PlanningError, UnreachableError
from gcs.grid import Grid
from gcs.trajectory.mdp import ACTIONS, LegEnv, cell_of, flat_index, rewards, transition_table

PX, MX, PY, MY, PZ, MZ = range(6)


def make_grid(blocked, cell_m: float = 20.0) -> Grid:
    blocked = np.asarray(blocked, dtype=bool)
    nz = blocked.shape[2]
    z = 120.0 + cell_m * np.arange(nz)
    top = np.where(blocked.any(axis=2), np.inf, -np.inf)
    return Grid(0.0, 0.0, cell_m, z, top, blocked)


def corridor() -> Grid:
    """5 × 3 × 2 grid, cube (2, 1, 0) blocked."""
    b = np.zeros((5, 3, 2), dtype=bool)
    b[2, 1, 0] = True
    return make_grid(b)


def test_rewards_follow_eq14_for_cell_size():
    r = rewards(20.0)
    assert (r.step, r.goal, r.collision) == (-2.0, 100.0, -102.0)
    assert rewards(10.0).step == pytest.approx(-1.0)


def test_plain_step_moves_one_cube_and_costs_point_one_cell():
    env = LegEnv(corridor(), (0, 0, 0), (4, 2, 1))
    obs, info = env.reset()
    obs, reward, term, trunc, info = env.step(PX)
    assert info["cell"] == (1, 0, 0) and obs == flat_index((5, 3, 2), (1, 0, 0))
    assert reward == -2.0 and not term and not trunc and not info["collided"]


def test_collision_keeps_the_agent_in_place_with_penalty():
    env = LegEnv(corridor(), (1, 1, 0), (4, 2, 1))
    obs0, _ = env.reset()
    obs, reward, term, trunc, info = env.step(PX)   # (2, 1, 0) is blocked
    assert obs == obs0 and info["cell"] == (1, 1, 0) and info["collided"]
    assert reward == -102.0 and not term and not trunc


@pytest.mark.parametrize("action", [MX, MY, MZ])
def test_leaving_the_grid_counts_as_a_collision(action):
    env = LegEnv(corridor(), (0, 0, 0), (4, 2, 1))
    obs0, _ = env.reset()
    obs, reward, term, _, info = env.step(action)
    assert obs == obs0 and info["collided"] and reward == -102.0 and not term


def test_reaching_the_hp_terminates_with_plus_100():
    env = LegEnv(corridor(), (4, 2, 0), (4, 2, 1))
    env.reset()
    obs, reward, term, trunc, info = env.step(PZ)
    assert term and not trunc and reward == 100.0 and info["cell"] == (4, 2, 1)


def test_step_after_terminal_or_before_reset_raises():
    env = LegEnv(corridor(), (4, 2, 0), (4, 2, 1))
    with pytest.raises(PlanningError, match="reset"):
        env.step(PZ)
    env.reset()
    env.step(PZ)
    with pytest.raises(PlanningError, match="reset"):
        env.step(MZ)
    obs, _ = env.reset()            # a new episode may start
    assert env.step(PZ)[2]


def test_truncation_after_max_steps():
    env = LegEnv(corridor(), (0, 0, 0), (4, 2, 1), max_steps=3)
    env.reset()
    flags = [env.step(MX)[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]
    with pytest.raises(PlanningError):
        env.step(MX)


@pytest.mark.parametrize("bad", [6, -1, 1.5, "x", None])
def test_invalid_action_is_refused(bad):
    env = LegEnv(corridor(), (0, 0, 0), (4, 2, 1))
    env.reset()
    with pytest.raises(PlanningError, match="action"):
        env.step(bad)


def test_start_or_goal_inside_an_obstacle_or_outside_is_refused():
    with pytest.raises(UnreachableError, match="obstacle"):
        LegEnv(corridor(), (2, 1, 0), (4, 2, 1))
    with pytest.raises(UnreachableError, match="outside"):
        LegEnv(corridor(), (0, 0, 0), (5, 0, 0))
    with pytest.raises(PlanningError, match="same cube"):
        LegEnv(corridor(), (0, 0, 0), (0, 0, 0))


def test_reset_contract_and_options_start():
    env = LegEnv(corridor(), (0, 0, 0), (4, 2, 1))
    obs, info = env.reset(seed=3)
    assert isinstance(obs, int) and 0 <= obs < env.n_states and isinstance(info, dict)
    assert info["cell"] == (0, 0, 0)
    obs2, info2 = env.reset(options={"start": (3, 2, 1)})
    assert info2["cell"] == (3, 2, 1) and obs2 == flat_index(env.shape, (3, 2, 1))
    with pytest.raises(UnreachableError):
        env.reset(options={"start": (2, 1, 0)})


def _rollout(env: LegEnv, seed: int, actions) -> list:
    out = [env.reset(seed=seed)]
    for a in actions:
        step = env.step(a)
        out.append(step)
        if step[2] or step[3]:
            out.append(env.reset(seed=seed))
    return out


def test_same_seed_and_actions_give_the_same_trajectory():
    """In the spirit of gymnasium's check_env determinism check."""
    actions = np.random.default_rng(7).integers(0, 6, size=300).tolist()
    a = _rollout(LegEnv(corridor(), (0, 0, 0), (4, 2, 1), max_steps=40), 11, actions)
    b = _rollout(LegEnv(corridor(), (0, 0, 0), (4, 2, 1), max_steps=40), 11, actions)
    assert a == b
    env = LegEnv(corridor(), (0, 0, 0), (4, 2, 1))
    env.reset(seed=5)
    x = env.np_random.random(3)
    env.reset(seed=5)
    assert np.array_equal(x, env.np_random.random(3))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.tuples(st.integers(1, 5), st.integers(1, 5), st.integers(1, 3)))
def test_transition_table_matches_the_geometry(seed, shape):
    rng = np.random.default_rng(seed)
    blocked = rng.random(shape) < 0.3
    table = transition_table(blocked)
    for s in range(blocked.size):
        c = cell_of(shape, s)
        for a, d in enumerate(ACTIONS):
            t = c + d
            inside = all(0 <= t[q] < shape[q] for q in range(3))
            ok = (not blocked[tuple(c)]) and inside and not blocked[tuple(t)]
            assert table[s, a] == (flat_index(shape, t) if ok else -1)
