"""Physically consistent inertial parameters (Wensing, Kim and Slotine, IEEE RA-L 2017): a rigid
body's ten parameters (m, h = m c, the inertia I about its frame's origin) are those of a real
mass distribution exactly when its pseudo-inertia

    J = [[Sigma, h], [h^T, m]] >= 0,   Sigma = tr(I)/2 * 1 - I   (the second moments)

is positive semi-definite, a linear matrix inequality in the parameters. The link side's
weighted least squares is solved again under that LMI for every body whose ten parameters it
fits (``<body>_m``, ``<body>_mcx``, ..., ``<body>_Izz``: a URDF arm's payload) and with the
friction coefficients non-negative, by CVXPY (Clarabel). Where the unconstrained fit is already
consistent the two agree to the solver's tolerance.

An arm estimating its base parameters (``estimate = "base"``) fits no body's ten parameters:
its every link's are recovered from the base ones, p_base = K phi with each link's J(phi) >= 0,
in the same problem (the base parameters the nearest consistent ones in the fit's own metric),
the directions the logs cannot see taken from the URDF's values (a small prior; FIGAROH and
Wensing et al. regularize towards the CAD model alike). An SDP, not Gaz et al.'s penalty method:
the constraint is exact and convex, so the solver's optimum is the constrained least-squares
estimate, with no penalty weight to tune.
"""
from __future__ import annotations

import numpy as np

from codegen.plant.config import ConfigError

MARGIN = 1e-7    # a recovered link's pseudo-inertia at least this times its URDF one's trace
PRIOR = 1e-4      # the link parameters' prior weight (per (100 %)^2) against one standard error squared
PHI = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


def bodies(names: list) -> dict:
    """body prefix -> the indices of its ten parameters in ``names`` (full blocks only)."""
    out = {}
    for n in names:
        if n.endswith("_m"):
            b = n[:-2]
            idx = [names.index(f"{b}_{p}") if f"{b}_{p}" in names else None for p in PHI]
            if None not in idx:
                out[b] = idx
    return out


def pseudo_inertia(phi) -> np.ndarray:
    """(4, 4) J of ten parameters in PHI's order (numbers)."""
    m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = (float(v) for v in phi)
    I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    S = 0.5 * np.trace(I) * np.eye(3) - I
    h = np.array([hx, hy, hz])
    return np.block([[S, h[:, None]], [h[None, :], np.array([[m]])]])


def _lmi(cp, p, idx, margin: float = 0.0):
    m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = (p[i] for i in idx)
    tr = 0.5 * (ixx + iyy + izz)
    return cp.bmat([[tr - ixx, -ixy, -ixz, hx], [-ixy, tr - iyy, -iyz, hy],
                    [-ixz, -iyz, tr - izz, hz], [hx, hy, hz, m]]) >> margin * np.eye(4)


