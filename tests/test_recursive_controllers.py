"""Matrix-free controllers of URDF arms (issue 31): the law, q_mr and its derivatives, the
simulated sensors' inverse dynamics and the adaptation go through recursive passes (one
passivity-RNEA call, forward-mode passes through it, one reverse pass for W_r^T v), and equal
the matrix-based programs (H, C and W_r formed, the plant's H by CasADi's general solve:
``codegen.spatial.model.RECURSIVE = False``)
at random states to 1e-12 relative, for every variant; their closed loops agree to 1e-10."""
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from codegen.derive.controller import Derivation, Variant
from codegen.emit.build import derive_plant, variants
from codegen.emit.translate import program_function, rk4_step
from codegen.plant import config
from codegen.spatial import model as spatial

RR_URDF = str(Path(__file__).resolve().parent / "data" / "rr_elastic_urdf.toml")
IN = ["t", "x", "z", "theta", "h"]


def _derived(plant):
    cfg = config.load(plant)
    model, _, par = derive_plant(cfg, None, None)
    return cfg, model, par


def _functions(par, v, recursive):
    """(ideal controller, deployed controller, closed-loop dynamics) of one variant, built
    with the recursive or the matrix-based terms."""
    saved = spatial.RECURSIVE
    spatial.RECURSIVE = recursive
    try:
        d = Derivation(par, v)
        c = d.controller()
        dep = d.controller(deployed=True) if v.measurement == "plant" else None
        return (program_function("ctrl", c, IN, ["u", "y", "z_next", "meas"]),
                dep and program_function("dep", dep, list(dep.inputs), ["u", "y", "z_next", "xc_dot"]),
                program_function("dyn", d.dynamics(), ["t", "x", "u", "theta"], ["xdot"]), c, dep)
    finally:
        spatial.RECURSIVE = saved


def _theta(cfg, par, prog, rng, gains=None):
    """The plant file's parameters and path, p_hat's true values in the model block, random
    positive gains (or ``gains``'), no variation, no input limit."""
    known = {**cfg.parameters, **cfg.trajectory}
    to_p = [float(sp.sympify(e).xreplace({s: known[s.name] for s in sp.sympify(e).free_symbols}))
            for e in par.to_p]
    known.update(zip(par.names, to_p))
    fixed = {"vary_amp": 0.0, "vary_omega": 1.0, "vary_change": 0.0, "vary_at": 0.0, "vary_over": 1.0,
             "umax": 1e300}
    out = []
    for blk, names in prog.signature["theta"]:
        for n in names:
            if blk in ("ctrl", "plant", "model", "traj", "p_prior"):
                out.append(known[n])
            elif blk in fixed:
                out.append(fixed[blk])
            elif gains and blk in gains:
                out.append(gains[blk][names.index(n)])
            else:                           # Lambda, kappa, Gamma and the laws' gains
                out.append(rng.uniform(0.5, 5.0) if blk != "eps_e" else 1e-3)
    return np.array(out), np.array(to_p)


def _state(prog, to_p, rng):
    x = []
    for blk, names in prog.signature["x"]:
        x += list(to_p * rng.uniform(0.5, 1.5, len(names))) if blk == "p_hat" else \
            list(rng.uniform(-0.6, 0.6, len(names)))
    z = []
    for blk, names in prog.signature["z"]:
        z += [1.0] if blk == "started" else list(rng.uniform(-1, 1, len(names)))
    return np.array(x), np.array(z)


def _start(model, c, ctrl, theta):
    """At rest on the desired path's start (links and motors), p_hat = 0, no memory."""
    sig = c.signature
    nx, nz = sum(len(n) for _, n in sig["x"]), sum(len(n) for _, n in sig["z"])
    y = np.asarray(ctrl(0.0, np.zeros(nx), np.zeros(nz), theta, 1e-3)[1]).ravel()
    off = {}
    at = 0
    for blk, names in sig["y"]:
        off[blk] = slice(at, at + len(names))
        at += len(names)
    q_ld = dict(zip(model.links, y[off["q_ld"]]))
    q_ld.update({tr.motor: q_ld[tr.link] for tr in model.transmissions})
    x = np.zeros(nx)
    x[:len(model.coordinates)] = [q_ld[c] for c in model.coordinates]
    x[-len(model.links):] = [q_ld[c] for c in model.links]          # q_lr
    return x, np.zeros(nz)


