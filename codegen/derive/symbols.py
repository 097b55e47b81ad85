"""The symbol table of a controller derivation: coordinates and their time derivatives,
desired trajectory and references (q_lr, q_mr), estimates p_hat and their rates, gains
Lambda, kappa, Gamma, inputs, the true plant's parameters, the memory of the differences.
Names follow the thesis (docs/conventions.md)."""
from __future__ import annotations

import sympy as sp

from codegen.plant.config import PREDICTION_LAWS
from codegen.plant.friction import ESTIMATED, FIELDS as FRICTION_FIELDS


def _S(name):
    return sp.Symbol(name, real=True)


def _vec(names):
    return [_S(n) for n in names]


def ref_name(c: str, order: int = 0) -> str:
    """Name of the reference of coordinate ``c`` or of its ``order``-th derivative (q_e_r_dot)."""
    return f"{c}_r" + (f"_{'d' * order}ot" if order else "")


class Symbols:
    """The symbols of one (parameterization, variant); ``rates`` maps each to its time
    derivative along the closed loop (for total derivatives by forward-mode AD)."""

    def _symbols(self):
        """The symbol tables: coordinates and their derivatives, references, estimates, gains."""
        m = self.m
        self.n = len(m.coordinates)
        self.L, self.M = m.links, m.motors
        self.li, self.mi = m.index(self.L), m.index(self.M)
        self.si, self.ei = m.index(m.stiff_links), m.index(m.elastic_links)
        self.t = m.syms["t"]
        self.q, self.qd = list(m.q), list(m.deriv(1))
        self.qdd, self.q3 = list(m.deriv(2)), list(m.deriv(3))
        self.des = [_vec(f"{c}_des_{k}" for c in self.L) for k in range(5)]
        self.lr = [_vec(ref_name(c, k) for c in self.L) for k in range(5)]
        self.mr = [_vec(ref_name(c, k) for c in self.M) for k in range(3)]
        self.p = list(self.par.p)
        self.pd = _vec(f"{s.name}_dot" for s in self.p)
        self.pdd = _vec(f"{s.name}_ddot" for s in self.p)
        self.Lam = _vec(f"Lambda_{c}" for c in self.L)
        self.kap = _vec(f"kappa_{c}" for c in m.coordinates)
        self.Gam = _vec(f"Gamma_{s.name}" for s in self.p)
        # the modifications of the adaptive law (codegen.derive.adaptation.LAWS)
        self.sigma = _vec(f"sigma_{s.name}" for s in self.p)
        self.nu = _vec(f"nu_{s.name}" for s in self.p)
        self.eps_e = _S("eps_e")
        self.p_prior = _vec(f"{s.name}_prior" for s in self.p)
        self._prediction_symbols()
        self.u = _vec(m.inputs)
        self.ud = _vec(f"{u}_dot" for u in m.inputs)
        self.ua = _vec(f"{u}_applied" for u in m.inputs)        # after actuator saturation
        self.uad = _vec(f"{u}_applied_dot" for u in m.inputs)
        self.plant = {s: _S(f"{s.name}__plant") for s in m.param_symbols()}
        # friction (codegen.plant.friction): (f_c, f_v, v_s) per coordinate, the truth's and the law's
        self.fr = list(self.v.friction)
        self.fr_true = [[_S(f"{c}_{f}__plant") for f in FRICTION_FIELDS] for c in self.fr]
        self.fr_model = [[_S(f"{c}_{f}") for f in FRICTION_FIELDS] for c in self.fr]
        # the adaptive compensation's estimates of the rotors' (f_c, f_v), their rates and gains
        fe = list(self.v.friction_estimates) if self.v.adaptive else []
        self.fe = fe
        self.frh = [[_S(f"{c}_{f}_hat") for f in ESTIMATED] for c in fe]
        self.frh_d = [[_S(f"{c}_{f}_hat_dot") for f in ESTIMATED] for c in fe]
        # a link's estimates enter q_mr (its rows are the elastic-link rows' and the stiff
        # inputs'): their second rate, for the exact algorithm's qdd_mr
        self.frh_dd = [[_S(f"{c}_{f}_hat_ddot") for f in ESTIMATED] for c in fe]
        self.fe_links = [k for k, c in enumerate(fe) if c in self.L]
        self.Gam_fr = [[_S(f"Gamma_{c}_{f}") for f in ESTIMATED] for c in fe]
        self.umax = _vec(f"umax_{u}" for u in m.inputs)
        self.h = _S("h")
        self.zq = _vec(f"{c}_dot_prev" for c in self.L)
        self.zm = _vec(f"{c}_r_dot_prev" for c in self.M)
        self.started = _S("started")
        # the approximated algorithm's optional first-order low-pass on its differences
        self.tau_f = _S("tau_f")
        self.lp_a = _S("lowpass_a")
        self.dq = _vec(f"{c}_ddot_raw" for c in self.L)
        self.dm = _vec(f"{c}_r_ddot_raw" for c in self.M)
        self.zqf = _vec(f"{c}_ddot_filt" for c in self.L)
        self.zmf = _vec(f"{c}_r_ddot_filt" for c in self.M)
        # remedies of the adaptive law: projection onto [p_min, p_max], freezing while clipped
        self.pmin = _vec(f"{s.name}_min" for s in self.par.p)
        self.pmax = _vec(f"{s.name}_max" for s in self.par.p)
        self.freeze = _S("freeze")
        self.pda = _vec(f"{s.name}_hat_dot_applied" for s in self.par.p)
        self.praw = _vec(f"{s.name}_hat_dot_raw" for s in self.par.p)
        self.prawd = _vec(f"{s.name}_hat_ddot_raw" for s in self.par.p)
        self.det_syms = [_S("H_ll_det"), _S("H_ll_diag_prod")]
        self.pd_flag = _S("H_ll_pd")
        # true plant parameters that may vary in time: P (1 + a_P cos(omega_P t)) + dP r(t), r a
        # ramp from 0 at t_P to 1 at t_P + T_P (a step where T_P = 0): a payload grasped or released
        self.varying = [m.syms[n] for n in m.unknown]
        self.var_amp = _vec(f"{s.name}__amp" for s in self.varying)
        self.var_omega = _vec(f"{s.name}__omega" for s in self.varying)
        self.var_change = _vec(f"{s.name}__change" for s in self.varying)
        self.var_at = _vec(f"{s.name}__at" for s in self.varying)
        self.var_over = _vec(f"{s.name}__over" for s in self.varying)

    def _prediction_symbols(self):
        """Composite adaptation's filtered regressor W_f (link rows x estimates) and torque tau_f,
        least squares' gain P (its upper triangle), their rates and gains; empty for other laws."""
        law = self.v.law if self.v.adaptive else "gradient"
        links, names = self.L, [s.name for s in self.p]
        on = law in PREDICTION_LAWS
        self.Wf = [_vec(f"W_f_{c}_{n}" for n in names) for c in links] if on else []
        self.Wfd = [_vec(f"W_f_{c}_{n}_dot" for n in names) for c in links] if on else []
        self.tauw = _vec(f"tau_f_{c}" for c in links) if on else []
        self.tauwd = _vec(f"tau_f_{c}_dot" for c in links) if on else []
        self.R = _vec(f"R_{c}" for c in links)
        self.lam_f, self.lam0, self.k0 = _S("lambda_f"), _S("lambda_0"), _S("k_0")
        self.P_pairs = [(i, j) for i in range(len(names)) for j in range(i, len(names))] \
            if law == "least_squares" else []
        self.Pu = [_S(f"P_{names[i]}_{names[j]}") for i, j in self.P_pairs]
        self.Pud = [_S(f"P_{names[i]}_{names[j]}_dot") for i, j in self.P_pairs]

    def _rates(self):
        """Symbol -> its time derivative along the closed loop (for total derivatives)."""
        r = {self.t: sp.Integer(1)}
        r.update(zip(self.q, self.qd))
        r.update(zip(self.qd, self.qdd))
        r.update(zip([self.qdd[i] for i in self.li], [self.q3[i] for i in self.li]))
        for k in range(4):
            r.update(zip(self.des[k], self.des[k + 1]))
            r.update(zip(self.lr[k], self.lr[k + 1]))
        if self.v.adaptive and not self.integrate_mr:
            r.update(zip(self.p, self.pd))
            r.update(zip(self.pd, self.pdd))
        for k in self.fe_links:              # a link's friction estimates move within q_mr's chain
            r.update(zip(self.frh[k], self.frh_d[k]))
            r.update(zip(self.frh_d[k], self.frh_dd[k]))
        for row, rrow in zip(self.Wf, self.Wfd):
            r.update(zip(row, rrow))
        r.update(zip(self.tauw, self.tauwd))
        r.update(zip(self.Pu, self.Pud))
        r.update(zip(self.u, self.ud))
        r.update(zip(self.ua, self.uad))
        return r
