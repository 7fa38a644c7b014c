"""QLUTP — tabular Q-learning of one leg, Algorithm 2 of the paper, our QLUTP* and an oracle ablation.

Four methods share one MDP (:mod:`gcs.trajectory.mdp`) and compiled loops
(:mod:`gcs.trajectory._kernels`, :mod:`gcs.trajectory._dyna`; QLUTP*'s in C when a compiler
is there, :mod:`gcs.trajectory._native`, so that a default plan never imports numba):

``"qlearning"``     Q₀ = 0, α = γ = 0.6, constant ε-greedy (eq. 22), ties at random.
``"qlutp"``         the same with the paper's ε(ep)-greedy, ε(ep) = max(ε_min, ε_start·decay^ep)
                    (the paper gives no formula; this exponential decay is ours).
``"qlutp*"``        (default) learns only from its own experience — Dyna-Q with a learnt model:

  * **optimistic initial values** from an obstacle-blind potential:
    Q₀(s, a) = r(s, a) + γ·Φ(s′) with Φ(s) = V_h(s), the discounted return of a
    straight run of h(s) steps to the HP (:func:`potential`), h = Manhattan
    (``star_potential``, default) or Euclidean distance — never shorter than the
    real distance, so the values are optimistic and unexplored moves attract;
  * **a model learnt from its transitions**: the cubes it bumped into (a collision
    says the cube is blocked; moves are deterministic) and the cubes it stood on;
    untried moves are modelled as free;
  * **prioritised sweeping** on that model after every real step (up to
    ``star_planning`` backups, over the cubes seen; unseen cubes keep Q₀);
  * the paper's ε*(ep) (``star_epsilon``, 0 by default: optimism explores), α = 1,
    γ = 0.999 (``star_gamma``: the advantage of a good move ≈ γ^d stays resolvable),
    ties of max Q towards the would-be next cube nearest the HP, then nearest the
    start–goal line (geometry only).

  Nothing computed from the obstacle map reaches it: no distance field, no exact
  path, no free-cube mask.  The BFS distance below only *reports* the optimum.
``"qlutp-oracle"``  ablation, never the default: the old QLUTP*, handed the answer —
                    shaping potential = the exact BFS distance field, moves masked and
                    looked ahead on the known map.  Its greedy policy is optimal from the
                    first episode, by construction.

Memory: the Q-table spans the whole grid, float64, 48 bytes per cube (100×100×4
→ 1.9 MB; 301×301×4 → 17 MB); QLUTP* adds its model, the box's neighbour table and
the queue (≈ 50 B per cube).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..config import TrajectoryConfig
from ..errors import ConfigError, UnreachableError
from ..grid import Grid
from . import _native
from .mdp import LINE_SCALE as _LINE_SCALE, N_ACTIONS, cell_of, check_cell, flat_index, rewards, transition_table

METHODS = ("qlearning", "qlutp", "qlutp*", "qlutp-oracle")
PAPER_FIGURE_METHODS = ("qlearning", "qlutp", "qlutp*")   # what Fig. 4 / 5 compare (the oracle is an ablation)
ProgressFn = Callable[[int, int], None]
_THETA = 1e-9          # prioritised sweeping: value changes below this are not propagated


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
    steps_per_episode: np.ndarray  # (episodes,) int steps taken in each training episode (bumps count)
    updates: int                  # Q updates done (real steps + planning backups)
    optimal_steps: int            # exact 6-connected shortest path (BFS), in grid steps — reported, not learnt from
    trace: np.ndarray | None = field(default=None, repr=False)  # flat states of every episode if recorded
    experienced: np.ndarray | None = field(default=None, repr=False)  # qlutp*: flat cubes it stood on or bumped

    @property
    def steps(self) -> int:
        """Grid steps of the greedy path."""
        return int(len(self.path) - 1)

    @property
    def excess_steps(self) -> int | None:
        """Greedy path steps minus the optimum; None when the goal is not reached."""
        return self.steps - self.optimal_steps if self.reached else None

    @property
    def first_optimal_episode(self) -> int | None:
        """The first training episode (1-based) that walked an optimal path, None if none did."""
        hit = np.flatnonzero(self.steps_per_episode == self.optimal_steps)
        return int(hit[0]) + 1 if len(hit) else None


def epsilon_schedule(method: str, cfg: TrajectoryConfig, episodes: int | None = None) -> np.ndarray:
    """Exploration probability per episode (float64, length ``episodes``), eq. (22).

    ``qlearning``: constant ε; ``qlutp``: ε(ep) = max(ε_min, ε_start·decay^ep);
    ``qlutp*`` / ``qlutp-oracle``: ε*(ep) = ε*_start·decay^ep.  ep counts from 0.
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
    """Potential Φ(s) = V_h(s): discounted return of a straight run of h steps to the HP.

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


def tie_keys(shape: tuple[int, int, int], start_cell, goal_cell) -> np.ndarray:
    """Integer tie-break key per cube (flat order): Manhattan steps to the goal, then nearness to the
    straight line start → goal.  Among equally good moves this keeps the learnt path close to the
    line, as the exact search does, so that smoothing shortcuts it as well (geometry only)."""
    ii, jj, kk = np.indices(shape)
    c = np.stack([ii, jj, kk], axis=-1).reshape(-1, 3).astype(np.float64)
    a, b = np.asarray(start_cell, dtype=np.float64), np.asarray(goal_cell, dtype=np.float64)
    ab = b - a
    t = np.clip((c - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    line = np.linalg.norm(c - (a + t[:, None] * ab), axis=1)
    near = np.minimum(np.round(line * 1000.0), _LINE_SCALE - 1).astype(np.int64)
    return manhattan_steps(shape, goal_cell) * _LINE_SCALE + near


def _dyna_kernels():
    """QLUTP*'s kernels: the C ones (:mod:`._native`) when available, else numba's (:mod:`._dyna`)."""
    kernels = _native.kernels()
    if kernels is None:
        from . import _dyna as kernels
    return kernels


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise ConfigError(f"trajectory.method = {method!r}: expected one of {', '.join(METHODS)}")


def train_leg(grid: Grid, start_cell, goal_cell, cfg: TrajectoryConfig, method: str, seed: int,
              record_steps: bool = False, progress: ProgressFn | None = None) -> LegResult:
    """Learn the leg start → goal HP with Algorithm 2 (``method`` as in :data:`METHODS`).

    Runs ``cfg.episodes`` episodes (each truncated after ``cfg.max_episode_steps``,
    0 = 4 × free cubes), then rolls the greedy policy out from the start and
    checks it reaches the HP without collision within #free-cubes steps.
    ``progress(done, total)`` is called between chunks of episodes.  With
    ``record_steps`` the visited states of every episode are kept in ``trace``.
    Raises UnreachableError if the HP cannot be reached on the free grid at all
    (checked by the planner on the map, before and apart from any learning).
    """
    _check_method(method)
    start = check_cell(grid, start_cell, "start")
    goal = check_cell(grid, goal_cell, "goal HP")
    shape = grid.shape
    s0, sg = flat_index(shape, start), flat_index(shape, goal)
    blocked = np.ascontiguousarray(grid.blocked, dtype=np.bool_).ravel()
    if method == "qlutp*":
        kernels = _dyna_kernels()
        env, dist = None, None
        optimum = int(kernels.bfs_steps(blocked, *shape, s0, sg))   # the referee's, never the learner's
    else:
        from . import _kernels as K
        env = transition_table(grid.blocked)
        dist = K.bfs_distance(env, sg)
        optimum = int(dist[s0])
    if optimum < 0:
        raise UnreachableError(f"trajectory: HP cube {goal} cannot be reached from {start} on the free grid "
                               "(walled in by obstacles or no-fly zones): move the HP or widen the band")
    n_free = int(grid.free.sum())
    episodes = int(cfg.episodes)
    if s0 == sg:
        return _freeze(LegResult(method, start, goal, np.array([start], dtype=np.int64), True, False, 0,
                                 np.zeros(0, dtype=np.int64), 0, 0, np.zeros(0, dtype=np.int64)
                                 if record_steps else None))
    eps = epsilon_schedule(method, cfg, episodes)
    seeds = np.random.default_rng(seed).integers(0, 2**31 - 1, size=episodes, dtype=np.int64)
    max_steps = int(cfg.max_episode_steps) or 4 * n_free
    buf_s = np.empty(max_steps, dtype=np.int32)
    steps = np.zeros(episodes, dtype=np.int64)
    if method == "qlutp*":
        learner = _Dyna(kernels, grid, blocked, s0, sg, cfg, eps, seeds, max_steps, buf_s, steps)
    else:
        learner = _Table(grid, env, dist, start, goal, sg, method, cfg, eps, seeds, s0, n_free, max_steps,
                         buf_s, steps)
    chunk = 1 if record_steps else max(1, episodes // 100)
    traces: list[np.ndarray] = []
    updates = 0
    for ep0 in range(0, episodes, chunk):
        ep1 = min(episodes, ep0 + chunk)
        updates += learner.run(ep0, ep1)
        if record_steps:
            traces.append(buf_s[: steps[ep0]].astype(np.int64))
        if progress is not None:
            progress(ep1, episodes)
    path_buf = np.empty(n_free + 1, dtype=np.int64)
    n, reached, collided = learner.rollout(n_free, path_buf)
    path = cell_of(shape, path_buf[:n])
    if not reached and method == "qlutp*" and episodes and steps[-1] < max_steps:
        # the greedy policy still explores, but its last flight reached the HP: that flight, less the
        # moves that bumped (a collision leaves the agent in place), is a free path it flew itself
        last = np.r_[buf_s[: steps[-1]].astype(np.int64), sg]
        last = last[np.r_[True, last[1:] != last[:-1]]]
        path, reached, collided = cell_of(shape, last), True, False
    trace = np.concatenate(traces) if record_steps else None
    return _freeze(LegResult(method, start, goal, path, bool(reached), bool(collided), episodes, steps,
                             int(updates), optimum, trace, learner.experienced()))


_POTENTIALS = {"none": 0, "manhattan": 1, "euclidean": 2}


class _Dyna:
    """QLUTP*: its state (Q, model, queue) and the compiled episode loop and rollout (``kernels``: _dyna or
    _native, same results).

    Q₀ and tie keys are computed in the loop the first time a cube is touched, so the
    learner is given no table built from the grid, and a leg costs what it explores."""

    def __init__(self, kernels, grid, blocked, s0, sg, cfg, eps, seeds, max_steps, buf_s, steps):
        self.kernels = kernels
        n = blocked.shape[0]
        r = rewards(grid.cell_m)
        self.p = (np.int64(sg), *(np.int64(v) for v in grid.shape), np.int64(_POTENTIALS[cfg.star_potential]),
                  float(cfg.star_gamma), r.step, r.goal, r.collision)
        self.q, self.qinit = np.empty((n, N_ACTIONS), dtype=np.float64), np.zeros(n, dtype=np.bool_)
        self.known_blocked, self.seen = np.zeros(n, dtype=np.bool_), np.zeros(n, dtype=np.bool_)
        self.heap, self.hpos = np.empty(n, dtype=np.int64), np.full(n, -1, dtype=np.int64)
        self.hprio, self.hsize = np.empty(n, dtype=np.float64), np.zeros(1, dtype=np.int64)
        self.blocked, self.s0, self.cfg, self.eps, self.seeds = blocked, s0, cfg, eps, seeds
        self.max_steps, self.buf_s, self.steps = max_steps, buf_s, steps
        self.ties = cfg.star_ties == "heuristic"

    def run(self, ep0: int, ep1: int) -> int:
        return self.kernels.train_dyna(self.q, self.qinit, self.blocked, self.p, self.s0, float(self.cfg.star_alpha),
                            self.eps, self.seeds, ep0, ep1, self.max_steps, 1e-9, self.ties,
                            int(self.cfg.star_planning), _THETA, self.known_blocked, self.seen, self.heap,
                            self.hpos, self.hprio, self.hsize, self.buf_s, self.steps)

    def rollout(self, cap: int, path_buf: np.ndarray):
        return self.kernels.rollout_dyna(self.q, self.qinit, self.blocked, self.p, self.s0, 1e-9, self.ties, cap, path_buf)

    def experienced(self) -> np.ndarray:
        """Flat indices of the cubes it stood on or bumped into."""
        return np.flatnonzero(self.known_blocked | self.seen)


class _Table:
    """qlearning / qlutp (Q₀ = 0, no shaping) and the oracle ablation (BFS shaping on the known map)."""

    def __init__(self, grid, env, dist, start, goal, sg, method, cfg, eps, seeds, s0, n_free, max_steps,
                 buf_s, steps):
        from . import _kernels as K
        self.K = K
        oracle = method == "qlutp-oracle"
        self.alpha, self.gamma = (cfg.star_alpha, cfg.star_gamma) if oracle else (cfg.alpha, cfg.gamma)
        self.phi = (potential(np.where(dist >= 0, dist, n_free), self.gamma, grid.cell_m) if oracle
                    else np.zeros(env.shape[0]))
        self.q = np.zeros((env.shape[0], N_ACTIONS), dtype=np.float64)
        if oracle:
            self.q[env < 0] = -np.inf                          # masked on the known map
        self.tie_mode = K.TIE_HEURISTIC if oracle and cfg.star_ties == "heuristic" else K.TIE_RANDOM
        self.tie_h = tie_keys(grid.shape, start, goal) if self.tie_mode != K.TIE_RANDOM else np.zeros(1, np.int64)
        self.tol = 1e-9 if oracle else 0.0
        self.oracle, self.env, self.sg, self.s0, self.eps, self.seeds = oracle, env, sg, s0, eps, seeds
        self.r, self.max_steps, self.buf_s, self.steps = rewards(grid.cell_m), max_steps, buf_s, steps
        self.buf_a = np.empty(max_steps, dtype=np.int8)

    def run(self, ep0: int, ep1: int) -> int:
        r = self.r
        return self.K.train_episodes(self.q, self.env, self.phi, self.tie_h, self.s0, self.sg, r.step, r.goal,
                                r.collision, self.alpha, self.gamma, self.eps, self.seeds, ep0, ep1, self.max_steps,
                                self.tol, self.tie_mode, self.oracle, 1 if self.oracle else 0, self.buf_s,
                                self.buf_a, self.steps)

    def rollout(self, cap: int, path_buf: np.ndarray):
        return self.K.greedy_rollout(self.q, self.env, self.env, self.tie_h, self.s0, self.sg, self.tol, self.tie_mode,
                                cap, path_buf)

    def experienced(self) -> None:
        return None


def _freeze(res: LegResult) -> LegResult:
    for a in (res.path, res.steps_per_episode, res.trace, res.experienced):
        if a is not None:
            a.flags.writeable = False
    return res
