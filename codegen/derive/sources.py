"""Acceleration sources of the law (thesis 3.3 and 4.6): where the link accelerations qdd_l
and the motor reference's derivatives qd_mr, qdd_mr come from.

Each source is one class that declares the blocks it adds (memory z, parameters theta,
measurements of the deployed controller) and writes its part of the controller program;
:data:`SOURCES` registers them by the registry's algorithm (``codegen.derive.names``) and the
measurement. Adding a source is one class here, one entry in ``SOURCES`` and one in
``codegen.derive.names.REGISTRY`` (docs/adding-a-variant.md).
"""
from __future__ import annotations

import sympy as sp

from codegen.errors import ModelError
from codegen.limits import SINGULAR_REL_DET
from codegen.energy.model import vel_name
from codegen.derive.symbols import _vec


class AccelerationSource:
    """The base: no memory, no parameters, no measured inputs."""
    applies_input = False          # True: the law sees the clipped input (ideal sensors)
    REMEDIES = ()                  # what it generates only for a variant with remedies

    def z_blocks(self, d) -> list:
        """Blocks of the memory z: (block, names, symbols)."""
        return []

    def theta_blocks(self, d) -> list:
        """Parameter blocks this source adds to theta."""
        return []

    def meas_blocks(self, d) -> list:
        """What the deployed controller reads beside q, qd."""
        return []

    def z_next(self, d) -> dict | None:
        """block -> expressions of the memory after this sample (None: no memory)."""
        return None

    def link_accelerations(self, d, prog, c, measured: bool, hold: bool):
        """Assign qdd_l in ``prog`` (``c``: the chain's shared terms, :meth:`Derivation._chain_terms`)."""
        raise NotImplementedError

    def motor_reference(self, d, prog, c, q_mr, clip_s, measured: bool, hold: bool):
        """Assign q_mr, qd_mr, qdd_mr (and what the adaptation needs on the way)."""
        raise NotImplementedError


class MeasuredAccelerations(AccelerationSource):
    """qdd_l and q3_l measured (thesis 3.3): on the target they are inputs; in simulation they
    are the true plant's, under the input the actuator applies (clipped). qd_mr and qdd_mr are
    total time derivatives of q_mr along the closed loop."""
    applies_input = True           # the ideal sensors see the clipped input

    def meas_blocks(self, d):
        if not d.m.elastic:
            return []
        return [("qdd_l", [vel_name(c, 2) for c in d.L], [d.qdd[i] for i in d.li]),
                ("q3_l", [vel_name(c, 3) for c in d.L], [d.q3[i] for i in d.li])]

    def link_accelerations(self, d, prog, c, measured, hold):
        if not measured:              # measured: qdd_l are inputs on the target
            prog.solve(c["qdd_l"], c["Hll"], c["Dl"] * c["u_col"] - c["n_l"], symmetric=_spd(d))

    def motor_reference(self, d, prog, c, q_mr, clip_s, measured, hold):
        stiff_in, Hll, Dl, u_col = c["stiff_in"], c["Hll"], c["Dl"], c["u_col"]
        u_s = sp.Matrix([c["Y"][i] for i in d.si])
        if stiff_in and not measured:
            prog.derivative([d.ud[j] for j in stiff_in], u_s)
            prog.assign([d.uad[j] for j in stiff_in],     # a clipped input does not move
                        [sp.Piecewise((d.ud[j], sp.StrictLessThan(sp.Abs(d.u[j]), d.umax[j])),
                                      (0, True)) for j in stiff_in])
        # link jerks: d/dt (H_ll qdd_l + n_l - D_l u_s) = 0, solved for q3_l
        q3_l = [d.q3[i] for i in d.li]
        if not measured:     # H_ll qdd_l + n_l - D_l u_s, the links' rows of the inverse dynamics
            qdd = [0] * d.n
            for i, a in zip(d.li, c["qdd_l"]):
                qdd[i] = a
            F = d.measurement_rows(qdd).extract(d.li, [0]) - Dl * u_col
            rest = _vec(f"{n}_jerk_rhs" for n in d.L)
            prog.derivative(rest, F, zero=q3_l)
            prog.solve(q3_l, Hll, -sp.Matrix(rest), symmetric=_spd(d))
        prog.assign(d.lr[4], sp.Matrix(d.des[4]) + c["Lam"] * (sp.Matrix(d.des[3]) - sp.Matrix(q3_l)))
        if d.v.adaptive and not d.integrate_mr:
            d.assign_second_rates(prog, clip_s)
        if not d.integrate_mr:
            prog.assign(d.mr[0], q_mr)
        prog.derivative(d.mr[1], q_mr)
        if d.integrate_mr:          # needs ed_mr: after qd_mr, which ignores k_hat'
            d.assign_rates(prog, clip_s)
        prog.derivative(d.mr[2], q_mr, order=2)


def _spd(d) -> bool:
    """The link block of the true plant's H, solved by LDL^T where the plant says so (a URDF
    arm); the model-based variant's may be guarded into the identity, and keeps the general solve."""
    return d.v.measurement == "plant" and d.par.dyn.SPD_SOLVE


