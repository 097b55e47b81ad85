"""Derivation of the controllers as straight-line programs (thesis 2.1, 3.2, 3.3, 4.6).

For a plant with elastic transmissions, q = [q_s, q_e, q_m]:

    D u = H(q, p_hat) qdd_r + C(q, qd, p_hat) qd_r + g(q, p_hat) + K_k q_r + kappa ed_r

row by row: the stiff-link rows give u_s, the elastic-link rows are solved
for q_mr, the motor rows give u_e. ``qd_mr`` and ``qdd_mr`` are total time
derivatives along the closed loop (``self.rates``; taken by forward-mode AD when
emitted, see :mod:`codegen.program`), with ideal link
accelerations and jerks from the true plant and ``p_hat' = Gamma W_r^T ed_r``.
For a rigid plant (no transmissions) the same law is Slotine and Li's basic
algorithm. The approximated algorithm replaces qdd_l and qdd_mr by two-point
differences over the sample period h (optionally low-passed), with a memory
z = [qd_l, qd_mr, started, filtered differences]. The adaptive law's rate can be
projected onto a box of the estimates and frozen while an input is clipped (theta
blocks p_min, p_max, freeze; inactive by default).
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .errors import ModelError
from .limits import SINGULAR_REL_DET
from .names import REGISTRY, algorithm as algorithm_of, variant_name
from .model import vel_name
from .program import Program
from .regressor import Parameterization


def _S(name):
    return sp.Symbol(name, real=True)


def _vec(names):
    return [_S(n) for n in names]


def ref_name(c: str, order: int = 0) -> str:
    """Name of the reference of coordinate ``c`` or of its ``order``-th derivative (q_e_r_dot)."""
    return f"{c}_r" + (f"_{'d' * order}ot" if order else "")


@dataclass
class Variant:
    """One controller variant of a plant."""
    algorithm: str      # "exact" or "approximated"
    adaptive: bool
    measurement: str = "plant"   # qdd_l, q3_l from the true plant, or "model" (from p_hat)

    @property
    def name(self):
        return variant_name(self.algorithm, self.adaptive, self.measurement)

    @property
    def differences(self) -> bool:
        """The registry's word: two-point differences instead of measured accelerations."""
        return algorithm_of(self.algorithm).differences


