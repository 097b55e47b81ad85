"""How many RK4 substeps the plant takes per sample h: from its fastest linearized mode.

The plant of a fixed-step run (the model's, in the sampled, continuous and deployed modes, and
MuJoCo's by default) advances each sample h in m RK4 substeps of h / m, the controller's input
held over the sample (the controller itself is still evaluated once per sample; the continuous
mode's in every stage of every substep). m is the smallest whole number with

    (h / m) |lambda|_max <= RULE = 0.2,

lambda the eigenvalues of the plant's own Jacobian d(qd, qdd) / d(q, qd) at the run's start under
its first (held) input: the springs against the link and rotor inertias, the viscous friction
and the smoothed Coulomb friction's slope f_c / v_s at rest. RK4 on an undamped oscillation at
h omega = 0.2 keeps its amplitude to 1 - 4.4e-7 per step (|R(0.2 i)|) and its phase to 2.7e-7
rad; at 1.43 (a spring of period 4.4 ms sampled at 1 ms, one step) it damps it by 4.5 % per step
and hides what the loop does to it. `plant_substeps` (a run's or ``[simulation] plant_substeps``)
overrides the rule. The variable-step mode controls its own step and takes none.
"""
from __future__ import annotations

import math

import numpy as np

from codegen.limits import MAX_SUBSTEPS, check_substeps
from codegen.plant.config import ConfigError

RULE = 0.2          # h_sub |lambda|_max, the largest the automatic substeps allow


def fastest_mode(s, x0, h: float) -> float:
    """|lambda|_max [1/s] of the true plant linearized at state ``x0`` (the prepared run ``s``'s
    layout), its input the controller's first one (clipped), by central differences of the
    library's closed-loop right-hand side over the plant's own states (q, qd)."""
    lib, v = s.lib, s.name
    nq = len(lib.meta["coordinates"])
    ctrl, nz = lib.function(f"ctrl_{v}"), s.signature.z.size
    x0 = np.asarray(x0, float)
    u = np.array(ctrl(0.0, x0, np.zeros(nz), s.theta, h)[0]).ravel()
    umax = np.asarray(s.theta, float)[len(s.theta) - u.size:]
    u = np.clip(u, -umax, umax)
    n = 2 * nq
    d = 1e-6 * np.maximum(1.0, np.abs(x0[:n]))
    X = np.tile(x0[:, None], (1, 2 * n))
    X[np.arange(n), np.arange(n)] += d
    X[np.arange(n), n + np.arange(n)] -= d
    F = np.array(lib.mapped(f"dyn_{v}", 2 * n)(0.0, X, np.tile(u[:, None], (1, 2 * n)), s.theta))[:n]
    with np.errstate(invalid="ignore", over="ignore"):
        J = (F[:, :n] - F[:, n:]) / (2 * d)
    if not np.all(np.isfinite(J)):       # (the run itself reports why, e.g. a singular model)
        return math.nan
    return float(np.max(np.abs(np.linalg.eigvals(J))))


def substeps(s, x0, h: float, given=None) -> tuple[int, float]:
    """(m, |lambda|_max) of a fixed-step run at step h [s]: ``given`` (checked) or the rule's (one
    substep, |lambda| NaN, where the start's linearization is not finite)."""
    omega = fastest_mode(s, x0, h)
    if given is not None:
        return check_substeps(given), omega
    if not math.isfinite(omega):
        return 1, omega
    m = max(1, math.ceil(h * omega / RULE - 1e-9))
    if m > MAX_SUBSTEPS:
        raise ConfigError(f"{s.spec.plant}: the plant's fastest mode, |lambda| = {omega:.3g} 1/s, needs "
                          f"{m} RK4 substeps per h = {h:g} s (at most {MAX_SUBSTEPS}): shorten h, or "
                          "give plant_substeps")
    return m, omega
