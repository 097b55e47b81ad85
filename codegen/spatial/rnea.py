"""Recursive rigid-body dynamics of a serial arm in CasADi SX (Featherstone's spatial algebra).

The passivity form of the recursive Newton-Euler algorithm (Niemeyer and Slotine) computes,
with two velocities, the law's rigid-body part

    tau(q, qd, qd_r, qdd_r; phi) = H(q) qdd_r + C(q, qd) qd_r + g(q)

with a C for which dH/dt - 2C is skew: per body, with v = J qd, v_r = J qd_r and the
recursive reference acceleration a_r = J qdd_r + dJ/dt qd_r + v x v_r,

    f = I a_r + 1/2 [ v x* (I v_r) + v_r x* (I v) - I (v x v_r) ],

so that f = I (J qdd_r + dJ/dt qd_r) + B(v) v_r with B(v) u = 1/2 [v x* I u + u x* I v +
I (v x u)], skew in u. With qd_r = qd it is the ordinary RNEA. Everything is linear in the
inertial parameters phi (10 per body, :data:`codegen.plant.urdf.PHI`), so the regressor is the
Jacobian with respect to phi. Never a SymPy closed form.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from codegen.plant.urdf import Arm


def _skew(v):
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0))


def crm(v):
    """Spatial motion cross product matrix v x (v = [omega; v_lin])."""
    w, u = _skew(v[0:3]), _skew(v[3:6])
    return ca.vertcat(ca.horzcat(w, ca.SX.zeros(3, 3)), ca.horzcat(u, w))


def crf(v):
    """Spatial force cross product matrix v x* = -(v x)^T."""
    return -crm(v).T


def spatial_inertia(phi):
    """6x6 spatial inertia about the body origin from its 10 parameters (angular first)."""
    m, h = phi[0], phi[1:4]
    I = ca.vertcat(ca.horzcat(phi[4], phi[5], phi[7]), ca.horzcat(phi[5], phi[6], phi[8]),
                   ca.horzcat(phi[7], phi[8], phi[9]))
    hx = _skew(h)
    return ca.vertcat(ca.horzcat(I, hx), ca.horzcat(hx.T, m * ca.SX.eye(3)))


def _rotation(axis, angle):
    K = ca.SX(np.asarray(_np_skew(axis)))
    return ca.SX.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * (K @ K)


def _np_skew(v):
    return [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]


def _transform(body, qi):
    """^iX_parent: spatial motion transform from the parent body frame to body i's."""
    R = ca.SX(body.R_tree)
    p = ca.SX(body.p_tree)
    if body.kind == "revolute":
        R = R @ _rotation(body.axis, qi)
    else:
        p = p + R @ ca.SX(body.axis) * qi
    E = R.T
    return ca.vertcat(ca.horzcat(E, ca.SX.zeros(3, 3)), ca.horzcat(-E @ _skew(p), E))


def _motion_axis(body):
    a = ca.SX(body.axis)
    return ca.vertcat(a, ca.SX.zeros(3, 1)) if body.kind == "revolute" else ca.vertcat(ca.SX.zeros(3, 1), a)


def passive_rnea(arm: Arm, q, qd, qd_r, qdd_r, phi, gravity):
    """tau = H qdd_r + C(q, qd) qd_r + g(q) (SX column, one row per body); ``phi``: the 10 n
    inertial parameters stacked body by body; ``gravity``: (3,) in the root frame [m/s^2]."""
    n = len(arm.bodies)
    X, S, v, vr, ar = [], [], [], [], []
    v_p = ca.SX.zeros(6, 1)
    vr_p = ca.SX.zeros(6, 1)
    ar_p = ca.vertcat(ca.SX.zeros(3, 1), -ca.SX(np.asarray(gravity, float)))    # base accelerates up
    for i, b in enumerate(arm.bodies):
        Xi, Si = _transform(b, q[i]), _motion_axis(b)
        vi = Xi @ v_p + Si * qd[i]
        vri = Xi @ vr_p + Si * qd_r[i]
        ari = Xi @ ar_p + Si * qdd_r[i] + crm(vi) @ (Si * qd_r[i])
        X.append(Xi), S.append(Si), v.append(vi), vr.append(vri), ar.append(ari)
        v_p, vr_p, ar_p = vi, vri, ari
    f = []
    for i in range(n):
        Ii = spatial_inertia(phi[10 * i:10 * i + 10])
        f.append(Ii @ ar[i] + 0.5 * (crf(v[i]) @ (Ii @ vr[i]) + crf(vr[i]) @ (Ii @ v[i])
                                     - Ii @ (crm(v[i]) @ vr[i])))
    tau = [None] * n
    for i in reversed(range(n)):
        tau[i] = S[i].T @ f[i]
        if i > 0:
            f[i - 1] = f[i - 1] + X[i].T @ f[i]
    return ca.vertcat(*tau)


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
            "H": ca.substitute(ca.jacobian(tau0, qdd_r), ca.vertcat(qd, qd_r), ca.vertcat(zero, zero)),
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
