"""The observer's CasADi functions (issue 32): one set per library, ``deploy/observer/``.

The observer of every deployed variant predicts with the plant model at the nominal
parameters pp (what the controller knows) under the held input, one RK4 step over h (the
deployed mode's own plant step), and propagates its covariance by that step's exact
Jacobian, chained stage by stage in C from the model's linearization: with the stages'
accelerations a_s and B_s = d a_s / dx (x = [q; qd]), B_s = -X_s (I + c_s h dk_(s-1)/dx) where
X = H^-1 dr/dx and r = H(q) a + n(q, qd) - D u is the inverse dynamics at the stage's
acceleration (no symbolic solve is differentiated); the kinematic rows of every k_s are
[0 I] + c_s h B_(s-1), so only B_s is formed, on X's structural nonzeros, and F = I + [h [0 I] +
h^2/6 (B_1 + B_2 + B_3); h/6 (B_1 + 2 B_2 + 2 B_3 + B_4)]. Generated here:

``<plant>_obs_terms`` (t, q, qd, u, pp) -> (H, n): the inertia and the rest of the dynamics
    (the C solves H a = -n by Cholesky on H's envelope);
``<plant>_obs_jac`` (t, q, qd, u, pp, a) -> dr/dx^T: the Jacobian of r at the acceleration a
    (transposed: CasADi stores column-major, the C reads row-major);
``<plant>_obs_rows`` (pp) -> C_y^T: the sensor rows (linear in x; their stiffness is pp's);
``<plant>_sensors`` (q, qd, pp) -> y: what the robot's sensors read (the plant side).

The first three go into ``<plant>_observer_casadi.c`` (double, and float in ``single/``), the
last into ``<plant>_sensors_casadi.c`` (double); ``templates/deploy/observer.c`` holds the
filter (Joseph form) and the algebraic path, with the structure of H and X (`structure`) as
constant tables.
"""
from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from codegen.emit.translate import run_program, sx_inputs


def _model(plant: str, mprog):
    """([``<plant>_obs_terms``, ``<plant>_obs_jac``], their `structure`)."""
    ins = sx_inputs(mprog, ["t", "q", "qd", "u", "pp", "a"])
    outs = run_program(mprog, ins)
    nq = ins["q"].numel()
    H = ca.reshape(outs["H"], nq, nq) if outs["H"].size2() == 1 else outs["H"]
    J = ca.jacobian(outs["r"], ca.vertcat(ins["q"], ins["qd"]))
    state = [ins[k] for k in ("t", "q", "qd", "u", "pp")]
    terms = ca.Function(f"{plant}_obs_terms", state, [ca.densify(H), ca.densify(outs["n"])],
                        ["t", "q", "qd", "u", "pp"], ["H", "n"], {"cse": True})
    jac = ca.Function(f"{plant}_obs_jac", state + [ins["a"]], [ca.densify(J.T)],
                      ["t", "q", "qd", "u", "pp", "a"], ["dr_dx_T"], {"cse": True})
    return [terms, jac], structure(H, J)


def structure(H: ca.SX, J: ca.SX) -> dict:
    """What is structurally zero in the inertia ``H`` (n x n) and ``J`` = dr/dx (n x 2n), for the
    C's loops: ``first`` (each row's first structurally nonzero column of H at or left of the
    diagonal: its envelope, which its Cholesky factor keeps) and ``xptr``/``xidx`` (the columns
    of X = H^-1 dr/dx that can be nonzero, by rows, CSR): H^-1 couples the rows of each connected
    block of H's pattern."""
    nq = H.size1()
    Hp = np.array(ca.DM(ca.sparsify(H).sparsity(), 1)) != 0
    Hp = Hp | Hp.T | np.eye(nq, dtype=bool)
    R = np.array(ca.DM(J.sparsity(), 1)) != 0
    reach = Hp.copy()                       # the connected blocks: the closure of H's pattern
    for _ in range(nq):
        nxt = (reach.astype(int) @ Hp.astype(int)) > 0
        if (nxt == reach).all():
            break
        reach = nxt
    X = (reach.astype(int) @ R.astype(int)) > 0
    first = [int(np.argmax(Hp[i, :i + 1])) for i in range(nq)]
    xidx = [int(j) for i in range(nq) for j in np.flatnonzero(X[i])]
    xptr = [0] + [int(v) for v in np.cumsum(X.sum(axis=1))]
    return {"first": first, "xptr": xptr, "xidx": xidx}


def functions(plant: str, mprog, sprog):
    """(controller-side functions, plant-side functions, the model's `structure`) of the
    library's observer."""
    ins = sx_inputs(sprog, ["q", "qd", "pp"])
    y = run_program(sprog, ins)["y"]
    x = ca.vertcat(ins["q"], ins["qd"])
    C = ca.jacobian(y, x)                             # linear in x: the rows alone
    rows = ca.Function(f"{plant}_obs_rows", [ins["pp"]], [ca.densify(ca.substitute(C, x, ca.DM.zeros(x.shape)).T)],
                       ["pp"], ["C_y_T"], {"cse": True})
    sensors = ca.Function(f"{plant}_sensors", [ins["q"], ins["qd"], ins["pp"]], [ca.densify(y)],
                          ["q", "qd", "pp"], ["y"], {"cse": True})
    model, struct = _model(plant, mprog)
    return [*model, rows], [sensors], struct


def write(folder: Path, dv) -> list[str]:
    """The library's observer into ``folder`` (``deploy/observer``): its CasADi C and
    observer.h/.c in double, the controller side in float in ``folder/single``, from a deployed
    variant ``dv`` (codegen.emit.deploy.DeployedVariant; the observer is the plant's, the same
    for every variant). Returns the .c files the library compiles."""
    from codegen.emit.csource import c_prefix, render
    from codegen.emit.deploy import FLOAT_MATH, _casadi_file, _sizes
    plant, single = dv.plant, folder / "single"
    single.mkdir(parents=True, exist_ok=True)
    ctrl, plant_side, struct = functions(plant, dv.mprog, dv.sprog)
    pragma = render("deploy/casadi_pragma.c")
    _casadi_file(folder, f"{plant}_observer_casadi", ctrl, pragma)
    _casadi_file(folder, f"{plant}_sensors_casadi", plant_side, pragma)
    _casadi_file(single, f"{plant}_observer_casadi", ctrl, render("deploy/casadi_float.c", functions=FLOAT_MATH),
                 {"casadi_real": "float", "include_math": False})
    c = {**dv.common(), "P": plant, "M": c_prefix(plant), "coords": dv.d.m.coordinates,
         "groups": dv.sensor_groups, "npp": sum(len(n) for _, n in dv.pprog.signature["pp"]),
         **struct, **_sizes("t_", ctrl[0]), **_sizes("j_", ctrl[1]), **_sizes("r_", ctrl[2]),
         **_sizes("y_", plant_side[0])}
    for where, real in ((folder, "double"), (single, "float")):
        lit = {"zero": "0.0f", "one": "1.0f", "f": "(float)"} if real == "float" else {"zero": "0.0", "one": "1.0", "f": ""}
        (where / "observer.h").write_text(render("deploy/observer.h", **c, real=real))
        (where / "observer.c").write_text(render("deploy/observer.c", **c, **lit, real=real))
    (folder / "sensors.h").write_text(render("deploy/sensors.h", **c))
    (folder / "sensors.c").write_text(render("deploy/sensors.c", **c))
    return [f"{plant}_observer_casadi.c", f"{plant}_sensors_casadi.c", "observer.c", "sensors.c"]
