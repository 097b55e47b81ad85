"""The adaptive law (thesis 2.2, 3.4): p_hat' = Gamma W_r^T ed_r, with its remedies under
saturation (projection onto a box of the estimates, freezing while an input is clipped), and
the modifications of it the literature uses for robustness (``Variant.law``, :data:`LAWS`):

- ``sigma`` (Ioannou and Kokotovic): p_hat' = Gamma (W_r^T ed_r - sigma (p_hat - p_prior));
- ``e_modification`` (Narendra and Annaswamy): p_hat' = Gamma (W_r^T ed_r - nu |ed_r|_eps
  (p_hat - p_prior)), |x|_eps = sqrt(x^T x + eps_e^2) over the link rows, a norm smooth at 0;
- ``desired_compensation`` (Sadegh and Horowitz): p_hat' = Gamma W_d^T ed_r, the regressor on
  the desired path (q_d, qd_d, qd_d, qdd_d) instead of the measured state and the references,
  so that no measurement noise enters it (the control law keeps W_r).

Each is smooth along the closed loop, so the exact algorithm's p_hat'' is its total time
derivative as for the gradient law.

The remedies are generated only for a variant that asks for them (``Variant.remedies``,
a library built with them); the plain law carries none of their operations."""
from __future__ import annotations

import sympy as sp

from codegen.errors import ModelError
from codegen.derive.program import Program
from codegen.derive.symbols import _vec
from codegen.plant.config import PREDICTION_LAWS


