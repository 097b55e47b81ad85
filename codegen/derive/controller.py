"""Derivation of the controllers as straight-line programs (thesis 2.1, 3.2, 3.3, 4.6).

For a plant with elastic transmissions, q = [q_s, q_e, q_m]:

    D u = H(q, p_hat) qdd_r + C(q, qd, p_hat) qd_r + g(q, p_hat) + K_k q_r + kappa ed_r

row by row: the stiff-link rows give u_s, the elastic-link rows are solved
for q_mr, the motor rows give u_e. ``qd_mr`` and ``qdd_mr`` are total time
derivatives along the closed loop (``self.rates``; taken by forward-mode AD when
emitted, see :mod:`codegen.derive.program`), with ideal link
accelerations and jerks from the true plant and ``p_hat' = Gamma W_r^T ed_r``.
For a rigid plant (no transmissions) the same law is Slotine and Li's basic
algorithm. The approximated algorithm replaces qdd_l and qdd_mr by two-point
differences over the sample period h (optionally low-passed), with a memory
z = [qd_l, qd_mr, started, filtered differences]. A variant with remedies
(``Variant.remedies``) also projects the adaptive law's rate onto a box of the estimates
and freezes it while an input is clipped (theta blocks p_min, p_max, freeze), and low-passes
the differences (theta block lowpass); a plain variant carries none of them.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from codegen.derive.adaptation import ADAPTATIONS, LAWS, GradientAdaptation
from codegen.errors import ModelError
from codegen.plant.config import law_refusal
from codegen.derive.law import Law
from codegen.derive.layout import Blocks
from codegen.energy.model import vel_name
from codegen.derive.names import REGISTRY, algorithm as algorithm_of, variant_name
from codegen.derive.program import Program
from codegen.energy.regressor import Parameterization
from codegen.derive.sources import source_of
from codegen.derive.symbols import Symbols, _vec, ref_name


@dataclass
class Variant:
    """One controller variant of a plant."""
    algorithm: str      # "exact" or "approximated"
    adaptive: bool
    measurement: str = "plant"   # qdd_l, q3_l from the true plant, or "model" (from p_hat)
    remedies: bool = False       # generate the adaptation's and the source's remedies
    table: bool = False          # the desired path as an input (the ref block), not an expression
    law: str = "gradient"        # the adaptive law (codegen.derive.adaptation.LAWS)
    friction: tuple = ()         # the coordinates with friction (codegen.plant.friction)
    friction_estimates: tuple = ()   # the coordinates whose f_c, f_v the law estimates ("adaptive")
    friction_coulomb: tuple | None = None   # those of ``friction`` with a Coulomb term (None: every one)

    @property
    def name(self):
        return variant_name(self.algorithm, self.adaptive, self.measurement)

    def remedy_names(self) -> list[str]:
        """The remedies this variant carries (theta blocks that switch them on), in order."""
        if not self.remedies:
            return []
        return list(ADAPTATIONS[self.adaptive].REMEDIES) + list(source_of(self).REMEDIES)

    @property
    def differences(self) -> bool:
        """The registry's word: two-point differences instead of measured accelerations."""
        return algorithm_of(self.algorithm).differences


