"""Numba-compiled loop of QLUTP*: Dyna-Q on a model learnt from the agent's own transitions (private).

What the learner is given: the grid's box ``(nx, ny, nz)`` — its state space (states are cube
indices, Section III.B), so it knows which cube a move *would* reach —, its start and HP, and
the rewards it receives.  What it is not given: which cubes are blocked.  ``blocked`` is the
environment's, read only in :func:`_env_step`, for the move the agent actually makes.

* **Optimistic initial values**: Q₀(s, a) = r(s, a) + γ·Φ(s′), Φ = the value of a straight run
  of h(s′) steps, h = Manhattan or Euclidean distance to the HP (``pot`` 1 / 2; 0: Q₀ = 0).
  Computed when a cube is first touched, so a leg costs what it explores, not the grid's size.
* **The model**: ``known_blocked[c]`` — the cubes it bumped into (a collision on a move into c;
  moves are deterministic, so c is blocked from every side) — and ``seen[s]``, the cubes it
  stood on.  Untried moves are modelled as free (optimism under uncertainty).
* **Prioritised sweeping** (Moore & Atkeson 1993) after every real step: full backups on the
  model, most-changed first, at most ``budget`` per step (0: plain one-step Q-learning).

``_dyna.c`` is the same code in C (:mod:`._native`), what a default plan runs when a C compiler is
there; these are the fallback.  Keep the two in step: tests/test_native_kernels.py compares them bit
for bit.
"""

from __future__ import annotations

import numpy as np
from ._jit import kernel
from .mdp import LINE_SCALE     # tie key = Manhattan · 2^20 + round(1000 · distance to the start–goal line)


@kernel
def _coords(s, ny, nz):
    return s // (ny * nz), (s // nz) % ny, s % nz


@kernel
def _nbr(s, a, nx, ny, nz):
    """The cube move ``a`` would reach from s (action order of mdp.ACTIONS), −1 outside the box."""
    i, j, k = _coords(s, ny, nz)
    if a == 0:
        return s + ny * nz if i + 1 < nx else -1
    if a == 1:
        return s - ny * nz if i > 0 else -1
    if a == 2:
        return s + nz if j + 1 < ny else -1
    if a == 3:
        return s - nz if j > 0 else -1
    if a == 4:
        return s + 1 if k + 1 < nz else -1
    return s - 1 if k > 0 else -1


@kernel
def _env_step(blocked, s, a, nx, ny, nz):
    """The environment: the cube reached, or −1 on a collision (the agent stays)."""
    t = _nbr(s, a, nx, ny, nz)
    if t < 0 or blocked[t]:
        return -1
    return t


@kernel
def _phi(s, goal, ny, nz, pot, gamma, step_r, goal_r):
    """Φ(s) = V_h(s) (see qlearning.potential) for the obstacle-blind h of ``pot``."""
    if pot == 0 or s == goal:
        return 0.0
    i, j, k = _coords(s, ny, nz)
    gi, gj, gk = _coords(goal, ny, nz)
    if pot == 1:
        h = float(abs(i - gi) + abs(j - gj) + abs(k - gk))
    else:
        h = np.sqrt(float((i - gi) ** 2 + (j - gj) ** 2 + (k - gk) ** 2))
    g_pow = gamma ** max(h - 1.0, 0.0)
    run = step_r * (1.0 - g_pow) / (1.0 - gamma) if gamma < 1.0 else step_r * max(h - 1.0, 0.0)
    return run + goal_r * g_pow


@kernel
def _ensure(q, qinit, s, goal, nx, ny, nz, pot, gamma, step_r, goal_r, coll_r):
    """Give cube s its optimistic Q₀ the first time it is read."""
    if qinit[s]:
        return
    qinit[s] = True
    for a in range(q.shape[1]):
        if pot == 0:
            q[s, a] = 0.0
            continue
        t = _nbr(s, a, nx, ny, nz)
        if t < 0:
            q[s, a] = coll_r + gamma * _phi(s, goal, ny, nz, pot, gamma, step_r, goal_r)
        elif t == goal:
            q[s, a] = goal_r
        else:
            q[s, a] = step_r + gamma * _phi(t, goal, ny, nz, pot, gamma, step_r, goal_r)


