"""Physically consistent inertial parameters (Wensing, Kim and Slotine, IEEE RA-L 2017): a rigid
body's ten parameters (m, h = m c, the inertia I about its frame's origin) are those of a real
mass distribution exactly when its pseudo-inertia

    J = [[Sigma, h], [h^T, m]] >= 0,   Sigma = tr(I)/2 * 1 - I   (the second moments)

is positive semi-definite, a linear matrix inequality in the parameters. The link side's
weighted least squares is solved again under that LMI for every body whose ten parameters it
fits (``<body>_m``, ``<body>_mcx``, ..., ``<body>_Izz``: a URDF arm's payload) and with the
friction coefficients non-negative, by CVXPY (Clarabel). Where the unconstrained fit is already
consistent the two agree to the solver's tolerance.
"""
from __future__ import annotations

import numpy as np

from codegen.plant.config import ConfigError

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


def _lmi(cp, p, idx):
    m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = (p[i] for i in idx)
    tr = 0.5 * (ixx + iyy + izz)
    return cp.bmat([[tr - ixx, -ixy, -ixz, hx], [-ixy, tr - iyy, -iyz, hy],
                    [-ixz, -iyz, tr - izz, hz], [hx, hy, hz, m]]) >> 0


def solve(A, y, w, names: list, p_ols) -> tuple[np.ndarray, dict]:
    """(p, report): min |w (A p - y)|^2 subject to every body's J >= 0 and every friction
    coefficient (a name with ``coulomb`` or ``viscous``) >= 0. ``report``: per body the smallest
    eigenvalue of J before and after, and the cost's relative increase."""
    try:
        import cvxpy as cp
    except ImportError:
        raise ConfigError("identify(consistent=True) needs CVXPY (pip install cvxpy)") from None
    blocks = bodies(names)
    if not blocks:
        raise ConfigError("consistent: the logs fit no body's ten inertial parameters (a URDF arm with "
                          "estimate = \"payload\" has them)")
    scale = np.abs(A).max(axis=0)                               # columns scaled for the solver;
    scale = np.where(scale > 1e-12 * max(scale.max(), 1e-300), scale, 1.0)   # an unexcited column (a planar arm's) at 1
    As, ws = (A / scale) * w[:, None], w
    p = cp.Variable(A.shape[1])
    q = cp.multiply(p, 1 / scale)                               # the parameters themselves
    ref = np.nan_to_num(p_ols) * scale
    cost = cp.sum_squares(As @ p - ws * y) + 1e-9 * cp.sum_squares(p - ref)
    cons = [_lmi(cp, q, idx) for idx in blocks.values()]
    cons += [q[i] >= 0 for i, n in enumerate(names) if "coulomb" in n or "viscous" in n]
    prob = cp.Problem(cp.Minimize(cost), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as e:
        raise ConfigError(f"consistent: the solver failed ({e})") from None
    if prob.status not in ("optimal", "optimal_inaccurate"):
        raise ConfigError(f"consistent: the constrained fit is {prob.status}")
    out = np.asarray(p.value, float) / scale
    c0 = float(np.sum((ws * (A @ np.nan_to_num(p_ols) - y)) ** 2))
    c1 = float(np.sum((ws * (A @ out - y)) ** 2))
    report = {b: {"min_eig_unconstrained": float(np.linalg.eigvalsh(pseudo_inertia(np.nan_to_num(p_ols)[idx]))[0]),
                  "min_eig": float(np.linalg.eigvalsh(pseudo_inertia(out[idx]))[0])} for b, idx in blocks.items()}
    report["cost_increase"] = (c1 - c0) / max(c0, 1e-300)
    return out, report
