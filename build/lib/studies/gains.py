"""Starting gains from the linearized plant (thesis section 4.1), with python-control's LQR.

The plant is linearized about q = q0, qd = 0 (the input that holds it there
added); an LQR state feedback u = -L [q; qd] is computed, and each driven
coordinate's row is read as a PD law kappa (ed + Lambda e): kappa_c is the
velocity gain, Lambda_c the ratio of the position to the velocity gain. An
elastic link takes the gains its motor's input has on it.
"""
from __future__ import annotations

import numpy as np

from codegen import config


def linearize(plant: str, q0=None, config_dir=None):
    """(A, B, names) of the plant at rest at q0 (default 0), parameters from its config."""
    import sympy as sp
    from codegen.build import derive_plant
    cfg = config.load(plant, config_dir)
    model, dyn, _ = derive_plant(cfg)
    sub = {model.syms[p]: v for p, v in cfg["parameters"].items()}
    q, qd = model.q, model.deriv(1)
    n, m = len(q), len(model.inputs)
    q0 = np.zeros(n) if q0 is None else np.array(config.vector(list(q0), n, "q0"))
    at = {**{q[i]: q0[i] for i in range(n)}, **{s: 0 for s in qd}}
    u = sp.Matrix(sp.symbols(f"u0:{m}"))
    H, nv = dyn.H.subs(sub), dyn.n_vec().subs(sub)
    acc = H.LUsolve(dyn.D * u - nv)
    x = sp.Matrix(list(q) + list(qd))
    f = sp.Matrix(list(qd) + list(acc))
    # input holding the operating point (least squares on the driven rows)
    g0 = np.array(nv.subs(at), dtype=float).ravel()
    D = np.array(dyn.D, dtype=float)
    u0 = np.linalg.lstsq(D, g0, rcond=None)[0]
    pt = {**at, **dict(zip(u, u0))}
    A = np.array(f.jacobian(x).subs(pt), dtype=float)
    B = np.array(f.jacobian(u).subs(pt), dtype=float)
    residual = float(np.abs(D @ u0 - g0).max())     # > 0: no input holds the plant at rest there
    return A, B, model, residual


def lqr_gains(plant: str, q_weight=1e4, r_weight=1e-2, config_dir=None, q0=None) -> dict:
    """Lambda (per link) and kappa (per coordinate) from an LQR design of the linearization."""
    import control
    A, B, model, residual = linearize(plant, q0=q0, config_dir=config_dir)
    n = len(model.coordinates)
    Q = np.diag([q_weight if c in model.links else 1.0 for c in model.coordinates] + [1.0] * n)
    R = r_weight * np.eye(B.shape[1])
    L, _, _ = control.lqr(A, B, Q, R)
    inputs = list(model.inputs.values())
    motor_of = {tr.link: tr.motor for tr in model.transmissions}
    kappa, Lam = [], []
    for i, c in enumerate(model.coordinates):
        j = inputs.index(motor_of.get(c, c))
        kappa.append(float(abs(L[j, n + i])))
        if c in model.links:
            Lam.append(float(abs(L[j, i]) / max(abs(L[j, n + i]), 1e-12)))
    return {"Lambda": Lam, "kappa": kappa, "L": L, "A": A, "B": B, "residual": residual,
            "equilibrium": residual <= 1e-9 * max(1.0, float(np.abs(A).max())),
            "how": f"LQR of the plant linearized at rest at q0 = {list(q0) if q0 is not None else 0}, Q = diag({q_weight:g} on link positions, "
                   f"1 elsewhere), R = {r_weight:g} I; kappa = velocity gain, "
                   "Lambda = position gain / velocity gain of the coordinate's input row"}
