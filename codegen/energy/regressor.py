"""Parameterizations and the regressor W_r.

    W_r(q, qd, qd_r, qdd_r) p + Y_0 = H qdd_r + C qd_r + g     (+ K_k q_r if a stiffness is estimated)

``p`` is either the lumped parameters of the plant description (``[m1, m2, m3]``
for the TR robots) or named physical parameters (``m_e1``), in which case the
known part ``Y_0`` is generally non-zero (affine parameterization).
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from codegen.errors import ModelError
from codegen.energy.lagrange import Dynamics


@dataclass
class Parameterization:
    """The controller's model: dynamics in terms of estimates ``p`` and known parameters."""
    dyn: Dynamics
    kind: str                      # "lumped" or "physical"
    p: list[sp.Symbol]             # estimated parameters
    known: list[sp.Symbol]         # parameters the controller knows (its own values)
    to_p: list[sp.Expr]            # p in terms of physical parameters
    H: sp.Matrix
    C: sp.Matrix
    g: sp.Matrix
    K: sp.Matrix

    @property
    def names(self):
        return [s.name for s in self.p]

    def reference_symbols(self):
        """Columns qd_r, qdd_r, q_r of reference velocity, acceleration and position symbols."""
        cs = self.dyn.model.coordinates
        return (sp.Matrix([sp.Symbol(f"{c}_r_dot", real=True) for c in cs]),
                sp.Matrix([sp.Symbol(f"{c}_r_ddot", real=True) for c in cs]),
                sp.Matrix([sp.Symbol(f"{c}_r", real=True) for c in cs]))

    @property
    def stiffness_estimates(self):
        stiff = {s for tr in self.dyn.model.transmissions for s in tr.stiffness.free_symbols}
        return [s for s in self.p if s in stiff]

    def rigid_rows(self, qd_r, qdd_r):
        """H(q, p) qdd_r + C(q, qd, p) qd_r + g(q, p): the law's rigid-body part, one row per coordinate."""
        return self.H * qdd_r + self.C * qd_r + self.g

    def model_n_vec(self):
        """n(q, qd, p) = C qd + g + K q of the controller's model."""
        m = self.dyn.model
        return self.C * m.deriv(1) + self.g + self.K * m.q

    def model_rows(self, qdd):
        """H qdd + n(q, qd, p) of the controller's model (column over every coordinate)."""
        return self.H * sp.Matrix(qdd) + self.model_n_vec()

    def regressor_times(self, v, qd_r, qdd_r, q_r, at=None):
        """W_r^T v (len(p) column) for a column ``v`` over every coordinate; ``at``: a
        substitution of the state (the desired compensation's regressor on the path)."""
        W, _ = self.regressor(qd_r, qdd_r, q_r)
        if at:
            W = W.xreplace(at)
        return W.T * sp.Matrix(v)

    def regressor(self, qd_r=None, qdd_r=None, q_r=None):
        """(W_r, Y_0): W_r is n x len(p), Y_0 the known part, both SymPy matrices."""
        if qd_r is None:
            qd_r, qdd_r, q_r = self.reference_symbols()
        key = (tuple(qd_r), tuple(qdd_r), tuple(q_r) if q_r is not None else None)
        cache = self.__dict__.setdefault("_regressors", {})
        if key not in cache:
            cache[key] = self._regressor(qd_r, qdd_r, q_r)
        return cache[key]

    def _regressor(self, qd_r, qdd_r, q_r):
        Y = self.H * qdd_r + self.C * qd_r + self.g
        if self.stiffness_estimates:
            Y = Y + self.K * q_r
        Y = Y.applyfunc(sp.expand)
        W = Y.jacobian(sp.Matrix(self.p)).applyfunc(sp.expand)
        Y0 = Y.xreplace({s: sp.Integer(0) for s in self.p}).applyfunc(sp.expand)
        return W, Y0


