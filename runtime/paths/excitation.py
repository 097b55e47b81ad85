"""Exciting paths for identification: a finite Fourier series per joint.

Swevers et al. (1997): each link follows

    q_j(t) = q0_j + c_j + sum_{k=1..N} (a_jk / (k w)) sin(k w t) - (b_jk / (k w)) cos(k w t),

w = 2 pi / T, periodic over the duration T and infinitely differentiable, so that the exact
algorithm can follow it. It starts (and, being periodic, ends) at rest at q0: c_j sets q(0) = q0
and the coefficients satisfy qd(0) = qdd(0) = q3(0) = q4(0) = 0 (four linear equations per
joint). The coefficients minimize the condition numbers of the fits identification makes
(`runtime.identify`), over M samples of a period: the links' stacked regressor, W(q, qd, qd, qdd)
of the plant's estimated parameters (`runtime.dynamics`) beside each link's friction columns
tanh(qd / v_s) and qd; on an elastic plant also each rotor's [qdd_m, tanh(qd_m / v_s), qd_m]
(its inertia and friction), taken along the links' path (q_m = q + tau / k differs from q by the
springs' deflection, a small fraction of the motion). The links' columns are those some motion
excites (QR with column pivoting at random states: a planar arm's payload has out-of-plane
parameters none can, left out as identify leaves them). The cost is log cond(links) plus the mean
over the rotors of log cond(rotor); a spring's fit is one column per joint (its condition is 1,
its accuracy the torque's amplitude). Under the plant's ``[limits]`` on a dense grid (SciPy's
SLSQP); the result
is then checked against the limits exactly: the extrema of a trigonometric polynomial are the
roots of its derivative, a polynomial of degree 2N in z = exp(i w t), and where one lies beyond
a limit the oscillation is scaled down until none does.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from codegen.plant.config import ConfigError

ORDERS = 5            # q and its derivatives 1 to 4


@dataclass
class Excitation:
    """An exciting path (from `excitation`): ``evaluate(t)``, its condition number and a random
    feasible path's beside it.

    Attributes
    ----------
    joints : list of str
        The links, in order.
    T : float
        The period and duration [s].
    q0 : numpy.ndarray
        The rest pose at t = 0 and t = T [rad or m], (J,).
    a, b : numpy.ndarray
        The Fourier coefficients, (J, N) [rad/s].
    condition, random_condition : float
        cond of the links' fit (the estimated parameters and the links' friction) of this path
        and of a random path of the same form within the limits.
    conditions, random_conditions : dict
        Per fit (``links``; an elastic plant's ``rotors``: the largest over its joints) of this
        path and the random one; ``cost`` the design's (log cond(links) + mean log cond(rotor)).
    peaks : dict
        Peak |derivative| / limit per kind (velocity, acceleration, jerk) and the position's
        margin, from the exact extrema.
    """
    plant: str
    joints: list
    T: float
    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    condition: float = math.nan
    random_condition: float = math.nan
    parameters: list = field(default_factory=list)
    peaks: dict = field(default_factory=dict)
    conditions: dict = field(default_factory=dict)
    random_conditions: dict = field(default_factory=dict)

    @property
    def omega(self) -> float:
        """The fundamental frequency w = 2 pi / T [rad/s]."""
        return 2 * math.pi / self.T

    def evaluate(self, t) -> np.ndarray:
        """q and its derivatives 1 to 4 at times t [s]: shape (5, len(t), J)."""
        t = np.atleast_1d(np.asarray(t, float))
        return _series(self.a, self.b, self.q0, self.omega, t)

    def trajectory(self, segments: int = 60):
        """The path as a `runtime.Trajectory` (degree-9 segments matching q and its derivatives
        1 to 4 at ``segments`` + 1 knots; a run's ``reference``)."""
        from .trajectory import Trajectory
        knots = np.linspace(0.0, self.T, segments + 1)
        return Trajectory.hermite(knots, self.evaluate(knots).transpose(1, 0, 2), self.joints)

    def to_csv(self, path) -> None:
        """The path sampled at 1 ms: t, then q_<joint>, qd_<joint>, qdd_<joint> per joint."""
        from codegen.files import atomic_path
        t = np.arange(round(self.T / 1e-3) + 1) * 1e-3
        v = self.evaluate(t)
        cols = ["t"] + [f"{p}_{j}" for p in ("q", "qd", "qdd") for j in self.joints]
        data = np.column_stack([t] + [v[k] for k in range(3)])
        with atomic_path(path) as part:
            np.savetxt(part, data, delimiter=",", header=",".join(cols), comments="", fmt="%.12g")


def _series(a, b, q0, w, t) -> np.ndarray:
    """(5, len(t), J): the series and its derivatives 1 to 4."""
    J, N = a.shape
    k = np.arange(1, N + 1)
    wt = np.outer(t, k * w)                              # (M, N)
    s, c = np.sin(wt), np.cos(wt)
    out = np.empty((ORDERS, t.size, J))
    # q = q0 + sum (a/(kw)) (sin kwt) - (b/(kw)) (cos kwt - 1): q(0) = q0
    out[0] = q0 + s @ (a / (k * w)).T - (c - 1) @ (b / (k * w)).T
    for d in range(1, ORDERS):                           # d/dt of (sin, cos) rotates by a quarter turn
        f = (k * w) ** (d - 1)
        ph = [(c, s), (-s, c), (-c, -s), (s, -c)][d - 1]     # qd = a cos + b sin, then on
        out[d] = ph[0] @ (a * f).T + ph[1] @ (b * f).T
    return out


def _rest_matrix(N: int) -> np.ndarray:
    """E (4, 2N) with E [a; b] = 0 the rest conditions qd, qdd, q3, q4 at t = 0 of one joint."""
    k = np.arange(1, N + 1, dtype=float)
    z = np.zeros(N)
    return np.array([np.r_[np.ones(N), z], np.r_[z, -k], np.r_[-k ** 2, z], np.r_[z, k ** 3]])


def excitation(plant, duration: float = 10.0, harmonics: int = 5, samples: int = 200, seed: int = 0,
               config_dir=None, maxiter: int = 200, columns: str = "all") -> Excitation:
    """An exciting path of a plant within its limits (see the module).

    Parameters
    ----------
    plant : str
        A plant name or the path of a plant file with ``[limits]`` (velocity, acceleration and
        jerk per link; position ranges where given).
    duration : float
        The period T [s] (the lowest frequency 1 / T).
    harmonics : int
        N, the harmonics per joint (at least 5: four coefficients go to the rest conditions).
    samples : int
        M, the samples of a period the regressor is stacked over.
    seed : int
        The random start (and the random path compared with).
    columns : str
        ``"all"``: the fits of the module (the links' estimates and friction, the rotors);
        ``"inertial"``: the links' estimated parameters alone (a plant whose friction and rotors
        are known: their columns then cost the inertial ones nothing).

    Returns
    -------
    Excitation
        The path, its condition number and a random feasible path's.

    Raises
    ------
    ConfigError
        A plant without limits, a bad duration, harmonics or samples.
    """
    from scipy.optimize import minimize
    from .limits import plant_limits
    from ..compiled.dynamics import dynamics
    from codegen.plant import config as cfgmod
    T = _positive(duration, "duration", 1e-2, 1e4)
    N = _count(harmonics, "harmonics", 5, 50)
    M = _count(samples, "samples", 10, 100_000)
    if columns not in ("all", "inertial"):
        raise ConfigError(f"columns: \"all\" or \"inertial\", got {columns!r}")
    cfg = cfgmod.load(plant, config_dir)
    lim = plant_limits(cfg)
    missing = [k for k in ("velocity", "acceleration", "jerk") if k not in lim]
    if missing:
        raise ConfigError(f"{cfg.where}: an exciting path needs the links' [limits] {missing} "
                          "(and position ranges where the joints have them)")
    d = dynamics(plant, config_dir=config_dir)
    cols = [i for i, n in enumerate(d.parameters) if n != "known"]
    J, N2 = len(d.coordinates), 2 * N - 4
    q0 = np.array([float(cfg.q0.get(c, 0.0)) for c in d.coordinates])
    limits = np.array([lim["velocity"], lim["acceleration"], lim["jerk"]], float)     # (3, J)
    pos = np.array(lim["position"], float) if "position" in lim else None
    from codegen.plant.friction import velocity_scale
    rotors = bool(cfg.model.get("transmissions"))
    unpack, conds, margins = _problem(d, q0, 2 * math.pi / T, T, N, M, limits, pos,
                                      velocity_scale(cfg.friction), rotors and columns == "all", columns == "all")
    w = 2 * math.pi / T
    rng = np.random.default_rng(seed)
    x0 = _feasible(rng.normal(size=J * N2), margins)
    a_r, b_r = unpack(x0)
    random = conds(*_exact_scale(a_r, b_r, q0, w, limits, pos))
    res = minimize(lambda x: conds(*unpack(x))["cost"], x0, method="SLSQP",
                   constraints=[{"type": "ineq", "fun": margins}], options={"maxiter": maxiter, "ftol": 1e-6})
    x = res.x
    if not np.all(margins(x) >= -1e-9):           # SLSQP ended outside the limits: shrink it inside
        try:
            x = _feasible(x, margins, shrink=0.95)
        except ConfigError:
            x = x0
    if conds(*unpack(x))["cost"] > conds(*unpack(x0))["cost"]:
        x = x0
    a, b = _exact_scale(*unpack(x), q0, w, limits, pos)
    c = conds(a, b)
    ex = Excitation(cfg.name, list(d.coordinates), T, q0, a, b, c["links"], random["links"],
                    [d.parameters[i] for i in cols], conditions=c, random_conditions=random)
    ex.peaks = _peaks(a, b, q0, w, limits, pos)
    return ex


def _problem(d, q0, w, T, N, M, limits, pos, v_s: float = 0.01, rotors: bool = False, friction: bool = True):
    """(unpack, conds, margins) of the design: x -> (a, b) over the null space of the rest
    conditions; (a, b) -> the fits' condition numbers at M samples of a period (``links``,
    ``rotors`` where the plant has them, and the design's ``cost``); the limits' margins (>= 0
    inside) on a dense grid."""
    cols = [i for i, n in enumerate(d.parameters) if n != "known"]
    J = len(d.coordinates)
    t = (np.arange(M) + 0.5) * T / M
    grid = np.linspace(0.0, T, 80 * N + 1)
    Wm = d._W.map(M)
    Z = np.linalg.svd(_rest_matrix(N))[2][4:].T          # (2N, 2N - 4): the rest conditions' null space

    def unpack(x):
        c = (Z @ x.reshape(J, -1).T).T                   # (J, 2N)
        return c[:, :N], c[:, N:]

    def cond(A):
        s = np.linalg.svd(A, compute_uv=False)
        return s[0] / max(s[-1], 1e-300)

    # the columns any motion can excite (QR with column pivoting of the regressor at random
    # states, as identify finds them): a planar arm's payload has out-of-plane ones that none can
    rng = np.random.default_rng(0)
    qs, vs_, as_ = (rng.uniform(-s_, s_, (M, J)) for s_ in (math.pi, 2.0, 2.0))
    Wr = np.array(Wm(qs.T, vs_.T, vs_.T, as_.T)).reshape(J, M, -1).transpose(1, 0, 2)[:, :, cols]
    from codegen.spatial.base_parameters import identifiable_columns
    cols = [cols[i] for i in identifiable_columns(Wr.reshape(M * J, -1))]

    def conds(a, b):
        v = _series(a, b, q0, w, t)
        W = np.array(Wm(v[0].T, v[1].T, v[1].T, v[2].T)).reshape(J, M, -1).transpose(1, 0, 2)[:, :, cols]
        fr = np.zeros((M, J, 2 * J if friction else 0))  # each link's tanh(qd / v_s), qd (identify's columns)
        for j in range(J if friction else 0):
            fr[:, j, 2 * j], fr[:, j, 2 * j + 1] = np.tanh(v[1][:, j] / v_s), v[1][:, j]
        out = {"links": cond(np.concatenate([W, fr], axis=2).reshape(M * J, -1))}
        out["cost"] = math.log(out["links"])
        if rotors:
            r = [cond(np.column_stack([v[2][:, j], np.tanh(v[1][:, j] / v_s), v[1][:, j]])) for j in range(J)]
            out["rotors"] = max(r)
            out["cost"] += float(np.mean(np.log(r)))
        return out

    def margins(x):
        v = _series(*unpack(x), q0, w, grid)
        out = [(1 - np.abs(v[k]) / limits[k - 1]).ravel() for k in (1, 2, 3)]
        if pos is not None:
            out += [(v[0] - pos[:, 0]).ravel(), (pos[:, 1] - v[0]).ravel()]
        return np.concatenate(out)
    return unpack, conds, margins


def _feasible(x, margins, shrink: float = 0.7) -> np.ndarray:
    """``x`` scaled down until every grid margin holds (the oscillation shrinks with it)."""
    x = np.asarray(x, float)
    for _ in range(200):
        if np.all(margins(x) >= 0):
            return x
        x = shrink * x
    raise ConfigError("no exciting path within the limits was found (are the position ranges "
                      "around the start pose?)")


def _extrema(a, b, w, order):
    """Exact extrema of the order-th derivative of one joint's oscillation over a period: the
    values at the real roots in [0, 2 pi) of the next derivative (a trigonometric polynomial,
    as a polynomial in z = exp(i w t) of degree 2N), and its value at t = 0."""
    N = a.size
    k = np.arange(1, N + 1)
    f = (k * w) ** order                                 # next derivative: order + 1
    # d^(order+1) of (a/(kw)) sin - (b/(kw)) cos: coefficients of sin and cos after rotation
    ph = [(1, 0, 0, 1), (0, 1, -1, 0), (-1, 0, 0, -1), (0, -1, 1, 0)][order]
    A = f * (ph[0] * a + ph[1] * b)                      # cos coefficient
    B = f * (ph[2] * a + ph[3] * b)                      # sin coefficient
    # sum A_k cos(k x) + B_k sin(k x) = Re sum (A_k - i B_k) z^k, z = e^{ix}: times z^N,
    # the polynomial sum_k ((A_k - iB_k)/2) z^(N+k) + ((A_k + iB_k)/2) z^(N-k)
    poly = np.zeros(2 * N + 1, complex)
    for kk in range(1, N + 1):
        poly[N + kk] += (A[kk - 1] - 1j * B[kk - 1]) / 2
        poly[N - kk] += (A[kk - 1] + 1j * B[kk - 1]) / 2
    roots = np.roots(poly[::-1]) if np.any(poly) else np.array([])
    xs = np.angle(roots[np.abs(np.abs(roots) - 1) < 1e-6]) % (2 * math.pi)
    return np.r_[xs, 0.0] / w


def _values(a, b, q0j, w, order, t):
    v = _series(a[None], b[None], np.array([q0j]), w, np.atleast_1d(t))
    return v[order][:, 0]


def _peaks(a, b, q0, w, limits, pos) -> dict:
    """Peak |derivative| / limit per kind and joint, and the position's extremes, exact."""
    J = a.shape[0]
    out = {}
    for order, name in ((1, "velocity"), (2, "acceleration"), (3, "jerk")):
        out[name] = [float(np.abs(_values(a[j], b[j], q0[j], w, order, _extrema(a[j], b[j], w, order))).max()
                           / limits[order - 1, j]) for j in range(J)]
    ext = [_values(a[j], b[j], q0[j], w, 0, _extrema(a[j], b[j], w, 0)) for j in range(J)]
    out["position"] = [[float(e.min()), float(e.max())] for e in ext]
    if pos is not None:
        out["position_inside"] = bool(all(e.min() >= pos[j, 0] - 1e-12 and e.max() <= pos[j, 1] + 1e-12
                                          for j, e in enumerate(ext)))
    return out


def _exact_scale(a, b, q0, w, limits, pos):
    """(a, b) scaled down, joint by joint, until the exact extrema are within the limits."""
    a, b = a.copy(), b.copy()
    for j in range(a.shape[0]):
        for _ in range(100):
            ok = all(np.abs(_values(a[j], b[j], q0[j], w, o, _extrema(a[j], b[j], w, o))).max()
                     <= limits[o - 1, j] for o in (1, 2, 3))
            if ok and pos is not None:
                e = _values(a[j], b[j], q0[j], w, 0, _extrema(a[j], b[j], w, 0))
                ok = e.min() >= pos[j, 0] and e.max() <= pos[j, 1]
            if ok:
                break
            a[j], b[j] = 0.99 * a[j], 0.99 * b[j]
    return a, b


def _positive(v, what, lo, hi) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
        raise ConfigError(f"{what}: a number from {lo:g} to {hi:g}, got {v!r}")
    return float(v)


def _count(v, what, lo, hi) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
        raise ConfigError(f"{what}: a whole number from {lo} to {hi}, got {v!r}")
    return int(v)
