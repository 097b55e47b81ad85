"""Recursive rigid-body dynamics of a serial arm in CasADi SX (Featherstone's spatial algebra).

The passivity form of the recursive Newton-Euler algorithm (Niemeyer and Slotine) computes,
with two velocities, the law's rigid-body part

    tau(q, qd, qd_r, qdd_r; phi) = H(q) qdd_r + C(q, qd) qd_r + g(q)

with a C for which dH/dt - 2C is skew: per body, with v = J qd, v_r = J qd_r and the
recursive reference acceleration a_r = J qdd_r + dJ/dt qd_r + v x v_r,

    f = I a_r + 1/2 [ v x* (I v_r) + v_r x* (I v) - I (v x v_r) ],

so that f = I (J qdd_r + dJ/dt qd_r) + B(v) v_r with B(v) u = 1/2 [v x* I u + u x* I v +
I (v x u)], skew in u; :func:`passive_force` computes it in 3-vectors (the linear velocity of
v_r drops out). With qd_r = qd it is the ordinary RNEA. Everything is linear in the
inertial parameters phi (10 per body, :data:`codegen.plant.urdf.PHI`), so the regressor is the
Jacobian with respect to phi. Never a SymPy closed form.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from codegen.plant.urdf import Arm


def _skew(v):
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0))


def _cross(a, b):
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


# Spatial vectors as pairs of 3-vectors (angular, linear), never as 6x6 matrices: the SX graph
# then holds only the products that are not structurally zero.

def crm(v, u):
    """Spatial motion cross product v x u."""
    return _cross(v[0], u[0]), _cross(v[0], u[1]) + _cross(v[1], u[0])


def _add(*vs):
    return tuple(sum(parts[1:], parts[0]) for parts in zip(*vs))


def _scale(c, v):
    return c * v[0], c * v[1]


def passive_force(phi, v, v_r, a_r):
    """A body's force f = I a_r + 1/2 [v x* (I v_r) + v_r x* (I v) - I (v x v_r)] in 3-vectors
    (angular, linear) about its origin, linear in its 10 parameters (m, h, I_o): with
    beta = a_r,lin + w_r x v_lin,

        f_ang = I_o (alpha_r - 1/2 w x w_r) + 1/2 [w x I_o w_r + w_r x I_o w] + h x beta
        f_lin = m beta - h x alpha_r + w_r x (w x h)

    (the spatial products expanded; the mass terms of the two cross products cancel), three
    3 x 3 products instead of three spatial ones and two spatial cross products."""
    m, h, I = _inertia_params(phi)
    (w, v_lin), (w_r, _), (alpha_r, a_lin) = v, v_r, a_r
    beta = a_lin + _cross(w_r, v_lin)
    f_ang = I @ (alpha_r - 0.5 * _cross(w, w_r)) + 0.5 * (_cross(w, I @ w_r) + _cross(w_r, I @ w)) \
        + _cross(h, beta)
    f_lin = m * beta - _cross(h, alpha_r) + _cross(w_r, _cross(w, h))
    return f_ang, f_lin


def snap(a, tol: float = 1e-15) -> np.ndarray:
    """``a`` with the entries within ``tol`` of 0 or +-1 made exact: the cos(pi/2) = 6e-17 of a
    URDF's rpy would make every transform dense (the SX graph simplifies exact zeros and ones)."""
    a = np.array(a, dtype=float)
    for c in (0.0, 1.0, -1.0):
        a[np.abs(a - c) <= tol] = c
    return a


def _rotation(axis, angle):
    """Rotation by ``angle`` about the unit ``axis``: a a^T + cos (I - a a^T) + sin [a]x, whose
    constant zeros and ones stay exact for a coordinate axis."""
    a = snap(axis)
    aa = np.outer(a, a)
    return ca.SX(aa) + ca.cos(angle) * ca.SX(np.eye(3) - aa) + ca.sin(angle) * ca.SX(np.asarray(_np_skew(a)))


def _np_skew(v):
    return [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]


class Transform:
    """^iX_parent of a body at its joint position: rotation R (body axes in the parent's) and
    origin p (in the parent's)."""

    def __init__(self, body, qi):
        R = ca.SX(snap(body.R_tree))
        p = ca.SX(snap(body.p_tree))
        if body.kind == "revolute":
            R = R @ _rotation(body.axis, qi)
        else:
            p = p + R @ ca.SX(snap(body.axis)) * qi
        self.R, self.E, self.p = R, R.T, p

    def motion(self, v):
        """X v = [E w; E (v_lin - p x w)] (parent's coordinates to the body's)."""
        return self.E @ v[0], self.E @ (v[1] - _cross(self.p, v[0]))

    def force_back(self, f):
        """X^T f = [R n + p x (R f_lin); R f_lin] (the body's coordinates to the parent's)."""
        fl = self.R @ f[1]
        return self.R @ f[0] + _cross(self.p, fl), fl


def _motion_axis(body):
    """The joint's motion subspace S as (angular, linear) constants."""
    a, z = ca.SX(snap(body.axis)), ca.SX.zeros(3, 1)
    return (a, z) if body.kind == "revolute" else (z, a)