def _rel(a, b):
    """max |a - b| over max |b| (0 for empty outputs)."""
    a, b = np.asarray(a).ravel(), np.asarray(b).ravel()
    if not b.size:
        return 0.0
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def _compare(plant, extra=()):
    cfg, model, par = _derived(plant)
    rng = np.random.default_rng(31)
    worst = 0.0
    for v in list(variants(model, par)) + list(extra):
        rec, mat = _functions(par, v, True), _functions(par, v, False)
        c, dep = rec[3], rec[4]
        for _ in range(5):
            theta, to_p = _theta(cfg, par, c, rng)
            x, z = _state(c, to_p, rng)
            t, h = rng.uniform(0, 5), 1e-3
            for a, b in zip(rec[0](t, x, z, theta, h), mat[0](t, x, z, theta, h)):
                worst = max(worst, _rel(a, b))
                assert _rel(a, b) <= 1e-12, (plant, v.name, "ideal")
            if dep is None:                 # the model-based variant is not deployable
                continue
            ins = {"t": t, "x": x, "z": z, "h": h,
                   "theta": _theta(cfg, par, dep, rng)[0],
                   "meas": rng.uniform(-2, 2, len(dep.inputs.get("meas", [])))}
            args = [ins[n] for n in dep.inputs]
            for a, b in zip(rec[1](*args), mat[1](*args)):
                worst = max(worst, _rel(a, b))
                assert _rel(a, b) <= 1e-12, (plant, v.name, "deployed")
    print(f"{plant}: largest relative difference {worst:.1e}")
    return worst


def test_recursive_controllers_of_the_urdf_rr_elastic_equal_the_matrix_based_ones():
    """Every variant, the desired compensation law and the model-based measurements."""
    _compare(RR_URDF, [Variant("exact", True, law="desired_compensation"),
                       Variant("approximated", True, law="e_modification"),
                       Variant("exact", True, measurement="model")])


@pytest.mark.slow              # derives every variant of both arms twice (about a minute)
@pytest.mark.parametrize("plant", ["panda_elastic", "ur5_elastic"])
def test_recursive_controllers_of_the_arms_equal_the_matrix_based_ones(plant):
    _compare(plant, [Variant("exact", True, law="desired_compensation")])


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_closed_loops_of_both_forms_agree_on_the_panda(algorithm):
    """300 sampled RK4 steps of 1 ms of the elastic Panda, adaptive: states agree to 1e-10."""
    cfg, model, par = _derived("panda_elastic")
    v = Variant(algorithm, True)
    runs = []
    for recursive in (True, False):
        saved = spatial.RECURSIVE
        spatial.RECURSIVE = recursive
        try:
            d = Derivation(par, v)
            c = d.controller()
            ctrl = program_function("ctrl", c, IN, ["u", "y", "z_next"])
            dyn = program_function("dyn", d.dynamics(), ["t", "x", "u", "theta"], ["xdot"])
        finally:
            spatial.RECURSIVE = saved
        step = rk4_step("step", ctrl, dyn, continuous=False)
        theta, _ = _theta(cfg, par, c, None, gains=cfg.gains["adaptive"])
        x, z = _start(model, c, ctrl, theta)
        xs = []
        for k in range(300):
            x, _, _, z = (np.asarray(r).ravel() for r in step(k * 1e-3, x, z, theta, 1e-3))
            xs.append(x)
        runs.append(np.array(xs))
    assert np.isfinite(runs[0]).all()
    moved = np.abs(runs[1] - runs[1][0]).max()
    assert moved > 1e-3                    # the arm and its estimates move
    diff = np.abs(runs[0] - runs[1]).max() / np.abs(runs[1]).max()
    print(f"{algorithm}: moved {moved:.2e}, relative difference {diff:.1e}")
    assert diff <= 1e-10