class IdealMeasurement(MeasuredAccelerations):
    """The ideal sensors of the thesis: qdd_l, q3_l of the true plant."""


class ModelBased(MeasuredAccelerations):
    """qdd_l and q3_l from the controller's model (p_hat) instead of the true plant: a variant
    offered beside the ideal one, never instead (docs/conventions.md). A model inertia that is
    singular or indefinite is guarded, and reported through y (``model_check``)."""

    def link_accelerations(self, d, prog, c, measured, hold):
        li, Hll = d.li, c["Hll"]
        if len(li) > 4:
            raise ModelError("model-based measurements are generated for up to 4 links")
        nl = len(li)
        det, scale = prog.assign(d.det_syms, [Hll.det(), sp.prod([Hll[i, i] for i in range(nl)])])
        # Sylvester: every leading minor positive, relative to its diagonal product
        minors = [Hll.extract(list(range(k)), list(range(k))).det() for k in range(1, nl)] + [det]
        diags = [sp.prod([Hll[i, i] for i in range(k)]) for k in range(1, nl)] + [scale]
        ok = sp.And(*[sp.StrictGreaterThan(mk, SINGULAR_REL_DET * sp.Abs(dk))
                      for mk, dk in zip(minors, diags)])
        prog.assign([d.pd_flag], [sp.Piecewise((1, ok), (0, True))])
        A = Hll.applyfunc(lambda e: e)
        for i in range(nl):
            for j in range(nl):
                A[i, j] = sp.Piecewise((Hll[i, j], ok), (1 if i == j else 0, True))
        b = (c["Dl"] * c["u_col"] - c["n_l"]).applyfunc(lambda e: sp.Piecewise((e, ok), (sp.nan, True)))
        prog.solve(c["qdd_l"], A, b)


class TwoPointDifferences(AccelerationSource):
    """The approximated algorithm (thesis 4.6): qdd_l and qdd_mr as two-point differences of
    qd_l and qd_mr over the sample period h, optionally low-passed (theta ``lowpass``: tau_f),
    with a memory z of the previous sample. Held (``hold``), the differences are read from the
    memory: the variable-step mode's stages."""

    def z_blocks(self, d):
        return [("qd_l_prev", [s.name for s in d.zq], d.zq),
                ("qd_mr_prev", [s.name for s in d.zm], d.zm),
                ("started", ["started"], [d.started]),
                ("qdd_l_filt", [s.name for s in d.zqf], d.zqf),
                ("qdd_mr_filt", [s.name for s in d.zmf], d.zmf)]

    REMEDIES = ("lowpass",)

    def theta_blocks(self, d):
        return [("lowpass", ["tau_f"], [d.tau_f])] if d.v.remedies else []

    def z_next(self, d):
        return {"qd_l_prev": [d.qd[i] for i in d.li], "qd_mr_prev": d.mr[1], "started": [1],
                "qdd_l_filt": [d.qdd[i] for i in d.li], "qdd_mr_filt": d.mr[2]}

    @staticmethod
    def lowpass(d, raw, prev):
        """First-order low-pass of two-point differences: a raw + (1 - a) prev, a = h / (h + tau_f);
        tau_f = 0 gives a = 1, the differences themselves (to the bit); without the remedies
        the differences themselves."""
        if not d.v.remedies:
            return list(raw)
        a = d.lp_a
        return [a * r + (1 - a) * z for r, z in zip(raw, prev)]

    def link_accelerations(self, d, prog, c, measured, hold):
        if hold:
            prog.assign(c["qdd_l"], d.zqf)
            return
        qd_l = sp.Matrix([d.qd[i] for i in d.li])
        prog.assign(d.dq, d.started * (qd_l - sp.Matrix(d.zq)) / d.h)
        if d.v.remedies:
            prog.assign([d.lp_a], [d.h / (d.h + d.tau_f)])
        prog.assign(c["qdd_l"], self.lowpass(d, d.dq, d.zqf))

    def motor_reference(self, d, prog, c, q_mr, clip_s, measured, hold):
        prog.assign(d.mr[0], q_mr)
        prog.derivative(d.mr[1], q_mr)
        if hold:
            prog.assign(d.mr[2], d.zmf)
        else:
            prog.assign(d.dm, d.started * (sp.Matrix(d.mr[1]) - sp.Matrix(d.zm)) / d.h)
            prog.assign(d.mr[2], self.lowpass(d, d.dm, d.zmf))


SOURCES = {("exact", "plant"): IdealMeasurement(), ("exact", "model"): ModelBased(),
           ("approximated", "plant"): TwoPointDifferences()}


def source_of(variant) -> AccelerationSource:
    """The acceleration source of a variant (its algorithm and measurement)."""
    try:
        return SOURCES[(variant.algorithm, variant.measurement)]
    except KeyError:
        raise ModelError(f"no acceleration source for algorithm {variant.algorithm!r} with "
                         f"measurement {variant.measurement!r}") from None
