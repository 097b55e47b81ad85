"""Preparation of a run: resolve a `RunSpec` against its plant's library.

`prepare` loads (building if needed) the library, merges the config's
defaults with the overrides, validates them once and packs theta by the
variant's signature. `initial_state` gives x0 (docs/conventions.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from codegen.plant.friction import compensated, theta_blocks
from codegen.plant.config import (PER_ESTIMATE, ConfigError, PlantConfig, check_law, gain_sizes, number, suggest, validate_gains,
                                  validate_parameters, vector)

from codegen.derive.names import algorithm as algorithm_of

from ..compiled.library import Library, Variant, library_for
from ..compiled.signature import Signature
from .spec import RunSpec


@dataclass
class Prepared:
    """Everything a run of one spec needs (from `prepare`).

    Attributes
    ----------
    spec : RunSpec
        What to run.
    lib : Library
        The compiled library.
    cfg : PlantConfig
        The plant file, validated.
    theta : numpy.ndarray
        Every parameter of the compiled functions, packed in the variant's layout.
    params, plant_params, gains, trajectory, saturation : dict
        The validated numbers of the controller's model, the true plant, the gains, the path
        and the input limits.
    p_model, p_true : numpy.ndarray
        The estimates' model and true values.
    """
    spec: RunSpec
    lib: Library
    cfg: PlantConfig
    variant: Variant
    theta: np.ndarray
    params: dict
    plant_params: dict
    p_model: np.ndarray
    p_true: np.ndarray
    gains: dict
    trajectory: dict
    saturation: dict
    reference: object = None          # the desired path as data (a runtime.Trajectory), or None

    @property
    def name(self) -> str:
        """The variant's name, e.g. ``exact_adaptive``."""
        return self.variant.name

    @property
    def signature(self) -> Signature:
        """The variant's named blocks (x, theta, z, u, y, ...)."""
        return self.variant.signature

    @property
    def algorithm(self):
        """``exact`` or ``approximated``."""
        return self.spec.algorithm

    @property
    def adaptive(self):
        """Whether the run adapts its estimates."""
        return self.spec.adaptive

    @property
    def measurement(self):
        """``plant`` (ideal sensors) or ``model`` (qdd_l, q3_l from p_hat)."""
        return self.spec.measurement

    def traj_input(self) -> list:
        """The ``traj`` argument of the library's ``desired`` function: the expression path's
        parameters, or the reference's table."""
        if self.reference is not None:
            return list(self.theta[self.signature.theta["table"].slice])
        return [self.trajectory[p] for p in self.lib.meta["trajectory"]]


def _file_waypoints(spec: RunSpec, cfg) -> RunSpec:
    """The spec with the plant file's ``[trajectory] waypoints`` as its reference, where it has
    neither its own reference nor trajectory parameters."""
    if spec.reference is None and cfg.waypoints is not None and not spec.trajectory:
        from dataclasses import replace
        from ..paths.waypoints import from_waypoints
        spec = replace(spec, reference=from_waypoints(cfg, cfg.waypoints, cfg.waypoint_method))
    return spec


