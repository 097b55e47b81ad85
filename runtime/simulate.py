"""The Python API: ``load_controller`` and ``simulate`` over the compiled library.

State layout (docs/conventions.md): x = [q, qd, p_hat (adaptive only), q_lr (, q_mr)], as
the variant's signature names it.
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from codegen.config import ConfigError
from codegen.errors import SimulationError

from .prepare import Prepared, check_trajectory, initial_state, prepare
from .signature import Signature
from codegen.names import step_name

from .spec import RunSpec, SimOptions, check_combination


def _real_vector(a, n, what):
    a = np.asarray(a)
    if a.dtype.kind == "c":
        raise ConfigError(f"{what}: complex values are not accepted")
    if a.dtype.kind not in "fiu" or a.size != n:
        raise ConfigError(f"{what} has {a.size} entries of {a.dtype}, expected {n} real numbers")
    return np.ascontiguousarray(a, dtype=float).ravel()


class Controller:
    """A compiled controller; ``evaluate`` calls it once (for checks, not for loops)."""

    def __init__(self, prepared: Prepared):
        self.setup = prepared
        self.signature = prepared.signature
        self._f = prepared.lib.function(f"ctrl_{prepared.name}")
        self.state_names = self.signature.x.names
        self.y_names = self.signature.y.names

    def initial_state(self, q0=None, qd0=None, p_hat0=None, h=1e-3) -> np.ndarray:
        """x0 of a run (docs/conventions.md): rest at q0 (default 0), the config's estimates."""
        return initial_state(self.setup, q0, qd0, p_hat0, h)

    def initial_memory(self):
        return np.zeros(self.signature.z.size)

    def evaluate(self, t, x, z=None, h=1e-3) -> dict:
        """Controller output at time t [s], state x (the signature's x), memory z.

        Returns ``u``, ``y``, ``z_next`` and every block of y by name: ``q_mr``, ``qd_mr``,
        ``qdd_mr`` (elastic plants), ``p_hat_dot`` (adaptive), ``q_ld``, ``qd_ld``, ...
        """
        sig = self.signature
        x = _real_vector(x, sig.x.size, f"state x {sig.x.names}")
        z = self.initial_memory() if z is None else _real_vector(z, sig.z.size, f"memory z {sig.z.names}")
        for what, v in (("t", t), ("h", h)):
            if np.iscomplexobj(v):
                raise ConfigError(f"{what}: complex values are not accepted")
        u, y, zn = self._f(float(t), x, z, self.setup.theta, float(h))
        y = np.array(y).ravel()
        out = {"u": np.array(u).ravel(), "z_next": np.array(zn).ravel(), "y": y}
        out.update(sig.y.unpack(y))
        return out


def load_controller(plant, algorithm, adaptive, params=None, gains=None, plant_params=None,
                    trajectory=None, config_dir=None, estimate=None, measurement="plant") -> Controller:
    """Load (generating if needed) a compiled controller of ``plant`` (see :class:`RunSpec`)."""
    return Controller(prepare(RunSpec(plant, algorithm, adaptive, params, plant_params, gains,
                                      trajectory, None, estimate, None, measurement, config_dir)))


