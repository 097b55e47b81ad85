"""The dynamics and parameterization of a URDF plant, for the controller derivation.

The rotors, springs and inputs come from the energy path (codegen.energy.lagrange on the table that
codegen.plant.urdf_plant implies); the arm's rigid-body terms are the recursive CasADi ones
(codegen.spatial.rnea), entering the SymPy programs as opaque entries (codegen.spatial.opaque). The inertial
parameters of the arm are affine in the estimates p:

    phi = phi_0 + A p      payload: phi_0 the URDF's, A the payload's place in its body;
                           base:    phi_0 = 0, A selects the base columns (the dependent ones 0,
                                    so W phi = W_base p_base); inertial: phi_0 = 0, A = identity.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import sympy as sp

from codegen.spatial import opaque
from codegen.spatial import rnea
from codegen.plant import urdf
from codegen.energy.lagrange import Dynamics, derive
from codegen.energy.regressor import Parameterization
from codegen.plant.urdf_plant import of_config, plant_table

# the controllers' programs go through recursive passes (issue 31): the inverse dynamics of the
# measurements as one passivity-RNEA call (its time derivative a forward pass through it), the
# adaptation's W_r^T v as one reverse pass; False: through H and W_r as matrices (the checks)
RECURSIVE = True


@dataclass
class Terms:
    """The registered opaque functions of one arm and parameterization (names into
    codegen.spatial.opaque.REGISTRY), and the affine map phi = phi0 + A p."""
    tau: str
    Y: str
    Wt: str
    H: str
    C: str
    g: str
    bias: str
    phi0: np.ndarray
    A: np.ndarray
    names: list
    base: object = None


def terms(sp_plant, key: str) -> Terms:
    """The arm's opaque functions (registered under ``key``) for its parameterization."""
    arm, n = sp_plant.arm, len(sp_plant.arm.bodies)
    phi_urdf = rnea.phi_values(arm)
    full = [f"{p}_{b.joint}" for b in arm.bodies for p in urdf.PHI]
    base = None
    if sp_plant.estimate == "payload":
        k = arm.body_of(sp_plant.payload)
        A = np.zeros((10 * n, 10))
        A[10 * k:10 * k + 10] = urdf.transform_matrix(*arm.bodies[k].pose[sp_plant.payload])
        phi0, names = phi_urdf, [f"payload_{p}" for p in urdf.PHI]
    elif sp_plant.estimate == "base":
        from codegen.spatial.base_parameters import base_parameters
        Y = rnea.functions(arm, sp_plant.gravity)["Y"]
        base = base_parameters(lambda *a: np.array(Y(*a)), n, full)
        A = np.zeros((10 * n, len(base.index)))
        A[base.index, np.arange(len(base.index))] = 1.0
        phi0, names = np.zeros(10 * n), base.names
    else:
        A, phi0, names = np.eye(10 * n), np.zeros(10 * n), full
    p = ca.SX.sym("p", A.shape[1])
    t = rnea.rigid_terms(arm, ca.DM(phi0) + ca.DM(A) @ p, sp_plant.gravity)
    q, qd, qd_r, qdd_r = t["q"], t["qd"], t["qd_r"], t["qdd_r"]
    v = ca.SX.sym("v", n)
    # W^T v by reverse mode; tau is affine in p, so its gradient does not depend on p
    Wt = ca.substitute(ca.jtimes(t["tau"], p, v, True), p, ca.SX.zeros(p.numel()))
    fns = {"tau": ([q, qd, qd_r, qdd_r, p], t["tau"]), "Y": ([q, qd, qd_r, qdd_r], ca.jacobian(t["tau"], p)),
           "Wt": ([q, qd, qd_r, qdd_r, v], Wt),
           "H": ([q, p], t["H"]), "C": ([q, qd, p], t["C"]), "g": ([q, p], t["g"]), "bias": ([q, qd, p], t["bias"])}
    reg = {}
    for k, (ins, out) in fns.items():
        x = ca.vertcat(*ins)
        reg[k] = opaque.register(f"{key}_{k}", ca.Function(f"{key}_{k}", [x], [out]))
    return Terms(**reg, phi0=phi0, A=A, names=names, base=base)


@dataclass
class SpatialDynamics(Dynamics):
    """Dynamics whose link block is the recursive arm's (opaque entries), plus the rotors and
    springs."""
    bias: sp.Matrix = field(default=None)       # C qd + g + K q, full coordinates
    tau: str = None                              # the arm's passivity RNEA (opaque name)
    p: list = None                               # the arm's parameters as the plant has them
    rotors: sp.Matrix = None                     # the rotors' inertia (motor block)

    @property
    def SPD_SOLVE(self):        # an arm's H by LDL^T (n^3 / 6), with the recursive programs
        return RECURSIVE

    def n_vec(self):
        return self.bias

    def rows(self, qdd):
        """H qdd + n by one RNEA call (qd_r = qd, qdd_r = the links' qdd) plus the rotors and
        springs (with ``RECURSIVE`` False: through the matrices)."""
        if not RECURSIVE:
            return super().rows(qdd)
        return _rows(self.model, self.tau, self.p, self.rotors, self.K, qdd)


