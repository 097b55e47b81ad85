"""What is measured on a run, in one place: tracking errors, settle time, input peaks and
activity, spring forces, the elastic period. Used by the command line, the studies, the
sweeps, the tuning and the benchmark. Errors are q_ld - q_l of the links [m or rad]."""
from __future__ import annotations

import math

import numpy as np

from codegen.errors import ToolchainError


def last_seconds(run, last: float) -> np.ndarray:
    """Mask of the samples in the run's last ``last`` seconds."""
    return run.t >= run.t[-1] - last


def last_fraction(run, fraction: float = 0.1) -> np.ndarray:
    """Mask of the samples in the last ``fraction`` of the run's length T."""
    return run.t >= (1.0 - fraction) * run.T


def steady_error(run, last: float = 10.0, per_link: bool = False):
    """Max |q_ld - q_l| over the last ``last`` seconds (over all links, or per link)."""
    e = np.abs(run.link_error[last_seconds(run, last)]).max(axis=0)
    return e if per_link else float(e.max())


def final_error(run, fraction: float = 0.1) -> float:
    """Max |q_ld - q_l| over all links in the last ``fraction`` of T (NaN for an empty run)."""
    if run is None or len(run.t) == 0:
        return math.nan
    e = np.abs(run.link_error[last_fraction(run, fraction)])
    return float(np.nanmax(e)) if e.size and not np.all(np.isnan(e)) else math.nan


def path_and_rest_errors(run) -> tuple[float, float]:
    """(max |q_ld - q_l| while the desired path moves, max after it has come to rest): the rest
    is the trailing samples whose desired pose is exactly the last one and whose desired
    velocity is zero (a path holds its end pose after its end); NaN for a part the run does not have (a circle never rests)."""
    if run is None or len(run.t) == 0:
        return math.nan, math.nan
    e = np.abs(run.link_error)
    still = np.all(run.q_d == run.q_d[-1], axis=1) & np.all(run.qd_d == 0.0, axis=1)
    moving = np.flatnonzero(~still)
    end = int(moving[-1]) + 1 if moving.size else 0           # the first sample of the rest
    path = float(np.nanmax(e[:end])) if end else math.nan
    rest = float(np.nanmax(e[end:])) if end < len(run.t) else math.nan
    return path, rest


def rms_error(run, last: float = 10.0) -> float:
    """RMS of q_ld - q_l over the last ``last`` seconds, the worst link."""
    e = run.link_error[last_seconds(run, last)]
    return float(np.sqrt(np.mean(e ** 2, axis=0)).max())


def integral_squared_error(run) -> float:
    """The integral of sum_links e(t)^2 over the run, by the rectangle rule on the samples
    [m^2 s or rad^2 s]."""
    return float(np.sum(run.link_error[:-1] ** 2) * run.h)


def peak_inputs(run) -> np.ndarray:
    """(n_inputs,) max |u| over the run [N or Nm]."""
    return np.nanmax(np.abs(run.u), axis=0)


def activity(run, mask=None) -> np.ndarray:
    """(n_inputs,) RMS of the input's increments u_n+1 - u_n over the samples of ``mask``
    (default the last 10 % of T): how much the input chatters [N or Nm per step]."""
    mask = last_fraction(run) if mask is None else mask
    u = run.u[mask]
    if u.shape[0] < 2:
        return np.full(run.u.shape[1], math.nan)
    return np.array([np.sqrt(np.mean(np.diff(u[:, j]) ** 2)) for j in range(u.shape[1])])


def stays_below(t, signal, thr) -> float:
    """First time after which ``signal`` stays below ``thr`` (inf if it never does)."""
    bad = np.nonzero(signal >= thr)[0]
    if bad.size == 0:
        return 0.0
    return float(t[bad[-1] + 1]) if bad[-1] + 1 < t.size else math.inf


def settle_time(run, thr: float) -> float:
    """First time after which max |q_ld - q_l| stays below ``thr`` (inf if never) [s]."""
    return stays_below(run.t, np.abs(run.link_error).max(axis=1), thr)


def _stiffness(lib, plant_params: dict) -> tuple:
    meta = lib.meta
    n = len(meta["coordinates"])
    H, _, _, K = (np.array(a) for a in lib.function("model")(
        np.zeros(n), np.zeros(n), [plant_params[p] for p in meta["parameters"]]))
    return H, K


def spring_forces(run, lib=None):
    """(N+1, n_transmissions) spring force on each motor, (K_k q)_motor, of the true plant
    [Nm or N]; None for a rigid plant or a loaded run whose library is gone."""
    from .library import run_library
    meta = run.meta
    if not meta.get("transmissions"):
        return None
    if lib is None:
        try:
            lib = run_library(run)
        except (OSError, ToolchainError):
            return None
    if lib is None:
        return None
    _, K = _stiffness(lib, run.plant_params)
    q = run.signature.x.get(run.x, "q")
    rows = [meta["coordinates"].index(m) for _, m in meta["transmissions"]]
    return q @ K[rows].T


def elastic_period(lib, plant_params: dict) -> float:
    """The fastest elastic period of the plant at rest, 2 pi / sqrt(max eig(H^-1 K)) [s]
    (inf for a rigid plant or a singular H)."""
    H, K = _stiffness(lib, plant_params)
    try:
        w2 = np.linalg.eigvals(np.linalg.solve(H, K)).real
    except np.linalg.LinAlgError:
        return math.inf
    return 2 * np.pi / np.sqrt(w2.max()) if w2.max() > 0 else math.inf
