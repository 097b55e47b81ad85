"""The Python API: ``load_controller`` and ``simulate`` over the compiled library.

State layout (docs/conventions.md): x = [q, qd, p_hat (adaptive only), q_lr (, q_mr)], as
the variant's signature names it.
"""
from __future__ import annotations

import math
import os
import time
from pathlib import Path
from contextlib import nullcontext
from dataclasses import dataclass

import numpy as np

from codegen.plant.config import ConfigError, check_bandwidth
from codegen.errors import SimulationError

from codegen.derive.names import mode as mode_of

from .controller import initial_state
from .engine import attached
from .engine_options import parse_options, resolve_engine
from .prepare import Prepared, check_trajectory, prepare
from ..results.record import Run
from .spec import RunSpec, SimOptions, check_combination
from .loop_options import mode_options
from .stops import raise_stop
from .substeps import substeps


def _memory_limit() -> int:
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2
    except (ValueError, OSError, AttributeError):
        return 8 << 30


def steps_of(T: float, h: float) -> int:
    """Number of steps N = T / h, refusing what is not a whole number or is absurdly many."""
    ratio = T / h
    if not np.isfinite(ratio) or ratio > 1e12:
        raise ConfigError(f"T / h = {T:g} / {h:g} is too many steps")
    N = round(ratio)
    if N < 1:
        raise ConfigError(f"the step h = {h:g} s is longer than the run T = {T:g} s")
    if abs(N * h - T) > 1e-9 * max(T, 1.0):
        raise ConfigError(f"T = {T} s is not a whole number of steps h = {h} s")
    return N


def simulate(plant, algorithm, adaptive, params=None, gains=None, T=None, h=None, mode="sampled",
             plant_params=None, p_hat0=None, saturation=None, trajectory=None, q0=None, qd0=None,
             bound=1e6, input_bound=1e9, config_dir=None, estimate=None,
             plant_variation=None, measurement="plant", rtol=None, atol=None, max_step=None,
             sensors=None, projection=None, freeze=False, lowpass=None, differences=None,
             remedies=False, update=None, reference=None, engine=None, engine_options=None,
             adaptation=None, friction=None, plant_substeps=None) -> Run:
    """Simulate the closed loop over [0, T] s, all in compiled code.

    Parameters
    ----------
    plant : str
        A plant name or the path of a plant file.
    algorithm : {"exact", "approximated"}
        The ACTCRC's algorithm.
    adaptive : bool
        The adaptive law or the fixed CTCRC.
    T, h : float, optional
        Length and step [s] (default the plant file's ``[simulation]``; T a whole number of h).
    mode : {"sampled", "continuous", "deployed", "variable"}
        ``"sampled"``: the controller once per step, its input held; ``"continuous"``: the
        controller in every RK4 stage (exact algorithm only); ``"deployed"``: the exported C
        controller (its own states advanced at the samples by Euler or, ``update="ab2"``, by
        Adams-Bashforth 2) against the plant, its measurements degraded by ``sensors``
        (`runtime.simulation.sensors`); ``"variable"``: Dormand-Prince 5(4) at ``rtol``, ``atol``
        (``max_step``), the controller in every stage, output on the grid of step h, the
        approximated algorithm's differences ``differences="held"`` (default) or ``"stage"``.
    p_hat0 : array_like, optional
        The estimates' start (default the plant file's ``[estimate.start]``).
    q0, qd0 : dict or array_like, optional
        The start [rad or m, and per s] (default at rest on the path's start).
    bound, input_bound : float
        A state or an input beyond these stops the run.
    reference : Trajectory or path, optional
        The desired path as data, read at run time (the plant's table library).
    engine : {"model", "mujoco"}, optional
        The plant the loop closes on; ``engine_options``: what MuJoCo adds.
    adaptation : str, optional
        The adaptive law (``gradient``, ``sigma``, ``e_modification``, ``desired_compensation``,
        ``composite``, ``least_squares``; the last two for the exact algorithm of an elastic plant).
    friction : {"none", "model", "adaptive"}, optional
        What the law does with the plant's ``[friction]`` (default its ``compensate``).
    plant_substeps : int, optional
        The plant's RK4 substeps per sample (default from its fastest mode: `runtime.simulation.substeps`).
    params, gains, plant_params, saturation, trajectory, estimate, plant_variation, measurement, projection, freeze, lowpass, remedies, config_dir
        As the fields of `RunSpec` (what to run).
    rtol, atol, max_step, sensors, differences, update, engine_options
        As the fields of `SimOptions` (how to run).

    Returns
    -------
    Run
        One row per sample t_n = n h: ``t``, ``x``, ``u``, ``y``, ``p_hat``, ``link_error``,
        signals by name (``run["u_s"]``), ``plot()``, ``save()``.

    Raises
    ------
    ConfigError, ModelError
        Bad input, named, before anything runs.
    SimulationError
        A state became non-finite or left ``bound``; ``.result`` holds the run up to there.

    Examples
    --------
    >>> run = runtime.simulate("flexible_tr", "exact", adaptive=True, T=60.0)
    >>> run.p_hat[-1]            # [m1, m2, m3] against the true [15, 3.5, 3] kg
    """
    sensors = _sensor_set(plant, config_dir, mode, sensors)
    spec = RunSpec(plant, algorithm, adaptive, params, plant_params, gains, trajectory, saturation,
                   estimate, plant_variation, measurement, config_dir, projection, freeze, lowpass,
                   remedies, reference, adaptation,
                   observer=isinstance(sensors, dict) and sensors.get("measured") is not None,
                   friction=friction)
    opts = SimOptions(T, h, mode, q0, qd0, p_hat0, bound, input_bound, rtol=rtol, atol=atol,
                      max_step=max_step, sensors=sensors, differences=differences,
                      update=update, engine=engine, engine_options=engine_options,
                      plant_substeps=plant_substeps)
    check_combination(spec, opts)
    return run(prepare(spec), opts)


