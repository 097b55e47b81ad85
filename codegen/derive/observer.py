"""What a robot measures (issue 32).

The sensor groups (``SENSORS``), per joint: ``q`` and ``qd`` the link side (every link),
``q_m`` and ``qd_m`` the motor side, ``tau = k (q_m - q)`` the spring torque and ``taud`` its
rate (every transmission): the rows of ``y = C_y [q; qd]``, linear in the state, with the
plant's stiffness. The observer (codegen.emit.observer) evaluates the same program at the
nominal parameters (what the controller knows) for the rows it expects.
"""
from __future__ import annotations

import sympy as sp

from codegen.plant.config import SENSORS
from codegen.derive.program import Program

__all__ = ["SENSORS", "sensor_names", "sensor_rows", "plant_sensors"]


def sensor_names(L: list[str], M: list[str]) -> dict:
    """Sensor group -> the names of its rows (links for q, qd; transmissions for the rest)."""
    return {"q": list(L), "qd": [f"{c}_dot" for c in L], "q_m": list(M), "qd_m": [f"{c}_dot" for c in M],
            "tau": [f"tau_{c}" for c in M], "taud": [f"tau_{c}_dot" for c in M]}


def sensor_rows(d, K: sp.Matrix) -> sp.Matrix:
    """C_y (rows of every group in ``SENSORS`` order, 2 n columns) with the stiffness ``K``."""
    n = len(d.m.coordinates)
    rows = []

    def unit(i, off):
        r = [sp.Integer(0)] * (2 * n)
        r[off + i] = sp.Integer(1)
        return r
    for off in (0, n):                        # q, qd: the links
        rows.append([unit(i, off) for i in d.li])
    for off in (0, n):                        # q_m, qd_m: the motors
        rows.append([unit(i, off) for i in d.mi])
    for off in (0, n):                        # tau = (K q) of the motor rows, taud = (K qd)
        rows.append([[sp.Integer(0)] * off + list(K.row(i)) + [sp.Integer(0)] * (n - off) for i in d.mi])
    return sp.Matrix([r for grp in rows for r in grp])


def plant_sensors(d) -> Program:
    """What the plant's sensors read: y = C_y [q; qd] with the true plant's stiffness."""
    prog = Program(rates=d.rates)
    cs = d.m.coordinates
    prog.block_input("q", [("q", list(cs), d.q)])
    prog.block_input("qd", [("qd", [f"{c}_dot" for c in cs], d.qd)])
    prog.block_input("pp", d.plant_blocks())
    K = d.par.dyn.K.xreplace(dict(d.plant))
    y = sensor_rows(d, K) * sp.Matrix(list(d.q) + list(d.qd))
    names = sensor_names(d.L, d.M)
    blocks, k = [], 0
    for g in SENSORS:
        blocks.append((g, names[g], list(y[k:k + len(names[g])])))
        k += len(names[g])
    prog.block_output("y", blocks)
    return prog


def plant_model(d) -> Program:
    """The plant model the observer predicts with (at the nominal parameters) and linearizes:
    H(q) and n(q, qd) = C qd + g + K q + F(qd) - D u at (t, q, qd, u, pp), and the inverse
    dynamics r(a) = H a + n at an acceleration input ``a`` (a URDF arm's by one RNEA call: its
    Jacobian in [q; qd] is the cheaper one to differentiate)."""
    prog = d.plant_program()
    cs = d.m.coordinates
    a = [sp.Symbol(f"obs_a_{i}") for i in range(len(cs))]
    prog.block_input("a", [("a", [f"{c}_acc" for c in cs], a)])
    H, n = d.plant_terms()
    Du = d.par.dyn.D * sp.Matrix(d.u)
    prog.outputs["H"] = sp.Matrix(H)
    prog.outputs["n"] = sp.Matrix(n) - Du
    prog.outputs["r"] = d.par.dyn.rows(sp.Matrix(a)).xreplace(d._plant_sub()) + d.friction() - Du
    return prog