class Derivation(Symbols, Blocks, Law, GradientAdaptation):
    """One (parameterization, variant): its symbols, blocks, law, adaptation and acceleration
    source (``self.source``, :mod:`codegen.derive.sources`), and the programs built from them."""

    def __init__(self, par: Parameterization, variant: Variant):
        self.par, self.v = par, variant
        self.m = par.dyn.model
        self._check_variant()
        self.source = source_of(variant)
        self.adapter = ADAPTATIONS[variant.adaptive]      # none or gradient: its blocks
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
        if variant.law not in LAWS:
            raise ModelError(f"adaptation must be one of {list(LAWS)}, got {variant.law!r}")
        why = variant.adaptive and law_refusal(variant.law, variant.algorithm, algorithm_of(variant.algorithm).accelerations,
                                               variant.measurement, m.elastic, bool(self.par.stiffness_estimates))
        if why:
            raise ModelError(f"plant '{m.name}': {why}")
        if variant.measurement == "model" and (not algorithm_of(variant.algorithm).measured or not m.elastic):
            raise ModelError("model-based measurements belong to the exact algorithm of an elastic plant")
        if algorithm_of(variant.algorithm).needs_elastic and not m.elastic:
            raise ModelError(f"plant '{m.name}' is rigid: the approximated algorithm differentiates "
                             "the motor reference, which a rigid plant does not have")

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
            targets, rates = self.friction_rates("motors")
            if targets:
                prog.assign(targets, rates)
        elif v.adaptive:
            self.assign_rates(prog, self.clipped())
            self.assign_link_friction_rates(prog, second=False)
        if v.adaptive:
            self.assign_applied_rates(prog)
        y += self.adapter.rate_blocks(self)
        if self.fe:                     # held over each sample by the steps (codegen.emit.translate)
            y.append(("fr_hat_dot", [f"{s.name}" for s in sum(self.frh_d, [])], sum(self.frh_d, [])))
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
        nxt = self.source.z_next(self)
        prog.block_output("z_next", [(blk, names, nxt[blk]) for blk, names, _ in self.z_blocks()]
                          if nxt is not None else [])
        return prog

    def _elastic_chain(self, prog, Y, stiff_in, measured=False, hold=False):
        """q_mr and its derivatives from the elastic-link rows of the law ``Y``: the source's
        link accelerations, the adaptation's rates, qddd_lr, then the source's motor reference."""
        H_p, n_p = self.measurement_terms()
        li = self.li
        Hll = H_p.extract(li, li)
        if self.source.applies_input and stiff_in and not measured:
            # the ideal sensors see the plant under the input the actuator applies (clipped)
            prog.assign([self.ua[j] for j in stiff_in],
                        [sp.Min(sp.Max(self.u[j], -self.umax[j]), self.umax[j]) for j in stiff_in])
        u_col = sp.Matrix([self.ua[j] if j in stiff_in else 0 for j in range(len(self.u))])
        c = {"Y": Y, "stiff_in": stiff_in, "Hll": Hll, "n_l": n_p.extract(li, [0]), "u_col": u_col,
             "Dl": self.par.dyn.D.extract(li, list(range(len(self.u)))), "Lam": sp.diag(*self.Lam),
             "qdd_l": [self.qdd[i] for i in li]}
        self.source.link_accelerations(self, prog, c, measured, hold)
        # freezing: the stiff inputs are known here; a clipped motor input is at its limit
        # whatever q_mr's derivatives are, so only the applied rate (y, x') sees it
        clip_s = self.clipped(stiff_in)
        if self.v.adaptive and not self.integrate_mr:
            self.assign_rates(prog, clip_s)
        self.assign_link_friction_rates(prog, second=self.source.applies_input)   # the measured chain's qdd_mr
        prog.assign(self.lr[3], sp.Matrix(self.des[3]) + c["Lam"] * (sp.Matrix(self.des[2]) - sp.Matrix(c["qdd_l"])))
        self.source.motor_reference(self, prog, c, self.q_mr_formula(Y), clip_s, measured, hold)
        return self.mr

    def plant_program(self) -> Program:
        """A program of the true plant's inputs (t, q, qd, u, pp), no steps yet."""
        prog = Program(rates=self.rates)
        prog.inputs["t"] = [self.t]
        cs = self.m.coordinates
        prog.block_input("q", [("q", list(cs), self.q)])
        prog.block_input("qd", [("qd", [f"{c}_dot" for c in cs], self.qd)])
        prog.block_input("u", self.u_blocks())
        prog.block_input("pp", self.plant_blocks())
        return prog

    def plant_dynamics(self) -> Program:
        """The true plant alone: qdd(t, q, qd, u; plant parameters), for deployed runs."""
        prog, cs = self.plant_program(), self.m.coordinates
        H_p, n_p = self.plant_terms()
        qdd = prog.solve(_vec(f"{c}_acc" for c in cs), H_p, self.par.dyn.D * sp.Matrix(self.u) - n_p,
                         symmetric=self.par.dyn.SPD_SOLVE)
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
                         self.par.dyn.D * sp.Matrix(self.u) - n_p, symmetric=self.par.dyn.SPD_SOLVE)
        rates = {"q": list(self.qd), "qd": list(qdd)}
        if self.integrate_mr or self.Wf:      # the links' accelerations (qd_mr, the prediction)
            prog.assign([self.qdd[i] for i in self.li], [qdd[i] for i in self.li])
        if self.integrate_mr:                 # qd_mr (without k_hat') along the plant
            Lam = sp.diag(*self.Lam)
            prog.assign(self.lr[3], sp.Matrix(self.des[3]) + Lam * (
                sp.Matrix(self.des[2]) - sp.Matrix([self.qdd[i] for i in self.li])))
            prog.derivative(self.mr[1], self.q_mr_formula(self.law()))
        if self.v.adaptive:      # u is the applied (clipped) input: freezing sees every input
            self.assign_rates(prog, self.clipped())
            rates.update(self.adapter.rates_by_block(self))
        rates["q_lr"] = self.lr[1]
        if self.integrate_mr:
            rates["q_mr"] = self.mr[1]
        if self.fe:        # their rate needs qd_mr: the controller's, held (the steps put it in)
            rates["fr_hat"] = [sp.Integer(0)] * (2 * len(self.fe))
        prog.block_output("xdot", [(f"{blk}_dot", [f"{n}'" for n in names], rates[blk])
                                   for blk, names, _ in self.x_blocks()])
        return prog
