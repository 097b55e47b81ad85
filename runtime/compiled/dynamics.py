"""Rigid-body dynamics of a plant as a public API, numpy in and out (link-side coordinates):

    d = runtime.dynamics("panda_elastic")
    d.regressor(q, qd, qd_r, qdd_r) @ d.values == d.H(q) @ qdd_r + d.C(q, qd) @ qd_r + d.g(q)

For a URDF plant the terms are the recursive ones (codegen.spatial.rnea, CasADi); for a TOML plant
the Lagrange derivation's (codegen.energy.lagrange, SymPy, translated to CasADi once). ``parameters``
names the regressor's columns; a column ``known`` (value 1) holds what the estimated
parameters do not explain (an affine parameterization).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from codegen.errors import ConfigError


@dataclass
class Dynamics:
    """A plant's rigid-body dynamics at its parameters (from `dynamics`).

    Attributes
    ----------
    coordinates : list of str
        The n link coordinates [rad or m].
    parameters : list of str
        The parameters the regressor's columns belong to.
    values : numpy.ndarray
        Their values in the plant, (len(parameters),).
    base : object
        The base parameters' report (URDF plants with ``estimate = "base"``).
    inertial : dict or None
        A URDF plant estimating its base parameters: ``full`` (the 10 n link parameters' names,
        ``m_<joint>``, ``mcx_<joint>``, ...), ``base`` (the base parameters, K's rows), ``map`` K (r, 10 n) with
        p_base = K phi, ``phi`` (the URDF's phi about each body's frame), ``bodies`` (joint ->
        the URDF links merged into its body, its own first) and ``urdf`` (the file).

    ``H(q)`` (n, n), ``C(q, qd)`` (n, n), ``g(q)`` (n,) and ``regressor(q, qd, qd_r, qdd_r)``
    (n, len(values)) evaluate them.
    """
    plant: str
    coordinates: list[str]
    parameters: list[str]
    values: np.ndarray
    _H: object = field(repr=False)
    _C: object = field(repr=False)
    _g: object = field(repr=False)
    _W: object = field(repr=False)
    base: str | None = None
    inertial: dict | None = field(default=None, repr=False)

    def _vec(self, x, what):
        a = np.asarray(x, float).ravel()
        if a.size != len(self.coordinates):
            raise ConfigError(f"{what}: expected {len(self.coordinates)} values "
                              f"({', '.join(self.coordinates)}), got {a.size}")
        return a

    def H(self, q) -> np.ndarray:
        """Inertia matrix H(q), shape (n, n), at the plant's parameters."""
        return np.array(self._H(self._vec(q, "q")))

    def C(self, q, qd) -> np.ndarray:
        """Coriolis matrix C(q, qd), shape (n, n), Christoffel-consistent (dH/dt - 2C skew)."""
        return np.array(self._C(self._vec(q, "q"), self._vec(qd, "qd")))

    def g(self, q) -> np.ndarray:
        """Gravity vector g(q), shape (n,)."""
        return np.array(self._g(self._vec(q, "q"))).ravel()

    def regressor(self, q, qd, qd_r, qdd_r) -> np.ndarray:
        """Regressor W(q, qd, qd_r, qdd_r), shape (n, len(parameters)): W p = H qdd_r + C qd_r + g."""
        return np.array(self._W(self._vec(q, "q"), self._vec(qd, "qd"), self._vec(qd_r, "qd_r"),
                                self._vec(qdd_r, "qdd_r")))


def dynamics(plant: str, params: dict | None = None, config_dir=None) -> Dynamics:
    """The rigid-body dynamics of a plant at its parameters.

    Parameters
    ----------
    plant : str
        A plant name (``configs/plants/<name>.toml``) or the path of a plant file.
    params : dict, optional
        Parameter name -> value [SI], overriding the plant file's (TOML plants only).
    config_dir : path, optional
        Where plant names are looked up (default the shipped plants).

    Returns
    -------
    Dynamics
        ``H(q)``, ``C(q, qd)``, ``g(q)`` and ``regressor(q, qd, qd_r, qdd_r)`` over the link
        coordinates [rad or m], and the parameters with their values.

    Raises
    ------
    ConfigError
        An unknown plant, parameter or a value that is not a number.

    Examples
    --------
    >>> d = runtime.dynamics("panda_elastic")
    >>> d.H(np.zeros(7)).shape
    (7, 7)
    """
    from codegen.plant import config as cfgmod
    cfg = cfgmod.load(plant, config_dir)
    from codegen.plant.urdf_plant import of_config
    if cfg.is_urdf:
        if params:
            raise ConfigError("params: a URDF plant's inertial parameters come from its URDF")
        return _spatial(of_config(cfg), cfg)
    return _lagrange(cfg, params)


def _spatial(sp, cfg) -> Dynamics:
    import casadi as ca
    from codegen.spatial import opaque
    from codegen.spatial.model import terms
    T = terms(sp, f"dyn{len(opaque.REGISTRY)}")
    F = {k: opaque.REGISTRY[getattr(T, k)] for k in ("tau", "Y", "H", "C", "g")}
    if sp.estimate == "payload":
        p = np.array([float(cfg.parameters[n]) for n in T.names])
    else:
        from codegen.spatial import rnea
        phi = rnea.phi_values(sp.arm)
        p = T.base.values(phi) if T.base is not None else phi
    n = len(sp.joints)
    q, qd, qd_r, qdd_r = (ca.SX.sym(s, n) for s in ("q", "qd", "qd_r", "qdd_r"))
    x = ca.vertcat(q, qd, qd_r, qdd_r)
    W = F["Y"](x)
    names, values = list(T.names), p
    if sp.estimate == "payload":         # the arm's own terms: a known column
        W = ca.horzcat(W, F["tau"](ca.vertcat(x, ca.DM.zeros(len(p)))))
        names, values = names + ["known"], np.concatenate([p, [1.0]])
    Wf = ca.Function("W", [q, qd, qd_r, qdd_r], [W], {"cse": True})
    inertial = None
    if T.base is not None:
        from codegen.spatial import rnea
        inertial = {"full": list(T.base.full), "base": list(T.base.names), "map": T.base.map(), "phi": rnea.phi_values(sp.arm),
                    "bodies": {b.joint: list(b.links) for b in sp.arm.bodies}, "urdf": sp.arm.path}
    return Dynamics(sp.name, sp.joints, names, np.asarray(values, float),
                    lambda q: F["H"](np.concatenate([q, p])),
                    lambda q, qd: F["C"](np.concatenate([q, qd, p])),
                    lambda q: F["g"](np.concatenate([q, p])), Wf, T.base.report() if T.base else None,
                    inertial)


def _lagrange(cfg, params) -> Dynamics:
    import casadi as ca
    import sympy as sp
    from codegen.derive.dynamics import derive_plant
    from codegen.plant.config import validate_parameters
    from codegen.emit.translate import Translator
    model, dyn, par = derive_plant(cfg)
    values = validate_parameters({**cfg.parameters, **(params or {})}, model.parameters, "params",
                                 signed=cfg.signed)
    li = model.index(model.links)
    n = len(li)
    q, qd, qd_r, qdd_r = (ca.SX.sym(s, n) for s in ("q", "qd", "qd_r", "qdd_r"))
    full = len(model.coordinates)
    env = {s: ca.SX(float(values[s.name])) for s in model.param_symbols()}
    zeros = [ca.SX(0)] * full
    qs, qds = list(zeros), list(zeros)
    for j, i in enumerate(li):
        qs[i], qds[i] = q[j], qd[j]
    env.update(zip(model.q, qs))
    env.update(zip(model.deriv(1), qds))
    R_qd, R_qdd, R_q = par.reference_symbols()
    for j, i in enumerate(li):
        env[R_qd[i]], env[R_qdd[i]] = qd_r[j], qdd_r[j]
    for i in range(full):
        if i not in li:
            env[R_qd[i]] = env[R_qdd[i]] = env[R_q[i]] = ca.SX(0)
    for j, i in enumerate(li):
        env[R_q[i]] = q[j]
    W, Y0 = par.regressor()
    rows = lambda M, cols: ca.vertcat(*[ca.horzcat(*[tr(sp.sympify(M[i, k])) for k in cols]) for i in li])
    p_vals = np.array([float(sp.sympify(e).xreplace({s: values[s.name] for s in model.param_symbols()}))
                       for e in par.to_p])
    # H, C, g at the plant's own parameters (the estimates take their values through to_p)
    env.update({s: ca.SX(v) for s, v in zip(par.p, p_vals)})
    tr = Translator(env)
    H = ca.Function("H", [q], [rows(dyn.H, li)])
    C = ca.Function("C", [q, qd], [rows(dyn.C, li)])
    g = ca.Function("g", [q], [rows(dyn.g, [0])])
    Wf = ca.Function("W", [q, qd, qd_r, qdd_r], [ca.horzcat(rows(W, range(W.shape[1])), rows(Y0, [0]))])
    return Dynamics(cfg.name, list(model.links), par.names + ["known"],
                    np.concatenate([p_vals, [1.0]]), H, C, g, Wf)