class GradientAdaptation:
    """The gradient law (theta block Gamma) and, with ``self.v.remedies``, its remedies
    (theta blocks p_min, p_max, freeze)."""

    REMEDIES = ("projection", "freeze")

    def adaptation(self):
        """p_hat' of the variant's law (link rows only; the motor rows of W_r are zero)."""
        q_r, qd_r, qdd_r = self._full_refs()
        ed_r = qd_r - sp.Matrix(self.qd)
        law = self.v.law
        if law == "desired_compensation":
            g = self._desired_regressor_times(ed_r)
        else:
            g = self.par.regressor_times(ed_r, qd_r, qdd_r, q_r)
        if law in PREDICTION_LAWS:          # minus W_f^T R e_p, e_p = W_f p_hat - tau_f
            Wf = sp.Matrix(self.Wf)
            e_p = Wf * sp.Matrix(self.p) - sp.Matrix(self.tauw)
            g = g - Wf.T * (sp.diag(*self.R) * e_p)
        if law == "sigma":
            g = g - sp.Matrix([s * (p - p0) for s, p, p0 in zip(self.sigma, self.p, self.p_prior)])
        elif law == "e_modification":
            norm = sp.sqrt(sum((ed_r[i] ** 2 for i in self.li), sp.Integer(0)) + self.eps_e ** 2)   # link rows
            g = g - sp.Matrix([v * norm * (p - p0) for v, p, p0 in zip(self.nu, self.p, self.p_prior)])
        pd = (self.gain_matrix() if law == "least_squares" else sp.diag(*self.Gam)) * g
        bad = pd.free_symbols & set(self.mr[1] + self.mr[2] + self.mr[0])
        if bad and not self.integrate_mr:
            raise ModelError(f"plant '{self.m.name}': the adaptation law needs the motor "
                             f"references {sorted(map(str, bad))}")
        return pd

    def gain_matrix(self) -> sp.Matrix:
        """Least squares' gain P, symmetric, from the states of its upper triangle."""
        n = len(self.p)
        P = sp.zeros(n, n)
        for (i, j), s in zip(self.P_pairs, self.Pu):
            P[i, j] = P[j, i] = s
        return P

    def prediction(self):
        """(W, tau) on the link rows: W(q, qd, qdd_l) p = tau, the link rows of the model
        H qdd + C qd + g + K q + F(qd) = D u at the measured state, link accelerations and applied
        input, so tau is the spring torque K (q_m - q) less the known part and the links' friction
        as the law has it (the model's numbers, or its estimates) (plus D u on a stiff link)."""
        li, n = self.li, self.n
        qdd = sp.Matrix([self.qdd[i] if i in li else 0 for i in range(n)])
        W, Y0 = self.par.regressor(sp.Matrix(self.qd), qdd, sp.Matrix(self.q))
        D = self.par.dyn.D.extract(li, list(range(len(self.u))))
        u = sp.Matrix([sp.Min(sp.Max(self.u[j], -self.umax[j]), self.umax[j]) if any(D[:, j]) else 0
                       for j in range(len(self.u))])
        tau = D * u - (self.par.K * sp.Matrix(self.q)).extract(li, [0]) - Y0.extract(li, [0])
        tau = tau - self.friction("model").extract(li, [0])     # the links' friction, as the law has it
        return W.extract(li, list(range(len(self.p)))), tau

    def assign_prediction_rates(self, prog):
        """The filters' rates W_f' = lambda_f (W - W_f), tau_f' = lambda_f (tau - tau_f) and least
        squares' P' = lambda(t) P - P W_f^T R W_f P, lambda(t) = lambda_0 (1 - |P|_F / k_0) (weighted by
        R: with R = I the published law; d/dt P^-1 = -lambda P^-1 + W_f^T R W_f)."""
        W, tau = self.prediction()
        Wf = sp.Matrix(self.Wf)
        prog.assign(sum(self.Wfd, []), list(self.lam_f * (W - Wf)))
        prog.assign(self.tauwd, list(self.lam_f * (tau - sp.Matrix(self.tauw))))
        if self.P_pairs:              # with M = W_f P: P' = lambda P - M^T R M, O(n_l n_p^2)
            P, nl, n_p = self.gain_matrix(), len(self.li), len(self.p)
            M = sp.Matrix(nl, n_p, _vec(f"P_M_{i}" for i in range(nl * n_p)))
            prog.assign(list(M), list(Wf * P))
            lam, = prog.assign([sp.Symbol("P_lambda", real=True)],
                               [self.lam0 * (1 - sp.sqrt(sum(P.applyfunc(lambda e: e ** 2))) / self.k0)])
            prog.assign(self.Pud, [lam * P[i, j] - sum((self.R[k] * M[k, i] * M[k, j] for k in range(nl)),
                                                       sp.Integer(0)) for i, j in self.P_pairs])

    def _desired_regressor_times(self, v):
        """W_d^T v, W_d the regressor on the desired path: the links at q_d, qd_d (the motors'
        references zero: they enter no estimate's column), qd_r = qd_d, qdd_r = qdd_d."""
        if self.par.stiffness_estimates:
            raise ModelError(f"plant '{self.m.name}': desired compensation with a stiffness estimate "
                             "(its column needs the motor reference)")
        z = sp.Integer(0)
        q_r, qd_r, qdd_r = ([z] * self.n for _ in range(3))
        sub = {}
        for j, i in enumerate(self.li):
            qd_r[i], qdd_r[i] = self.des[1][j], self.des[2][j]
            sub[self.q[i]], sub[self.qd[i]] = self.des[0][j], self.des[1][j]
        return self.par.regressor_times(v, sp.Matrix(qd_r), sp.Matrix(qdd_r), None, at=sub)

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
        if self.Wf:
            self.assign_prediction_rates(prog)
        if not self.v.remedies:
            prog.assign(self.pd, self.adaptation())
            return
        prog.assign(self.praw, self.adaptation())
        prog.assign(self.pd, [sp.Piecewise((0, self._stop(i, r, clipped)), (r, True))
                              for i, r in enumerate(self.praw)])

    def assign_second_rates(self, prog, clipped=sp.false):
        """p_hat'': the law's time derivative, zero where :meth:`_stop` holds (after q3_lr)."""
        if not self.v.remedies:
            prog.derivative(self.pdd, self.adaptation())
            return
        prog.derivative(self.prawd, self.adaptation())
        prog.assign(self.pdd, [sp.Piecewise((0, self._stop(i, r, clipped)), (rd, True))
                               for i, (r, rd) in enumerate(zip(self.praw, self.prawd))])

    def assign_applied_rates(self, prog):
        """The rate p_hat actually moves with: p_hat', zero while freezing and an input clips."""
        if not self.v.remedies:
            prog.assign(self.pda, self.pd)
            return
        stop = sp.And(sp.StrictGreaterThan(self.freeze, 0), self.clipped())
        prog.assign(self.pda, [sp.Piecewise((0, stop), (r, True)) for r in self.pd])

    def projection(self) -> Program:
        """x with the estimates clipped to their box [p_min, p_max] (after each integration step;
        x itself without the remedies)."""
        prog = Program(rates=self.rates)
        prog.block_input("x", self.x_blocks())
        prog.block_input("theta", self.theta_blocks())
        out = []
        for blk, names, syms in self.x_blocks():
            if blk == "p_hat" and self.v.remedies:
                syms = [sp.Min(sp.Max(p, lo), hi) for p, lo, hi in zip(self.p, self.pmin, self.pmax)]
            out.append((blk, names, syms))
        prog.block_output("x_proj", out)
        return prog