def _sensor_set(plant, config_dir, mode: str, sensors):
    """The sensors of a run: the plant file's ``[sensors] measured`` where the run names none
    (deployed runs only; the full state where the file names none either)."""
    named = isinstance(sensors, dict) and "measured" in sensors
    if (sensors is not None and not isinstance(sensors, dict)) or (mode != "deployed" and not named):
        return sensors                     # (a bad value is refused with its own message by runtime.simulation.sensors)
    from codegen.plant.config import load
    from .sensors import check_set
    cfg = load(plant, config_dir)
    if named:
        check_set(sensors, cfg.elastic)     # before anything is built
        return sensors
    if cfg.measured is None:
        return sensors
    return {**(sensors or {}), "measured": list(cfg.measured)}


@dataclass(frozen=True)
class Plan:
    """What a run is, checked before it starts (from `preflight`).

    Attributes
    ----------
    T, h : float
        Length and step [s].
    N : int
        The number of steps.
    x0 : numpy.ndarray
        The start state.

    Also the compiled loop's mode options (``opt``, ``out``), the plant's engine and its
    options.
    """
    T: float
    h: float
    N: int
    x0: np.ndarray
    opt: np.ndarray | None
    out: np.ndarray | None
    engine: tuple = ("model", {})
    observer: tuple | None = None      # (offset of its record in out, NO, algebraic 0/1/2), or None
    substeps: int | None = None        # the plant's RK4 substeps per sample (None: variable step)
    fastest_mode: float | None = None  # the plant's |lambda|_max at the start [1/s]


def preflight(s: Prepared, opts: SimOptions = SimOptions()) -> Plan:
    """Every check a run makes before its loop starts.

    The combination of spec and options, the step count, the memory the results need, x0, the
    trajectory's domain and the mode's options. Sweeps validate their runs with it.

    Parameters
    ----------
    s : Prepared
        From `prepare`.
    opts : SimOptions
        How the run would go.

    Returns
    -------
    Plan
        What the run is: its length, step, start and the mode's settings.

    Raises
    ------
    ConfigError, ModelError, SimulationError
        The first problem, named.
    """
    spec, sig = s.spec, s.signature
    check_combination(spec, opts)
    sim = s.cfg.simulation
    T = opts.T if opts.T is not None else float(sim.get("T", 10.0))
    h = opts.h if opts.h is not None else float(sim.get("h", 1e-3))
    N = steps_of(T, h)
    if "lambda_f" in sig.theta:
        check_bandwidth(float(sig.theta.get(s.theta, "lambda_f")[0]), h, "gains")
    need = (N + 1) * (sig.x.size + sig.u.size + sig.y.size) * 8
    if need > _memory_limit():
        raise ConfigError(f"a run of {N + 1} samples needs {need / 2**30:.1f} GiB for its results, "
                          f"more than half of this machine's memory; shorten T or lengthen h")
    x0 = initial_state(s, opts.q0, opts.qd0, opts.p_hat0, h)
    check_trajectory(s, T)
    engine = check_engine(s, opts)
    m, omega = None, None
    if not mode_of(opts.mode).variable_step:
        given = opts.plant_substeps if opts.plant_substeps is not None else sim.get("plant_substeps")
        if engine[0] == "mujoco" and engine[1].get("substeps") is not None:
            given = engine[1]["substeps"]
        m, omega = substeps(s, x0, h, given)
    opt, out, obs = mode_options(s, opts, h, x0, N, m)
    return Plan(T, h, N, x0, opt, out, engine, obs, m, omega)


