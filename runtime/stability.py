"""Is a fixed step h stable for the closed loop? An estimate for a warning, never a refusal.

The compiled step of the run's mode maps (x_n, z_n) to (x_n+1, z_n+1): plant, estimates
and integrated references by one RK4 step with the controller's input held (its memory z
updated). Its Jacobian, by central differences after the first step, has spectral radius
rho(h); the growth rate of the linearized loop is sigma(h) = log(rho(h)) / h [1/s]. A step
that is too large shows as a growth rate well beyond the one the same loop has at h / 10
(where the discretization is accurate): sigma(h) > 2 sigma(h / 10) + 20 / s (an e-fold in
50 ms or less, the divergence within a fraction of a second that users meet). A loop that
grows at every step size (an unstable linearization at the start) is not the step's fault
and is not reported. The largest safe step is found by bisection on the same criterion.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

MARGIN = 20.0        # [1/s] growth beyond the accurate step's that counts as the step's fault


def spectral_radius(lib, step: str, theta, x0, h: float) -> float:
    """rho of d(x, z)_{n+1} / d(x, z)_n of the compiled step ``step`` at the state after its
    first step from x0 (memory zero) with step h [s]."""
    return _radius(lib, step, np.asarray(theta, float).tobytes(), np.asarray(x0, float).tobytes(),
                   float(h))


@lru_cache(maxsize=512)
def _radius(lib, step, theta, x0, h):
    f = lib.function(step)
    th, x0 = np.frombuffer(theta), np.frombuffer(x0)
    nx, nz = x0.size, f.size1_in(2)
    r = f(0.0, x0, np.zeros(nz), th, h)
    v = np.r_[np.array(r[0]).ravel(), np.array(r[3]).ravel()]
    if not np.all(np.isfinite(v)):
        return math.inf
    n = v.size
    d = 1e-6 * np.maximum(1.0, np.abs(v))
    V = np.tile(v[:, None], (1, 2 * n))               # columns: v + d_j e_j, then v - d_j e_j
    V[np.arange(n), np.arange(n)] += d
    V[np.arange(n), n + np.arange(n)] -= d
    out = lib.mapped(step, 2 * n)(h, V[:nx], V[nx:] if nz else np.zeros((0, 2 * n)), th, h)
    F = np.vstack([np.array(out[0]), np.array(out[3])]) if nz else np.array(out[0])
    J = (F[:, :n] - F[:, n:]) / (2 * d)
    if not np.all(np.isfinite(J)):
        return math.inf
    return float(np.abs(np.linalg.eigvals(J)).max())


def growth_rate(lib, step, theta, x0, h) -> float:
    """sigma(h) = log(rho(h)) / h [1/s] of the linearized sampled loop."""
    r = spectral_radius(lib, step, theta, x0, h)
    return math.inf if not math.isfinite(r) else math.log(max(r, 1e-300)) / h


def step_too_large(lib, step, theta, x0, h) -> bool:
    """Whether h makes the linearized loop grow much faster than it does at h / 10."""
    s = growth_rate(lib, step, theta, x0, h)
    if s <= 1e-6:
        return False
    return s > 2 * max(growth_rate(lib, step, theta, x0, h / 10), 0.0) + MARGIN


def largest_safe_step(lib, step, theta, x0, h) -> float:
    """The largest h' <= h [s] (to 5 %) that :func:`step_too_large` does not flag."""
    lo, hi = 0.0, h
    while hi - lo > 0.05 * hi:
        mid = 0.5 * (lo + hi) if lo > 0 else hi / 4
        if step_too_large(lib, step, theta, x0, mid):
            hi = mid
        else:
            lo = mid
    return lo
