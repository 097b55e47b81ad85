"""The control law (thesis 2.1, 3.2): references, the computed-torque law row by row, the
motor reference q_mr from the elastic-link rows, the plant's and the model's terms."""
from __future__ import annotations

from functools import lru_cache

import sympy as sp

from codegen.errors import ModelError
from codegen.derive.program import Program


@lru_cache(maxsize=64)
def _path_derivatives(path: tuple, t, upto: int) -> list:
    """The desired path and its time derivatives 1 to ``upto`` (columns; each variant's
    programs take the same ones, derived once)."""
    base = sp.Matrix(path)
    return [base.diff(t, k) if k else base for k in range(upto + 1)]


class Law:
    """D u = H qdd_r + C qd_r + g + K_k q_r + kappa ed_r over the derivation's symbols."""

    def _references(self, prog: Program, upto: int = 2):
        """Assign desired trajectory derivatives and qd_lr, qdd_lr."""
        m, t = self.m, self.t
        if not self.v.table:             # else the des symbols are inputs (theta's ref block)
            ders = _path_derivatives(tuple(m.desired[c] for c in self.L), t, upto)
            for k in range(upto + 1):
                prog.assign(self.des[k], ders[k])
        ql = sp.Matrix([self.q[i] for i in self.li])
        qdl = sp.Matrix([self.qd[i] for i in self.li])
        Lam = sp.diag(*self.Lam)
        prog.assign(self.lr[1], sp.Matrix(self.des[1]) + Lam * (sp.Matrix(self.des[0]) - ql))
        prog.assign(self.lr[2], sp.Matrix(self.des[2]) + Lam * (sp.Matrix(self.des[1]) - qdl))

    def _full_refs(self):
        """Columns q_r, qd_r, qdd_r over all coordinates (link and motor reference symbols)."""
        cols = []
        for k in range(3):
            col = [None] * self.n
            for j, i in enumerate(self.li):
                col[i] = self.lr[k][j]
            for j, i in enumerate(self.mi):
                col[i] = self.mr[k][j]
            cols.append(sp.Matrix(col))
        return cols

    def law(self):
        """Right-hand side of the control law, one row per coordinate."""
        q_r, qd_r, qdd_r = self._full_refs()
        P = self.par
        ed_r = qd_r - sp.Matrix(self.qd)
        return P.rigid_rows(qd_r, qdd_r) + P.K * q_r + sp.diag(*self.kap) * ed_r + self.friction("model")

    def friction(self, which: str = "truth"):
        """F(qd), a column over every coordinate: f_c tanh(qd / v_s) + f_v qd on each that has
        friction (codegen.plant.friction), at the true plant's or the law's (``"model"``) numbers."""
        col = [sp.Integer(0)] * self.n
        est = dict(zip(self.fe, self.frh)) if which == "model" else {}
        coulomb = self.fr if self.v.friction_coulomb is None else self.v.friction_coulomb
        for c, (fc, fv, vs) in zip(self.fr, self.fr_true if which == "truth" else self.fr_model):
            i = self.m.coordinates.index(c)
            fc, fv = est.get(c, (fc, fv))          # the adaptive law's estimates in the model's place
            col[i] = (fc * sp.tanh(self.qd[i] / vs) if c in coulomb else 0) + fv * self.qd[i]
        return sp.Matrix(col)

    def friction_rates(self, side: str = "motors"):
        """The friction estimates' rates of one ``side`` ("motors" or "links"), Gamma Y(qd)^T ed
        per coordinate with Y = [tanh(qd / v_s), qd] and ed its own error: a rotor's ed_m =
        qd_mr - qd_m, a link's ed_l = qd_lr - qd_l (the link rows of ed_r: W_r's friction
        columns). The gradient law of the Lyapunov term 1/2 f~^T Gamma^-1 f~
        (docs/concepts/friction.md). Returns (estimates' rate symbols, expressions)."""
        vs = dict(zip(self.fr, (row[2] for row in self.fr_model)))
        targets, out = [], []
        for k, (c, (gc, gv)) in enumerate(zip(self.fe, self.Gam_fr)):
            link = k in self.fe_links
            if link != (side == "links"):
                continue
            i = self.m.coordinates.index(c)
            ed = (self.lr[1][self.L.index(c)] if link else self.mr[1][self.M.index(c)]) - self.qd[i]
            targets += self.frh_d[k]
            out += [gc * sp.tanh(self.qd[i] / vs[c]) * ed, gv * self.qd[i] * ed]
        return targets, out

    def assign_link_friction_rates(self, prog, second: bool):
        """A link's friction estimates' rates (they need qd_lr, not qd_mr) and, with ``second``
        (the exact algorithm's qdd_mr), their time derivatives."""
        targets, rates = self.friction_rates("links")
        if not targets:
            return
        prog.assign(targets, rates)
        if second:
            prog.derivative(sum((self.frh_dd[k] for k in self.fe_links), []), rates)

    def q_mr_formula(self, Y):
        """q_mr solved from the elastic-link rows of the law (column of expressions)."""
        m = self.m
        E = sp.Matrix([Y[i] for i in self.ei])
        if E.free_symbols & set(self.mr[1] + self.mr[2]):
            raise ModelError(f"plant '{m.name}': the elastic-link rows need motor reference velocities")
        A = E.jacobian(sp.Matrix(self.mr[0]))
        if A.free_symbols & set(self.q + self.qd) or sp.simplify(A.det()) == 0:
            raise ModelError(f"plant '{m.name}': the elastic-link rows cannot be solved for q_mr")
        return A.LUsolve(-E.xreplace({s: sp.Integer(0) for s in self.mr[0]}))

    def _plant_sub(self):
        """The plant's parameter symbols -> their values in theta (varying ones over time)."""
        sub = dict(self.plant)
        for s, a, w, d, t0, T in zip(self.varying, self.var_amp, self.var_omega, self.var_change,
                                     self.var_at, self.var_over):
            ramp = sp.Piecewise((0, self.t < t0), (1, self.t >= t0 + T), ((self.t - t0) / T, True))
            sub[s] = self.plant[s] * (1 + a * sp.cos(w * self.t)) + d * ramp
        return sub

    def plant_terms(self):
        """True plant H and n = C qd + g + K q + F(qd), in the plant's own parameter symbols."""
        if getattr(self, "_plant_terms", None) is None:
            dyn, sub = self.par.dyn, self._plant_sub()
            self._plant_terms = dyn.H.xreplace(sub), dyn.n_vec().xreplace(sub) + self.friction()
        return self._plant_terms

    def measurement_rows(self, qdd):
        """H qdd + n of the measurement model (the true plant's, or the controller's) at the
        accelerations ``qdd`` (column over every coordinate): a URDF arm's by one RNEA call."""
        if self.v.measurement == "plant":
            return self.par.dyn.rows(qdd).xreplace(self._plant_sub()) + self.friction()
        return self.par.model_rows(qdd) + self.friction("model")

    def measurement_terms(self):
        """H and n of the model that gives qdd_l and q3_l: the true plant, or the controller's."""
        if self.v.measurement == "plant":
            return self.plant_terms()
        return self.par.H, self.par.model_n_vec() + self.friction("model")
