"""Limits of a path: parsed per joint, and checked exactly against a piecewise polynomial's extrema.

Limits are a mapping ``{"velocity": [...], "acceleration": [...], "jerk": [...],
"snap": [...] (optional), "position": [(lower, upper), ...] (optional)}``, one entry per joint
(`plant_limits` reads them from a plant file). A path's extrema are those of each polynomial
piece, at its ends and at the real roots of the next derivative.
"""
from __future__ import annotations

import math

import numpy as np

from codegen.plant.config import ConfigError

DERIVATIVES = ("position", "velocity", "acceleration", "jerk", "snap")
RATE_LIMITS = DERIVATIVES[1:]

def check_limits(tr, limits, what: str = "trajectory"):
    """Refuse (ConfigError naming joint, derivative, time and value) a path that leaves
    ``limits`` (see the module); returns the ratios peak / limit, shape (4, joints) for
    velocity to snap (nan where no limit is given)."""
    lim = parse_limits(limits, tr.joints, require=())
    peaks = tr.peaks()
    ratio = np.full((4, len(tr.joints)), np.nan)
    for k, name in enumerate(RATE_LIMITS, start=1):
        if name not in lim:
            continue
        ratio[k - 1] = peaks[k] / lim[name]
        j = int(np.argmax(ratio[k - 1]))
        if ratio[k - 1, j] > 1 + 1e-9:
            t = _where(tr, k, j)
            raise ConfigError(f"{what}: joint {tr.joints[j]} {name} {tr.evaluate(t)[k, j]:.6g} "
                              f"{_unit(tr.units[j], k)} at t = {t:.6g} s exceeds its limit "
                              f"{lim[name][j]:g}")
    if "position" in lim:
        lo, hi = lim["position"][:, 0], lim["position"][:, 1]
        for j in range(len(tr.joints)):
            for bound, side in ((lo[j], -1), (hi[j], 1)):
                t, v = _extreme(tr, j, side)
                if side * (v - bound) > 1e-12 * max(1.0, abs(bound)):
                    raise ConfigError(f"{what}: joint {tr.joints[j]} position {v:.6g} "
                                      f"{tr.units[j]} at t = {t:.6g} s is outside its range "
                                      f"[{lo[j]:g}, {hi[j]:g}]")
    return ratio


def _candidates(tr, k, j):
    """(times, values) of the extrema candidates of q_j^(k) (kept on the object: a path's
    table is not changed after it is made)."""
    memo = tr.__dict__.setdefault("_candidates", {})
    if (k, j) not in memo:
        memo[(k, j)] = _extrema(tr, k, j)
    return memo[(k, j)]


def piece_candidates(c, T: float, k: int):
    """(times in [0, T], values) of the extrema candidates of the k-th derivative of one
    piece's polynomial with coefficients ``c`` (of (t - t_s)^m): its ends and the real roots of
    the next derivative inside."""
    p = np.polynomial.Polynomial(c)
    d = p.deriv(k) if k else p
    pts = [0.0, T] + ([x.real for x in d.deriv().roots() if abs(x.imag) <= 1e-9 * max(1.0, T)
                       and 0 < x.real < T] if d.degree() > 0 else [])
    return np.array(pts), d(np.array(pts))


def _extrema(tr, k, j):
    ts, vs = [], []
    for s in range(tr.knots.size - 1):
        pts, v = piece_candidates(tr.coeffs[s, :, j], tr.knots[s + 1] - tr.knots[s], k)
        ts += list(tr.knots[s] + pts)
        vs += list(v)
    return np.array(ts), np.array(vs)


def _where(tr, k, j):
    """The time of the largest |q_j^(k)|."""
    ts, vs = _candidates(tr, k, j)
    return float(ts[int(np.argmax(np.abs(vs)))])


def _extreme(tr, j, side):
    ts, vs = _candidates(tr, 0, j)
    i = int(np.argmax(side * vs))
    return float(ts[i]), float(vs[i])


def _unit(u, k):
    return u if k == 0 else f"{u}/s" if k == 1 else f"{u}/s^{k}"



