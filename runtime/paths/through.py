"""`Trajectory.through`: a path through waypoints without stopping, a time per segment, its
overshoot bounded.

Between waypoints each segment is the degree-9 Hermite polynomial with the waypoints'
positions and velocities at its ends and acceleration, jerk and snap zero there (so the path's
derivatives 0 to 4 are continuous). The velocity at an interior waypoint is, per joint, the
harmonic mean of the two adjacent chords' slopes where they have one sign (Fritsch and Butland's
monotone choice) and zero where the joint turns there; a segment whose joint leaves the range of
its two waypoints by more than ``margin`` times their distance has the velocities at its ends
halved until it does not (zero velocities give the rest-to-rest step, which never overshoots).
Each segment's time starts at the rest-to-rest segment's and is rescaled, segment by segment,
until its binding limit is reached (a few passes; the velocities follow the times); a last
common factor makes every limit hold exactly. Where the result would take longer than stopping
at every waypoint, the rest-to-rest path is returned instead: ``through`` is never slower.
"""
from __future__ import annotations

import numpy as np

from .limits import RATE_LIMITS, piece_candidates

MARGIN = 0.05          # overshoot allowed beyond a segment's two waypoints: 5 % of their distance
PASSES = 12            # rescaling passes of the segments' times


def _segment_extrema(coeffs, T, k):
    """(J,) min and max of q^(k) over one segment (coefficients (10, J)), exact."""
    v = [piece_candidates(coeffs[:, j], T, k)[1] for j in range(coeffs.shape[1])]
    return np.array([x.min() for x in v]), np.array([x.max() for x in v])


def _velocities(W, T, damp):
    """(points, joints) waypoint velocities: zero at the ends and where a joint turns, else the
    harmonic mean of the adjacent chords' slopes, times ``damp`` (points, joints) in [0, 1]."""
    m = np.diff(W, axis=0) / T[:, None]                     # (S, J) chord slopes
    v = np.zeros_like(W)
    a, b = m[:-1], m[1:]
    same = a * b > 0
    v[1:-1] = np.where(same, 2 * a * b / np.where(same, a + b, 1.0), 0.0)
    return v * damp


def _build(cls, W, T, damp, joints, units, t0):
    v = _velocities(W, T, damp)
    D = np.zeros((W.shape[0], 5, W.shape[1]))
    D[:, 0], D[:, 1] = W, v
    return cls.hermite(t0 + np.concatenate([[0.0], np.cumsum(T)]), D, joints, units)


def _bound_overshoot(cls, W, T, damp, margin, joints, units, t0):
    """``damp`` halved at the ends of every segment and joint that overshoots, until none does."""
    for _ in range(60):
        tr = _build(cls, W, T, damp, joints, units, t0)
        bad = False
        for s in range(T.size):
            lo, hi = _segment_extrema(tr.coeffs[s], T[s], 0)
            a, b = np.minimum(W[s], W[s + 1]), np.maximum(W[s], W[s + 1])
            slack = margin * (b - a) + 1e-12 * np.maximum(1.0, np.abs(W).max())
            over = (lo < a - slack) | (hi > b + slack)
            if over.any():
                bad = True
                damp[s, over] *= 0.5
                damp[s + 1, over] *= 0.5
        if not bad:
            return tr
    damp[:] = 0.0
    return _build(cls, W, T, damp, joints, units, t0)


def _ratio(tr, s, lim):
    """max over derivatives k and joints of (peak of q^(k) on segment s / its limit)^(1/k)."""
    r = 0.0
    T = tr.knots[s + 1] - tr.knots[s]
    for k, name in enumerate(RATE_LIMITS, start=1):
        if name in lim:
            lo, hi = _segment_extrema(tr.coeffs[s], T, k)
            peak = np.maximum(np.abs(lo), np.abs(hi))
            r = max(r, float(np.max((peak / lim[name]) ** (1 / k))))
    return r


def through(cls, W, lim, joints, units, t0, rest, margin=MARGIN):
    """The path (see the module) through ``W`` (points, joints) within the parsed limits
    ``lim``; ``rest``: the rest-to-rest path through the same waypoints (its segments' times
    start the search, and it is returned where this one would be slower); ``margin``: the
    overshoot allowed, a fraction of each segment's distance per joint (None: unbounded)."""
    T = np.diff(rest.knots).astype(float)
    damp = np.ones_like(W)
    make = (lambda: _build(cls, W, T, damp, joints, units, t0)) if margin is None else \
        (lambda: _bound_overshoot(cls, W, T, damp, margin, joints, units, t0))
    for _ in range(PASSES):
        tr = make()
        r = np.array([_ratio(tr, s, lim) for s in range(T.size)])
        if np.all(np.abs(r - 1.0) < 1e-3):
            break
        T *= np.where(r > 0, r, 1.0)
    tr = make()
    s = max(_ratio(tr, k, lim) for k in range(T.size))
    if s > 1.0:                   # the last common factor: every limit holds
        tr = tr.scaled(s)
        tr = cls(tr.knots - tr.knots[0] + t0, tr.coeffs, joints, units)
    return rest if tr.duration > rest.duration else tr
