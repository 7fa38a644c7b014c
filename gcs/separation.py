"""Exact least distances between polylines: the separation check of every pair of UAVs' whole flights.

Segment–segment closest points (Ericson, *Real-Time Collision Detection* §5.1.9, vectorised), and
the least distance between any two of several paths computed over the segment pairs whose
bounding boxes come close enough to hold it (:func:`min_path_separation_m`).  Used by
:mod:`gcs.swarm` (separation, launch-row scores), :mod:`gcs.launch` and the review.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from .errors import SafetyError


class PathSeparation(NamedTuple):
    """Closest approach of two polylines: distance, their indices, the two closest points (2, 3)."""

    distance_m: float
    i: int
    j: int
    where: np.ndarray


def as_path(path, what: str) -> np.ndarray:
    p = np.asarray(path, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0 or not np.all(np.isfinite(p)):
        raise SafetyError(f"{what}: expected a non-empty (N, 3) array of finite east/north/up metres, "
                          f"got shape {p.shape}")
    return p


def closest_points(p1, q1, p2, q2):
    """Closest points of segment pairs [p1, q1] × [p2, q2] (broadcast arrays (..., 3)).

    Ericson, *Real-Time Collision Detection* §5.1.9, vectorised; degenerate
    (zero-length) segments are points.  Returns (distance, point1, point2).
    """
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("...k,...k", d1, d1)
    e = np.einsum("...k,...k", d2, d2)
    b = np.einsum("...k,...k", d1, d2)
    c = np.einsum("...k,...k", d1, r)
    f = np.einsum("...k,...k", d2, r)
    eps = 1e-18
    pa, pe = a > eps, e > eps
    sa, se = np.where(pa, a, 1.0), np.where(pe, e, 1.0)
    denom = a * e - b * b
    general = denom > 1e-12 * a * e
    s = np.where(general, np.clip((b * f - c * e) / np.where(general, denom, 1.0), 0.0, 1.0), 0.0)
    t = (b * s + f) / se
    s = np.where(t < 0.0, np.clip(-c / sa, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / sa, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    # one or both segments reduced to a point
    s = np.where(pa & ~pe, np.clip(-c / sa, 0.0, 1.0), s)
    t = np.where(pa & ~pe, 0.0, t)
    t = np.where(~pa & pe, np.clip(f / se, 0.0, 1.0), t)
    s = np.where(~pa, 0.0, s)
    t = np.where(~pa & ~pe, 0.0, t)
    c1 = p1 + s[..., None] * d1
    c2 = p2 + t[..., None] * d2
    dist = np.linalg.norm(c1 - c2, axis=-1)
    parallel = pa & pe & ~general
    if np.any(parallel):
        dist, c1, c2 = _parallel_pairs(p1, q1, p2, q2, dist, c1, c2, parallel)
    return dist, c1, c2


def _parallel_pairs(p1, q1, p2, q2, dist, c1, c2, parallel):
    """Closest points of (nearly) parallel segment pairs, where :func:`closest_points` takes s = 0: the least
    distance of two parallel segments is reached at an end of one of them, so the best of that guess and
    the four ends against the other segment (a nearly parallel pair may meet at its far end; the guess
    stays unless an end is more than 1e-9 m closer)."""
    p1, q1, p2, q2 = (np.broadcast_to(x, dist.shape + (3,))[parallel] for x in (p1, q1, p2, q2))
    ends, base, tip = np.stack([p1, q1, p2, q2]), np.stack([p2, p2, p1, p1]), np.stack([q2, q2, q1, q1])
    v = tip - base
    t = np.clip(np.einsum("...k,...k", ends - base, v) / np.einsum("...k,...k", v, v), 0.0, 1.0)
    on = base + t[..., None] * v                  # the point of the other segment nearest to each end
    d = np.linalg.norm(ends - on, axis=-1)
    best, pick = dist[parallel], np.full(len(p1), -1)
    for k in range(4):
        better = d[k] < best - 1e-9
        best, pick = np.where(better, d[k], best), np.where(better, k, pick)
    rows = np.flatnonzero(pick >= 0)
    if len(rows) == 0:
        return dist, c1, c2
    k = pick[rows]
    first = k < 2                                 # an end of the first segment against the second
    at_end, at_on = ends[k, rows], on[k, rows]
    at = np.flatnonzero(parallel)[rows]            # flat positions of the pairs that got closer
    shape = dist.shape
    dist, c1, c2 = dist.reshape(-1).copy(), c1.reshape(-1, 3).copy(), c2.reshape(-1, 3).copy()
    dist[at] = best[rows]
    c1[at] = np.where(first[:, None], at_end, at_on)
    c2[at] = np.where(first[:, None], at_on, at_end)
    return dist.reshape(shape), c1.reshape(shape + (3,)), c2.reshape(shape + (3,))


def segment_distance_m(p1, q1, p2, q2) -> np.ndarray:
    """Least 3D distance (m) of every segment pair [p1, q1] × [p2, q2] (broadcast arrays (..., 3))."""
    return closest_points(np.asarray(p1, dtype=float), np.asarray(q1, dtype=float),
                    np.asarray(p2, dtype=float), np.asarray(q2, dtype=float))[0]


def segment_ends(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return (p, p) if len(p) == 1 else (p[:-1], p[1:])


def _near_pairs(p: np.ndarray, q: np.ndarray, own: np.ndarray, chunk_pairs: int) -> tuple[np.ndarray, np.ndarray]:
    """Segment pairs (a, b) of different paths (own[a] < own[b]) that may be the closest: the gap between
    their bounding boxes is at most an upper bound of the least distance (that between two segment
    starts), with room for rounding.  Sorted by (own[a], own[b], a, b), the order of a pair-by-pair scan."""
    lo, hi, start = np.minimum(p, q).T.copy(), np.maximum(p, q).T.copy(), p.T.copy()   # (3, S): long rows
    rows = max(1, chunk_pairs // len(p))
    bound, kept = math.inf, []
    for r in range(0, len(p), rows):
        sl = slice(r, r + rows)
        gap2 = ends2 = 0.0
        for k in range(3):
            gap = np.maximum(np.maximum(lo[k, sl, None] - hi[k, None], lo[k, None] - hi[k, sl, None]), 0.0)
            end = start[k, sl, None] - start[k, None]
            gap2, ends2 = gap2 + gap * gap, ends2 + end * end
        other = own[sl, None] < own[None, :]
        bound = min(bound, math.sqrt(float(np.where(other, ends2, np.inf).min())))
        a, b = np.nonzero(other & (gap2 <= (bound * (1.0 + 1e-9) + 1e-6) ** 2))
        kept.append((a + r, b, gap2[a, b]))
    a = np.concatenate([k[0] for k in kept])
    b = np.concatenate([k[1] for k in kept])
    keep = np.concatenate([k[2] for k in kept]) <= (bound * (1.0 + 1e-9) + 1e-6) ** 2
    a, b = a[keep], b[keep]
    order = np.lexsort((b, a, own[b], own[a]))
    return a[order], b[order]


def min_path_separation_m(paths: Sequence[np.ndarray], chunk_pairs: int = 1 << 18) -> PathSeparation:
    """Exact minimum 3D distance (m) between any two of the polylines ``paths`` ((N_i, 3) each).

    Segment–segment distances (:func:`closest_points`) over every pair of segments of two different paths
    whose bounding boxes come close enough to hold the minimum (the others cannot); a one-point path
    is a point.  Returns (distance, i, j, where) with ``where`` the closest points on path i and
    path j (2, 3), the first such pair (i, j) on a tie; fewer than two paths give (inf, -1, -1, NaNs).
    """
    ps = [as_path(p, f"path {k}") for k, p in enumerate(paths)]
    if len(ps) < 2:
        return PathSeparation(math.inf, -1, -1, np.full((2, 3), np.nan))
    segs = [segment_ends(p) for p in ps]
    p = np.vstack([s[0] for s in segs])
    q = np.vstack([s[1] for s in segs])
    own = np.repeat(np.arange(len(ps)), [len(s[0]) for s in segs])
    a, b = _near_pairs(p, q, own, chunk_pairs)
    d, c1, c2 = closest_points(p[a], q[a], p[b], q[b])
    m = int(np.argmin(d))
    return PathSeparation(float(d[m]), int(own[a[m]]), int(own[b[m]]), np.array([c1[m], c2[m]]))


__all__ = ["PathSeparation", "as_path", "closest_points", "min_path_separation_m", "segment_distance_m",
           "segment_ends"]