def check_engine(s: Prepared, opts: SimOptions) -> tuple[str, dict]:
    """(engine, options) of a run, checked: MuJoCo closes the loop as the deployed mode does,
    on a URDF plant or the plant file's MJCF, with valid options."""
    eng, eng_opts = resolve_engine(s.cfg, opts.engine, opts.engine_options)
    if eng != "mujoco":
        if opts.engine_options:
            raise ConfigError("engine_options belong to engine='mujoco' (neither the run nor "
                              f"{s.cfg.where} [engine] names it)")
        return eng, eng_opts
    if not mode_of(opts.mode).deployed:
        raise ConfigError(f"{s.cfg.where} [engine] name = 'mujoco' closes the loop as the deployed "
                          f"mode does: run it with mode='deployed' (the run's mode is {opts.mode!r})")
    if not (s.cfg.is_urdf or s.cfg.engine.get("mjcf")):
        raise ConfigError(f"{s.cfg.where}: engine 'mujoco' needs a URDF plant or an MJCF file of the "
                          "plant's own ([engine] mjcf = \"file.xml\")")
    parse_options(eng_opts, s.lib.meta["links"])
    return eng, eng_opts


def run(s: Prepared, opts: SimOptions = SimOptions(), check: bool = True) -> Run:
    """Simulate a prepared spec.

    Parameters
    ----------
    s : Prepared
        From `prepare`.
    opts : SimOptions
        How to run (length, step, mode, start, sensors, engine).
    check : bool
        Warn first (`StepSizeWarning`) when the step, or in the deployed mode the
        controller's update of its own states, is likely to make the loop grow.

    Returns
    -------
    Run
        As `simulate` returns it.
    """
    spec, sig, meta = s.spec, s.signature, s.lib.meta
    p = preflight(s, opts)
    h, N, x0, opt, out = p.h, p.N, p.x0, p.opt, p.out
    mode = mode_of(opts.mode)
    if check and not mode.variable_step:
        warn_step(s, x0, opts, h, p.T, substeps=p.substeps)
    nx, nu, ny = sig.x.size, sig.u.size, sig.y.size
    X, U, Y = np.empty((N + 1, nx)), np.empty((N + 1, nu)), np.empty((N + 1, ny))
    eng, eng_opts = p.engine                      # checked once, in preflight
    t0 = time.perf_counter()
    with (attached(s, eng_opts, h, x0, p.substeps) if eng == "mujoco" else nullcontext()):
        info = s.lib.run(s.variant, opts.mode, N, h, x0, np.zeros(sig.z.size), s.theta, X, U, Y,
                         opts.bound, opts.input_bound, opt, out)
    wall = time.perf_counter() - t0
    rows = int(info[0])
    result = Run(spec.plant, spec.algorithm, spec.adaptive, opts.mode, h, np.arange(rows) * h,
                 X[:rows], U[:rows], Y[:rows], sig, s.p_true, s.p_model, wall, meta, s.params,
                 s.plant_params, s.gains, s.saturation, str(s.lib.dir), s.name, s.theta,
                 engine={"name": eng, **({"options": eng_opts} if eng != "model" else {})},
                 plant_file=str(Path(s.cfg.path).resolve()) if s.cfg.path else "",
                 adaptation=s.variant.capabilities.get("adaptation"))
    result.substeps, result.fastest_mode = p.substeps, p.fastest_mode
    if p.observer is not None:
        ring, no, algebraic = p.observer
        rec = out[ring:ring + 2 * (N + 1) * no].reshape(2, N + 1, no)
        result.observer = {"x_hat": rec[0, :rows].copy(), "P_diag": rec[1, :rows].copy(),
                           "algebraic": int(algebraic), "measured": list(opts.sensors["measured"])}
    if mode.variable_step:
        acc = int(out[0])
        result.steps = out[5:5 + min(acc, out.size - 5)].copy()
        result.stats = {"accepted": acc, "rejected": int(out[1]), "evaluations": int(out[2]),
                        "h_min": float(out[3]) if acc else math.nan,
                        "h_max": float(out[4]) if acc else math.nan}
    status = s.lib.status[int(info[1])]
    if status != "ok":
        raise_stop(s, opts, result, status, int(info[2]), rows, N, X, Y)
    return result