def prepare(plant, algorithm="exact", adaptive=False, **kw) -> Prepared:
    """Resolve a run request against the plant's library, once.

    Parameters
    ----------
    plant : str or RunSpec
        A plant name or path (``algorithm``, ``adaptive``, ``**kw``: a RunSpec's fields).

    Returns
    -------
    Prepared
        Library, variant, validated numbers, packed theta: `run` it with SimOptions.

    Raises
    ------
    ConfigError, ModelError
        An invalid request, named.
    """
    from codegen.plant import config as cfgmod
    spec = plant if isinstance(plant, RunSpec) else RunSpec(plant, algorithm, adaptive, **kw)
    cfg = compensated(cfgmod.load(spec.plant, spec.config_dir), spec.friction, spec.adaptive)
    spec = _file_waypoints(spec, cfg)
    if spec.reference is not None:                   # before anything is built
        from ..paths.reference import check_joints
        check_joints(spec.reference, cfg.name, cfg.links)
    precheck(spec, cfg)
    law = law_of(spec, cfg)
    lib = library_for(cfg, estimate=list(spec.estimate) if spec.estimate else None,
                      measurement=spec.measurement, remedies=spec.guarded,
                      reference="expression" if spec.reference is None else "table", law=law,
                      observer=spec.observer)
    meta = lib.meta
    var = lib.variant(spec.algorithm, spec.adaptive, spec.measurement)
    names = meta["parameters"]
    signed = cfg.signed
    params = validate_parameters({**cfg.parameters, **(spec.params or {})}, names,
                                 "params", signed=signed)
    plant_params = validate_parameters({**params, **(spec.plant_params or {})}, names,
                                       "plant_params", signed=signed)
    gains = _gains(cfg, meta, spec, law)
    traj = {} if spec.reference is not None else validate_parameters(
        {**cfg.trajectory, **(spec.trajectory or {})}, meta["trajectory"], "trajectory",
        signed=cfg.trajectory_signed)
    umax = {u: math.inf for u in meta["inputs"]}
    bad = set(spec.saturation or {}) - set(umax)
    if bad:
        raise ConfigError(f"saturation: unknown input(s) {sorted(bad)}; inputs: {meta['inputs']}")
    # the plant file's [saturation], each input overridden by the run's
    sat = {**cfg.saturation,
           **{u: number(v, f"saturation {u}", positive=True) for u, v in (spec.saturation or {}).items()}}
    umax.update(sat)
    variation = dict(spec.plant_variation or {})
    bad = set(variation) - set(meta["varying"])
    if bad:
        raise ConfigError(f"plant_variation: {sorted(bad)} cannot vary in time; the generated code "
                          f"lets {meta['varying']} vary (the plant's 'unknown' list)")
    amp, omega, change, at, over = {}, {}, {}, {}, {}
    for n in meta["varying"]:
        amp[n], omega[n], change[n], at[n], over[n] = _variation(variation.get(n), n)
    to_p = lib.function("to_p")
    p_model = np.array(to_p([params[n] for n in names])).ravel()
    p_true = np.array(to_p([plant_params[n] for n in names])).ravel()
    lo, hi = _box(spec, meta["p"])
    values = {"ctrl": params, "model": p_model, "plant": plant_params, "vary_amp": amp,
              "vary_omega": omega, "vary_change": change, "vary_at": at, "vary_over": over,
              "Lambda": gains["Lambda"], "kappa": gains["kappa"],
              "Gamma": gains.get("Gamma"), "p_min": lo, "p_max": hi,
              "freeze": [1.0 if spec.freeze else 0.0],
              "lowpass": [0.0 if spec.lowpass is None else 1.0 / (2 * math.pi * spec.lowpass)],
              "traj": traj, "umax": umax, **_law_values(gains, lib, params, cfg)}
    values.update(theta_blocks(cfg.friction, spec.friction, cfg.where))
    if spec.reference is not None:
        from ..paths.reference import table_for
        values["table"] = table_for(spec.reference, meta)
    layout = var.signature.theta          # a fixed-parameter variant has "model", not "Gamma"
    theta = layout.pack({b: v for b, v in values.items() if b in layout})
    _check_inertia(lib, plant_params, "plant_params")
    _check_inertia(lib, params, "params")
    return Prepared(spec, lib, cfg, var, theta, params, plant_params, p_model, p_true, gains,
                    traj, sat, spec.reference)


_VARIATION = {"amplitude", "omega", "change", "at", "over"}