@dataclass
class Run:
    """A simulated run: arrays with one row per sample t_n = n h."""
    plant: str
    algorithm: str
    adaptive: bool
    mode: str
    h: float
    t: np.ndarray              # (N+1,) [s]
    x: np.ndarray              # (N+1, nx) states, signature.x
    u: np.ndarray              # (N+1, nu) inputs held over [t_n, t_n+1)
    y: np.ndarray              # (N+1, ny) controller outputs, signature.y
    signature: Signature
    p_true: np.ndarray
    p_model: np.ndarray
    wall_time: float
    meta: dict = field(repr=False, default_factory=dict)
    params: dict = field(default_factory=dict)          # the controller model's
    plant_params: dict = field(default_factory=dict)    # the true plant's
    gains: dict = field(default_factory=dict)
    saturation: dict = field(default_factory=dict)
    lib_dir: str = ""
    variant: str = ""
    theta: np.ndarray = field(default=None, repr=False)
    steps: np.ndarray | None = field(default=None, repr=False)   # variable mode: accepted steps [s]
    stats: dict = field(default_factory=dict)                     # variable mode: step counts

    def excitation(self, rel: float = 1e-6) -> dict:
        """How well the run excited the estimates: M = sum_n W_r^T W_r h over its samples
        (the regressor along the run). Returns M, its eigenvalues (ascending), condition
        number, and ``unexcited``: eigen-directions (as {estimate: weight}) whose eigenvalue is
        below ``rel`` times the largest, i.e. combinations of parameters the run cannot learn."""
        from .library import _load
        if not self.adaptive:
            raise ConfigError("excitation() is for adaptive runs (they have estimates)")
        lib = _load(self.lib_dir, self.meta["fingerprint"])
        n, r = len(self.t), len(self.meta["p"])
        f = lib.mapped(f"wtw_{self.variant}", n)
        z = np.zeros((self.signature.z.size, n))
        WtW = np.array(f(self.t.reshape(1, -1), self.x.T, z, self.theta, self.h)).reshape(r, n, r)
        M = WtW.sum(axis=1) * self.h
        ev, vec = np.linalg.eigh(0.5 * (M + M.T))
        top = max(float(ev[-1]), 1e-300)
        names = self.meta["p"]
        weak = [{nm: round(float(w), 4) for nm, w in zip(names, vec[:, k]) if abs(w) > 1e-3}
                for k in range(r) if ev[k] < rel * top]
        return {"M": M, "eigenvalues": ev, "condition": top / max(float(ev[0]), 1e-300),
                "unexcited": weak}

    @property
    def metadata(self) -> dict:
        """What says what the run was (plant, variant, mode, h, T, every number), as saved."""
        from .results import metadata
        return metadata(self)

    @property
    def T(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    def plot(self, path=None):
        """The run's figure (matplotlib): see :func:`runtime.plot.plot_run`."""
        from .plot import plot_run
        return plot_run(self, path)

    def save(self, path, csv=False):
        """Write the run as a self-describing compressed NPZ (and a CSV beside it)."""
        from .results import save_run
        return save_run(self, path, csv=csv)

    @property
    def state_names(self):
        return self.signature.x.names

    @property
    def y_names(self):
        return self.signature.y.names

    @property
    def input_names(self):
        return self.signature.u.names

    @property
    def q_d(self):
        """(N+1, n_links) desired link positions."""
        return self.signature.y.get(self.y, "q_ld")

    @property
    def qd_d(self):
        """(N+1, n_links) desired link velocities."""
        return self.signature.y.get(self.y, "qd_ld")

    def __getitem__(self, name):
        """A signal by name: a state, an input, a y entry or ``e_<link>`` (desired - actual)."""
        sig = self.signature
        for layout, arr in ((sig.x, self.x), (sig.u, self.u), (sig.y, self.y)):
            if name in layout.names:
                return arr[:, layout.index(name)]
        links = self.meta["links"]
        if name.startswith("e_") and name[2:] in links:
            i = links.index(name[2:])
            return self.q_d[:, i] - self.x[:, sig.x.index(name[2:])]
        raise KeyError(name)

    @property
    def p_hat(self):
        """(N+1, r) estimates (the model's values, held, in a non-adaptive run)."""
        p = self.signature.x.get(self.x, "p_hat")
        return p if p is not None else np.tile(self.p_model, (len(self.t), 1))

    @property
    def link_error(self):
        """(N+1, n_links) q_ld - q_l."""
        q = self.signature.x.get(self.x, "q")
        idx = [self.meta["coordinates"].index(c) for c in self.meta["links"]]
        return self.q_d - q[:, idx]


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
             sensors=None, projection=None, freeze=False, lowpass=None, differences=None) -> Run:
    """Simulate the closed loop over [0, T] s with fixed step h [s], all in compiled code.

    ``mode="sampled"``: controller once per step, input held; ``"continuous"``: the
    controller in every RK4 stage (exact algorithm only); ``"deployed"``: the exported C
    controller (its own states advanced by Euler at the samples) against the plant, its
    measurements degraded by ``sensors`` (:mod:`runtime.sensors`); ``"variable"``: the
    Dormand-Prince 5(4) pair at ``rtol``, ``atol`` (``max_step``), the controller in every
    stage, output on the grid of step h (the accepted steps in ``.steps``, counts in
    ``.stats``); the approximated algorithm's differences there ``differences="held"``
    (default) or ``"stage"`` (:class:`SimOptions`). ``p_hat0`` defaults to the config's ``[estimate.start]`` (m_e1_hat = 0).
    Other arguments: :class:`RunSpec`.
    A state that becomes non-finite or exceeds ``bound`` (an input: ``input_bound``)
    raises :class:`SimulationError` naming time and signal; its ``.result`` is the run up to there.
    """
    spec = RunSpec(plant, algorithm, adaptive, params, plant_params, gains, trajectory, saturation,
                   estimate, plant_variation, measurement, config_dir, projection, freeze, lowpass)
    opts = SimOptions(T, h, mode, q0, qd0, p_hat0, bound, input_bound, rtol=rtol, atol=atol,
                      max_step=max_step, sensors=sensors, differences=differences)
    check_combination(spec, opts)
    return run(prepare(spec), opts)