class NoAdaptation:
    """The fixed law (CTCRC, thesis 3.2): the model's parameters are theta's block "model"; no
    states, no rates, no gains of its own."""
    adaptive = False
    REMEDIES = ()

    def model_blocks(self, d) -> list:
        return [("model", [s.name for s in d.p], list(d.p))]

    def gain_blocks(self, d) -> list:
        return []

    def x_blocks(self, d) -> list:
        return []

    def rate_blocks(self, d, deployed=False) -> list:
        return []

    def rates_by_block(self, d) -> dict:
        return {}


class Gradient(NoAdaptation):
    """The gradient law p_hat' = Gamma W_r^T ed_r (thesis 2.2, 3.4): the estimates are states,
    Gamma its gain, and with the variant's remedies the box and the freezing flag."""
    adaptive = True
    REMEDIES = GradientAdaptation.REMEDIES

    def model_blocks(self, d):
        return []

    def gain_blocks(self, d):
        names = [s.name for s in d.p]
        b = [("Gamma", names, d.Gam)] + LAWS[d.v.law](d, names)
        if d.v.remedies:
            b += [("p_min", names, d.pmin), ("p_max", names, d.pmax), ("freeze", ["freeze"], [d.freeze])]
        return b

    @staticmethod
    def _prediction_blocks(d) -> list:
        """(block, states, rates, discretized) of the prediction laws' own states: the filters
        W_f, tau_f (their deployed Euler step the exact discretization) and least squares' P."""
        W, Wd = sum(d.Wf, []), sum(d.Wfd, [])
        b = [("W_f", W, Wd, True), ("tau_f", d.tauw, d.tauwd, True)] if W else []
        return b + ([("P", d.Pu, d.Pud, False)] if d.Pu else [])

    def x_blocks(self, d):
        return [("p_hat", [f"{s.name}_hat" for s in d.p], d.p)] + [
            (blk, [s.name for s in xs], xs) for blk, xs, _, _ in self._prediction_blocks(d)]

    def rate_blocks(self, d, deployed=False):
        """The own states' rates; ``deployed``: the filters' as the Euler step of their exact
        discretization under a held input, (1 - exp(-lambda_f h)) / h (W - W_f)."""
        a = (1 - sp.exp(-d.lam_f * d.h)) / (d.lam_f * d.h) if deployed else 1
        return [("p_hat_dot", [f"{s.name}_hat_dot" for s in d.p], d.pda)] + [
            (f"{blk}_dot", [s.name for s in rs], [a * r for r in rs] if disc else rs)
            for blk, _, rs, disc in self._prediction_blocks(d)]

    def rates_by_block(self, d) -> dict:
        """x block -> its rate along the closed loop (for the dynamics' x')."""
        return {"p_hat": list(d.pd), **{blk: list(rs) for blk, _, rs, _ in self._prediction_blocks(d)}}


ADAPTATIONS = {False: NoAdaptation(), True: Gradient()}     # by the variant's ``adaptive``

# the adaptive laws by name: each one's theta blocks besides Gamma (its gains, in order)
LAWS = {
    "gradient": lambda d, names: [],
    "sigma": lambda d, names: [("sigma", names, d.sigma), ("p_prior", names, d.p_prior)],
    "e_modification": lambda d, names: [("nu", names, d.nu), ("eps_e", ["eps_e"], [d.eps_e]),
                                        ("p_prior", names, d.p_prior)],
    "desired_compensation": lambda d, names: [],
    "composite": lambda d, names: [("R", list(d.L), d.R), ("lambda_f", ["lambda_f"], [d.lam_f])],
    "least_squares": lambda d, names: [("R", list(d.L), d.R), ("lambda_f", ["lambda_f"], [d.lam_f]),
                                       ("lambda_0", ["lambda_0"], [d.lam0]), ("k_0", ["k_0"], [d.k0])],
}