@kernel
def tie_key(t, start, goal, ny, nz):
    """Tie-break key of cube t: Manhattan steps to the HP, then nearness to the start–goal line."""
    i, j, k = _coords(t, ny, nz)
    ai, aj, ak = _coords(start, ny, nz)
    bi, bj, bk = _coords(goal, ny, nz)
    abx, aby, abz = float(bi - ai), float(bj - aj), float(bk - ak)
    cx, cy, cz = float(i - ai), float(j - aj), float(k - ak)
    u = (cx * abx + cy * aby + cz * abz) / max(abx * abx + aby * aby + abz * abz, 1e-12)
    u = min(max(u, 0.0), 1.0)
    line = np.sqrt((cx - u * abx) ** 2 + (cy - u * aby) ** 2 + (cz - u * abz) ** 2)
    near = min(np.rint(line * 1000.0), LINE_SCALE - 1)
    return (abs(i - bi) + abs(j - bj) + abs(k - bk)) * LINE_SCALE + np.int64(near)


# The tuple ``p`` passed around the kernels: (goal, nx, ny, nz, pot, gamma, step_r, goal_r, coll_r).


@kernel
def _v(q, qinit, s, p):
    _ensure(q, qinit, s, p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8])
    m = q[s, 0]
    for b in range(1, q.shape[1]):
        if q[s, b] > m:
            m = q[s, b]
    return m


@kernel
def _model_target(q, qinit, known_blocked, s, a, p):
    """Backup target of (s, a) on the learnt model (untried moves modelled as free)."""
    goal, nx, ny, nz, gamma, step_r, goal_r, coll_r = p[0], p[1], p[2], p[3], p[5], p[6], p[7], p[8]
    t = _nbr(s, a, nx, ny, nz)
    if t < 0 or known_blocked[t]:
        return coll_r + gamma * _v(q, qinit, s, p)
    if t == goal:
        return goal_r
    return step_r + gamma * _v(q, qinit, t, p)


@kernel
def _choose(q, qinit, s, start, p, tol, heuristic_ties, randomise):
    """Greedy action at s: max Q within tol; ties by the would-be next cube's key, then random or lowest."""
    goal, nx, ny, nz = p[0], p[1], p[2], p[3]
    m = _v(q, qinit, s, p)
    best_h = np.int64(1) << 62
    n_tied = 0
    chosen = 0
    for a in range(q.shape[1]):
        if q[s, a] >= m - tol:
            h = np.int64(0)
            if heuristic_ties:
                t = _nbr(s, a, nx, ny, nz)
                h = tie_key(t, start, goal, ny, nz) if t >= 0 else tie_key(s, start, goal, ny, nz) + 1
            if h < best_h:
                best_h = h
                n_tied = 1
                chosen = a
            elif h == best_h:
                n_tied += 1
                if randomise and np.random.random() * n_tied < 1.0:   # uniform among the tied
                    chosen = a
    return chosen


@kernel
def _heap_push(heap, hpos, hprio, size, s, prio):
    """Insert s, or raise its priority if queued (indexed max-heap); returns the new size."""
    i = hpos[s]
    if i >= 0:
        if prio <= hprio[i]:
            return size
        hprio[i] = prio
    else:
        i = size
        size += 1
        heap[i] = s
        hprio[i] = prio
        hpos[s] = i
    while i > 0:                       # sift up
        par = (i - 1) // 2
        if hprio[par] >= hprio[i]:
            break
        heap[par], heap[i] = heap[i], heap[par]
        hprio[par], hprio[i] = hprio[i], hprio[par]
        hpos[heap[par]] = par
        hpos[heap[i]] = i
        i = par
    return size


@kernel
def _heap_pop(heap, hpos, hprio, size):
    """Remove the top; returns (state, new size)."""
    s = heap[0]
    hpos[s] = -1
    size -= 1
    if size > 0:
        heap[0] = heap[size]
        hprio[0] = hprio[size]
        hpos[heap[0]] = 0
        i = 0
        while True:                    # sift down
            left, right, m = 2 * i + 1, 2 * i + 2, i
            if left < size and hprio[left] > hprio[m]:
                m = left
            if right < size and hprio[right] > hprio[m]:
                m = right
            if m == i:
                break
            heap[m], heap[i] = heap[i], heap[m]
            hprio[m], hprio[i] = hprio[i], hprio[m]
            hpos[heap[m]] = m
            hpos[heap[i]] = i
            i = m
    return s, size


@kernel
def _push_around(known_blocked, u, prio, theta, p, heap, hpos, hprio, size):
    """Queue the free-modelled neighbours of u (its predecessors: moves are reversible)."""
    if prio > theta:
        for b in range(6):
            v = _nbr(u, b, p[1], p[2], p[3])
            if v >= 0 and v != p[0] and not known_blocked[v]:
                size = _heap_push(heap, hpos, hprio, size, v, prio)
    return size