def _variation(v, n: str):
    """(amplitude, omega, change, at, over) of one entry of ``plant_variation``: a pair
    (amplitude, omega [rad/s]) for P (1 + amplitude cos(omega t)), or a mapping with those keys
    and/or ``change`` (added to P), ``at`` [s] and ``over`` [s] (a ramp; 0 or absent: a step)."""
    where = f"plant_variation {n}"
    if v is None:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    if isinstance(v, (list, tuple)):
        a, w = vector(list(v), 2, where)
        return a, w, 0.0, 0.0, 0.0
    if not isinstance(v, dict):
        raise ConfigError(f"{where}: expected (amplitude, omega) or a mapping with keys "
                          f"{sorted(_VARIATION)}, got {v!r}")
    bad = set(v) - _VARIATION
    if bad:
        raise ConfigError(f"{where}: unknown key(s) {sorted(bad)}; keys: {sorted(_VARIATION)}")
    if "change" in v and "at" not in v:
        raise ConfigError(f"{where}: a change needs 'at', the time it starts [s]")
    out = [number(v.get("amplitude", 0.0), f"{where} amplitude"), number(v.get("omega", 0.0), f"{where} omega"),
           number(v.get("change", 0.0), f"{where} change"), number(v.get("at", 0.0), f"{where} at", nonnegative=True),
           number(v.get("over", 0.0), f"{where} over", nonnegative=True)]
    return tuple(out)


def precheck(spec: RunSpec, cfg: PlantConfig):
    """What a spec can get wrong that needs no library: names of parameters, estimates,
    inputs and trajectory values, gain sizes, the variant's existence. Runs before a build,
    so a typo is refused at once instead of after compiling."""
    model = cfg.model
    where = cfg.where
    params, signed = model["parameters"], model.get("signed", [])
    for p in spec.estimate or ():
        if p not in params:
            raise ConfigError(f"estimate: {p!r} is not a parameter of {where}"
                              f"{suggest(p, params)}; parameters: {params}")
    validate_parameters(spec.params or {}, params, "params", partial=True, signed=signed)
    validate_parameters(spec.plant_params or {}, params, "plant_params", partial=True, signed=signed)
    tpars = model.get("trajectory", {}).get("parameters", [])
    validate_parameters(spec.trajectory or {}, tpars, "trajectory", partial=True,
                        signed=model.get("trajectory", {}).get("signed", []))
    bad = set(spec.saturation or {}) - set(model["inputs"])
    if bad:
        raise ConfigError(f"saturation: unknown input(s) {sorted(bad)}; inputs: {list(model['inputs'])}")
    if spec.gains is not None:
        n_est = len(spec.estimate) if spec.estimate else None
        g = spec.gains
        if n_est is None and cfg.is_urdf and model.get("estimate") in ("base", "inertial") and isinstance(g, dict):
            g = {k: v for k, v in g.items() if not (k in PER_ESTIMATE and isinstance(v, (list, tuple)))}   # once derived
        validate_gains(g, gain_sizes(model, n_est), "gains", spec.adaptive, partial=True,
                       law=law_of(spec, cfg))
    if not model.get("transmissions") and (algorithm_of(spec.algorithm).needs_elastic or spec.measurement == "model"):
        raise ConfigError(f"{cfg.name} is rigid (no elastic transmission): it has only the exact "
                          "algorithm with ideal measurements (Slotine-Li)")
    if spec.adaptive:
        check_law(law_of(spec, cfg), spec.algorithm, algorithm_of(spec.algorithm).accelerations, spec.measurement,
                  cfg.elastic)
    est = list(spec.estimate) if spec.estimate else list(model.get("lumped") or model.get("unknown", []))
    bad = set(spec.projection or {}) - set(est)
    if bad:
        raise ConfigError(f"projection: unknown estimate(s) {sorted(bad)}; estimates: {est}")


def plain_law(meta: dict, layout) -> dict:
    """The remedies' theta blocks of ``layout`` set to the plain law: no box, no freezing, no
    low-pass (for a theta packed by hand, as the benchmark's chains are; a plain variant has none)."""
    n = len(meta["p"])
    off = {"p_min": [-math.inf] * n, "p_max": [math.inf] * n, "freeze": [0.0], "lowpass": [0.0]}
    return {b: v for b, v in off.items() if b in layout}