def passive_rnea(arm: Arm, q, qd, qd_r, qdd_r, phi, gravity):
    """tau = H qdd_r + C(q, qd) qd_r + g(q) (SX column, one row per body); ``phi``: the 10 n
    inertial parameters stacked body by body; ``gravity``: (3,) in the root frame [m/s^2]."""
    n = len(arm.bodies)
    X, S, v, vr, ar = [], [], [], [], []
    zero = (ca.SX.zeros(3, 1), ca.SX.zeros(3, 1))
    v_p, vr_p = zero, zero
    ar_p = (ca.SX.zeros(3, 1), -ca.SX(np.asarray(gravity, float)))    # base accelerates up
    for i, b in enumerate(arm.bodies):
        Xi, Si = Transform(b, q[i]), _motion_axis(b)
        vi = _add(Xi.motion(v_p), _scale(qd[i], Si))
        vri = _add(Xi.motion(vr_p), _scale(qd_r[i], Si))
        ari = _add(Xi.motion(ar_p), _scale(qdd_r[i], Si), crm(vi, _scale(qd_r[i], Si)))
        X.append(Xi), S.append(Si), v.append(vi), vr.append(vri), ar.append(ari)
        v_p, vr_p, ar_p = vi, vri, ari
    f = [passive_force(phi[10 * i:10 * i + 10], v[i], vr[i], ar[i]) for i in range(n)]
    tau = [None] * n
    for i in reversed(range(n)):
        tau[i] = S[i][0].T @ f[i][0] + S[i][1].T @ f[i][1]
        if i > 0:
            f[i - 1] = _add(f[i - 1], X[i].force_back(f[i]))
    return ca.vertcat(*tau)


def _inertia_params(phi):
    """(m, h, I_o) of a body's 10 parameters (mass, first moment, inertia about its origin)."""
    I = ca.vertcat(ca.horzcat(phi[4], phi[5], phi[7]), ca.horzcat(phi[5], phi[6], phi[8]),
                   ca.horzcat(phi[7], phi[8], phi[9]))
    return phi[0], phi[1:4], I


def _to_parent(X: Transform, body):
    """A body's (m, h, I_o) in its parent's coordinates about the parent's origin (X^T I X):
    h' = R h + m p, I_o' = R I_o R^T - [(R h)x px + px (R h)x + m px px]."""
    m, h, I = body
    Rh = X.R @ h
    P, Q = _skew(X.p), _skew(Rh)
    return m, Rh + m * X.p, X.R @ I @ X.R.T - (Q @ P + P @ Q + m * (P @ P))


def crba(arm: Arm, q, phi):
    """H(q) by the composite-rigid-body algorithm (Featherstone): composite inertias from the
    tip, each column's force carried to the base; O(n^2), no RNEA differentiated."""
    n = len(arm.bodies)
    X = [Transform(b, q[i]) for i, b in enumerate(arm.bodies)]
    S = [_motion_axis(b) for b in arm.bodies]
    Ic = [_inertia_params(phi[10 * i:10 * i + 10]) for i in range(n)]
    for i in reversed(range(1, n)):
        m, h, I = _to_parent(X[i], Ic[i])
        mp, hp, Ip = Ic[i - 1]
        Ic[i - 1] = (mp + m, hp + h, Ip + I)
    H = ca.SX.zeros(n, n)
    for i in range(n):
        m, h, I = Ic[i]
        w, v = S[i]
        F = (I @ w + _cross(h, v), m * v - _cross(h, w))      # Ic S_i
        for j in range(i, -1, -1):
            if j < i:
                F = X[j + 1].force_back(F)
            H[i, j] = H[j, i] = S[j][0].T @ F[0] + S[j][1].T @ F[1]
    return H


def rigid_terms(arm: Arm, phi, gravity) -> dict:
    """SX of the arm's terms in the inertial parameters ``phi`` (10 n, any SX expression, e.g.
    affine in estimates): the symbols ``q, qd, qd_r, qdd_r`` (n each) and ``tau`` (the
    passivity RNEA), ``H`` (q), ``C`` (q, qd), ``g`` (q) and ``bias`` = C qd + g (q, qd)."""
    n = len(arm.bodies)
    q, qd, qd_r, qdd_r = (ca.SX.sym(s, n) for s in ("q", "qd", "qd_r", "qdd_r"))
    tau = passive_rnea(arm, q, qd, qd_r, qdd_r, phi, gravity)
    tau0 = passive_rnea(arm, q, qd, qd_r, qdd_r, phi, [0.0, 0.0, 0.0])
    zero = ca.SX.zeros(n, 1)
    return {"q": q, "qd": qd, "qd_r": qd_r, "qdd_r": qdd_r, "tau": tau,
            "H": crba(arm, q, phi),
            "C": ca.jacobian(tau0, qd_r),
            "g": ca.substitute(tau, ca.vertcat(qd_r, qdd_r), ca.vertcat(zero, zero)),
            "bias": ca.substitute(tau, ca.vertcat(qd_r, qdd_r), ca.vertcat(qd, zero))}


def functions(arm: Arm, gravity) -> dict:
    """CasADi Functions of the arm: ``tau_r`` (q, qd, qd_r, qdd_r, phi) -> tau; ``H`` (q, phi);
    ``C`` (q, qd, phi); ``g`` (q, phi); ``Y`` (q, qd, qd_r, qdd_r) -> dtau/dphi (n x 10 n)."""
    phi = ca.SX.sym("phi", 10 * len(arm.bodies))
    t = rigid_terms(arm, phi, gravity)
    q, qd, qd_r, qdd_r = t["q"], t["qd"], t["qd_r"], t["qdd_r"]
    opts = {"cse": True}
    return {"tau_r": ca.Function("tau_r", [q, qd, qd_r, qdd_r, phi], [t["tau"]], opts),
            "H": ca.Function("H", [q, phi], [t["H"]], opts),
            "C": ca.Function("C", [q, qd, phi], [t["C"]], opts),
            "g": ca.Function("g", [q, phi], [t["g"]], opts),
            "Y": ca.Function("Y", [q, qd, qd_r, qdd_r], [ca.jacobian(t["tau"], phi)], opts)}


def phi_values(arm: Arm) -> np.ndarray:
    """The URDF's inertial parameters, stacked body by body (10 n,)."""
    return np.concatenate([b.phi for b in arm.bodies])
