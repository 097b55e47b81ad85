"""Run files: self-describing compressed NPZ (arrays, names and the run's metadata), CSV.

A saved run holds what a fresh `runtime.Run` holds (its layout, the
library's description, every number), so `load_run` gives back a ``Run`` with the
same fields and methods (``plot()``; ``excitation()`` while its library exists). Reading
one back, checked field by field: `runtime.results.reader`."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from codegen.files import atomic_path
from codegen.plant.config import ConfigError

from ..compiled.signature import Signature


@dataclass
class Run:
    """A simulated run: arrays with one row per sample t_n = n h.

    Attributes
    ----------
    t : numpy.ndarray
        (N + 1,) [s].
    x : numpy.ndarray
        (N + 1, nx) the states in the layout of ``signature.x`` (q, qd, p_hat, q_lr, ...).
    u : numpy.ndarray
        (N + 1, nu) the inputs held over [t_n, t_n+1) [N or Nm].
    y : numpy.ndarray
        (N + 1, ny) the controller's outputs (``signature.y``: q_mr and its derivatives,
        p_hat_dot, the desired path).
    p_true, p_model : numpy.ndarray
        The estimates' true values and the model's.
    signature : Signature
        Every vector's named blocks.

    ``run["name"]`` gives a signal by name (a state, an input, an output or ``e_<link>``);
    ``p_hat``, ``link_error``, ``q_d``, ``qd_d`` are properties; ``plot()``, ``save()`` and
    ``excitation()`` are methods.
    """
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
    engine: dict = field(default_factory=lambda: {"name": "model"})   # the plant's engine and options
    plant_file: str = ""                                          # the plant file it ran (absolute)
    adaptation: str | None = None                                 # the adaptive law (None: fixed)
    # a run whose controller read an observer (issue 32): x_hat, P_diag (rows, 2 nq), measured
    observer: dict | None = field(default=None, repr=False)
    # the plant's RK4 substeps per sample and the fastest linearized mode |lambda|_max [1/s] they
    # were chosen from (runtime.simulation.substeps; None: the variable-step mode)
    substeps: int | None = None
    fastest_mode: float | None = None

    @property
    def observer_error(self) -> np.ndarray:
        """The observer's estimate minus the plant's [q; qd] (rows, 2 nq)."""
        if self.observer is None:
            raise ConfigError("the run read the plant's state: it has no observer")
        nq = len(self.meta["coordinates"])
        return self.observer["x_hat"] - self.x[:, :2 * nq]

    def true_estimates(self) -> np.ndarray:
        """(N+1, r) the estimates' true values at each sample: ``p_true`` in every row, except
        where the plant varies in time (``plant_variation``: a grasp's change of payload, a
        periodic mass), there the true plant's parameters P (1 + a cos(w t)) + change ramp(t)
        mapped to the estimates by the library's ``to_p``."""
        const = np.tile(np.asarray(self.p_true, float), (len(self.t), 1))
        th = self.signature.theta
        if self.theta is None or "vary_amp" not in th or not len(th["vary_amp"].names):
            return const
        get = lambda b: np.asarray(th.get(self.theta, b), float)          # noqa: E731
        amp, w, d, t0, T = (get(b) for b in ("vary_amp", "vary_omega", "vary_change", "vary_at", "vary_over"))
        if not (np.any(amp) or np.any(d)):
            return const
        from ..compiled.library import run_library
        lib = run_library(self)
        if lib is None:
            return const
        names = self.meta["parameters"]
        P = np.tile([float(self.plant_params[n]) for n in names], (len(self.t), 1))
        t = self.t[:, None]
        ramp = np.where(t < t0, 0.0, np.where(t >= t0 + T, 1.0, (t - t0) / np.where(T > 0, T, 1.0)))
        cols = [names.index(n) for n in th["vary_amp"].names]
        P[:, cols] = P[:, cols] * (1 + amp * np.cos(w * t)) + d * ramp
        return np.array(lib.function("to_p").map(len(self.t))(P.T)).T

    def excitation(self, rel: float = 1e-6) -> dict:
        """How well the run excited the estimates: M = sum_n W_r^T W_r h over its samples
        (the regressor along the run). Returns M, its eigenvalues (ascending), condition
        number, and ``unexcited``: eigen-directions (as {estimate: weight}) whose eigenvalue is
        below ``rel`` times the largest, i.e. combinations of parameters the run cannot learn."""
        from ..compiled.library import run_library
        if not self.adaptive:
            raise ConfigError("excitation() is for adaptive runs (they have estimates)")
        lib = run_library(self)
        if lib is None:
            raise ConfigError(f"excitation(): the library of this run (fingerprint "
                              f"{str(self.meta.get('fingerprint'))[:16]}) is not in the generated folder; "
                              f"build it again (actcrc generate {self.plant}, or simulate the run again)")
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
        return metadata(self)

    @property
    def T(self) -> float:
        """The run's length [s] (its last sample's time)."""
        return float(self.t[-1]) if len(self.t) else 0.0

    def plot(self, path=None):
        """The run's figure (matplotlib): see `runtime.results.plot.plot_run`."""
        from .plot import plot_run
        return plot_run(self, path)

    def save(self, path, csv=False):
        """Write the run as a self-describing compressed NPZ (and a CSV beside it)."""
        return save_run(self, path, csv=csv)

    @property
    def state_names(self):
        """Names of the state x's elements, in order."""
        return self.signature.x.names

    @property
    def y_names(self):
        """Names of the outputs y's elements, in order."""
        return self.signature.y.names

    @property
    def input_names(self):
        """Names of the inputs u, in order."""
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