@kernel
def _sweep(q, qinit, known_blocked, p, theta, budget, heap, hpos, hprio, size):
    """Prioritised sweeping on the learnt model until the queue empties or ``budget`` backups;
    returns (backups done, queue size)."""
    done = 0
    while size > 0 and done < budget:
        u, size = _heap_pop(heap, hpos, hprio, size)
        old = _v(q, qinit, u, p)
        for b in range(q.shape[1]):
            q[u, b] = _model_target(q, qinit, known_blocked, u, b, p)
        done += q.shape[1]
        size = _push_around(known_blocked, u, abs(_v(q, qinit, u, p) - old), theta, p, heap, hpos, hprio, size)
    return done, size


@kernel
def train_dyna(q, qinit, blocked, p, start, alpha, eps, seeds, ep0, ep1, max_steps, tol, heuristic_ties,
               budget, theta, known_blocked, seen, heap, hpos, hprio, hsize, buf_s, steps_out):
    """Episodes ep0..ep1−1 of QLUTP*; returns the number of Q updates (real + planning backups).

    Each real step: ε*(ep)-greedy action on q, the environment's answer, the Q-learning
    update of eq. (20)–(21) with step size α, the model update (a bump marks the cube
    blocked), then prioritised sweeping.  ``steps_out[ep]`` gets the episode's step count
    (bumps count), ``buf_s`` its visited states.  The queue (``heap``, ``hpos``, ``hprio``,
    ``hsize[0]``) persists between calls: results do not depend on how episodes are split.
    """
    goal, nx, ny, nz, gamma, step_r, goal_r, coll_r = p[0], p[1], p[2], p[3], p[5], p[6], p[7], p[8]
    na = q.shape[1]
    updates = 0
    size = hsize[0]
    for ep in range(ep0, ep1):
        np.random.seed(seeds[ep])
        e = eps[ep]
        s = start
        seen[s] = True
        n = 0
        while n < max_steps:
            if e > 0.0 and np.random.random() < e:
                a = np.random.randint(0, na)
            else:
                a = _choose(q, qinit, s, start, p, tol, heuristic_ties, not heuristic_ties)
            buf_s[n] = s
            n += 1
            t = _env_step(blocked, s, a, nx, ny, nz)
            if t < 0:                                  # a collision: the agent stays and learns
                c = _nbr(s, a, nx, ny, nz)
                if c >= 0 and not known_blocked[c]:
                    known_blocked[c] = True            # every cube next to c must back it up again
                    size = _push_around(known_blocked, c, 1e300, theta, p, heap, hpos, hprio, size)
                target = coll_r + gamma * _v(q, qinit, s, p)
                t = s
            else:
                seen[t] = True
                target = goal_r if t == goal else step_r + gamma * _v(q, qinit, t, p)
            old = _v(q, qinit, s, p)
            q[s, a] += alpha * (target - q[s, a])
            updates += 1
            size = _push_around(known_blocked, s, abs(_v(q, qinit, s, p) - old), theta, p, heap, hpos, hprio, size)
            if budget > 0:
                done, size = _sweep(q, qinit, known_blocked, p, theta, budget, heap, hpos, hprio, size)
                updates += done
            s = t
            if s == goal:
                break
        steps_out[ep] = n
    hsize[0] = size
    return updates


@kernel
def rollout_dyna(q, qinit, blocked, p, start, tol, heuristic_ties, cap, path_out):
    """Follow the greedy policy (deterministic ties) from start in the environment.

    Stops on the goal, on a collision, on revisiting a state or after ``cap`` steps;
    returns (n_states_written, reached, collided)."""
    goal, nx, ny, nz = p[0], p[1], p[2], p[3]
    visited = np.zeros(blocked.shape[0], dtype=np.bool_)
    s = start
    path_out[0] = s
    n = 1
    visited[s] = True
    while n <= cap:
        if s == goal:
            return n, True, False
        a = _choose(q, qinit, s, start, p, tol, heuristic_ties, False)
        t = _env_step(blocked, s, a, nx, ny, nz)
        if t < 0:
            return n, False, True
        if visited[t]:
            return n, False, False
        visited[t] = True
        path_out[n] = t
        n += 1
        s = t
    return n, s == goal, False


@kernel
def bfs_steps(blocked, nx, ny, nz, source, target):
    """The referee's exact 6-connected distance source → target on the free cubes (−1: unreachable).
    Never given to the learner; it only reports the optimum and refuses impossible legs."""
    dist = np.full(blocked.shape[0], -1, dtype=np.int64)
    queue = np.empty(blocked.shape[0], dtype=np.int64)
    dist[source] = 0
    queue[0] = source
    head, tail = 0, 1
    while head < tail:
        s = queue[head]
        head += 1
        if s == target:
            return dist[s]
        for a in range(6):
            t = _env_step(blocked, s, a, nx, ny, nz)
            if t >= 0 and dist[t] < 0:
                dist[t] = dist[s] + 1
                queue[tail] = t
                tail += 1
    return -1
