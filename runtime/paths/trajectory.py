"""Desired link paths as data: piecewise polynomials with continuous derivatives up to snap.

The exact ACTCRC needs the desired path q_d and its derivatives 1 to 4: the motor reference
q_mr = q_r + K^-1 (H qdd_r + C qd_r + g) enters the law through its second derivative. A
`Trajectory` holds per joint a piecewise polynomial (knots t_0 < ... < t_S [s],
coefficients of (t - t_s)^k in the joint's unit) and evaluates it and its derivatives exactly.
Its constructors make paths whose derivatives 0 to 4 are continuous:

- `Trajectory.rest_to_rest`: degree-9 segments at rest (derivatives 1 to 4 zero) at
  every waypoint, each as short as the limits allow;
- `Trajectory.through`: degree-9 Hermite segments through every waypoint without stopping
  (C^4), a time per segment within the limits, its overshoot bounded (`runtime.paths.through`);
- `Trajectory.from_samples`: time-stamped positions fitted by a degree-5 (C^4)
  least-squares spline within a tolerance;
- `Trajectory.hermite`: derivatives 0 to 4 given at knots (say, an expression path
  sampled), joined by degree-9 Hermite segments.

Limits (`runtime.paths.limits`) are verified exactly on a constructed path (`Trajectory.peaks`);
before ``t_0`` and after the end the path holds its first and last pose at rest.
"""
from __future__ import annotations

from math import factorial
from pathlib import Path

import numpy as np

from codegen.derive.reference import CAP, DEGREE_1, table_size, taylor_shift
from codegen.files import atomic_path
from codegen.limits import MAX_PATH_SECONDS, MAX_WAYPOINT
from codegen.plant.config import ConfigError

from .fit import fit_samples
from .limits import RATE_LIMITS, _candidates, check_limits, joint_names, parse_limits

# peaks of the k-th derivative of the degree-9 rest-to-rest step p(s) = 126 s^5 - 420 s^6 +
# 540 s^7 - 315 s^8 + 70 s^9 on [0, 1] (p(0) = 0, p(1) = 1, derivatives 1 to 4 zero at both ends)
STEP9 = np.array([0, 0, 0, 0, 0, 126, -420, 540, -315, 70], float)
STEP9_PEAKS = {1: 2.4609375, 2: 9.371976216962981, 3: 78.75, 4: 622.5327354977608}