def _box(spec: RunSpec, names) -> tuple[list, list]:
    """The projection's bounds per estimate: (low, high), None for an open side (-inf, inf)."""
    box = spec.projection or {}
    bad = set(box) - set(names)
    if bad:
        raise ConfigError(f"projection: unknown estimate(s) {sorted(bad)}; estimates: {list(names)}")
    lo, hi = [], []
    for n in names:
        pair = box.get(n, (None, None))
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            raise ConfigError(f"projection {n}: expected (low, high), got {pair!r}")
        a, b = (d if v is None else number(v, f"projection {n}") for v, d in zip(pair, (-math.inf, math.inf)))
        if not a < b:
            raise ConfigError(f"projection {n}: the low bound {a:g} must be below the high bound {b:g}")
        lo.append(a)
        hi.append(b)
    return lo, hi


def law_of(spec: RunSpec, cfg) -> str:
    """The adaptive law of a run: the run's, else the plant file's (a fixed run's: gradient)."""
    if not spec.adaptive:
        return "gradient"
    return spec.adaptation or cfg.adaptation


def start_values(cfg, params: dict) -> dict:
    """The estimates' start by physical parameter: the plant file's ``[estimate] start``, else
    the controller's model value: ``params``, except a URDF arm's payload, which its model
    does not have (zero for every payload parameter the start does not name), never the truth."""
    payload = [p for p in cfg.model.get("unknown", []) if cfg.is_urdf and p.startswith("payload_")]
    return {**params, **{p: 0.0 for p in payload}, **cfg.estimate_start}


def _law_values(gains: dict, lib: Library, params: dict, cfg) -> dict:
    """Theta's blocks of the law's own gains; p_prior defaults to the start estimate."""
    out = {k: gains[k] for k in ("sigma", "nu", "eps_e", "R", "lambda_f", "lambda_0", "k_0") if k in gains}
    if "sigma" in gains or "nu" in gains:
        start = start_values(cfg, params)
        out["p_prior"] = gains.get("p_prior") or np.array(lib.function("to_p")(
            [start[p] for p in lib.meta["parameters"]])).ravel().tolist()
    return out


def _gains(cfg, meta, spec: RunSpec, law: str = "gradient") -> dict:
    """The config's gains of the variant's kind (an adaptive law's table over the adaptive one),
    overridden by ``spec.gains``, validated once."""
    kind = "adaptive" if spec.adaptive else "fixed"
    where = cfg.where
    base = dict(cfg.gains_of(kind))
    if law != "gradient":
        base.update(cfg.gains_of(law))
        kind = f"adaptive] and [gains.{law}"
    sizes = gain_sizes(cfg.model, len(meta["p"]))
    if spec.gains is not None:
        validate_gains(spec.gains, sizes, "gains", spec.adaptive, partial=True, law=law)
    elif spec.estimate and spec.adaptive and len(base.get("Gamma", [])) != sizes["Gamma"]:
        raise ConfigError(f"estimate={list(spec.estimate)}: {sizes['Gamma']} estimate(s) "
                          f"{meta['p']}, but [gains.adaptive] Gamma of {where} has "
                          f"{len(base.get('Gamma', []))} values; pass gains={{'Gamma': [...]}}")
    return validate_gains({**base, **(spec.gains or {})}, sizes, f"gains ({where} [gains.{kind}] "
                          "with overrides)", spec.adaptive, law=law)


def _check_inertia(lib: Library, values: dict, what: str):
    """Refuse parameters for which H(q) is not positive definite at sampled configurations."""
    bad = _inertia_fault(lib, tuple(values[p] for p in lib.meta["parameters"]))
    if bad:
        raise ConfigError(f"{what}: the inertia matrix H of plant '{lib.meta['plant']}' {bad}")


