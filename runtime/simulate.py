"""The Python API: ``load_controller`` and ``simulate`` over the compiled library.

State layout (conventions.md): x = [q, qd, p_hat (adaptive only), q_lr].
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from codegen.config import ConfigError, number, validate_parameters, vector
from codegen.errors import SimulationError

from .library import Library, get_library


def _gains(lib: Library, cfg: dict, adaptive: bool, gains):
    meta = lib.meta
    key = "adaptive" if adaptive else "fixed"
    g = dict(cfg.get("gains", {}).get(key, {}))
    if gains is not None:
        if not isinstance(gains, dict):
            raise ConfigError(f"gains must be a mapping with Lambda, kappa{', Gamma' if adaptive else ''}")
        bad = set(gains) - {"Lambda", "kappa", "Gamma"}
        if bad:
            raise ConfigError(f"gains: unknown key(s) {sorted(bad)}; allowed: Lambda, kappa, Gamma")
        g.update(gains)
    need = {"Lambda": len(meta["links"]), "kappa": len(meta["coordinates"])}
    if adaptive:
        need["Gamma"] = len(meta["p"])
    out = {}
    for k, n in need.items():
        if k not in g:
            raise ConfigError(f"gains: missing '{k}' ({n} values) for plant '{meta['plant']}'")
        out[k] = vector(g[k], n, f"gains {k}", positive=True)
    return out


@dataclass
class Setup:
    """Everything a run needs, packed: theta, x0, z0 and names."""
    lib: Library
    cfg: dict
    algorithm: str
    adaptive: bool
    variant: dict
    theta: np.ndarray
    params: dict
    plant_params: dict
    p_model: np.ndarray
    p_true: np.ndarray
    gains: dict
    trajectory: dict
    measurement: str = "plant"

    @property
    def name(self):
        base = f"{self.algorithm}_{'adaptive' if self.adaptive else 'fixed'}"
        return base + ("_model" if self.measurement == "model" else "")


def _setup(plant, algorithm, adaptive, params, gains, plant_params=None, saturation=None,
           trajectory=None, config_dir=None, estimate=None, plant_variation=None,
           measurement="plant") -> Setup:
    if algorithm not in ("exact", "approximated"):
        raise ConfigError(f"algorithm must be 'exact' or 'approximated', got {algorithm!r}")
    if estimate is not None and (not isinstance(estimate, (list, tuple)) or not estimate):
        raise ConfigError(f"estimate must be a non-empty list of parameter names, got {estimate!r}")
    if measurement not in ("plant", "model"):
        raise ConfigError(f"measurement must be 'plant' or 'model', got {measurement!r}")
    if measurement == "model" and algorithm != "exact":
        raise ConfigError("model-based measurements belong to the exact algorithm")
    lib, cfg = get_library(plant, config_dir, estimate=list(estimate) if estimate else None,
                           measurement=measurement)
    meta = lib.meta
    var = lib.variant(algorithm, bool(adaptive), measurement)
    names = meta["parameters"]
    signed = cfg["model"].get("signed", [])
    base = dict(cfg.get("parameters", {}))
    params = validate_parameters({**base, **(params or {})}, names, "params", signed=signed)
    plant_params = validate_parameters({**params, **(plant_params or {})}, names, "plant_params",
                                       signed=signed)
    g = _gains(lib, cfg, adaptive, gains)
    traj = dict(cfg.get("trajectory", {}))
    if trajectory:
        traj.update(trajectory)
    traj = validate_parameters(traj, meta["trajectory"], "trajectory",
                               signed=cfg["model"].get("trajectory", {}).get("signed", []))
    umax = {u: math.inf for u in meta["inputs"]}
    if saturation:
        bad = set(saturation) - set(umax)
        if bad:
            raise ConfigError(f"saturation: unknown input(s) {sorted(bad)}; inputs: {meta['inputs']}")
        umax.update({u: number(v, f"saturation {u}", positive=True) for u, v in saturation.items()})
    to_p = lib.function("to_p")
    p_model = np.array(to_p([params[n] for n in names])).ravel()
    p_true = np.array(to_p([plant_params[n] for n in names])).ravel()
    theta = pack_theta(meta, var, params, plant_params, p_model, g, traj, umax, plant_variation)
    _check_inertia(lib, plant_params, "plant_params")
    _check_inertia(lib, params, "params")
    return Setup(lib, cfg, algorithm, bool(adaptive), var, theta, params, plant_params,
                 p_model, p_true, g, traj, measurement)


def pack_theta(meta, var, params, plant_params, p_model, gains, traj, umax, variation=None):
    """The flat parameter vector theta of a variant, in the order its meta data gives."""
    values = {}
    values.update({f"ctrl.{n}": v for n, v in params.items()})
    values.update({f"model.{n}": v for n, v in zip(meta["p"], p_model)})
    values.update({f"plant.{n}": v for n, v in plant_params.items()})
    values.update({f"Lambda.{c}": v for c, v in zip(meta["links"], gains["Lambda"])})
    values.update({f"kappa.{c}": v for c, v in zip(meta["coordinates"], gains["kappa"])})
    values.update({f"Gamma.{n}": v for n, v in zip(meta["p"], gains.get("Gamma", []))})
    values.update({f"traj.{n}": v for n, v in traj.items()})
    variation = dict(variation or {})
    bad = set(variation) - set(meta["varying"])
    if bad:
        raise ConfigError(f"plant_variation: {sorted(bad)} cannot vary in time; the generated code "
                          f"lets {meta['varying']} vary (the plant's 'unknown' list)")
    for n in meta["varying"]:
        a, w = variation.get(n, (0.0, 0.0))
        values[f"vary_amp.{n}"] = number(a, f"plant_variation {n} amplitude")
        values[f"vary_omega.{n}"] = number(w, f"plant_variation {n} omega")
    values.update({f"umax.{u}": v for u, v in umax.items()})
    return np.array([values[n] for n in var["theta"]], dtype=float)


def initial_state(s: "Setup", q0=None, qd0=None, p_hat0=None, h=1e-3):
    """x0 of conventions.md: plant at q0, qd0 (default rest at zero), p_hat0 (default the
    config's [estimate.start]), q_lr(0) = q_l(0); an integrated q_mr starts on the law's e-row."""
    meta, var = s.lib.meta, s.variant
    n = len(meta["coordinates"])
    q0 = np.zeros(n) if q0 is None else np.array(vector(list(q0), n, "q0"))
    qd0 = np.zeros(n) if qd0 is None else np.array(vector(list(qd0), n, "qd0"))
    parts = [q0, qd0]
    if s.adaptive:
        if p_hat0 is None:
            start = {**s.params, **s.cfg.get("estimate", {}).get("start", {})}
            p_hat0 = np.array(s.lib.function("to_p")([start[p] for p in meta["parameters"]])).ravel()
        parts.append(np.array(vector(list(np.ravel(p_hat0)), len(meta["p"]), "p_hat0")))
    parts.append(q0[[meta["coordinates"].index(c) for c in meta["links"]]])   # q_lr(0) = q_l(0)
    integrated_mr = len(var["state"]) > sum(len(a) for a in parts)
    if integrated_mr:
        parts.append(q0[[meta["coordinates"].index(c) for c in meta["motors"]]])
    x0 = np.concatenate(parts)
    if integrated_mr:
        y0 = Controller(s).evaluate(0.0, x0, h=h)["y"]
        alg = [var["y"].index(f"{c}_r_alg") for c in meta["motors"]]
        x0[len(x0) - len(alg):] = y0[alg]
    return x0


def _check_inertia(lib: Library, values: dict, what: str, samples: int = 16):
    """Refuse parameters for which H(q) is not positive definite at sampled configurations."""
    meta = lib.meta
    n = len(meta["coordinates"])
    qs = np.random.default_rng(0).uniform(-np.pi, np.pi, (samples, n))
    qs[0] = 0.0
    H = lib.mapped("model", samples)(qs.T, np.zeros((n, samples)),
                                           [values[p] for p in meta["parameters"]])[0]
    H = np.array(H).reshape(n, samples, n).transpose(1, 0, 2)
    for qv, Hq in zip(qs, H):
        ev = np.linalg.eigvalsh(0.5 * (Hq + Hq.T))
        if not np.all(np.isfinite(ev)) or ev.min() <= 1e-12 * max(1.0, np.abs(ev).max()):
            raise ConfigError(f"{what}: the inertia matrix H of plant '{meta['plant']}' is not "
                              f"positive definite at q = {np.round(qv, 3).tolist()} "
                              f"(eigenvalues {np.round(ev, 6).tolist()})")


def _check_trajectory(s: Setup, T: float, points: int = 2001):
    """Refuse a desired trajectory that leaves its domain (an unreachable circle) on a grid."""
    meta = s.lib.meta
    t = np.linspace(0.0, T, points)
    des = s.lib.mapped("desired", t.size)
    out = [np.array(a) for a in des(t.reshape(1, -1), [s.params[p] for p in meta["parameters"]],
                                     [s.trajectory[p] for p in meta["trajectory"]])]
    for k, a in enumerate(out):
        bad = ~np.isfinite(a)
        if bad.any():
            j, n = np.argwhere(bad)[0]
            raise ConfigError(f"the desired trajectory of '{meta['links'][j]}' (derivative {k}) is "
                              f"not defined at t = {t[n]:.6g} s: the inverse kinematics leaves its "
                              f"domain (can the arm reach the [trajectory] it is given?)")
    return out


class Controller:
    """A compiled controller; ``evaluate`` calls it once (for checks, not for loops)."""

    def __init__(self, setup: Setup):
        self.setup = setup
        self._f = setup.lib.function(f"ctrl_{setup.name}")
        self.state_names = setup.variant["state"]
        self.y_names = setup.variant["y"]

    def initial_memory(self):
        return np.zeros(len(self.setup.variant["memory"]))

    def evaluate(self, t, x, z=None, h=1e-3):
        """Controller output at time t [s], state x (layout of conventions.md).

        Returns a dict: ``u`` (inputs), ``q_mr``, ``qd_mr``, ``qdd_mr`` (elastic plants),
        ``p_hat_dot`` (adaptive), ``z_next`` (memory of the approximated algorithm).
        """
        x = np.asarray(x, dtype=float).ravel()
        if x.size != len(self.state_names):
            raise ConfigError(f"state has {x.size} entries, expected {len(self.state_names)}: "
                              f"{self.state_names}")
        z = self.initial_memory() if z is None else np.asarray(z, dtype=float).ravel()
        u, y, zn = self._f(float(t), x, z, self.setup.theta, float(h))
        y = np.array(y).ravel()
        out = {"u": np.array(u).ravel(), "z_next": np.array(zn).ravel(), "y": y}
        nm = len(self.setup.lib.meta["motors"])
        if nm:
            out["q_mr"], out["qd_mr"], out["qdd_mr"] = y[:nm], y[nm:2 * nm], y[2 * nm:3 * nm]
        if self.setup.adaptive:
            out["p_hat_dot"] = y[3 * nm:]
        return out


def load_controller(plant, algorithm, adaptive, params=None, gains=None, plant_params=None,
                    trajectory=None, config_dir=None, estimate=None, measurement="plant") -> Controller:
    """Load (generating if needed) a compiled controller of ``plant``.

    ``params``: the controller model's physical parameters (defaults: the config's);
    ``plant_params``: the true plant's (default ``params``), used for the ideal
    acceleration and jerk measurements of the exact algorithm; ``gains``: Lambda
    (per link), kappa (per coordinate), Gamma (per estimate, adaptive).
    """
    return Controller(_setup(plant, algorithm, adaptive, params, gains, plant_params,
                             trajectory=trajectory, config_dir=config_dir, estimate=estimate,
                             measurement=measurement))


@dataclass
class Run:
    """A simulated run: arrays with one row per sample t_n = n h."""
    plant: str
    algorithm: str
    adaptive: bool
    mode: str
    h: float
    t: np.ndarray              # (N+1,)
    x: np.ndarray              # (N+1, nx) states
    u: np.ndarray              # (N+1, nu) inputs held over [t_n, t_n+1)
    y: np.ndarray              # (N+1, ny) q_mr, qd_mr, qdd_mr, p_hat' (as available)
    q_d: np.ndarray            # (N+1, n_links) desired link positions
    qd_d: np.ndarray           # (N+1, n_links) desired link velocities
    state_names: list
    y_names: list
    input_names: list
    p_true: np.ndarray
    p_model: np.ndarray
    wall_time: float
    meta: dict = field(repr=False, default_factory=dict)
    params: dict = field(default_factory=dict)          # the controller model's
    plant_params: dict = field(default_factory=dict)    # the true plant's
    gains: dict = field(default_factory=dict)

    def __getitem__(self, name):
        """A signal by name: a state, an input, a y entry or ``e_<link>`` (desired - actual)."""
        if name in self.state_names:
            return self.x[:, self.state_names.index(name)]
        if name in self.input_names:
            return self.u[:, self.input_names.index(name)]
        if name in self.y_names:
            return self.y[:, self.y_names.index(name)]
        links = self.meta["links"]
        if name.startswith("e_") and name[2:] in links:
            i = links.index(name[2:])
            return self.q_d[:, i] - self.x[:, self.state_names.index(name[2:])]
        raise KeyError(name)

    @property
    def p_hat(self):
        idx = [self.state_names.index(f"{p}_hat") for p in self.meta["p"]] if self.adaptive else []
        return self.x[:, idx] if idx else np.tile(self.p_model, (len(self.t), 1))

    @property
    def link_error(self):
        """(N+1, n_links) q_ld - q_l."""
        idx = [self.state_names.index(c) for c in self.meta["links"]]
        return self.q_d - self.x[:, idx]


def simulate(plant, algorithm, adaptive, params=None, gains=None, T=None, h=None, mode="sampled",
             plant_params=None, p_hat0=None, saturation=None, trajectory=None, q0=None, qd0=None,
             bound=1e6, input_bound=1e9, config_dir=None, estimate=None,
             plant_variation=None, measurement="plant") -> Run:
    """Simulate the closed loop over [0, T] s with fixed step h [s], all in compiled code.

    ``mode="sampled"``: controller once per step, input held; ``"continuous"``: the
    controller in every RK4 stage (exact algorithm only). ``p_hat0`` defaults to the
    config's ``[estimate.start]`` (m_e1_hat = 0). ``saturation`` maps input names to
    limits. ``estimate``: physical parameters to estimate instead of the plant's
    default parameterization (e.g. ``["k"]``: q_mr is then integrated).
    ``plant_variation``: {name: (a, omega)} makes a true parameter P (1 + a cos(omega t)).
    ``measurement="model"``: the exact algorithm's qdd_l, q3_l from the controller's model
    (p_hat) instead of the true plant; a singular model inertia stops the run, reported.
    A state that becomes non-finite or exceeds ``bound`` (an input:
    ``input_bound``) raises
    :class:`SimulationError` naming time and signal, with the partial run attached.
    """
    s = _setup(plant, algorithm, adaptive, params, gains, plant_params, saturation, trajectory,
               config_dir, estimate, plant_variation, measurement)
    meta, var, cfg = s.lib.meta, s.variant, s.cfg
    sim = cfg.get("simulation", {})
    T = number(T if T is not None else sim.get("T", 10.0), "T", positive=True)
    h = number(h if h is not None else sim.get("h", 1e-3), "h", positive=True)
    bound = number(bound, "bound", positive=True)
    input_bound = number(input_bound, "input_bound", positive=True)
    if mode not in ("sampled", "continuous"):
        raise ConfigError(f"mode must be 'sampled' or 'continuous', got {mode!r}")
    if mode == "continuous" and algorithm != "exact":
        raise ConfigError("continuous mode evaluates the exact algorithm in every RK4 stage; "
                          "the approximated algorithm is defined on samples only")
    N = round(T / h)
    if N < 1 or abs(N * h - T) > 1e-9 * max(T, 1.0):
        raise ConfigError(f"T = {T} s is not a whole number of steps h = {h} s")
    x0 = initial_state(s, q0, qd0, p_hat0, h)
    nx, nu, ny = len(var["state"]), len(meta["inputs"]), len(var["y"])
    _check_trajectory(s, T)
    X = np.empty((N + 1, nx))
    U = np.empty((N + 1, nu))
    Y = np.empty((N + 1, ny))
    z0 = np.zeros(max(len(var["memory"]), 1))
    step = f"{'stepc' if mode == 'continuous' else 'step'}_{s.name}"
    t0 = time.perf_counter()
    info = s.lib.run(step, N, h, x0, z0, s.theta, X, U, Y, bound, input_bound)
    wall = time.perf_counter() - t0
    rows = int(info[0])
    t = np.arange(rows) * h
    links = meta["links"]
    di = [var["y"].index(f"{c}_des") for c in links]
    dvi = [var["y"].index(f"{c}_des_dot") for c in links]
    if info[1] != 0 and rows <= N and not np.all(np.isfinite(Y[rows, di + dvi])):
        raise ConfigError(f"the desired trajectory is not defined at t = {rows * h:.6g} s: the inverse "
                          "kinematics leaves its domain (can the arm reach the [trajectory] it is given?)")
    run = Run(plant, algorithm, bool(adaptive), mode, h, t, X[:rows], U[:rows], Y[:rows, :ny],
              Y[:rows, di], Y[:rows, dvi], var["state"], var["y"],
              meta["inputs"], s.p_true, s.p_model, wall, meta, s.params, s.plant_params, s.gains)
    if info[1] != 0 and "H_ll_det" in var["y"] and rows <= N:
        det = Y[rows, var["y"].index("H_ll_det")]
        scale = Y[rows, var["y"].index("H_ll_diag_prod")]
        if Y[rows, var["y"].index("H_ll_pd")] != 1.0:
            rel = f"det / product of diagonal = {det / scale:.3g}" if scale > 0 else f"det = {det:.3g}"
            p_hat = X[rows, [var["state"].index(f"{p}_hat") for p in meta["p"]]] if adaptive else s.p_model
            raise SimulationError(
                f"{plant} {s.name} ({mode}): at t = {rows * h:.6g} s the estimates p_hat = "
                f"{np.round(p_hat, 6).tolist()} make the model's link inertia matrix singular or "
                f"indefinite ({rel}); the model-based accelerations are not computed. The run "
                "before it is kept in .result", run)
    if info[1] != 0:
        sig = int(info[2])
        what = var["state"][sig] if 0 <= sig < nx else (meta["inputs"][sig - nx] if sig >= nx else "?")
        limit = bound if 0 <= sig < nx else input_bound
        reason = {1: "became non-finite", 2: f"exceeded the bound {limit:g}",
                  3: "could not be evaluated"}[int(info[1])]
        raise SimulationError(f"{plant} {s.name} ({mode}): {what} {reason} at t = "
                              f"{rows * h:.6g} s; the run before it is kept in .result", run)
    return run