def run(s: Prepared, opts: SimOptions = SimOptions()) -> Run:
    """Simulate a prepared spec with the given options (see :func:`simulate`)."""
    spec, sig, meta = s.spec, s.signature, s.lib.meta
    check_combination(spec, opts)
    sim = s.cfg.get("simulation", {})
    T = opts.T if opts.T is not None else float(sim.get("T", 10.0))
    h = opts.h if opts.h is not None else float(sim.get("h", 1e-3))
    N = steps_of(T, h)
    nx, nu, ny = sig.x.size, sig.u.size, sig.y.size
    need = (N + 1) * (nx + nu + ny) * 8
    if need > _memory_limit():
        raise ConfigError(f"a run of {N + 1} samples needs {need / 2**30:.1f} GiB for its results, "
                          f"more than half of this machine's memory; shorten T or lengthen h")
    x0 = initial_state(s, opts.q0, opts.qd0, opts.p_hat0, h)
    check_trajectory(s, T)
    if opts.mode != "variable":
        _warn_step(s, x0, opts, h)
    opt, out = _mode_options(s, opts, h)
    X, U, Y = np.empty((N + 1, nx)), np.empty((N + 1, nu)), np.empty((N + 1, ny))
    t0 = time.perf_counter()
    info = s.lib.run(s.variant, opts.mode, N, h, x0, np.zeros(sig.z.size), s.theta, X, U, Y,
                     opts.bound, opts.input_bound, opt, out)
    wall = time.perf_counter() - t0
    rows = int(info[0])
    result = Run(spec.plant, spec.algorithm, spec.adaptive, opts.mode, h, np.arange(rows) * h,
                 X[:rows], U[:rows], Y[:rows], sig, s.p_true, s.p_model, wall, meta, s.params,
                 s.plant_params, s.gains, s.saturation, str(s.lib.dir), s.name, s.theta)
    if opts.mode == "variable":
        acc = int(out[0])
        result.steps = out[5:5 + min(acc, out.size - 5)].copy()
        result.stats = {"accepted": acc, "rejected": int(out[1]), "evaluations": int(out[2]),
                        "h_min": float(out[3]) if acc else math.nan,
                        "h_max": float(out[4]) if acc else math.nan}
    status = s.lib.status[int(info[1])]
    if status != "ok":
        _raise_stop(s, opts, result, status, int(info[2]), rows, N, X, Y)
    return result


class StepSizeWarning(UserWarning):
    """A fixed step h beyond the integrator's stability for the closed loop's fastest mode."""


def _warn_step(s: Prepared, x0, opts: SimOptions, h: float):
    """Warn (the run still goes ahead) when the step h makes the sampled closed loop,
    linearized at its start, unstable (:mod:`runtime.stability`); say the largest safe h."""
    import warnings
    from .stability import largest_safe_step, step_too_large
    step = step_name(s.name, "continuous" if opts.mode == "continuous" else "sampled")
    if not step_too_large(s.lib, step, s.theta, x0, h):
        return
    h_safe = largest_safe_step(s.lib, step, s.theta, x0, h)
    warnings.warn(f"{s.spec.plant} {s.name}: the step h = {h:g} s is likely too large for this "
                  f"closed loop (linearized at its start with these gains, one step of h makes it "
                  f"grow where steps of h/10 do not); the largest safe step is about {h_safe:.2g} s",
                  StepSizeWarning, stacklevel=3)


STEP_RECORD = 1 << 20        # accepted step sizes a variable-step run keeps (the first ones)