def joint_names(joints, J):
    """``joints`` as J names (default q1 .. qJ), refused when their count is not J."""
    if joints is None:
        return [f"q{j + 1}" for j in range(J)]
    joints = [str(j) for j in joints]
    if len(joints) != J:
        raise ConfigError(f"trajectory: {J} joints in the waypoints, {len(joints)} joint names {joints}")
    return joints


def positive(v, what):
    """``v`` as a positive finite float, refused naming ``what``."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ConfigError(f"trajectory: {what} must be a number, got {v!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"trajectory: {what} must be positive and finite, got {v!r}")
    return v


def parse_limits(limits, joints, require=("velocity", "acceleration")) -> dict:
    """Validate a limits mapping for ``joints``: name -> array (joints,) (position: (joints, 2)).
    Each rate limit a positive finite number per joint (or one for all); ``require``: the
    keys that must be there."""
    if not isinstance(limits, dict):
        raise ConfigError(f"trajectory limits must be a mapping with keys {list(DERIVATIVES)}, got "
                          f"{type(limits).__name__}")
    bad = set(limits) - set(DERIVATIVES) - {"joints"}
    if bad:
        raise ConfigError(f"trajectory limits: unknown key(s) {sorted(bad)}; keys: {list(DERIVATIVES)}")
    if "joints" in limits and list(limits["joints"]) != list(joints):
        raise ConfigError(f"trajectory limits are for the joints {list(limits['joints'])}, the path's are "
                          f"{list(joints)}")
    missing = [k for k in require if limits.get(k) is None]
    if missing:
        raise ConfigError(f"trajectory limits: {', '.join(missing)} missing (a limit per joint for "
                          f"{joints})")
    J = len(joints)
    out = {}
    for name in RATE_LIMITS:
        v = limits.get(name)
        if v is None:
            continue
        a = np.atleast_1d(np.asarray(v, dtype=object))
        if a.size == 1:
            a = np.repeat(a, J)
        if a.size != J:
            raise ConfigError(f"trajectory limits: {name} needs {J} values (for {joints}), got {a.size}")
        try:
            a = a.astype(float)
        except (TypeError, ValueError):
            raise ConfigError(f"trajectory limits: {name} must be numbers, got {v!r}") from None
        for j in range(J):
            if not (math.isfinite(a[j]) and a[j] > 0):
                raise ConfigError(f"trajectory limits: {name} of joint {joints[j]} must be positive and "
                                  f"finite, got {a[j]}")
        out[name] = a
    if limits.get("position") is not None:
        try:
            p = np.asarray(limits["position"], float).reshape(J, 2)
        except (TypeError, ValueError):
            raise ConfigError(f"trajectory limits: position must be one (lower, upper) per joint "
                              f"({J}), got {limits['position']!r}") from None
        if not (np.all(np.isfinite(p)) and np.all(p[:, 0] < p[:, 1])):
            raise ConfigError("trajectory limits: every position range must be finite with lower < upper")
        out["position"] = p
    return out


def plant_limits(plant, config_dir=None) -> dict:
    """The limits of a plant's links, as the mapping the Trajectory constructors take.

    Parameters
    ----------
    plant : str
        A plant name or the path of a plant file.
    config_dir : path, optional
        Where plant names are looked up.

    Returns
    -------
    dict
        ``position`` (links, 2) [rad or m] and ``velocity`` to ``snap`` (links,) per kind
        the file gives (``[limits]``; a URDF's joint ranges and velocity limits where the file
        has none), and ``"joints"``: the links, in order.
    """
    from codegen.plant import config
    cfg = plant if isinstance(plant, config.PlantConfig) else config.load(plant, config_dir)
    links = cfg.links
    out = {"joints": links}
    if links and all(c in cfg.limits for c in links):
        out["position"] = [tuple(cfg.limits[c]) for c in links]
    for kind, per_link in cfg.rate_limits.items():
        if all(c in per_link for c in links):
            out[kind] = [per_link[c] for c in links]
    return out
