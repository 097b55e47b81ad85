"""The MuJoCo plant in the deployed loop: the C loop's plant step hooked to a `MujocoPlant`."""
from __future__ import annotations

import ctypes
from contextlib import contextmanager
from dataclasses import replace

import numpy as np

from codegen.derive.names import algorithm as algorithm_of
from codegen.plant.config import ConfigError

from ..paths.reference import held_by_springs
from .engine_options import EngineOptions, parse_options
from .mujoco_plant import MujocoPlant


_ENGINE_FN = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                              ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)


def engine_plant(s, o: EngineOptions, h: float, x0) -> MujocoPlant:
    """The MuJoCo plant of prepared run ``s`` at its initial state ``x0``: its own model, or
    (option ``plant``) another plant file's: one with this plant's coordinates and inputs (the
    same arm's hidden truth: its own URDF, numbers and friction), or one whose links are this
    plant's coordinates and whose inputs are this plant's (a rigid law on the elastic arm): that
    plant's true parameters, its motors where the springs hold the links at rest (the truth of a
    run from rest: at rest where its own springs hold the run's links); the loop reads its links
    only."""
    meta = s.lib.meta
    nq = len(meta["coordinates"])
    if o.plant is None:
        plant = MujocoPlant(s.cfg, meta, s.plant_params, o, h)
        plant.set_state(x0[:nq], x0[nq:2 * nq])
        return plant
    from .prepare import prepare
    e = prepare(o.plant, "exact", False)
    em = e.lib.meta
    if em["coordinates"] == meta["coordinates"] and em["inputs"] == meta["inputs"]:
        if algorithm_of(s.spec.algorithm).measured:
            raise ConfigError(f"engine option plant = {o.plant!r} (the arm's hidden truth): the {s.spec.algorithm} "
                              "algorithm's measured accelerations and jerks would be its own plant's, not the "
                              "truth's; run the approximated algorithm, which measures none")
        plant = MujocoPlant(e.cfg, em, e.plant_params, o, h)
        q, qd = np.array(x0[:nq], float), np.array(x0[nq:2 * nq], float)
        if not qd.any():                 # a run from rest: the truth at rest there, held by its own springs
            q = np.array(held_by_springs(e.lib, e.plant_params, [q[meta["coordinates"].index(c)] for c in em["links"]]))
            x0[:nq] = q                  # the run starts (and its record) where the truth is
        plant.set_state(q, qd)
        return plant
    if em["links"] != meta["coordinates"] or em["inputs"] != meta["inputs"]:
        raise ConfigError(f"engine option plant = {o.plant!r}: its coordinates and inputs must be this plant's "
                          f"({meta['coordinates']}, {meta['inputs']}), or its links {em['links']} and inputs "
                          f"{em['inputs']} this plant's coordinates and inputs")
    plant = MujocoPlant(e.cfg, em, e.plant_params, o, h)
    q = held_by_springs(e.lib, e.plant_params, x0[:nq])
    qd = np.zeros(len(q))
    links = [em["coordinates"].index(c) for c in em["links"]]
    qd[links] = x0[nq:2 * nq]
    for link, motor in em["transmissions"]:
        qd[em["coordinates"].index(motor)] = x0[nq + meta["coordinates"].index(link)]
    plant.set_state(q, qd)
    plant.q_index, plant.v_index = plant.q_index[links], plant.v_index[links]
    return plant


@contextmanager
def attached(s, options: dict, h: float, x0, substeps: int | None = None):
    """The MuJoCo plant of prepared run ``s`` in place of the model's RK4 in its deployed loop
    for the run (the hook cleared after it); yields the plant. ``substeps``: MuJoCo's steps per
    sample where the options name none (`runtime.simulation.substeps`' rule)."""
    meta = s.lib.meta
    o = parse_options(options, meta["links"])
    if o.substeps is None:
        o = replace(o, substeps=substeps or 1)
    plant = engine_plant(s, o, h, x0)
    nq, nu = len(meta["coordinates"]), len(meta["inputs"])

    views = {}

    def view(addr, n):
        """The C loop's array at ``addr`` as numpy (made once per address)."""
        v = views.get(addr)
        if v is None:
            v = views[addr] = np.frombuffer((ctypes.c_double * n).from_address(addr))
        return v

    def step(ctx, t, hh, q, qd, u):
        try:
            plant.step(np.frombuffer((ctypes.c_double * nu).from_address(u)))
            qq, vv = view(q, nq), view(qd, nq)
            qq[:] = plant.data.qpos[plant.q_index]
            vv[:] = plant.data.qvel[plant.v_index]
            return 0 if np.isfinite(qq).all() and np.isfinite(vv).all() and not plant.diverged else 1
        except Exception:               # an exception cannot cross the C loop: stop it instead
            return 1
    fn = _ENGINE_FN(step)
    hook = getattr(s.lib._cdll, f"set_engine_deployed_{s.name}")
    hook.restype, hook.argtypes = None, [_ENGINE_FN, ctypes.c_void_p]
    hook(fn, None)
    try:
        yield plant
    finally:
        hook(_ENGINE_FN(0), None)