def metadata(run) -> dict:
    """Everything that says what a run was: plant, variant, mode, step, length, every number."""
    return {"plant": run.plant, "algorithm": run.algorithm, "adaptive": run.adaptive,
            "mode": run.mode, "h": run.h, "T": run.T, "params": run.params,
            "plant_params": run.plant_params,
            "gains": {k: list(map(float, v)) for k, v in run.gains.items()},
            "saturation": run.saturation, "p_true": run.p_true.tolist(),
            "estimates": list(run.meta.get("p", [])), "fingerprint": run.meta.get("fingerprint"),
            "wall_time_s": run.wall_time, "step_stats": run.stats, "p_model": run.p_model.tolist(),
            "p_hat0": run.p_hat[0].tolist() if run.adaptive and len(run.t) else None,
            "variant": run.variant,
            "theta": None if run.theta is None else [float(v) for v in run.theta],
            "signature": run.meta["variants"][run.variant]["signature"] if run.variant in
            run.meta.get("variants", {}) else None,
            "library": {k: run.meta[k] for k in LIBRARY_KEYS if k in run.meta}, "engine": run.engine,
            "plant_file": run.plant_file, "adaptation": run.adaptation,
            "substeps": run.substeps,
            "fastest_mode": run.fastest_mode if run.fastest_mode is not None and np.isfinite(run.fastest_mode) else None,
            "observer": None if run.observer is None else {k: run.observer[k] for k in ("algebraic", "measured")}}


# what of the library's meta.json a run needs (layout of links and estimates, names)
LIBRARY_KEYS = ("plant", "coordinates", "links", "motors", "inputs", "parameters", "p", "transmissions",
                 "fingerprint", "trajectory", "varying", "parameterization", "units")


def save_run(run, path, csv=False) -> list[Path]:
    """Write ``path`` (.npz) and, with ``csv``, the same path with .csv; returns the files."""
    path = Path(path)
    with atomic_path(path) as tmp:
        _write_npz(run, tmp)
    out = [path]
    if csv:
        c = path.with_suffix(".csv")
        header = ",".join(["t"] + run.state_names + run.input_names)
        with atomic_path(c) as tmp:
            np.savetxt(tmp, np.column_stack([run.t, run.x, run.u]), delimiter=",", header=header,
                       comments="", fmt="%.17g")
        out.append(c)
    return out


def _write_npz(run, path: Path):
    np.savez_compressed(path, t=run.t, x=run.x, u=run.u, y=run.y,
                        state_names=np.array(run.state_names), input_names=np.array(run.input_names),
                        y_names=np.array(run.y_names), estimate_names=np.array(run.meta.get("p", [])),
                        metadata=np.array(json.dumps(metadata(run), sort_keys=True)),
                        **({"steps": run.steps} if run.steps is not None else {}),
                        **({"observer_x_hat": run.observer["x_hat"], "observer_P_diag": run.observer["P_diag"]}
                           if run.observer is not None else {}))