def _check_linear(entries, p, where):
    pset = set(p)
    for name, M in entries:
        for idx in range(len(M)):
            e = M[idx]
            for a in p:
                da = sp.diff(e, a)
                if not (da.free_symbols & pset):
                    continue                     # affine in a, no cross terms: the usual case
                for b in p:
                    if sp.simplify(sp.diff(da, b)) != 0:
                        pos = f"[{idx // M.shape[1]},{idx % M.shape[1]}]" if M.shape[1] > 1 else f"[{idx}]"
                        other = "" if a == b else f" (jointly with '{b}')"
                        raise ModelError(
                            f"{where}: unknown parameter '{a}' does not enter linearly{other}: "
                            f"{name}{pos} = {e}")


def parameterize(dyn: Dynamics, kind: str = "lumped", unknown=None) -> Parameterization:
    """Express the dynamics in estimated parameters and check they enter linearly.

    ``kind="lumped"`` uses the plant's ``[model.lumped]`` table; ``kind="physical"``
    estimates ``unknown`` (default: the plant's ``unknown`` list) directly.
    """
    m = dyn.model
    where = f"plant '{m.name}'"
    stiff = {s for tr in m.transmissions for s in tr.stiffness.free_symbols}
    if kind == "lumped":
        if not m.lumped:
            raise ModelError(f"{where}: no [model.lumped] parameterization is declared")
        p = [m.syms[k] for k in m.lumped]
        known_set = {m.syms[k] for k in m.known}
        elim = sorted({s for e in m.lumped.values() for s in e.free_symbols} - known_set,
                      key=lambda s: s.name)
        if len(elim) != len(p):
            raise ModelError(f"{where}: the lumped parameters {[s.name for s in p]} must determine "
                             f"exactly the unknown physical parameters {[s.name for s in elim]}")
        eqs = [sp.Eq(s, e) for s, e in zip(p, m.lumped.values())]
        sol = sp.solve(eqs, elim, dict=True)
        if len(sol) != 1 or set(sol[0]) != set(elim):
            raise ModelError(f"{where}: cannot solve the lumped definitions for {elim}")
        sub = sol[0]
        H, C, g = (M.subs(sub).applyfunc(lambda e: sp.factor_terms(sp.expand(e)))
                   for M in (dyn.H, dyn.C, dyn.g))
        left = (H.free_symbols | C.free_symbols | g.free_symbols) & set(elim)
        if left:
            raise ModelError(f"{where}: the lumped parameters do not absorb {sorted(map(str, left))}")
        known = [s for s in m.param_symbols() if s not in elim]
        to_p = list(m.lumped.values())
    elif kind == "physical":
        names = list(unknown if unknown is not None else m.unknown)
        if not names:
            raise ModelError(f"{where}: no unknown parameters named")
        bad = [n for n in names if n not in m.parameters]
        if bad:
            raise ModelError(f"{where}: unknown parameter(s) {bad} are not parameters of the plant "
                             f"(parameters: {m.parameters})")
        p = [m.syms[n] for n in names]
        H, C, g = dyn.H, dyn.C, dyn.g
        known = [s for s in m.param_symbols() if s not in p]
        to_p = list(p)
    else:
        raise ModelError(f"{where}: parameterization must be 'lumped' or 'physical', got {kind!r}")
    est_stiff = stiff & set(p)
    if est_stiff and len(est_stiff) != len(p):
        raise ModelError(f"{where}: estimating stiffnesses {sorted(map(str, est_stiff))} together "
                         "with other parameters is not supported (the motor reference would need "
                         "the estimates' rates, which need the motor reference)")
    _check_linear([("H", H), ("C", C), ("g", g), ("K_k", dyn.K)], p, where)
    par = Parameterization(dyn, kind, p, known, to_p, H, C, g, dyn.K)
    W, _ = par.regressor()
    for j in m.index(m.motors) if not est_stiff else []:
        if any(w != 0 for w in W.row(j)):
            raise ModelError(f"{where}: the regressor row of motor '{m.coordinates[j]}' is not zero "
                             "(an estimated parameter enters the motor dynamics); the adaptation "
                             "law would need the motor velocity error, an algebraic loop")
    return par