@dataclass
class SpatialParameterization(Parameterization):
    """The controller's model of a URDF plant: rigid rows by the recursive Newton-Euler
    algorithm in its passivity form, the regressor as its Jacobian in p."""
    terms: Terms = field(default=None)
    spatial: object = field(default=None)
    rotors: sp.Matrix = field(default=None)      # the rotors' inertia J_m (the motor block)

    def _link_args(self, q, qd, qd_r, qdd_r):
        li = self.dyn.model.index(self.dyn.model.links)
        return [q[i] for i in li] + [qd[i] for i in li] + [qd_r[i] for i in li] + [qdd_r[i] for i in li]

    def _embed(self, link_col, motor_col):
        return _embed(self.dyn.model.index(self.dyn.model.links), link_col, motor_col)

    def rigid_rows(self, qd_r, qdd_r):
        m = self.dyn.model
        tau = opaque.matrix(self.terms.tau, self._link_args(m.q, m.deriv(1), qd_r, qdd_r) + list(self.p))
        return self._embed(tau, self.rotors * sp.Matrix(qdd_r))

    def model_n_vec(self):
        m = self.dyn.model
        li = m.index(m.links)
        bias = opaque.matrix(self.terms.bias, [m.q[i] for i in li] + [m.deriv(1)[i] for i in li] + list(self.p))
        return self._embed(bias, self.K * m.q)

    def model_rows(self, qdd):
        """H qdd + n of the controller's model by one RNEA call at p_hat."""
        if not RECURSIVE:
            return super().model_rows(qdd)
        return _rows(self.dyn.model, self.terms.tau, list(self.p), self.rotors, self.K, qdd)

    def regressor_times(self, v, qd_r, qdd_r, q_r, at=None):
        """W_r^T v by one reverse pass of the RNEA in p (the motor rows of W_r are zero)."""
        if not RECURSIVE:
            return super().regressor_times(v, qd_r, qdd_r, q_r, at)
        m = self.dyn.model
        li = m.index(m.links)
        args = self._link_args(m.q, m.deriv(1), qd_r, qdd_r)
        if at:
            args = [sp.sympify(a).xreplace(at) for a in args]
        return opaque.matrix(self.terms.Wt, args + [v[i] for i in li])

    def _regressor(self, qd_r, qdd_r, q_r):
        m = self.dyn.model
        W_l = opaque.matrix(self.terms.Y, self._link_args(m.q, m.deriv(1), qd_r, qdd_r))
        W = _embed(m.index(m.links), W_l, sp.zeros(len(m.coordinates), len(self.p)))
        Y = self.rigid_rows(qd_r, qdd_r)
        return W, Y.xreplace({s: sp.Integer(0) for s in self.p})


def _rows(model, tau, p, rotors, K, qdd):
    """The arm's RNEA at (q, qd, qd_r = qd, qdd_r = qdd on the links; parameters ``p``) on the
    link rows, plus rotors qdd and K q."""
    li = model.index(model.links)
    ql, qdl = [model.q[i] for i in li], [model.deriv(1)[i] for i in li]
    arm = opaque.matrix(tau, ql + qdl + qdl + [qdd[i] for i in li] + list(p))
    return _embed(li, arm, rotors * sp.Matrix(qdd) + K * model.q)


def _embed(li, block, into, square=False):
    """``into`` plus ``block`` on the rows ``li`` (the links) and, ``square``, the columns ``li``."""
    out = sp.Matrix(into)
    for a, i in enumerate(li):
        for b in range(block.shape[1]):
            j = li[b] if square else b
            out[i, j] = out[i, j] + block[a, b]
    return out


def derive_spatial(cfg, unknown=None):
    """(model, dynamics, parameterization) of a loaded URDF plant config."""
    from codegen.errors import ModelError
    from codegen.energy.model import parse_model
    if unknown:
        raise ModelError(f"{cfg.name}: a URDF plant estimates what its [model] estimate says "
                         f"(payload, base or inertial), not named parameters")
    sp_plant = of_config(cfg)
    model = parse_model(cfg.name, plant_table(cfg.model), where=cfg.where)
    rot = derive(model)                 # rotors, springs, inputs; the arm's terms are added below
    key = f"arm{len(opaque.REGISTRY)}"
    T = terms(sp_plant, key)
    li = model.index(model.links)
    ql, qdl = [model.q[i] for i in li], [model.deriv(1)[i] for i in li]
    p_model = [sp.Symbol(n, real=True) for n in T.names]
    if sp_plant.estimate == "payload":
        p_model = [model.syms[n] for n in T.names]       # physical: the plant's own payload
        p_plant, to_p = list(p_model), list(p_model)
    else:                                                 # the URDF's numbers
        phi = rnea.phi_values(sp_plant.arm)
        p_plant = to_p = [sp.Float(float(v)) for v in (T.base.values(phi) if T.base is not None else phi)]

    n = len(model.coordinates)

    def rigid(p):        # H, C, g and C qd + g + K q over all coordinates, at the arm's parameters p
        H = _embed(li, opaque.matrix(T.H, ql + p), rot.H, square=True)
        C = _embed(li, opaque.matrix(T.C, ql + qdl + p), rot.C, square=True)
        g = _embed(li, opaque.matrix(T.g, ql + p), sp.zeros(n, 1))
        return H, C, g, _embed(li, opaque.matrix(T.bias, ql + qdl + p), rot.K * model.q)
    H, C, g, bias = rigid(p_plant)
    dyn = SpatialDynamics(model, H, C, g, rot.K, rot.D, bias=bias, tau=T.tau, p=p_plant, rotors=rot.H)
    H_m, C_m, g_m, _ = rigid(p_model)
    known = [s for s in model.param_symbols() if s not in p_model]
    par = SpatialParameterization(dyn, sp_plant.estimate, p_model, known, to_p, H_m, C_m, g_m, rot.K,
                                  terms=T, spatial=sp_plant, rotors=rot.H)
    return model, dyn, par


def load(plant: str, config_dir=None):
    """(the checked URDF plant, its config) of a plant name or TOML path."""
    from codegen.plant.config import load as load_config
    cfg = load_config(plant, config_dir)
    return of_config(cfg), cfg
