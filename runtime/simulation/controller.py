"""A compiled controller called from Python (for checks and single evaluations, not loops),
and the initial state x0 of a run (docs/conventions.md)."""
from __future__ import annotations

import numpy as np

from codegen.plant.config import ConfigError, vector

from .prepare import Prepared, prepare, start_values
from .spec import RunSpec


def _real_vector(a, n, what):
    a = np.asarray(a)
    if a.dtype.kind == "c":
        raise ConfigError(f"{what}: complex values are not accepted")
    if a.dtype.kind not in "fiu" or a.size != n:
        raise ConfigError(f"{what} has {a.size} entries of {a.dtype}, expected {n} real numbers")
    return np.ascontiguousarray(a, dtype=float).ravel()


class Controller:
    """A compiled controller (from `load_controller`); ``evaluate`` calls it once, for
    checks, not for loops.

    Attributes
    ----------
    signature : Signature
        Its named blocks.
    state_names, y_names : list of str
        The names of x's and y's elements.
    """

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
        """The memory z of a run's first sample: zeros, shape (nz,)."""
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
                    trajectory=None, config_dir=None, estimate=None, measurement="plant",
                    remedies=False) -> Controller:
    """A compiled controller of a plant, generating its library if needed.

    Parameters
    ----------
    plant : str
        A plant name or the path of a plant file.
    algorithm : {"exact", "approximated"}
        The ACTCRC's algorithm (a rigid plant: Slotine and Li's law with "exact").
    adaptive : bool
        The adaptive law (True) or the fixed CTCRC (False).
    params, gains, plant_params, trajectory, estimate, measurement
        As in `RunSpec`.
    config_dir : path, optional
        Where plant names are looked up.
    remedies : bool
        The variant generated with the remedies (projection, freezing, low-pass), as
        ``actcrc export`` writes it.

    Returns
    -------
    Controller
        ``evaluate(t, x, z)`` calls it once; ``initial_state()`` gives x0; ``signature`` its
        named blocks.
    """
    return Controller(prepare(RunSpec(plant, algorithm, adaptive, params, plant_params, gains,
                                      trajectory, None, estimate, None, measurement, config_dir,
                                      remedies=remedies)))


def _prediction_start(sig, theta) -> dict:
    """The composite law's filters start at zero; least squares' gain at P(0) = diag(Gamma)."""
    out = {b: np.zeros(sig.x[b].size) for b in ("W_f", "tau_f") if b in sig.x}
    if "P" in sig.x:
        Gamma = np.ravel(sig.theta.get(theta, "Gamma"))
        n = len(Gamma)
        out["P"] = [Gamma[i] if i == j else 0.0 for i in range(n) for j in range(i, n)]
    return out


def initial_state(s: Prepared, q0=None, qd0=None, p_hat0=None, h=1e-3) -> np.ndarray:
    """x0 of a run (docs/conventions.md).

    Parameters
    ----------
    s : Prepared or Controller
        What the state is of.
    q0, qd0 : array_like, optional
        The plant's start [rad or m, and per s] (default at rest at zero, or on the path).
    p_hat0 : array_like, optional
        The estimates' start (default the plant file's ``[estimate.start]``).
    h : float
        The step [s] (an integrated q_mr starts on the law's elastic-link rows).

    Returns
    -------
    numpy.ndarray
        Shape (nx,), in the layout of ``s.signature.x``: q, qd, p_hat, q_lr (q_lr(0) = q_l(0)).
    """
    s = getattr(s, "setup", s)
    meta, sig = s.lib.meta, s.signature
    coords = meta["coordinates"]
    n = len(coords)
    if q0 is None and getattr(s, "reference", None) is not None:      # the path's start at rest
        from ..paths.reference import rest_pose
        q0 = rest_pose(s.lib, s.plant_params, s.reference)
    if q0 is None:                     # the plant file's start pose; a motor follows its link
        pose = dict(getattr(s.cfg, "q0", {}) or {})
        for link, motor in meta["transmissions"]:
            pose.setdefault(motor, pose.get(link, 0.0))
        q0 = [pose.get(c, 0.0) for c in coords]
    q0 = np.array(vector(q0, n, "q0"))
    qd0 = np.zeros(n) if qd0 is None else np.array(vector(qd0, n, "qd0"))
    at = dict(zip(coords, q0))
    blocks = {"q": q0, "qd": qd0, "q_lr": [at[c] for c in meta["links"]]}
    if "p_hat" in sig.x:
        if p_hat0 is None:
            start = start_values(s.cfg, s.params)
            p_hat0 = np.array(s.lib.function("to_p")([start[p] for p in meta["parameters"]])).ravel()
            fr_names = [n[:-len("_hat")] for n in sig.x["fr_hat"].names] if "fr_hat" in sig.x else []
            named = {k: v for k, v in s.cfg.estimate_start.items() if k not in meta["parameters"] and k not in fr_names}
            bad = sorted(set(named) - set(meta["p"]))
            if bad:
                raise ConfigError(f"{s.cfg.where} [estimate] start: {bad} neither parameters nor estimates "
                                  f"of this plant; its estimates: {list(meta['p'])}")
            for k, v in named.items():          # an estimate started by its own name (a base parameter)
                p_hat0[list(meta["p"]).index(k)] = float(v)
        blocks["p_hat"] = vector(np.ravel(p_hat0), sig.x["p_hat"].size, "p_hat0")
        n_p = sig.x["p_hat"].size
        lo, hi = ((sig.theta.get(s.theta, "p_min"), sig.theta.get(s.theta, "p_max")) if "p_min" in sig.theta
                  else ([-np.inf] * n_p, [np.inf] * n_p))
        out = [n for n, p, a, b in zip(meta["p"], blocks["p_hat"], lo, hi) if not a <= p <= b]
        if out:
            raise ConfigError(f"p_hat0: the estimates of {out} start outside their projection box")
    elif p_hat0 is not None:
        raise ConfigError("p_hat0 is given, but the run is not adaptive")
    if "q_mr" in sig.x:
        blocks["q_mr"] = [at[c] for c in meta["motors"]]
    blocks.update(_prediction_start(sig, s.theta))
    if "fr_hat" in sig.x:               # the friction estimates: [estimate] start by name, else zero
        start = s.cfg.estimate_start
        blocks["fr_hat"] = [float(start.get(n[:-len("_hat")], 0.0)) for n in sig.x["fr_hat"].names]
    x0 = sig.x.pack(blocks)
    if "q_mr" in sig.x:
        y0 = Controller(s).evaluate(0.0, x0, h=h)["q_mr_alg"]
        x0[sig.x["q_mr"].slice] = y0
    return x0
