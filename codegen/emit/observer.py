"""The observer's CasADi functions (issue 32): one set per library, ``deploy/observer/``.

The observer of every deployed variant predicts with the plant model at the nominal
parameters pp (what the controller knows) under the held input, one RK4 step over h (the
deployed mode's own plant step), and propagates its covariance by that step's exact
Jacobian, chained stage by stage in C from the model's linearization (F = I + h/6 (J1 + 2 J2
+ 2 J3 + J4), J_s = A(x_s) (I + c_s h J_{s-1})), where A = [[0, I], [-H^-1 dr/dq, -H^-1 dr/dqd]]
and r = H(q) a + n(q, qd) - D u is the inverse dynamics at the stage's acceleration a: no
symbolic solve is differentiated. Generated here:

``<plant>_obs_model`` (t, q, qd, u, pp) -> (qdd, H, dr/dx^T): the stage's acceleration, the
    inertia and the Jacobian of r in x = [q; qd] (transposed: CasADi stores column-major, the
    C reads row-major);
``<plant>_obs_rows`` (pp) -> C_y^T: the sensor rows (linear in x; their stiffness is pp's);
``<plant>_sensors`` (q, qd, pp) -> y: what the robot's sensors read (the plant side).

The first two go into ``<plant>_observer_casadi.c`` (double, and float in ``single/``), the
last into ``<plant>_sensors_casadi.c`` (double); ``templates/deploy/observer.c`` holds the
filter (Joseph form) and the algebraic path.
"""
from __future__ import annotations

from pathlib import Path

import casadi as ca

from codegen.emit.translate import run_program, sx_inputs


def _model(name: str, mprog) -> ca.Function:
    ins = sx_inputs(mprog, ["t", "q", "qd", "u", "pp"])
    outs = run_program(mprog, ins)
    nq = ins["q"].numel()
    H = ca.reshape(outs["H"], nq, nq) if outs["H"].size2() == 1 else outs["H"]
    n = outs["n"]
    qdd = ca.solve(H, -n)
    a = ca.SX.sym("a", nq)
    r = ca.mtimes(H, a) + n
    x = ca.vertcat(ins["q"], ins["qd"])
    J = ca.substitute(ca.jacobian(r, x), a, qdd)
    return ca.Function(name, [ins["t"], ins["q"], ins["qd"], ins["u"], ins["pp"]],
                       [ca.densify(qdd), ca.densify(H), ca.densify(J.T)],
                       ["t", "q", "qd", "u", "pp"], ["qdd", "H", "dr_dx_T"], {"cse": True})


def functions(plant: str, mprog, sprog):
    """(controller-side functions, plant-side functions) of the library's observer."""
    ins = sx_inputs(sprog, ["q", "qd", "pp"])
    y = run_program(sprog, ins)["y"]
    x = ca.vertcat(ins["q"], ins["qd"])
    C = ca.jacobian(y, x)                             # linear in x: the rows alone
    rows = ca.Function(f"{plant}_obs_rows", [ins["pp"]], [ca.densify(ca.substitute(C, x, ca.DM.zeros(x.shape)).T)],
                       ["pp"], ["C_y_T"], {"cse": True})
    sensors = ca.Function(f"{plant}_sensors", [ins["q"], ins["qd"], ins["pp"]], [ca.densify(y)],
                          ["q", "qd", "pp"], ["y"], {"cse": True})
    return [_model(f"{plant}_obs_model", mprog), rows], [sensors]


def write(folder: Path, dv) -> list[str]:
    """The library's observer into ``folder`` (``deploy/observer``): its CasADi C and
    observer.h/.c in double, the controller side in float in ``folder/single``, from a deployed
    variant ``dv`` (codegen.emit.deploy.DeployedVariant; the observer is the plant's, the same
    for every variant). Returns the .c files the library compiles."""
    from codegen.emit.csource import c_prefix, render
    from codegen.emit.deploy import FLOAT_MATH, _casadi_file, _sizes
    plant, single = dv.plant, folder / "single"
    single.mkdir(parents=True, exist_ok=True)
    ctrl, plant_side = functions(plant, dv.mprog, dv.sprog)
    pragma = render("deploy/casadi_pragma.c")
    _casadi_file(folder, f"{plant}_observer_casadi", ctrl, pragma)
    _casadi_file(folder, f"{plant}_sensors_casadi", plant_side, pragma)
    _casadi_file(single, f"{plant}_observer_casadi", ctrl, render("deploy/casadi_float.c", functions=FLOAT_MATH),
                 {"casadi_real": "float", "include_math": False})
    c = {**dv.common(), "P": plant, "M": c_prefix(plant), "coords": dv.d.m.coordinates,
         "groups": dv.sensor_groups, "npp": sum(len(n) for _, n in dv.pprog.signature["pp"]),
         **_sizes("", ctrl[0]), **_sizes("r_", ctrl[1]), **_sizes("y_", plant_side[0])}
    for where, real in ((folder, "double"), (single, "float")):
        lit = {"zero": "0.0f", "one": "1.0f", "f": "(float)"} if real == "float" else {"zero": "0.0", "one": "1.0", "f": ""}
        (where / "observer.h").write_text(render("deploy/observer.h", **c, real=real))
        (where / "observer.c").write_text(render("deploy/observer.c", **c, **lit, real=real))
    (folder / "sensors.h").write_text(render("deploy/sensors.h", **c))
    (folder / "sensors.c").write_text(render("deploy/sensors.c", **c))
    return [f"{plant}_observer_casadi.c", f"{plant}_sensors_casadi.c", "observer.c", "sensors.c"]