@lru_cache(maxsize=1024)
def _inertia_fault(lib: Library, values: tuple, samples: int = 16) -> str:
    """'' if H(q) > 0 at the sampled configurations, else what is wrong (cached per values)."""
    meta = lib.meta
    n = len(meta["coordinates"])
    qs = np.random.default_rng(0).uniform(-np.pi, np.pi, (samples, n))
    qs[0] = 0.0
    H = lib.mapped("model", samples)(qs.T, np.zeros((n, samples)), list(values))[0]
    H = np.array(H).reshape(n, samples, n).transpose(1, 0, 2)
    ev = np.linalg.eigvalsh(0.5 * (H + H.transpose(0, 2, 1)))
    for qv, e in zip(qs, ev):
        if not np.all(np.isfinite(e)) or e.min() <= 1e-12 * max(1.0, np.abs(e).max()):
            return (f"is not positive definite at q = {np.round(qv, 3).tolist()} "
                    f"(eigenvalues {np.round(e, 6).tolist()})")
    return ""


def check_trajectory(s: Prepared, T: float):
    """Refuse a desired trajectory that leaves its domain (an unreachable circle), a link's
    position range (the plant file's [limits], else its URDF's) or its velocity or
    acceleration limit ([limits] velocity, acceleration; a URDF's velocity limits) on a grid."""
    meta = s.lib.meta
    if s.reference is not None:
        from ..paths.reference import check_reference
        check_reference(s.reference, s.cfg, meta["links"], T)
        return
    rates = tuple((k, tuple(sorted(v.items()))) for k, v in sorted(s.cfg.rate_limits.items())
                  if k in ("velocity", "acceleration"))
    bad = _trajectory_fault(s.lib, tuple(s.params[p] for p in meta["parameters"]),
                            tuple(s.trajectory[p] for p in meta["trajectory"]), float(T),
                            tuple(sorted(s.cfg.limits.items())), s.cfg.where, rates=rates)
    if bad:
        raise ConfigError(bad)


@lru_cache(maxsize=1024)
def _trajectory_fault(lib: Library, params: tuple, traj: tuple, T: float, limits: tuple = (),
                      where: str = "", points: int = 2001, rates: tuple = ()) -> str:
    """'' if q_ld and its first two derivatives are finite on a grid of [0, T] and q_ld stays
    in every link's position range (``limits``: (link, (lower, upper)) pairs) and its first
    two derivatives within ``rates`` ((kind, ((link, largest), ...)) pairs), else why not."""
    t = np.linspace(0.0, T, points)
    des = [np.array(a) for a in lib.mapped("desired", t.size)(t.reshape(1, -1), list(params), list(traj))]
    for k, a in enumerate(des):
        bad = ~np.isfinite(a)
        if bad.any():
            j, n = np.argwhere(bad)[0]
            return (f"the desired trajectory of '{lib.meta['links'][j]}' (derivative {k}) is "
                    f"not defined at t = {t[n]:.6g} s: the inverse kinematics leaves its "
                    f"domain (can the arm reach the [trajectory] it is given?)")
    links = lib.meta["links"]
    for link, (lo, hi) in limits:
        row = des[0][links.index(link)]
        out = np.flatnonzero((row < lo) | (row > hi))
        if out.size:
            n = out[0]
            return (f"the desired path of '{link}' leaves its position range [{lo:g}, {hi:g}] at "
                    f"t = {t[n]:.6g} s (q_d = {row[n]:.6g}); the range is {where}'s [limits] position "
                    f"or its URDF's joint limits (a [limits] position table overrides the URDF)")
    for kind, per_link in rates:
        k = {"velocity": 1, "acceleration": 2}[kind]
        for link, top in per_link:
            row = des[k][links.index(link)]
            n = int(np.argmax(np.abs(row)))
            if abs(row[n]) > top:
                unit = "/s" if k == 1 else "/s^2"
                return (f"the desired path of '{link}' exceeds its {kind} limit {top:g} at t = {t[n]:.6g} s "
                        f"(|{kind}| = {abs(row[n]):.6g} rad{unit} or m{unit}); the limit is {where}'s "
                        f"[limits] {kind}" + (" or its URDF's" if kind == "velocity" else ""))
    return ""