class StepSizeWarning(UserWarning):
    """A fixed step h beyond the integrator's stability for the closed loop's fastest mode."""


def warn_step(s: Prepared, x0, opts: SimOptions, h: float, T: float, stacklevel: int = 3,
              substeps: int | None = None):
    """Warn (the run still goes ahead) when the step h makes the closed loop of the run's mode
    (the deployed one with its estimates advanced by its update), linearized at its start, unstable
    (`runtime.simulation.stability`): what grows, the gain to lower and the largest safe h; in the
    deployed mode, also when its pilot run does much worse than the sampled one's."""
    import warnings
    from .stability import diagnose
    msg = diagnose(s, x0, h, opts.mode, T=T, update=opts.update, substeps=substeps)
    if msg is None and mode_of(opts.mode).deployed:
        msg = deployed_gap(s, opts, h, T)
    if msg is not None:
        warnings.warn(msg, StepSizeWarning, stacklevel=stacklevel)


PILOT_T = 2.0          # [s] the pilot runs of the deployed check
GAP = 3.0              # the deployed pilot's peak link error beyond GAP times the sampled one's


def _pilot_peak(s: Prepared, opts: SimOptions, mode: str, T: float) -> float:
    """Peak |link error| of a quiet run of ``mode`` over T (inf if it stops)."""
    from dataclasses import replace
    update = opts.update if mode_of(mode).deployed else None
    try:
        r = run(s, replace(opts, T=T, mode=mode, sensors=None, update=update, engine="model",
                           engine_options=None), check=False)
    except SimulationError:
        return math.inf
    e = np.abs(r.link_error)
    return float(e.max()) if np.all(np.isfinite(e)) else math.inf


def deployed_gap(s: Prepared, opts: SimOptions, h: float, T: float) -> str | None:
    """The deployed loop (the controller's own states advanced by its update at the samples) against
    the sampled one (RK4 over them) in pilot runs over min(T, PILOT_T) at h, noise-free: None if
    the deployed one tracks within GAP times the sampled one's peak error; else a sentence with
    both peaks and the estimate's Gamma whose lowering closes the gap (its largest such value,
    by bisection on the pilots)."""
    from dataclasses import replace
    Tp = min(T, PILOT_T)
    Tp = max(h, round(Tp / h) * h)
    opts = replace(opts, h=h)
    sam, dep = _pilot_peak(s, opts, "sampled", Tp), _pilot_peak(s, opts, "deployed", Tp)
    if not (dep > GAP * sam) or not math.isfinite(sam):
        return None
    fixes = []
    b = s.signature.theta.blocks.get("Gamma")
    for i, name in enumerate(b.names if b is not None else []):
        k = b.offset + i

        def closes(v):
            th = np.array(s.theta, float)
            th[k] = v
            t = replace(s, theta=th)
            return _pilot_peak(t, opts, "deployed", Tp) <= GAP * _pilot_peak(t, opts, "sampled", Tp)
        g = float(s.theta[k])
        if g > 0 and closes(g / 10):
            lo, hi = g / 10, g
            while hi / lo > 1.1:
                mid = math.sqrt(lo * hi)
                lo, hi = (mid, hi) if closes(mid) else (lo, mid)
            fixes.append((lo / g, f"Gamma[{name}] from {g:.4g} to {lo:.3g}"))
    fixes.sort(reverse=True)
    fix = (f"lowering {fixes[0][1]} closes the gap" + (f" (or {', '.join(f for _, f in fixes[1:3])})"
                                                      if len(fixes) > 1 else "")
           if fixes else "no single Gamma lowered tenfold closes it (try a smaller h)")
    ab2 = opts.update == "ab2"
    if not ab2 and _pilot_peak(s, replace(opts, update="ab2"), "deployed", Tp) <= GAP * sam:
        fix += "; or keep the gains and update by Adams-Bashforth 2 (update='ab2', --update ab2)"
    what = "stops" if math.isinf(dep) else f"peaks at {dep:.3g}"
    rule = "Adams-Bashforth 2" if ab2 else "Euler"
    return (f"{s.spec.plant} {s.name} (deployed): at h = {h:g} s the deployed controller, which "
            f"advances its estimates by {rule} steps, does much worse than the sampled loop in a "
            f"pilot run over {Tp:g} s (its link error {what} against {sam:.3g}); {fix}")
