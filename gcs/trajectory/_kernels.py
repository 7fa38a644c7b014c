"""Numba-compiled inner loops of the trajectory learner (private).

Everything works on the flat transition table of :func:`gcs.trajectory.mdp.transition_table`
(``nxt[s, a]`` = next state or −1 for a collision).  Random numbers come from
numba's own Mersenne Twister, re-seeded at the start of every episode with a
seed drawn by the caller from a ``numpy.random.Generator``: results do not
depend on how episodes are split into calls.
"""

from __future__ import annotations

import numpy as np
from ._jit import kernel

TIE_RANDOM = 0     # ties of max Q broken uniformly at random (lowest index in a rollout)
TIE_HEURISTIC = 1  # ties broken towards the smallest heuristic distance h(s') of the next cube,
#                    then the lowest action index (no randomness)


@kernel
def bfs_distance(nxt, source):
    """Steps from ``source`` to every state on the 6-connected free graph (−1: unreachable)."""
    n = nxt.shape[0]
    dist = np.full(n, -1, dtype=np.int64)
    queue = np.empty(n, dtype=np.int64)
    dist[source] = 0
    queue[0] = source
    head, tail = 0, 1
    while head < tail:
        s = queue[head]
        head += 1
        for a in range(nxt.shape[1]):
            t = nxt[s, a]
            if t >= 0 and dist[t] < 0:
                dist[t] = dist[s] + 1
                queue[tail] = t
                tail += 1
    return dist


@kernel
def _choose(Q, nxt, tie_h, s, tol, tie_mode, randomise):
    """Greedy action at s: max Q within tol; ties by h(s') (mode 1), then random or lowest index."""
    na = Q.shape[1]
    m = Q[s, 0]
    for a in range(1, na):
        if Q[s, a] > m:
            m = Q[s, a]
    best_h = 1 << 62
    n_tied = 0
    chosen = 0
    for a in range(na):
        if Q[s, a] >= m - tol:
            h = 0
            if tie_mode != TIE_RANDOM:
                t = nxt[s, a]
                h = tie_h[t] if t >= 0 else tie_h[s] + 1
            if h < best_h:
                best_h = h
                n_tied = 1
                chosen = a
            elif h == best_h:
                n_tied += 1
                # reservoir sampling: uniform among the tied actions
                if randomise and np.random.random() * n_tied < 1.0:
                    chosen = a
    return chosen


@kernel
def _update(Q, nxt, phi, s, a, goal, step_r, goal_r, coll_r, alpha, gamma):
    """One Q-learning update, eq. (20)-(21), with shaping F = γΦ(s′) − Φ(s); returns s′."""
    t = nxt[s, a]
    if t < 0:
        t = s
        r = coll_r
    elif t == goal:
        r = goal_r
    else:
        r = step_r
    if t == goal:
        target = r - phi[s]
    else:
        m = Q[t, 0]
        for b in range(1, Q.shape[1]):
            if Q[t, b] > m:
                m = Q[t, b]
        target = r + gamma * phi[t] - phi[s] + gamma * m
    Q[s, a] += alpha * (target - Q[s, a])
    return t


@kernel
def train_episodes(Q, nxt, phi, tie_h, start, goal, step_r, goal_r, coll_r, alpha, gamma,
                   eps, seeds, ep0, ep1, max_steps, tol, tie_mode, lookahead, replay, buf_s, buf_a, steps_out):
    """Episodes ep0..ep1−1 of Algorithm 2 (ε-greedy Q-learning); returns the number of Q updates.

    ``eps[ep]`` is the exploration probability of episode ep, ``seeds[ep]`` its seed.
    Actions whose Q is −inf are masked (never explored).  With ``lookahead`` every
    action of the current state is backed up on the known model before a greedy
    choice (one-step lookahead; counted in the updates).  After each episode the
    visited states are swept ``replay`` times backwards, backing up *every*
    action of each (Dyna-style planning: the map is known, so the model of an
    untried move is too).  ``steps_out[ep]`` gets the
    episode's step count; ``buf_s``/``buf_a`` (length ≥ max_steps) hold its trace.
    """
    na = Q.shape[1]
    updates = 0
    for ep in range(ep0, ep1):
        np.random.seed(seeds[ep])
        e = eps[ep]
        s = start
        n = 0
        while n < max_steps:
            if e > 0.0 and np.random.random() < e:
                a = np.random.randint(0, na)
                while Q[s, a] == -np.inf:
                    a = np.random.randint(0, na)
            else:
                if lookahead:
                    for b in range(na):
                        if Q[s, b] != -np.inf:
                            _update(Q, nxt, phi, s, b, goal, step_r, goal_r, coll_r, alpha, gamma)
                            updates += 1
                a = _choose(Q, nxt, tie_h, s, tol, tie_mode, tie_mode == TIE_RANDOM)
            buf_s[n] = s
            buf_a[n] = a
            n += 1
            s = _update(Q, nxt, phi, s, a, goal, step_r, goal_r, coll_r, alpha, gamma)
            if s == goal:
                break
        updates += n
        steps_out[ep] = n
        for _ in range(replay):
            for u in range(n - 1, -1, -1):
                su = buf_s[u]
                for b in range(na):
                    if Q[su, b] != -np.inf:
                        _update(Q, nxt, phi, su, b, goal, step_r, goal_r, coll_r, alpha, gamma)
                        updates += 1
    return updates


@kernel
def greedy_rollout(Q, nxt, nbr, tie_h, start, goal, tol, tie_mode, cap, path_out):
    """Follow the greedy policy (no exploration, deterministic ties) from start.

    The action is chosen on Q with ties by ``tie_h`` of ``nbr[s, a]`` (the cube the
    learner would reach: ``nxt`` itself for the map-aware learners, the grid's box for
    QLUTP*); the move is made in the environment ``nxt``.  Stops on the goal, on a
    collision, on revisiting a state (a deterministic policy then loops forever) or
    after ``cap`` steps.  Writes visited states to ``path_out`` and returns
    (n_states_written, reached, collided).
    """
    visited = np.zeros(nxt.shape[0], dtype=np.bool_)
    s = start
    path_out[0] = s
    n = 1
    visited[s] = True
    while n <= cap:
        if s == goal:
            return n, True, False
        a = _choose(Q, nbr, tie_h, s, tol, tie_mode, False)
        t = nxt[s, a]
        if t < 0:
            return n, False, True
        if visited[t]:
            return n, False, False
        visited[t] = True
        path_out[n] = t
        n += 1
        s = t
    return n, s == goal, False
