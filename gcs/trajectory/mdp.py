"""The trajectory MDP of Section III.B: one leg from a start cube to a target HP.

* **States** S: the free cubes of the altitude band.  A state is observed as its
  *flat index* ``s = (i·ny + j)·nz + k`` over the whole grid (C order, the order
  of ``Grid.blocked.ravel()``); blocked cubes are never occupied.
* **Actions** A (6): ``0: +x (east)``, ``1: −x (west)``, ``2: +y (north)``,
  ``3: −y (south)``, ``4: +z (up)``, ``5: −z (down)`` — the paper's forward,
  backward, right, left, up, down.
* **Transitions** P: deterministic.  A move into a blocked cube or out of the
  grid is a collision: the agent stays where it was.
* **Reward** R, eq. (14): ``R = −0.1·Δl·(1 − H) + 100·H − 100·L_ob`` where H = 1
  when the move reaches the target HP (the episode terminates) and L_ob = 1 on a
  collision.  So a plain step costs −0.1·Δl (−2 at Δl = 20 m), reaching the HP
  gives +100 and a collision −0.1·Δl − 100 (eq. 15's H_n is printed inverted in
  the paper; we use the meaning of the text: H = 1 at the end of the leg).

:class:`LegEnv` follows Gymnasium's ``reset``/``step`` contract without
depending on gymnasium; the Q-learning kernels use the same
:func:`transition_table` and :func:`rewards`, so both see one MDP.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import PlanningError, UnreachableError
from ..grid import Grid

#: unit moves (di, dj, dk) of the 6 actions, in action-index order
ACTIONS = np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)], dtype=np.int64)
ACTION_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")
N_ACTIONS = 6
GOAL_REWARD = 100.0
COLLISION_PENALTY = 100.0
#: QLUTP*'s tie-break key of a cube = Manhattan steps to the HP · LINE_SCALE + round(1000 · distance to the
#: start–goal line, in cells), shared by qlearning.tie_keys and the kernels (_dyna.py, _dyna.c)
LINE_SCALE = 1 << 20


@dataclass(frozen=True)
class Rewards:
    """The three reward values of eq. (14) for a cube edge Δl."""

    step: float        # −0.1·Δl
    goal: float        # +100
    collision: float   # −0.1·Δl − 100


def rewards(cell_m: float) -> Rewards:
    """Reward values of eq. (14) for cube edge ``cell_m`` (Δl, metres)."""
    step = -0.1 * float(cell_m)
    return Rewards(step=step, goal=GOAL_REWARD, collision=step - COLLISION_PENALTY)


def flat_index(shape: tuple[int, int, int], cell) -> int:
    """Flat state index of cube ``cell`` = (i, j, k) in a grid of ``shape`` (C order)."""
    i, j, k = (int(c) for c in cell)
    return (i * shape[1] + j) * shape[2] + k


def cell_of(shape: tuple[int, int, int], s) -> np.ndarray:
    """Cube indices (i, j, k) of flat state index/indices ``s``; shape (..., 3) int."""
    return np.stack(np.unravel_index(np.asarray(s), shape), axis=-1).astype(np.int64)


def transition_table(blocked: np.ndarray) -> np.ndarray:
    """Deterministic transition function P as a table: (nx·ny·nz, 6) int32.

    Entry [s, a] is the flat index reached from cube s with action a, or −1 when
    the move is a collision (target blocked or outside the grid; the agent then
    stays at s).  Rows of blocked cubes are all −1.  Vectorised over the grid.
    """
    blocked = np.asarray(blocked, dtype=bool)
    shape = blocked.shape
    idx = np.arange(blocked.size, dtype=np.int64).reshape(shape)
    free = ~blocked
    table = np.full((blocked.size, N_ACTIONS), -1, dtype=np.int32)
    for a, (di, dj, dk) in enumerate(ACTIONS):
        # source slice and target slice for a shift by (di, dj, dk)
        src, dst = [], []
        for d, n in zip((di, dj, dk), shape):
            src.append(slice(max(0, -d), n - max(0, d)))
            dst.append(slice(max(0, d), n - max(0, -d)))
        src, dst = tuple(src), tuple(dst)
        ok = free[src] & free[dst]
        col = np.full(shape, -1, dtype=np.int64)
        col[src] = np.where(ok, idx[dst], -1)
        table[:, a] = col.ravel()
    return table


def check_cell(grid: Grid, cell, what: str) -> tuple[int, int, int]:
    """Validate that ``cell`` is a free cube of ``grid``; returns it as a tuple of ints."""
    try:
        c = tuple(int(v) for v in cell)
    except (TypeError, ValueError):
        raise UnreachableError(f"trajectory: {what} {cell!r} is not an (i, j, k) cube index") from None
    if len(c) != 3 or not all(0 <= v < n for v, n in zip(c, grid.shape)):
        raise UnreachableError(f"trajectory: {what} cube {c} is outside the grid of shape {grid.shape}: "
                               "give a cube inside the area and the altitude band")
    if grid.blocked[c]:
        raise UnreachableError(f"trajectory: {what} cube {c} (altitude {float(grid.z_m[c[2]]):g} m) is inside "
                               "an obstacle or no-fly zone: move it to a free cube")
    return c  # type: ignore[return-value]


class LegEnv:
    """Gymnasium-style environment of one leg (start cube → target HP cube).

    ``reset(*, seed=None, options=None) -> (obs, info)`` and
    ``step(action) -> (obs, reward, terminated, truncated, info)`` with
    ``obs`` the flat state index and ``info = {"cell": (i, j, k), "collided": bool}``.
    ``terminated`` is True on reaching the HP; ``truncated`` after ``max_steps``
    steps.  ``options={"start": (i, j, k)}`` restarts from another free cube.
    Transitions are deterministic, so ``seed`` only seeds ``np_random`` (kept for
    agents that draw from the environment's generator).
    """

    n_actions = N_ACTIONS

    def __init__(self, grid: Grid, start_cell, goal_cell, max_steps: int | None = None):
        self.grid = grid
        self.shape = grid.shape
        self.n_states = int(np.prod(self.shape))
        self.start_cell = check_cell(grid, start_cell, "start")
        self.goal_cell = check_cell(grid, goal_cell, "goal HP")
        if self.start_cell == self.goal_cell:
            raise PlanningError(f"trajectory: start and goal HP are the same cube {self.start_cell}: "
                                "a leg needs two different cubes")
        self.goal = flat_index(self.shape, self.goal_cell)
        self.max_steps = int(max_steps) if max_steps else 4 * int(grid.free.sum())
        self.table = transition_table(grid.blocked)
        self.rewards = rewards(grid.cell_m)
        self.np_random = np.random.default_rng()
        self._state: int | None = None
        self._t = 0
        self._done = True

    def _info(self, collided: bool) -> dict[str, Any]:
        return {"cell": tuple(int(v) for v in cell_of(self.shape, self._state)), "collided": collided,
                "t": self._t}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[int, dict]:
        """Start an episode at the start cube (or ``options["start"]``); returns (obs, info)."""
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        start = self.start_cell
        if options and options.get("start") is not None:
            start = check_cell(self.grid, options["start"], "reset start")
        self._state = flat_index(self.shape, start)
        self._t = 0
        self._done = self._state == self.goal
        return self._state, self._info(False)

    def step(self, action) -> tuple[int, float, bool, bool, dict]:
        """Apply one of the 6 actions; returns (obs, reward, terminated, truncated, info), eq. (14)."""
        if self._state is None or self._done:
            raise PlanningError("trajectory MDP: step() called before reset() or after the episode "
                                "terminated or was truncated: call reset() first")
        try:
            a = int(action)
        except (TypeError, ValueError):
            raise PlanningError(f"trajectory MDP: action {action!r} is not an integer in 0..5") from None
        if not 0 <= a < N_ACTIONS or a != action:
            raise PlanningError(f"trajectory MDP: action {action!r} is not an integer in 0..5")
        nxt = int(self.table[self._state, a])
        collided = nxt < 0
        self._t += 1
        if collided:
            reward = self.rewards.collision
        else:
            self._state = nxt
            reward = self.rewards.goal if nxt == self.goal else self.rewards.step
        terminated = self._state == self.goal
        truncated = (not terminated) and self._t >= self.max_steps
        self._done = terminated or truncated
        return self._state, float(reward), bool(terminated), bool(truncated), self._info(collided)