class Derivation:
    """Symbols and shared expressions of one (parameterization, variant)."""

    def __init__(self, par: Parameterization, variant: Variant):
        self.par, self.v = par, variant
        self.m = par.dyn.model
        self._check_variant()
        self._symbols()
        # estimating a stiffness: q_mr becomes an integrated state and the estimates'
        # rates are dropped from its derivatives (thesis 4.5, docs/conventions.md)
        self.integrate_mr = variant.adaptive and bool(par.stiffness_estimates)
        if self.integrate_mr and variant.differences:
            raise ModelError(f"plant '{self.m.name}': estimating a stiffness is supported by the exact "
                             "algorithm only")
        self.rates = self._rates()

    def _check_variant(self):
        m, variant = self.m, self.v
        if variant.algorithm not in REGISTRY:
            raise ModelError(f"algorithm must be one of {list(REGISTRY)}, got {variant.algorithm!r}")
        if variant.measurement not in ("plant", "model"):
            raise ModelError(f"measurement must be 'plant' or 'model', got {variant.measurement!r}")
        if variant.measurement == "model" and (variant.differences or not m.elastic):
            raise ModelError("model-based measurements belong to the exact algorithm of an elastic plant")
        if algorithm_of(variant.algorithm).needs_elastic and not m.elastic:
            raise ModelError(f"plant '{m.name}' is rigid: the approximated algorithm differentiates "
                             "the motor reference, which a rigid plant does not have")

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
        self.u = _vec(m.inputs)
        self.ud = _vec(f"{u}_dot" for u in m.inputs)
        self.ua = _vec(f"{u}_applied" for u in m.inputs)        # after actuator saturation
        self.uad = _vec(f"{u}_applied_dot" for u in m.inputs)
        self.plant = {s: _S(f"{s.name}__plant") for s in m.param_symbols()}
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
        # true plant parameters that may vary in time: P (1 + a_P cos(omega_P t))
        self.varying = [m.syms[n] for n in m.unknown]
        self.var_amp = _vec(f"{s.name}__amp" for s in self.varying)
        self.var_omega = _vec(f"{s.name}__omega" for s in self.varying)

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
        r.update(zip(self.u, self.ud))
        r.update(zip(self.ua, self.uad))
        return r

    # -- pieces ----------------------------------------------------------------------
    def plant_blocks(self):
        """Blocks of the true plant's parameters: values, and amplitude and frequency of variation."""
        m = self.m
        return [("plant", list(m.parameters), [self.plant[s] for s in m.param_symbols()]),
                ("vary_amp", [s.name for s in self.varying], self.var_amp),
                ("vary_omega", [s.name for s in self.varying], self.var_omega)]

    def theta_blocks(self, deployed=False):
        """Blocks of the flat parameter vector theta: (block, element names, symbols).

        ``deployed``: the deployed controller's, without the true plant's parameters."""
        m, P = self.m, self.p
        b = [("ctrl", [s.name for s in self.par.known], list(self.par.known))]
        if not self.v.adaptive:
            b.append(("model", [s.name for s in P], list(P)))
        if not deployed:
            b += self.plant_blocks()
        b.append(("Lambda", list(self.L), self.Lam))
        b.append(("kappa", list(m.coordinates), self.kap))
        if self.v.adaptive:
            b.append(("Gamma", [s.name for s in P], self.Gam))
            b.append(("p_min", [s.name for s in P], self.pmin))
            b.append(("p_max", [s.name for s in P], self.pmax))
            b.append(("freeze", ["freeze"], [self.freeze]))
        if self.v.differences:
            b.append(("lowpass", ["tau_f"], [self.tau_f]))
        b.append(("traj", list(m.traj_parameters), [m.syms[n] for n in m.traj_parameters]))
        b.append(("umax", list(m.inputs), self.umax))
        return b

    def x_blocks(self):
        """Blocks of the closed-loop state: positions, velocities, estimates, integrated references."""
        cs = self.m.coordinates
        b = [("q", list(cs), self.q), ("qd", [f"{c}_dot" for c in cs], self.qd)]
        if self.v.adaptive:
            b.append(("p_hat", [f"{s.name}_hat" for s in self.p], self.p))
        b.append(("q_lr", [ref_name(c) for c in self.L], self.lr[0]))
        if self.integrate_mr:
            b.append(("q_mr", [ref_name(c) for c in self.M], self.mr[0]))
        return b

    def z_blocks(self):
        """Blocks of the approximated algorithm's memory (empty for the exact one)."""
        if not self.v.differences:
            return []
        return [("qd_l_prev", [s.name for s in self.zq], self.zq),
                ("qd_mr_prev", [s.name for s in self.zm], self.zm),
                ("started", ["started"], [self.started]),
                ("qdd_l_filt", [s.name for s in self.zqf], self.zqf),
                ("qdd_mr_filt", [s.name for s in self.zmf], self.zmf)]

    def u_blocks(self):
        return [("u", list(self.m.inputs), self.u)]

    def state_names(self):
        return [n for _, names, _ in self.x_blocks() for n in names]

    def state_symbols(self):
        return [s for _, _, syms in self.x_blocks() for s in syms]

    def memory_symbols(self):
        return [s for _, _, syms in self.z_blocks() for s in syms]

    def meas_blocks(self):
        """Blocks of the exact algorithm's measurements: link accelerations and jerks."""
        if self.v.differences or not self.m.elastic:
            return []
        return [("qdd_l", [vel_name(c, 2) for c in self.L], [self.qdd[i] for i in self.li]),
                ("q3_l", [vel_name(c, 3) for c in self.L], [self.q3[i] for i in self.li])]

    def own_rate_blocks(self):
        """Rates of the controller's own states (p_hat, q_lr, q_mr): x' blocks past q, qd."""
        b = []
        if self.v.adaptive:
            b.append(("p_hat_dot", [f"{s.name}_hat_dot" for s in self.p], self.pda))
        b.append(("q_lr_dot", [ref_name(c, 1) for c in self.L], self.lr[1]))
        if self.integrate_mr:
            b.append(("q_mr_dot", [ref_name(c, 1) for c in self.M], self.mr[1]))
        return b

    def _common_inputs(self, prog: Program, deployed=False):
        prog.inputs["t"] = [self.t]
        prog.block_input("x", self.x_blocks())
        prog.block_input("theta", self.theta_blocks(deployed))

    def _references(self, prog: Program, upto: int = 2):
        """Assign desired trajectory derivatives and qd_lr, qdd_lr."""
        m, t = self.m, self.t
        base = sp.Matrix([m.desired[c] for c in self.L])
        for k in range(upto + 1):
            prog.assign(self.des[k], base.diff(t, k) if k else base)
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
        return P.H * qdd_r + P.C * qd_r + P.g + P.K * q_r + sp.diag(*self.kap) * ed_r

    def adaptation(self):
        """p_hat' = Gamma W_r^T ed_r (link rows only; the motor rows of W_r are zero)."""
        q_r, qd_r, qdd_r = self._full_refs()
        W, _ = self.par.regressor(qd_r, qdd_r, q_r)
        ed_r = qd_r - sp.Matrix(self.qd)
        pd = sp.diag(*self.Gam) * (W.T * ed_r)
        bad = pd.free_symbols & set(self.mr[1] + self.mr[2] + self.mr[0])
        if bad and not self.integrate_mr:
            raise ModelError(f"plant '{self.m.name}': the adaptation law needs the motor "
                             f"references {sorted(map(str, bad))}")
        return pd

    def clipped(self, inputs=None):
        """Condition: some input (of ``inputs``, default all) at or beyond its limit |u| >= umax."""
        js = range(len(self.u)) if inputs is None else inputs
        conds = [sp.GreaterThan(sp.Abs(self.u[j]), self.umax[j]) for j in js]
        return sp.Or(*conds) if conds else sp.false

    def _stop(self, i, rate, clipped):
        """Condition under which estimate i does not move: projection (at a bound of the box
        [p_min, p_max] and pushed out of it) or, with freeze > 0, while ``clipped``."""
        p = self.p[i]
        stop = sp.Or(sp.And(sp.GreaterThan(p, self.pmax[i]), sp.StrictGreaterThan(rate, 0)),
                     sp.And(sp.LessThan(p, self.pmin[i]), sp.StrictLessThan(rate, 0)))
        if clipped is not sp.false:
            stop = sp.Or(stop, sp.And(sp.StrictGreaterThan(self.freeze, 0), clipped))
        return stop

    def assign_rates(self, prog, clipped=sp.false):
        """p_hat' into ``prog``: the adaptation law's rate, zero where :meth:`_stop` holds.
        With the default infinite box and freeze = 0 it is the plain law's, to the bit."""
        prog.assign(self.praw, self.adaptation())
        prog.assign(self.pd, [sp.Piecewise((0, self._stop(i, r, clipped)), (r, True))
                              for i, r in enumerate(self.praw)])

    def assign_second_rates(self, prog, clipped=sp.false):
        """p_hat'': the law's time derivative, zero where :meth:`_stop` holds (after q3_lr)."""
        prog.derivative(self.prawd, self.adaptation())
        prog.assign(self.pdd, [sp.Piecewise((0, self._stop(i, r, clipped)), (rd, True))
                               for i, (r, rd) in enumerate(zip(self.praw, self.prawd))])

    def assign_applied_rates(self, prog):
        """The rate p_hat actually moves with: p_hat', zero while freezing and an input clips."""
        stop = sp.And(sp.StrictGreaterThan(self.freeze, 0), self.clipped())
        prog.assign(self.pda, [sp.Piecewise((0, stop), (r, True)) for r in self.pd])

    def projection(self) -> Program:
        """x with the estimates clipped to their box [p_min, p_max] (after each integration step)."""
        prog = Program(rates=self.rates)
        prog.block_input("x", self.x_blocks())
        prog.block_input("theta", self.theta_blocks())
        out = []
        for blk, names, syms in self.x_blocks():
            if blk == "p_hat":
                syms = [sp.Min(sp.Max(p, lo), hi) for p, lo, hi in zip(self.p, self.pmin, self.pmax)]
            out.append((blk, names, syms))
        prog.block_output("x_proj", out)
        return prog

    def plant_terms(self):
        """True plant H and n = C qd + g + K q, in the plant's own parameter symbols."""
        if getattr(self, "_plant_terms", None) is None:
            dyn = self.par.dyn
            sub = dict(self.plant)
            for s, a, w in zip(self.varying, self.var_amp, self.var_omega):
                sub[s] = self.plant[s] * (1 + a * sp.cos(w * self.t))
            self._plant_terms = dyn.H.xreplace(sub), dyn.n_vec().xreplace(sub)
        return self._plant_terms

    # -- programs ------------------------------------------------------------------
    def controller(self, deployed=False, hold=False) -> Program:
        """Controller at (t, x, z): outputs u, y (named blocks), z_next.

        ``hold`` (approximated algorithm): the two-point differences are not formed but read
        from the memory (its ``qdd_l_filt``, ``qdd_mr_filt``: those of the last accepted step),
        the sampled-memory semantics of the variable-step mode's stages.

        ``deployed``: the discrete controller that runs on a target: the exact algorithm's
        link accelerations and jerks are inputs ``meas`` (measured) instead of computed from
        the true plant, theta holds no plant parameters, and an output ``xc_dot`` gives the
        rates of its own states (p_hat, q_lr, q_mr) for their Euler step. Otherwise an
        output ``meas`` gives the ideal measurements it computed.
        """
        m, v = self.m, self.v
        if deployed and v.measurement != "plant":
            raise ModelError("the deployed controller takes measured accelerations and jerks; "
                             "the model-based variant is not deployable")
        prog = Program(rates=self.rates)
        self._common_inputs(prog, deployed)
        prog.block_input("z", self.z_blocks())
        if deployed:
            prog.block_input("meas", self.meas_blocks())
        prog.inputs["h"] = [self.h]
        self._references(prog, upto=4 if m.elastic else 2)
        Y = self.law()
        driven = {m.coordinates.index(c): j for j, c in enumerate(m.inputs.values())}
        mrefs = set(sum(self.mr, []))
        u_expr = [None] * len(self.u)
        for i in self.si if m.elastic else range(self.n):
            e = Y[i]
            if e.free_symbols & mrefs:
                raise ModelError(f"plant '{m.name}': the law of '{m.coordinates[i]}' needs the motor reference")
            u_expr[driven[i]] = e
        stiff_in = [driven[i] for i in (self.si if m.elastic else range(self.n))]
        if stiff_in:
            prog.assign([self.u[j] for j in stiff_in], [u_expr[j] for j in stiff_in])
        y = []                          # blocks of the output y
        if m.elastic:
            mr = self._elastic_chain(prog, Y, stiff_in, measured=deployed, hold=hold)
            y += [(blk, [ref_name(c, k) for c in self.M], mr[k])
                  for k, blk in enumerate(("q_mr", "qd_mr", "qdd_mr"))]
            mot_in = [driven[i] for i in self.mi]
            prog.assign([self.u[j] for j in mot_in], [Y[i] for i in self.mi])
        elif v.adaptive:
            self.assign_rates(prog, self.clipped())
        if v.adaptive:
            self.assign_applied_rates(prog)
            y.append(("p_hat_dot", [f"{s.name}_hat_dot" for s in self.p], self.pda))
        if self.integrate_mr:           # the algebraic q_mr, to start the integrated one on it
            y.append(("q_mr_alg", [f"{c}_r_alg" for c in self.M], list(self.q_mr_formula(Y))))
        # desired link positions and velocities, for the record
        y.append(("q_ld", [f"{c}_des" for c in self.L], self.des[0]))
        y.append(("qd_ld", [f"{c}_des_dot" for c in self.L], self.des[1]))
        if v.measurement == "model":
            y.append(("model_check", [s.name for s in self.det_syms + [self.pd_flag]],
                      self.det_syms + [self.pd_flag]))
        prog.block_output("u", self.u_blocks())
        prog.block_output("y", y)
        if deployed:
            prog.block_output("xc_dot", self.own_rate_blocks())
        else:
            prog.block_output("meas", self.meas_blocks())
            if v.adaptive:            # the excitation of the estimates: W_r^T W_r at (t, x)
                q_r, qd_r, qdd_r = self._full_refs()
                W, _ = self.par.regressor(qd_r, qdd_r, q_r)
                prog.outputs["WtW"] = W.T * W
        if v.differences:
            nxt = {"qd_l_prev": [self.qd[i] for i in self.li], "qd_mr_prev": self.mr[1],
                   "started": [1], "qdd_l_filt": [self.qdd[i] for i in self.li],
                   "qdd_mr_filt": self.mr[2]}
            prog.block_output("z_next", [(blk, names, nxt[blk]) for blk, names, _ in self.z_blocks()])
        else:
            prog.block_output("z_next", [])
        return prog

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

    def measurement_terms(self):
        """H and n of the model that gives qdd_l and q3_l: the true plant, or the controller's."""
        if self.v.measurement == "plant":
            return self.plant_terms()
        P = self.par
        return P.H, P.C * sp.Matrix(self.qd) + P.g + P.K * sp.Matrix(self.q)

    def _elastic_chain(self, prog, Y, stiff_in, measured=False, hold=False):
        v = self.v
        exact = not v.differences
        H_p, n_p = self.measurement_terms()
        li = self.li
        Hll = H_p.extract(li, li)
        Dl = self.par.dyn.D.extract(li, list(range(len(self.u))))
        if exact and stiff_in and not measured:
            # the ideal sensors see the plant under the input the actuator applies (clipped)
            prog.assign([self.ua[j] for j in stiff_in],
                        [sp.Min(sp.Max(self.u[j], -self.umax[j]), self.umax[j]) for j in stiff_in])
        u_col = sp.Matrix([self.ua[j] if j in stiff_in else 0 for j in range(len(self.u))])
        qdd_l = [self.qdd[i] for i in li]
        qd_l = sp.Matrix([self.qd[i] for i in li])
        Lam = sp.diag(*self.Lam)
        # link accelerations: ideal (true plant) or two-point difference
        if exact and measured:
            pass                          # qdd_l are inputs: measured on the target
        elif exact and v.measurement == "model":
            # never divide by a singular model inertia: guard, and report det through y
            if len(li) > 4:
                raise ModelError("model-based measurements are generated for up to 4 links")
            nl = len(li)
            det, scale = prog.assign(self.det_syms, [Hll.det(), sp.prod([Hll[i, i] for i in range(nl)])])
            # Sylvester: every leading minor positive, relative to its diagonal product
            minors = [Hll.extract(list(range(k)), list(range(k))).det() for k in range(1, nl)] + [det]
            diags = [sp.prod([Hll[i, i] for i in range(k)]) for k in range(1, nl)] + [scale]
            ok = sp.And(*[sp.StrictGreaterThan(mk, SINGULAR_REL_DET * sp.Abs(dk))
                          for mk, dk in zip(minors, diags)])
            prog.assign([self.pd_flag], [sp.Piecewise((1, ok), (0, True))])
            A = Hll.applyfunc(lambda e: e)
            for i in range(len(li)):
                for j in range(len(li)):
                    A[i, j] = sp.Piecewise((Hll[i, j], ok), (1 if i == j else 0, True))
            b = (Dl * u_col - n_p.extract(li, [0])).applyfunc(lambda e: sp.Piecewise((e, ok), (sp.nan, True)))
            prog.solve(qdd_l, A, b)
        elif exact:
            prog.solve(qdd_l, Hll, Dl * u_col - n_p.extract(li, [0]))
        elif hold:
            prog.assign(qdd_l, self.zqf)
        else:
            prog.assign(self.dq, self.started * (qd_l - sp.Matrix(self.zq)) / self.h)
            prog.assign([self.lp_a], [self.h / (self.h + self.tau_f)])
            prog.assign(qdd_l, self._lowpass(self.dq, self.zqf))
        # freezing: the stiff inputs are known here; a clipped motor input is at its limit
        # whatever q_mr's derivatives are, so only the applied rate (y, x') sees it
        clip_s = self.clipped(stiff_in)
        if v.adaptive and not self.integrate_mr:
            self.assign_rates(prog, clip_s)
        prog.assign(self.lr[3], sp.Matrix(self.des[3]) + Lam * (sp.Matrix(self.des[2]) - sp.Matrix(qdd_l)))
        q_mr = self.q_mr_formula(Y)
        if exact:
            u_s = sp.Matrix([Y[i] for i in self.si])
            if stiff_in and not measured:
                prog.derivative([self.ud[j] for j in stiff_in], u_s)
                prog.assign([self.uad[j] for j in stiff_in],     # a clipped input does not move
                            [sp.Piecewise((self.ud[j], sp.StrictLessThan(sp.Abs(self.u[j]), self.umax[j])),
                                          (0, True)) for j in stiff_in])
            # link jerks: d/dt (H_ll qdd_l + n_l - D_l u_s) = 0, solved for q3_l
            q3_l = [self.q3[i] for i in li]
            if not measured:
                F = Hll * sp.Matrix(qdd_l) + n_p.extract(li, [0]) - Dl * u_col
                rest = _vec(f"{c}_jerk_rhs" for c in self.L)
                prog.derivative(rest, F, zero=q3_l)
                prog.solve(q3_l, Hll, -sp.Matrix(rest))
            prog.assign(self.lr[4], sp.Matrix(self.des[4]) + Lam * (sp.Matrix(self.des[3]) - sp.Matrix(q3_l)))
            if v.adaptive and not self.integrate_mr:
                self.assign_second_rates(prog, clip_s)
            if not self.integrate_mr:
                prog.assign(self.mr[0], q_mr)
            prog.derivative(self.mr[1], q_mr)
            if self.integrate_mr:          # needs ed_mr: after qd_mr, which ignores k_hat'
                self.assign_rates(prog, clip_s)
            prog.derivative(self.mr[2], q_mr, order=2)
        else:
            prog.assign(self.mr[0], q_mr)
            prog.derivative(self.mr[1], q_mr)
            if hold:
                prog.assign(self.mr[2], self.zmf)
            else:
                prog.assign(self.dm, self.started * (sp.Matrix(self.mr[1]) - sp.Matrix(self.zm)) / self.h)
                prog.assign(self.mr[2], self._lowpass(self.dm, self.zmf))
        return self.mr

    def _lowpass(self, raw, prev):
        """First-order low-pass of two-point differences: a raw + (1 - a) prev, a = h / (h + tau_f);
        tau_f = 0 gives a = 1, the differences themselves (to the bit)."""
        a = self.lp_a
        return [a * r + (1 - a) * z for r, z in zip(raw, prev)]

    def plant_dynamics(self) -> Program:
        """The true plant alone: qdd(t, q, qd, u; plant parameters), for deployed runs."""
        prog = Program(rates=self.rates)
        prog.inputs["t"] = [self.t]
        cs = self.m.coordinates
        prog.block_input("q", [("q", list(cs), self.q)])
        prog.block_input("qd", [("qd", [f"{c}_dot" for c in cs], self.qd)])
        prog.block_input("u", self.u_blocks())
        prog.block_input("pp", self.plant_blocks())
        H_p, n_p = self.plant_terms()
        qdd = prog.solve(_vec(f"{c}_acc" for c in cs), H_p, self.par.dyn.D * sp.Matrix(self.u) - n_p)
        prog.block_output("qdd", [("qdd", [vel_name(c, 2) for c in cs], list(qdd))])
        return prog

    def dynamics(self) -> Program:
        """Closed-loop state derivative for a given input u: x' = [qd, qdd, p_hat', qd_lr (, qd_mr)]."""
        prog = Program(rates=self.rates)
        self._common_inputs(prog)
        prog.block_input("u", self.u_blocks())
        self._references(prog, upto=3 if self.integrate_mr else 2)
        H_p, n_p = self.plant_terms()
        qdd = prog.solve(_vec(f"{c}_acc" for c in self.m.coordinates), H_p,
                         self.par.dyn.D * sp.Matrix(self.u) - n_p)
        rates = {"q": list(self.qd), "qd": list(qdd)}
        if self.integrate_mr:                 # qd_mr (without k_hat') along the plant
            prog.assign([self.qdd[i] for i in self.li], [qdd[i] for i in self.li])
            Lam = sp.diag(*self.Lam)
            prog.assign(self.lr[3], sp.Matrix(self.des[3]) + Lam * (
                sp.Matrix(self.des[2]) - sp.Matrix([self.qdd[i] for i in self.li])))
            prog.derivative(self.mr[1], self.q_mr_formula(self.law()))
        if self.v.adaptive:      # u is the applied (clipped) input: freezing sees every input
            self.assign_rates(prog, self.clipped())
            rates["p_hat"] = list(self.pd)
        rates["q_lr"] = self.lr[1]
        if self.integrate_mr:
            rates["q_mr"] = self.mr[1]
        prog.block_output("xdot", [(f"{blk}_dot", [f"{n}'" for n in names], rates[blk])
                                   for blk, names, _ in self.x_blocks()])
        return prog
