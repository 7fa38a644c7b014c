"""QLUTP — tabular Q-learning of one leg, Algorithm 2 of the paper, and our variant QLUTP*.

Three methods share one MDP (:mod:`gcs.trajectory.mdp`) and one compiled loop
(:mod:`gcs.trajectory._kernels`); they differ only in their settings:

``"qlearning"``  Q₀ = 0, α = γ = 0.6, constant ε-greedy (eq. 22), ties at random.
``"qlutp"``      the same with the paper's ε(ep)-greedy, ε(ep) = max(ε_min, ε_start·decay^ep)
                 (the paper gives no formula; this exponential decay is ours).
``"qlutp*"``     what makes it converge within the paper's 40 episodes.  Measured on the
                 paper's scenario, 20 seeds × 7 legs (``bench/bench_qlearning.py --ablation``):
                 the defaults give 140/140 legs optimal, 20/20 seeds; changing one choice:

  * **potential-based shaping** F = γΦ(s′) − Φ(s) (Ng, Harada & Russell 1999: the
    optimal policy is unchanged), Φ(s) = V_h(s), the discounted return of a
    straight run of h(s) steps to the HP (:func:`potential`).  h = the exact
    BFS distance on the free grid (``star_potential = "bfs"``, default): the
    shaped Q* is then 0 for every optimal move and < 0 for every other, so
    Q₀ = 0 is exact for the good moves and one backup exposes a bad one.
    ``"manhattan"`` (ignores obstacles; Q₀ = 0 is then optimistic, LRTA*-like
    learning): 138/140 optimal, 18/20 seeds (20/20 with 1,000 episodes); no
    shaping: 95/140 optimal, 1/20 seeds.
  * **safe γ** (``star_gamma`` = 0.999): a move towards the HP is worth
    ≈ γ^d·(0.1Δl + 100(1 − γ)) more than one away; at γ = 0.6 that falls under
    float64 resolution beyond ~80 steps (γ = 0.6: 134/140 optimal, 14/20 seeds;
    a 127-step maze fails, see tests); at 0.999 it is still ≈ 1 at 600 steps.
  * **one-step lookahead** (``star_lookahead``, decision-time Dyna planning): the
    map is known (Section III.B.1 puts the obstacles in the state), so before each
    greedy move all 6 moves of the current cube are backed up on the known model.
    Without it: 139/140 optimal, 19/20 seeds.
  * **map-aware ties** (``star_ties = "heuristic"``): ties of max Q go to the move
    with the smallest Manhattan distance of the next cube, then the lowest action
    index — deterministic, so the greedy rollout follows the trained path.  At
    random: 18/140 legs reached.
  * **backward replay** (``star_replay`` = 1, Dyna-style): after each episode its
    cubes are swept backwards, backing up all their moves.  No effect with the
    BFS potential; without it Manhattan gives 130/140 optimal, 12/20 seeds, and
    no shaping 4/140 optimal.
  * no measured effect on the result, kept as options: masking moves into
    obstacles / out of the grid (``star_mask``, on: fewer updates, no collision
    in training), α = 1 (``star_alpha``; moves are deterministic; 0.6 gives the
    same), ε* > 0 (``star_epsilon``, 0; 0.1 gives the same).

With these defaults the greedy policy is optimal after the first episode; the
remaining episodes only confirm it.

Memory: the Q-table spans the whole grid, float64, 48 bytes per cube (100×100×4
→ 1.9 MB; a 6 km × 6 km site at Δl = 20 m, 301×301×4 → 17 MB), so no sub-box is
needed; with the transition table (24 B), Φ, distances and episode buffers a
leg peaks at ≈ 130 B per cube (measured 46 MiB on the 6 km site).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..config import TrajectoryConfig
from ..errors import ConfigError, UnreachableError
from ..grid import Grid
from . import _kernels as K
from .mdp import N_ACTIONS, cell_of, check_cell, flat_index, rewards, transition_table

METHODS = ("qlearning", "qlutp", "qlutp*")
ProgressFn = Callable[[int, int], None]


@dataclass(frozen=True)
class LegResult:
    """Outcome of training one leg: the greedy path and the learning record."""

    method: str
    start_cell: tuple[int, int, int]
    goal_cell: tuple[int, int, int]
    path: np.ndarray              # (T, 3) int cubes of the greedy rollout, start first
    reached: bool                 # the greedy rollout reaches the goal HP
    collided: bool                # the greedy rollout ran into an obstacle / the grid's edge
    episodes: int
    steps_per_episode: np.ndarray  # (episodes,) int steps taken in each training episode
    updates: int                  # Q updates done (real steps + planning replays)
    optimal_steps: int            # exact 6-connected shortest path (BFS), in grid steps
    trace: np.ndarray | None = field(default=None, repr=False)  # flat states of every episode if recorded

    @property
    def steps(self) -> int:
        """Grid steps of the greedy path."""
        return int(len(self.path) - 1)

    @property
    def excess_steps(self) -> int | None:
        """Greedy path steps minus the optimum; None when the goal is not reached."""
        return self.steps - self.optimal_steps if self.reached else None


def epsilon_schedule(method: str, cfg: TrajectoryConfig, episodes: int | None = None) -> np.ndarray:
    """Exploration probability per episode (float64, length ``episodes``), eq. (22).

    ``qlearning``: constant ε; ``qlutp``: ε(ep) = max(ε_min, ε_start·decay^ep);
    ``qlutp*``: ε*(ep) = ε*_start·decay^ep.  ep counts from 0.
    """
    _check_method(method)
    n = cfg.episodes if episodes is None else int(episodes)
    ep = np.arange(n, dtype=np.float64)
    if method == "qlearning":
        return np.full(n, cfg.epsilon, dtype=np.float64)
    if method == "qlutp":
        return np.maximum(cfg.epsilon_min, cfg.epsilon_start * cfg.epsilon_decay ** ep)
    return cfg.star_epsilon * cfg.epsilon_decay ** ep


def potential(h_steps: np.ndarray, gamma: float, cell_m: float) -> np.ndarray:
    """Shaping potential Φ(s) = V_h(s): discounted return of a straight run of h steps to the HP.

    Φ = Σ_{t<h−1} γ^t·(−0.1Δl) + γ^(h−1)·100 for h ≥ 1 and Φ = 0 at the HP
    (a terminal state must have Φ = 0 for shaping to keep the optimal policy).
    """
    r = rewards(cell_m)
    h = np.asarray(h_steps, dtype=np.float64)
    g_pow = np.power(gamma, np.maximum(h - 1.0, 0.0))
    if gamma < 1.0:
        run = r.step * (1.0 - g_pow) / (1.0 - gamma)
    else:
        run = r.step * np.maximum(h - 1.0, 0.0)
    return np.where(h > 0, run + r.goal * g_pow, 0.0)


def manhattan_steps(shape: tuple[int, int, int], goal_cell) -> np.ndarray:
    """Manhattan distance in grid steps from every cube (flat order) to ``goal_cell``."""
    ii, jj, kk = np.indices(shape, sparse=True)
    g = goal_cell
    return (np.abs(ii - g[0]) + np.abs(jj - g[1]) + np.abs(kk - g[2])).ravel().astype(np.int64)


_LINE_SCALE = 1 << 20    # tie key = Manhattan · 2^20 + 1000 · distance to the start–goal line (cells)


def tie_keys(shape: tuple[int, int, int], start_cell, goal_cell) -> np.ndarray:
    """Integer tie-break key per cube (flat order): Manhattan steps to the goal, then nearness to the
    straight line start → goal.  Among equally good moves this keeps the learnt path close to the
    line, as the exact search does, so that smoothing shortcuts it as well."""
    ii, jj, kk = np.indices(shape)
    c = np.stack([ii, jj, kk], axis=-1).reshape(-1, 3).astype(np.float64)
    a, b = np.asarray(start_cell, dtype=np.float64), np.asarray(goal_cell, dtype=np.float64)
    ab = b - a
    t = np.clip((c - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    line = np.linalg.norm(c - (a + t[:, None] * ab), axis=1)
    near = np.minimum(np.round(line * 1000.0), _LINE_SCALE - 1).astype(np.int64)
    return manhattan_steps(shape, goal_cell) * _LINE_SCALE + near


@dataclass(frozen=True)
class _Settings:
    alpha: float
    gamma: float
    shaping: str          # "bfs" | "manhattan" | "none"
    mask: bool
    replay: int
    lookahead: bool
    tie_mode: int
    tol: float


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise ConfigError(f"trajectory.method = {method!r}: expected one of {', '.join(METHODS)}")


def _settings(method: str, cfg: TrajectoryConfig) -> _Settings:
    _check_method(method)
    if method == "qlutp*":
        return _Settings(cfg.star_alpha, cfg.star_gamma, cfg.star_potential, cfg.star_mask,
                         cfg.star_replay, cfg.star_lookahead,
                         K.TIE_HEURISTIC if cfg.star_ties == "heuristic" else K.TIE_RANDOM, 1e-9)
    return _Settings(cfg.alpha, cfg.gamma, "none", False, 0, False, K.TIE_RANDOM, 0.0)


def train_leg(grid: Grid, start_cell, goal_cell, cfg: TrajectoryConfig, method: str, seed: int,
              record_steps: bool = False, progress: ProgressFn | None = None) -> LegResult:
    """Learn the leg start → goal HP with Algorithm 2 (``method`` as in :data:`METHODS`).

    Runs ``cfg.episodes`` episodes (each truncated after ``cfg.max_episode_steps``,
    0 = 4 × free cubes), then rolls the greedy policy out from the start and
    checks it reaches the HP without collision within #free-cubes steps.
    ``progress(done, total)`` is called between chunks of episodes.  With
    ``record_steps`` the visited states of every episode are kept in ``trace``.
    Raises UnreachableError if the HP cannot be reached on the free grid at all.
    """
    st = _settings(method, cfg)
    start = check_cell(grid, start_cell, "start")
    goal = check_cell(grid, goal_cell, "goal HP")
    shape = grid.shape
    nxt = transition_table(grid.blocked)
    s0, sg = flat_index(shape, start), flat_index(shape, goal)
    dist = K.bfs_distance(nxt, sg)
    if dist[s0] < 0:
        raise UnreachableError(f"trajectory: HP cube {goal} cannot be reached from {start} on the free grid "
                               "(walled in by obstacles or no-fly zones): move the HP or widen the band")
    n_free = int(grid.free.sum())
    episodes = int(cfg.episodes)
    if s0 == sg:
        return _freeze(LegResult(method, start, goal, np.array([start], dtype=np.int64), True, False, 0,
                                 np.zeros(0, dtype=np.int64), 0, 0, np.zeros(0, dtype=np.int64)
                                 if record_steps else None))

    manhattan = manhattan_steps(shape, goal)
    h = np.where(dist >= 0, dist, n_free) if st.shaping == "bfs" else manhattan
    phi = potential(h, st.gamma, grid.cell_m) if st.shaping != "none" else np.zeros(nxt.shape[0])
    tie_h = tie_keys(shape, start, goal) if st.tie_mode != K.TIE_RANDOM else np.zeros(1, dtype=np.int64)

    q = np.zeros((nxt.shape[0], N_ACTIONS), dtype=np.float64)
    if st.mask:
        q[nxt < 0] = -np.inf
    r = rewards(grid.cell_m)
    eps = epsilon_schedule(method, cfg, episodes)
    seeds = np.random.default_rng(seed).integers(0, 2**31 - 1, size=episodes, dtype=np.int64)
    max_steps = int(cfg.max_episode_steps) or 4 * n_free
    buf_s = np.empty(max_steps, dtype=np.int32)
    buf_a = np.empty(max_steps, dtype=np.int8)
    steps = np.zeros(episodes, dtype=np.int64)
    chunk = 1 if record_steps else max(1, episodes // 100)
    traces: list[np.ndarray] = []
    updates = 0
    for ep0 in range(0, episodes, chunk):
        ep1 = min(episodes, ep0 + chunk)
        updates += K.train_episodes(q, nxt, phi, tie_h, s0, sg, r.step, r.goal, r.collision, st.alpha,
                                    st.gamma, eps, seeds, ep0, ep1, max_steps, st.tol, st.tie_mode,
                                    st.lookahead, st.replay, buf_s, buf_a, steps)
        if record_steps:
            traces.append(buf_s[: steps[ep0]].astype(np.int64))
        if progress is not None:
            progress(ep1, episodes)

    path_buf = np.empty(n_free + 1, dtype=np.int64)
    n, reached, collided = K.greedy_rollout(q, nxt, tie_h, s0, sg, st.tol, st.tie_mode, n_free, path_buf)
    path = cell_of(shape, path_buf[:n])
    trace = np.concatenate(traces) if record_steps else None
    return _freeze(LegResult(method, start, goal, path, bool(reached), bool(collided), episodes, steps,
                             int(updates), int(dist[s0]), trace))


def _freeze(res: LegResult) -> LegResult:
    for a in (res.path, res.steps_per_episode, res.trace):
        if a is not None:
            a.flags.writeable = False
    return res