class Trajectory:
    """A desired path as data: per joint a piecewise polynomial.

    Parameters
    ----------
    knots : numpy.ndarray
        (S + 1,) increasing [s].
    coeffs : numpy.ndarray
        (S, D + 1, J): coefficient k of segment s, joint j multiplies (t - knots[s])^k.
    joints : list of str
        The joints' names.
    units : list of str
        Per joint "rad" or "m".

    Made by ``rest_to_rest``, ``through``, ``from_samples`` or ``hermite`` (derivatives 0 to 4
    continuous); ``evaluate(t)`` gives the path and its derivatives 1 to 4, shape
    (len(t), 5, J).
    """

    def __init__(self, knots, coeffs, joints=None, units=None):
        try:
            knots = np.asarray(knots, float)
            coeffs = np.asarray(coeffs, float)
        except (TypeError, ValueError):
            raise ConfigError("trajectory: knots and coefficients must be numbers") from None
        if knots.ndim != 1 or knots.size < 2:
            raise ConfigError(f"trajectory: knots must be a vector of at least 2 times, got shape {knots.shape}")
        if not np.all(np.isfinite(knots)) or not np.all(np.diff(knots) > 0):
            raise ConfigError("trajectory: knot times must be finite and strictly increasing")
        if knots[-1] - knots[0] > MAX_PATH_SECONDS or np.abs(knots).max() > 1e3 * MAX_PATH_SECONDS:
            raise ConfigError(f"trajectory: {knots[-1] - knots[0]:.3g} s from the first knot to the last, more "
                              f"than {MAX_PATH_SECONDS:g} s (are the waypoints or limits in their units?)")
        if coeffs.ndim != 3 or coeffs.shape[0] != knots.size - 1:
            raise ConfigError(f"trajectory: coefficients must have shape (segments {knots.size - 1}, "
                              f"degree + 1, joints), got {coeffs.shape}")
        if not np.all(np.isfinite(coeffs)):
            raise ConfigError("trajectory: a coefficient is not finite")
        J = coeffs.shape[2]
        joints = [f"q{j + 1}" for j in range(J)] if joints is None else [str(j) for j in joints]
        if len(joints) != J:
            raise ConfigError(f"trajectory: {len(joints)} joint names for {J} joints")
        units = ["rad"] * J if units is None else [str(u) for u in units]
        if len(units) != J:
            raise ConfigError(f"trajectory: {len(units)} units for {J} joints")
        if coeffs.shape[1] < 10:              # at least degree 9: every table has room for snap
            coeffs = np.concatenate([coeffs, np.zeros((coeffs.shape[0], 10 - coeffs.shape[1], J))], axis=1)
        self.knots, self.coeffs, self.joints, self.units = knots, coeffs, joints, units

    # -- what it is ---------------------------------------------------------------------
    @property
    def duration(self) -> float:
        """t_S - t_0 [s]."""
        return float(self.knots[-1] - self.knots[0])

    @property
    def degree(self) -> int:
        """The pieces' polynomial degree."""
        return self.coeffs.shape[1] - 1

    def __repr__(self):
        return (f"Trajectory({len(self.joints)} joints {self.joints}, {self.knots.size - 1} segments "
                f"of degree {self.degree}, t = {self.knots[0]:g} .. {self.knots[-1]:g} s)")

    # -- evaluation -----------------------------------------------------------------------
    def evaluate(self, t):
        """The path and its derivatives 1 to 4 at t [s]: shape (5, joints) for a scalar t,
        (len(t), 5, joints) for a vector. Outside [t_0, t_S]: the end pose, at rest."""
        scalar = np.ndim(t) == 0
        t = np.atleast_1d(np.asarray(t, float))
        out = np.zeros((t.size, 5, self.coeffs.shape[2]))
        s = np.clip(np.searchsorted(self.knots, t, side="right") - 1, 0, self.knots.size - 2)
        tau = np.clip(t, self.knots[0], self.knots[-1]) - self.knots[s]
        c = self.coeffs[s]                                  # (n, D + 1, J)
        # the k-th derivative / k! is coefficient k of the polynomial shifted to tau (the same
        # steps as the compiled and the exported evaluators)
        der = taylor_shift([c[:, m] for m in range(c.shape[1])], tau[:, None])
        for k in range(5):
            out[:, k] = der[k]
        outside = (t < self.knots[0]) | (t > self.knots[-1])
        out[outside, 1:] = 0.0
        return out[0] if scalar else out

    def __call__(self, t):
        return self.evaluate(t)

    def table(self, cap: int = CAP) -> np.ndarray:
        """The flat reference table a library built with ``reference="table"`` and the
        exported C read (layout: `codegen.derive.reference`), at most ``cap`` segments."""
        return table_of(self, cap)

    def peaks(self) -> np.ndarray:
        """(5, joints): the largest |q^(k)| over the path for k = 0 to 4, exact to round-off
        (every piece's extrema: its ends and the real roots of the next derivative inside)."""
        J = self.coeffs.shape[2]
        return np.array([[np.abs(_candidates(self, k, j)[1]).max() for j in range(J)] for k in range(5)])

    def check(self, limits, what: str = "trajectory"):
        """Refuse (ConfigError naming joint, derivative, time and value) a path that leaves
        ``limits`` (see the module); returns the ratios peak / limit, shape (4, joints) for
        velocity to snap (nan where no limit is given)."""
        return check_limits(self, limits, what)

    def scaled(self, s: float) -> "Trajectory":
        """The same path in time stretched by s > 0 (t -> t_0 + s (t - t_0)): the k-th
        derivative divided by s^k."""
        k = np.arange(self.coeffs.shape[1])
        return Trajectory(self.knots[0] + s * (self.knots - self.knots[0]),
                          self.coeffs / s ** k[None, :, None], self.joints, self.units)

    def to_dict(self) -> dict:
        """Plain lists (knots, coeffs, joints, units): what ``Trajectory(**d)`` and a run's
        ``reference`` take back (JSON-safe)."""
        return {"knots": self.knots.tolist(), "coeffs": self.coeffs.tolist(), "joints": list(self.joints),
                "units": list(self.units)}

    # -- files --------------------------------------------------------------------------
    def save(self, path) -> Path:
        """Write the table as NPZ (knots [s], coeffs, joints, units, format)."""
        path = Path(path)
        if path.suffix != ".npz":
            raise ConfigError(f"trajectory: save to a .npz file, got {path.name!r}")
        with atomic_path(path) as tmp:
            np.savez(tmp, format=np.array("actcrc-trajectory-1"), knots=self.knots, coeffs=self.coeffs,
                     joints=np.array(self.joints), units=np.array(self.units))
        return path

    @classmethod
    def load(cls, path) -> "Trajectory":
        """Read a table written by `save` (no pickled objects are read)."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as f:
                if "format" not in f or str(f["format"]) != "actcrc-trajectory-1":
                    raise ConfigError(f"{path}: not a trajectory file (no actcrc-trajectory-1 header)")
                return cls(f["knots"], f["coeffs"], [str(x) for x in f["joints"]],
                           [str(x) for x in f["units"]])
        except (OSError, ValueError, KeyError) as e:
            raise ConfigError(f"{path}: cannot read a trajectory: {e}") from None

    # -- constructors -----------------------------------------------------------------------
    @classmethod
    def rest_to_rest(cls, waypoints, limits, joints=None, units=None, t0: float = 0.0) -> "Trajectory":
        """Degree-9 segments from waypoint to waypoint, derivatives 1 to 4 zero at each, each
        segment as short as the limits allow: T = max over joints and k of
        (c_k |dq_j| / limit_k,j)^(1/k), c_k = 2.461, 9.372, 78.75, 622.5 (snap only if given).
        ``waypoints`` (points, joints)."""
        W, joints, lim = _prepared(waypoints, limits, joints)
        knots, coeffs = [t0], []
        for a, b in zip(W[:-1], W[1:]):
            d = b - a
            T = 0.0
            for k in range(1, 5):
                if RATE_LIMITS[k - 1] in lim:
                    T = max(T, float(np.max((STEP9_PEAKS[k] * np.abs(d) / lim[RATE_LIMITS[k - 1]]) ** (1 / k))))
            if T == 0.0:
                raise ConfigError("trajectory: two consecutive waypoints are equal (a segment of no motion)")
            c = np.zeros((10, W.shape[1]))
            c[0] = a
            c[5:] = (STEP9[5:, None] / T ** np.arange(5, 10)[:, None]) * d[None, :]
            coeffs.append(c)
            knots.append(knots[-1] + T)
        return cls(knots, coeffs, joints, units)

    @classmethod
    def through(cls, waypoints, limits, joints=None, units=None, t0: float = 0.0,
                margin: float | None = 0.05) -> "Trajectory":
        """Through every waypoint without stopping, at rest at both ends, derivatives 0 to 4
        continuous: degree-9 Hermite segments, a time per segment (each rescaled until its
        binding limit is reached), the waypoint velocities monotone (Fritsch-Butland) and
        damped until no joint leaves a segment's two waypoints by more than ``margin`` times
        their distance (None: unbounded); never slower than `rest_to_rest` (returned where it
        would be). Verified by `peaks` (exact extrema). See `runtime.paths.through`."""
        from .through import through
        W, joints, lim = _prepared(waypoints, limits, joints)
        rest = cls.rest_to_rest(W, limits, joints, units, t0)
        traj = through(cls, W, lim, joints, units, t0, rest, margin)
        traj.check(limits, "trajectory through the waypoints")   # position range, and the rates
        return traj

    @classmethod
    def from_samples(cls, t, q, tolerance: float, joints=None, units=None, limits=None) -> "Trajectory":
        """Time-stamped positions ``q`` (samples, joints) at ``t`` [s] fitted by a degree-5
        least-squares spline (continuous derivatives up to the fourth) with the fewest uniform
        knots, at most one per two samples, whose largest deviation from the samples is within
        ``tolerance``; refused when no such fit exists. ``.deviation`` holds the largest one."""
        return fit_samples(cls, t, q, tolerance, joints, units, limits)

    @classmethod
    def hermite(cls, t, derivatives, joints=None, units=None) -> "Trajectory":
        """Degree-9 segments matching the given derivatives 0 to 4 at every knot ``t`` (S + 1,)
        [s]; ``derivatives`` (S + 1, 5, joints). Continuous up to the fourth derivative by
        construction; how an expression path is sampled into a table."""
        t = np.asarray(t, float)
        Dv = np.asarray(derivatives, float)
        if Dv.ndim != 3 or Dv.shape[:2] != (t.size, 5):
            raise ConfigError(f"trajectory: derivatives must have shape ({t.size}, 5, joints), got {Dv.shape}")
        if not np.all(np.isfinite(Dv)):
            raise ConfigError("trajectory: a derivative is NaN or infinite")
        if not np.all(np.diff(t) > 0):
            raise ConfigError("trajectory: knot times must be strictly increasing")
        coeffs = []
        for s in range(t.size - 1):
            coeffs.append(_hermite9(Dv[s], Dv[s + 1], t[s + 1] - t[s]))
        return cls(t, coeffs, joints, units)

    @classmethod
    def _from_bspline(cls, spl, breaks, joints, units):
        """The power-basis table of a scipy BSpline over its distinct breakpoints."""
        breaks = np.asarray(breaks, float)
        k = spl.k
        coeffs = np.stack([np.stack([np.atleast_1d(spl(b, nu=m)) / factorial(m) for m in range(k + 1)])
                           for b in breaks[:-1]])
        return cls(breaks, coeffs, joints, units)


def table_of(tr, cap: int = CAP) -> np.ndarray:
    """`Trajectory.table`: the flat table, refused beyond ``cap`` segments or degree 9."""
    S, J = tr.knots.size - 1, tr.coeffs.shape[2]
    if S > cap:
        raise ConfigError(f"trajectory: {S} segments, more than the {cap} a reference table holds "
                          "(fewer waypoints, or a coarser fit: a larger tolerance)")
    if np.any(tr.coeffs[:, DEGREE_1:] != 0.0):
        raise ConfigError(f"trajectory: degree {tr.degree}; a reference table holds degree 9 at most")
    out = np.zeros(table_size(J, cap))
    out[:3] = S, tr.knots[0], tr.knots[-1]
    out[3:3 + S + 1] = tr.knots
    out[3 + S + 1:3 + cap + 1] = tr.knots[-1] + np.arange(1, cap - S + 1)
    c = tr.coeffs[:, :DEGREE_1]                                   # (S, 10, J): joints innermost
    out[3 + cap + 1:3 + cap + 1 + c.size] = c.ravel()
    return out


def _hermite9(a, b, T):
    """Coefficients (10, J) of the degree-9 polynomial on [0, T] with derivatives 0 to 4
    a (5, J) at 0 and b (5, J) at T."""
    J = a.shape[1]
    c = np.zeros((10, J))
    for m in range(5):
        c[m] = a[m] / factorial(m)
    # remaining c_5..c_9 from the conditions at T: sum_m c_m m!/(m-k)! T^(m-k) = b_k
    A = np.array([[factorial(m) / factorial(m - k) * T ** (m - k) for m in range(5, 10)] for k in range(5)])
    rhs = np.array([b[k] - sum(c[m] * factorial(m) / factorial(m - k) * T ** (m - k) for m in range(k, 5))
                    for k in range(5)])
    c[5:] = np.linalg.solve(A, rhs)
    return c


def _prepared(waypoints, limits, joints):
    """(waypoints (points, joints), joint names, parsed limits), every waypoint inside its
    joint's range; the names default to the limits mapping's ``joints``."""
    W = _waypoints(waypoints)
    if joints is None and isinstance(limits, dict) and "joints" in limits:
        joints = list(limits["joints"])
    joints = joint_names(joints, W.shape[1])
    lim = parse_limits(limits, joints)
    _inside(W, lim, joints)
    return W, joints, lim


def _waypoints(W):
    try:
        W = np.asarray(W, float)
    except (TypeError, ValueError):
        raise ConfigError("trajectory: waypoints must be numbers, (points, joints)") from None
    if W.ndim == 1:
        W = W[:, None]
    if W.ndim != 2:
        raise ConfigError(f"trajectory: waypoints must have shape (points, joints), got {W.shape}")
    if W.shape[0] < 2:
        raise ConfigError(f"trajectory: at least two waypoints are needed, got {W.shape[0]}")
    if not np.all(np.isfinite(W)):
        i, j = np.argwhere(~np.isfinite(W))[0]
        raise ConfigError(f"trajectory: waypoint {i + 1}, joint {j + 1} is not finite ({W[i, j]})")
    if np.any(np.abs(W) > MAX_WAYPOINT):
        i, j = np.argwhere(np.abs(W) > MAX_WAYPOINT)[0]
        raise ConfigError(f"trajectory: waypoint {i + 1}, joint {j + 1} is {W[i, j]:g}, beyond +-{MAX_WAYPOINT:g} "
                          "(rad or m)")
    return W


def _inside(W, lim, joints):
    if "position" not in lim:
        return
    lo, hi = lim["position"][:, 0], lim["position"][:, 1]
    for i, w in enumerate(W):
        for j in range(W.shape[1]):
            if not lo[j] <= w[j] <= hi[j]:
                raise ConfigError(f"trajectory: waypoint {i + 1} puts joint {joints[j]} at {w[j]:g}, "
                                  f"outside its range [{lo[j]:g}, {hi[j]:g}]")
