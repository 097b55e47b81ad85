"""Why a compiled loop stopped: the error that names the signal, the time and the likely cause."""
from __future__ import annotations

import numpy as np

from codegen.plant.config import ConfigError
from codegen.errors import SimulationError

from .prepare import Prepared


def raise_stop(s: Prepared, opts, result, status, sig_index, rows, N, X, Y):
    """The SimulationError (or ConfigError) that says why the compiled loop stopped."""
    spec, sig = s.spec, s.signature
    h, where = result.h, f"{spec.plant} {s.name} ({opts.mode})"
    if status in ("step_size", "max_steps"):
        st = result.stats
        cause = ("the approximated algorithm's differences formed in every stage cannot meet a "
                 "tight tolerance (docs/conventions.md, 'The thesis's own integration setting'); "
                 "loosen rtol or hold the differences (differences='held')"
                 if s.variant.capabilities["differences"] and opts.differences == "stage" else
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
        # the desired path at the stop, evaluated afresh (the loop's row there may be unwritten)
        meta = s.lib.meta
        des = np.concatenate([np.array(a).ravel() for a in s.lib.function("desired")(
            rows * h, [s.params[p] for p in meta["parameters"]], s.traj_input())])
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
    from ..compiled.metrics import elastic_period
    period = elastic_period(s.lib, s.plant_params)
    if h > period / 10:
        return (f". The step h = {h:g} s is longer than a tenth of the fastest elastic period "
                f"({period:.3g} s at rest): the step is likely too large")
    return ""
