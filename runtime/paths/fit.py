"""Time-stamped samples fitted by the least-squares spline of `Trajectory.from_samples`."""
from __future__ import annotations

import math

import numpy as np

from codegen.plant.config import ConfigError

from .limits import joint_names, positive


def fit_samples(cls, t, q, tolerance, joints, units, limits):
    """The fit of `Trajectory.from_samples`."""
    from scipy.interpolate import make_lsq_spline
    t = np.asarray(t, float)
    q = np.asarray(q, float)
    if q.ndim == 1:
        q = q[:, None]
    if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.size:
        raise ConfigError(f"trajectory samples: t has shape {t.shape} and q {q.shape}; expected "
                          "(samples,) and (samples, joints)")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise ConfigError("trajectory samples: a time or a position is NaN or infinite")
    if not np.all(np.diff(t) > 0):
        i = int(np.argmax(~(np.diff(t) > 0)))
        raise ConfigError(f"trajectory samples: times must be strictly increasing (sample {i + 1} at "
                          f"t = {t[i + 1]:g} s follows t = {t[i]:g} s)")
    if t.size < 12:
        raise ConfigError(f"trajectory samples: a degree-5 fit needs at least 12 samples, got {t.size}")
    tolerance = positive(tolerance, "tolerance")
    joints = joint_names(joints, q.shape[1])
    k = 5
    best = None
    lo, hi = 0, t.size // 2 - k - 1          # interior knots: the fewest that meet the tolerance
    while lo <= hi:
        n = (lo + hi) // 2
        inner = np.linspace(t[0], t[-1], n + 2)[1:-1]
        kn = np.r_[[t[0]] * (k + 1), inner, [t[-1]] * (k + 1)]
        try:
            spl = make_lsq_spline(t, q, kn, k=k)
            dev = float(np.max(np.abs(spl(t) - q)))
        except (ValueError, np.linalg.LinAlgError):
            dev = math.inf
        if dev <= tolerance:
            best, hi = (spl, np.r_[t[0], inner, t[-1]], dev), n - 1
        else:
            lo = n + 1
    if best is None:
        raise ConfigError(f"trajectory samples: no degree-5 spline with at most one knot per two "
                          f"samples fits within the tolerance {tolerance:g} (the samples are noisier "
                          "or sharper than that; raise the tolerance)")
    spl, breaks, dev = best
    traj = cls._from_bspline(spl, breaks, joints, units)
    traj.deviation = dev
    if limits is not None:
        traj.check(limits, "fitted trajectory")
    return traj