def solve(A, y, w, names: list, p_ols, inertial: dict | None = None, prior: float = PRIOR) -> tuple[np.ndarray, dict]:
    """(p, report): min |w (A p - y)|^2 subject to every body's J >= 0 and every friction
    coefficient (a name with ``coulomb`` or ``viscous``) >= 0.

    The bodies are those whose ten parameters ``names`` holds (a payload), or, with ``inertial``
    (`runtime.Dynamics.inertial`: a URDF arm estimating its base parameters), every link of the
    arm: the base columns are p_base = K phi of the 10 n link parameters phi, each link's J(phi)
    >= 0, and what the logs do not determine (K's null space: the link parameters no motion
    separates) is the prior's, ``prior`` * sum(((phi - phi_0) / s)^2) with phi_0 the URDF's and s
    each parameter's size in it (the prior weighs 1e-4 of one standard error squared per 100 %:
    the base parameters stay the data's). ``report``: per body the smallest eigenvalue of J
    before (payload bodies) and after, the cost's relative increase and, with ``inertial``,
    ``phi`` (the recovered link parameters) and the base parameters' largest shift in standard
    errors."""
    try:
        import cvxpy as cp
    except ImportError:
        raise ConfigError("identify(consistent=True) needs CVXPY (pip install cvxpy)") from None
    blocks = bodies(names)
    if not blocks and inertial is None:
        raise ConfigError("consistent: the logs fit no body's ten inertial parameters (a URDF arm with "
                          "estimate = \"payload\" has them, or estimate = \"base\": every link's)")
    scale = np.abs(A).max(axis=0)                               # columns scaled for the solver;
    scale = np.where(scale > 1e-12 * max(scale.max(), 1e-300), scale, 1.0)   # an unexcited column (a planar arm's) at 1
    # |w (A p - y)|^2 = |R (p / scale') - Q^T w y|^2 + const: the rows' QR keeps the SDP small
    Q, R = np.linalg.qr((A / scale) * w[:, None])
    z = Q.T @ (w * y)
    p = cp.Variable(A.shape[1])
    q = cp.multiply(p, 1 / scale)                               # the parameters themselves
    ref = np.nan_to_num(p_ols) * scale
    cost = cp.sum_squares(R @ p - z) + 1e-9 * cp.sum_squares(p - ref)
    cons = [_lmi(cp, q, idx) for idx in blocks.values()]
    cons += [q[i] >= 0 for i, n in enumerate(names) if "coulomb" in n or "viscous" in n]
    phi = None
    if inertial is not None:
        K, phi0 = np.asarray(inertial["map"], float), np.asarray(inertial["phi"], float)
        cols = [names.index(n) for n in inertial["base"]]
        size = _sizes(phi0)
        phi = cp.Variable(K.shape[1])
        cons.append(q[cols] == K @ phi)
        # each link's J >= MARGIN tr(J_0) 1: strictly inside, so that the link parameters written
        # out pass a URDF's own checks (the triangle inequality) after the solver's round-off
        cons += [_lmi(cp, phi, range(10 * b, 10 * b + 10), MARGIN * np.trace(pseudo_inertia(phi0[10 * b:10 * b + 10])))
                 for b in range(K.shape[1] // 10)]
        cost = cost + prior * cp.sum_squares(cp.multiply(phi - phi0, 1 / size))
    prob = cp.Problem(cp.Minimize(cost), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as e:
        raise ConfigError(f"consistent: the solver failed ({e})") from None
    if prob.status not in ("optimal", "optimal_inaccurate"):
        raise ConfigError(f"consistent: the constrained fit is {prob.status}")
    out = np.asarray(p.value, float) / scale
    c0 = float(np.sum((w * (A @ np.nan_to_num(p_ols) - y)) ** 2))
    c1 = float(np.sum((w * (A @ out - y)) ** 2))
    report = {b: {"min_eig_unconstrained": float(np.linalg.eigvalsh(pseudo_inertia(np.nan_to_num(p_ols)[idx]))[0]),
                  "min_eig": float(np.linalg.eigvalsh(pseudo_inertia(out[idx]))[0])} for b, idx in blocks.items()}
    if inertial is not None:
        ph = np.asarray(phi.value, float)
        for b, joint in enumerate(inertial["bodies"]):
            report[joint] = {"min_eig": float(np.linalg.eigvalsh(pseudo_inertia(ph[10 * b:10 * b + 10]))[0])}
        report["phi"] = ph
    report["cost_increase"] = (c1 - c0) / max(c0, 1e-300)
    return out, report


def _sizes(phi0) -> np.ndarray:
    """Each link parameter's size for the prior: |phi_0|, at least a thousandth of the largest
    of its kind (mass, first moment, inertia) over the arm."""
    phi0 = np.abs(np.asarray(phi0, float)).reshape(-1, 10)
    kinds = (slice(0, 1), slice(1, 4), slice(4, 10))
    out = np.empty_like(phi0)
    for k in kinds:
        out[:, k] = np.maximum(phi0[:, k], 1e-3 * max(phi0[:, k].max(), 1e-6))
    return out.ravel()
