"""Starting gains from the linearized plant (thesis section 4.1), with python-control's LQR.

The plant is linearized about q = q0, qd = 0 (the input that holds it there
added); an LQR state feedback u = -L [q; qd] is computed, and each driven
coordinate's row is read as a PD law kappa (ed + Lambda e): kappa_c is the
velocity gain, Lambda_c the ratio of the position to the velocity gain. An
elastic link takes the gains its motor's input has on it.
"""
from __future__ import annotations

import numpy as np

from codegen.plant import config


def linearize(plant: str, q0=None, config_dir=None):
    """(A, B, model, residual, q0) of the plant at rest at q0 (default 0; an elastic plant's motors
    where the springs hold its links there), parameters from its config: x = [q; qd] over every coordinate, u the plant's inputs, A = df/dx, B = df/du at
    the input u0 that holds it there (least squares; ``residual`` > 0 where none does).

    The model's terms are translated to CasADi and differentiated there, so the energy
    path's SymPy terms and a URDF arm's recursive ones are linearized alike."""
    import casadi as ca
    from codegen.derive.dynamics import derive_plant
    from codegen.emit.translate import Translator
    cfg = config.load(plant, config_dir)
    model, dyn, _ = derive_plant(cfg)
    n, m = len(model.q), len(model.inputs)
    q0 = _start(model, q0)
    q, qd, u = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("u", m)
    env = {s: ca.SX(float(cfg.parameters[s.name])) for s in model.param_symbols()}
    env.update(zip(model.q, ca.vertsplit(q)))
    env.update(zip(model.deriv(1), ca.vertsplit(qd)))
    tr = Translator(env)
    H, nv, D = tr.matrix(dyn.H), tr.matrix(dyn.n_vec()), tr.matrix(dyn.D)
    x = ca.vertcat(q, qd)
    f = ca.vertcat(qd, ca.solve(H, ca.mtimes(D, u) - nv))
    F = ca.Function("lin", [x, u], [ca.jacobian(f, x), ca.jacobian(f, u), nv, D])
    q0 = _motors_holding(F, model, q0, m)
    x0 = np.r_[q0, np.zeros(n)]
    _, _, g0, Dn = (np.array(v, float) for v in F(x0, np.zeros(m)))
    g0 = g0.ravel()
    u0 = np.linalg.lstsq(Dn, g0, rcond=None)[0]      # the input holding the operating point
    A, B, _, _ = (np.array(v, float) for v in F(x0, u0))
    residual = float(np.abs(Dn @ u0 - g0).max())     # > 0: no input holds the plant at rest there
    return A, B, model, residual, q0


def _start(model, q0) -> np.ndarray:
    """q0 over every coordinate: given for each (n values), or for the links alone (each motor
    starting at its link's position; the springs' deflection is then solved), default zero."""
    n = len(model.q)
    if q0 is None:
        return np.zeros(n)
    v = list(q0) if isinstance(q0, (list, tuple, np.ndarray)) else q0
    links = list(model.links)
    if isinstance(v, list) and len(v) == len(links) != n:
        at = dict(zip(links, config.vector(v, len(links), "q0")))
        motor_of = {tr.motor: tr.link for tr in model.transmissions}
        return np.array([at.get(c, at.get(motor_of.get(c), 0.0)) for c in model.coordinates])
    if isinstance(v, list) and len(v) not in (n, len(links)):
        raise config.ConfigError(f"q0: one value per link ({len(links)}: {links}) or per coordinate "
                                 f"({n}: {list(model.coordinates)}), got {len(v)}")
    return np.array(config.vector(v, n, "q0"))


def _motors_holding(F, model, q0, m):
    """q0 with the motors (the coordinates no input holds directly) where the springs hold the
    links at rest against gravity: n(q, 0) in the range of D, by least squares on the motor
    positions (n is affine in them: the springs are linear)."""
    import casadi as ca
    n = len(model.q)
    free = [i for i, c in enumerate(model.coordinates) if c not in model.links]
    if not free:
        return q0
    q = ca.SX.sym("q", n)
    _, _, nv, D = F(ca.vertcat(q, ca.DM.zeros(n)), ca.DM.zeros(m))
    Dn = np.array(ca.evalf(D), float)
    P = np.eye(n) - Dn @ np.linalg.pinv(Dn)              # the part of n no input can supply
    r = ca.Function("r", [q], [ca.mtimes(ca.DM(P), nv), ca.jacobian(ca.mtimes(ca.DM(P), nv), q)])
    q0 = np.array(q0, float)
    for _ in range(3):                                    # affine: the first step is exact
        res, J = (np.array(v, float) for v in r(q0))
        q0[free] -= np.linalg.lstsq(J[:, free], res.ravel(), rcond=None)[0]
    return q0