def _mode_options(s: Prepared, opts: SimOptions, h: float):
    """(opt, out) arrays of the compiled loop of ``opts.mode`` (see Library.run)."""
    if opts.mode == "variable":
        hmax = math.inf if opts.max_step is None else opts.max_step
        per_stage = 1.0 if opts.differences == "stage" else 0.0
        opt = np.array([opts.rtol, opts.atol, hmax, min(h, hmax), float(opts.max_steps), per_stage])
        return opt, np.zeros(5 + min(opts.max_steps, STEP_RECORD))
    if opts.mode == "deployed":
        from .sensors import options
        opt, ring = options(opts.sensors, s.lib.meta, s.spec.algorithm == "exact")
        return opt, np.zeros(ring)
    return None, None


def _raise_stop(s: Prepared, opts, result, status, sig_index, rows, N, X, Y):
    """The SimulationError (or ConfigError) that says why the compiled loop stopped."""
    spec, sig = s.spec, s.signature
    h, where = result.h, f"{spec.plant} {s.name} ({opts.mode})"
    if status in ("step_size", "max_steps"):
        st = result.stats
        cause = ("the approximated algorithm's differences formed in every stage cannot meet a "
                 "tight tolerance (docs/conventions.md, 'The thesis's own integration setting'); "
                 "loosen rtol or hold the differences (differences='held')"
                 if spec.algorithm == "approximated" and opts.differences == "stage" else
                 "a stiff or diverging closed loop?")
        t_acc = float(np.sum(result.steps)) if result.steps is not None else 0.0
        why = (f"its step size fell below the smallest step after t = {t_acc:.6g} s, the last "
               f"accepted step ({cause})" if status == "step_size" else
               f"it needed more than {opts.max_steps} steps before t = {t_acc:.6g} s")
        raise SimulationError(f"{where}: the variable-step integrator stopped: {why}; "
                              f"{st.get('accepted', 0)} steps accepted, {st.get('rejected', 0)} "
                              f"rejected at rtol = {opts.rtol:g}",
                              result)
    if rows <= N:
        des = np.r_[sig.y.get(Y[rows], "q_ld"), sig.y.get(Y[rows], "qd_ld")]
        if not np.all(np.isfinite(des)):
            raise ConfigError(f"the desired trajectory is not defined at t = {rows * h:.6g} s: the "
                              "inverse kinematics leaves its domain (can the arm reach the "
                              "[trajectory] it is given?)")
        check = sig.y.get(Y[rows], "model_check")
        if check is not None and check[2] != 1.0:
            det, scale = check[0], check[1]
            rel = f"det / product of diagonal = {det / scale:.3g}" if scale > 0 else f"det = {det:.3g}"
            p = sig.x.get(X[rows], "p_hat")
            p_hat = p if p is not None else s.p_model
            raise SimulationError(
                f"{where}: at t = {rows * h:.6g} s the estimates p_hat = {np.round(p_hat, 6).tolist()} "
                f"make the model's link inertia matrix singular or indefinite ({rel}); the "
                "model-based accelerations are not computed", result)
    nx = sig.x.size
    what = (sig.x.names[sig_index] if 0 <= sig_index < nx else
            sig.u.names[sig_index - nx] if sig_index >= nx else "?")
    limit = opts.bound if 0 <= sig_index < nx else opts.input_bound
    reason = {"non_finite": "became non-finite", "bound": f"exceeded the bound {limit:g}",
              "eval_error": "could not be evaluated"}[status]
    raise SimulationError(f"{where}: {what} {reason} at t = {rows * h:.6g} s" + _step_hint(s, h),
                          result)


def _step_hint(s: Prepared, h: float) -> str:
    """A sentence if h is longer than a tenth of the plant's fastest elastic period (at rest)."""
    meta = s.lib.meta
    n = len(meta["coordinates"])
    H, _, _, K = (np.array(a) for a in s.lib.function("model")(
        np.zeros(n), np.zeros(n), [s.plant_params[p] for p in meta["parameters"]]))
    try:
        w2 = np.linalg.eigvals(np.linalg.solve(H, K)).real
    except np.linalg.LinAlgError:
        return ""
    if w2.max() <= 0:
        return ""
    period = 2 * np.pi / np.sqrt(w2.max())
    if h > period / 10:
        return (f". The step h = {h:g} s is longer than a tenth of the fastest elastic period "
                f"({period:.3g} s at rest): the step is likely too large")
    return ""