def lqr_gains(plant: str, q_weight=1e4, r_weight=1e-2, config_dir=None, q0=None, h=None) -> dict:
    """Lambda (per link) and kappa (per coordinate) from an LQR design of the linearization.

    ``h`` [s]: design for the sampled plant (the linearization discretized with the input held
    over h, python-control's discrete LQR with weights Q h, R h) and verify the gains there: where
    the fixed CTCRC (each algorithm the plant has) does not run the plant file's path at h
    without stopping or a step warning, Lambda and kappa are scaled down by the largest
    common factor that makes every algorithm run it (``"scaled"``). Without ``h``: the thesis's
    continuous design (section 4.1), unverified."""
    import control
    A, B, model, residual, q_op = linearize(plant, q0=q0, config_dir=config_dir)
    n = len(model.coordinates)
    Q = np.diag([q_weight if c in model.links else 1.0 for c in model.coordinates] + [1.0] * n)
    R = r_weight * np.eye(B.shape[1])
    if h is None:
        L, _, _ = control.lqr(A, B, Q, R)
    else:
        d = control.c2d(control.ss(A, B, np.eye(2 * n), np.zeros((2 * n, B.shape[1]))), h, method="zoh")
        L, _, _ = control.dlqr(d.A, d.B, Q * h, R * h)
    inputs = list(model.inputs.values())
    motor_of = {tr.link: tr.motor for tr in model.transmissions}
    kappa, Lam = [], []
    for i, c in enumerate(model.coordinates):
        j = inputs.index(motor_of.get(c, c))
        kappa.append(float(abs(L[j, n + i])))
        if c in model.links:
            Lam.append(float(abs(L[j, i]) / max(abs(L[j, n + i]), 1e-12)))
    scale = 1.0 if h is None else _scale_to_step(plant, Lam, kappa, h, config_dir)
    kappa, Lam = [k * scale for k in kappa], [v * scale for v in Lam]
    design = ("the thesis's continuous LQR" if h is None else
              f"discrete LQR at h = {h:g} s (input held over h; Q h, R h)"
              + ("; verified: every algorithm's fixed CTCRC runs the plant file's path at h" if scale == 1.0 else
                 f", Lambda and kappa then scaled by {scale:.3g} so that every algorithm's fixed CTCRC runs the "
                 "plant file's path at h (the design's own gains do not)"))
    return {"Lambda": Lam, "kappa": kappa, "L": L, "A": A, "B": B, "residual": residual, "h": h,
            "scaled": scale,
            "equilibrium": residual <= 1e-9 * max(1.0, float(np.abs(A).max())),
            "q0": dict(zip(model.coordinates, map(float, q_op))),
            "how": f"{design} of the plant linearized at rest at q0 = [{', '.join(f'{v:.6g}' for v in q_op)}] "
                   f"({', '.join(model.coordinates)}; motors where the springs hold the links), "
                   f"Q = diag({q_weight:g} on link positions, "
                   f"1 elsewhere), R = {r_weight:g} I; kappa = velocity gain, "
                   "Lambda = position gain / velocity gain of the coordinate's input row"}


def _scale_to_step(plant, Lam, kappa, h, config_dir) -> float:
    """The largest factor c in [1e-3, 1] (to 5 %) such that the fixed CTCRC with gains c Lambda
    and c kappa runs the plant file's path (its T) at h with every algorithm of the plant: no stop
    and no step warning (`runtime.simulation.stability`, as every run checks itself); 1.0
    where the gains already do."""
    import math
    import warnings

    from codegen.errors import SimulationError
    from runtime import simulate
    from runtime.simulation.simulate import StepSizeWarning
    cfg = config.load(plant, config_dir)
    algs = ("exact", "approximated") if cfg.elastic else ("exact",)

    def ok(c):
        g = {"Lambda": [v * c for v in Lam], "kappa": [k * c for k in kappa]}
        for alg in algs:
            with warnings.catch_warnings():
                warnings.simplefilter("error", StepSizeWarning)
                try:
                    simulate(plant, alg, False, gains=g, h=h, config_dir=config_dir)
                except (SimulationError, StepSizeWarning):
                    return False
        return True
    if ok(1.0):
        return 1.0
    lo, hi = 1e-3, 1.0
    if not ok(lo):
        raise config.ConfigError(f"{plant}: no scaling of the LQR's gains down to 1e-3 "
                                 f"makes the fixed CTCRC run its path at h = {h:g} s: lower the "
                                 "weights (--q, --r) or h")
    while hi / lo > 1.05:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo
