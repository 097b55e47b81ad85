"""Issue 32's study: what real arms measure. The deployed adaptive ACTCRC (exact and approximated)
with the full state, the link side only, the motor side only and the link side with the spring
torques, every measured signal noisy; the observer (an extended Kalman filter on the nominal
model, or the algebraic path) gives the controller the rest. Tracking error, estimate error
and the observer's error against time, and what the observer costs per step."""
from __future__ import annotations

import math
import time

import numpy as np

from codegen.errors import ConfigError, SimulationError

from runtime import simulate

from .base import Outcome, _fig_path, _save, figure_legend, title

ALGS = ("exact", "approximated")
FILTER_NAMES = {"tomei": "Tomei's observer", "ekf": "the extended Kalman filter"}


def _noise(o: dict, measured) -> dict:
    """The noise of each measured group: positions, velocities [rad, m; per s], torques [Nm, N]."""
    level = {"q": o["position_noise"], "q_m": o["position_noise"], "qd": o["velocity_noise"],
             "qd_m": o["velocity_noise"], "tau": o["torque_noise"], "taud": o["torque_rate_noise"]}
    return {g: float(level[g]) for g in measured}


def _sensors(o: dict, measured) -> dict:
    """A set's sensors: a list of sensor names, or {measured, filter} (another observer)."""
    if not measured:            # today's: the whole state, q and qd over every coordinate
        return {"seed": int(o["seed"]), "noise": {"q": float(o["position_noise"]), "qd": float(o["velocity_noise"])}}
    filt = measured.get("filter") if isinstance(measured, dict) else None
    names = list(measured["measured"]) if isinstance(measured, dict) else list(measured)
    return {"seed": int(o["seed"]), "measured": names, "noise": _noise(o, names),
            **({"observer": {"filter": filt}} if filt else {})}


def _names(measured) -> list:
    return list(measured["measured"]) if isinstance(measured, dict) else list(measured)


def _run(plant, alg, sensors, T) -> dict:
    """One deployed run's curves and numbers, or why it was refused or stopped."""
    try:
        t0 = time.perf_counter()
        r = simulate(plant, alg, True, T=T, mode="deployed", sensors=sensors)
        wall = time.perf_counter() - t0
    except ConfigError as e:
        return {"status": "refused", "why": str(e).split(": the sensor set ")[-1]}
    except SimulationError as e:
        return {"status": "stopped", "why": str(e), "stopped_at": float(e.result.t[-1]) if len(e.result.t) else 0.0}
    nq = len(r.meta["coordinates"])
    e = np.linalg.norm(r.link_error, axis=1)
    p_err = np.linalg.norm(r.p_hat - r.p_true, axis=1) / max(np.linalg.norm(r.p_true), 1e-300)
    out = {"status": "ok", "t": r.t, "error": e, "p_error": p_err, "wall_per_step": r.wall_time / len(r.t),
           "total_per_step": wall / len(r.t), "final_error": float(np.abs(r.link_error[-len(r.t) // 10:]).max()),
           "p_error_T": float(p_err[-1])}
    if r.observer is not None:
        oe = r.observer_error
        out["obs_error"] = np.linalg.norm(oe[:, :nq], axis=1)
        out["obs_final"] = float(np.abs(oe[-len(r.t) // 10:, :nq]).max())
        out["algebraic"] = r.observer["algebraic"]
    return out


def observer_study(exp, out, T=None):
    """Every plant and algorithm with every sensor set, noisy: curves, table, figure."""
    o = exp.options
    sets = dict(o["sets"])
    curves, rows, v = {}, [], {"sets": list(sets)}
    for arm in o["plants"]:
        P, Tp = arm["plant"], float(T or arm["T"])
        for alg in ALGS:
            for name, measured in sets.items():
                c = curves[(P, alg, name)] = _run(P, alg, _sensors(o, measured), Tp)
                key = f"{P}|{alg}|{name}"
                v[key] = {k: c[k] for k in ("status", "final_error", "p_error_T", "obs_final", "wall_per_step",
                                            "algebraic", "why", "stopped_at") if k in c}
            base = curves[(P, alg, "full")].get("wall_per_step", math.nan)
            for name, measured in sets.items():
                rows.append(_row(P, alg, name, measured, curves[(P, alg, name)], base))
    return Outcome(exp, v, rows, "measured", _statement(o, v, sets), _draw(exp, o, curves, sets, _fig_path(out, exp)))


def _row(P, alg, name, measured, c, base):
    filt = (f", {FILTER_NAMES[measured['filter']]}" if isinstance(measured, dict) and measured.get("filter")
            else "")
    what = f"{P} {alg}, {name} ({', '.join(_names(measured)) if measured else 'q, qd of every coordinate'}{filt})"
    if c["status"] == "refused":
        return (what, f"refused: {c['why']}")
    if c["status"] == "stopped":
        return (what, f"stops at t = {c['stopped_at']:.3f} s")
    obs = (f"; observer |q_hat - q| last 10 % {c['obs_final']:.1e}" + (" (algebraic)" if c.get("algebraic") == 1 else "")
           if "obs_final" in c else "")
    return (what, f"max |e| last 10 % {c['final_error']:.2e} rad; |p_hat - p| / |p| at T {c['p_error_T']:.2g}{obs}; "
                  f"{c['wall_per_step'] * 1e6:.1f} us per step ({c['wall_per_step'] / base:.1f}x the full state's)")


def _statement(o, v, sets):
    parts = []
    for arm in o["plants"]:
        P = arm["plant"]
        for alg in ALGS:
            full = v[f"{P}|{alg}|full"]
            bits = []
            for name in sets:
                if name == "full":
                    continue
                r = v[f"{P}|{alg}|{name}"]
                bits.append(f"{name} refused" if r["status"] == "refused" else
                            f"{name} stops" if r["status"] == "stopped" else
                            f"{name} {r['final_error'] / full['final_error']:.2g}x")
            parts.append(f"{P} {alg}: tracking error against the full state's ({full['final_error']:.1e} rad): "
                         + ", ".join(bits))
    return "; ".join(parts) + ". A sensor set whose linearization is not observable is refused before anything runs."


def _rms(x, w: int):
    """Root mean square over a trailing window of ``w`` samples (shorter at the start)."""
    c = np.cumsum(np.r_[0.0, np.asarray(x) ** 2])
    n = np.arange(1, len(x) + 1)
    lo = np.maximum(n - w, 0)
    return np.sqrt((c[n] - c[lo]) / (n - lo))


def _draw(exp, o, curves, sets, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plants = [a["plant"] for a in o["plants"]]
    fig, ax = plt.subplots(3, len(plants), figsize=(8, 9.5), sharex="col", squeeze=False,
                           layout="constrained")
    ls = {"exact": "-", "approximated": "--"}
    for col, P in enumerate(plants):
        for k, name in enumerate(sets):
            for alg in ALGS:
                c = curves[(P, alg, name)]
                if c["status"] != "ok":
                    continue
                kw = dict(color=f"C{k}", ls=ls[alg], lw=1.0, label=f"{name}, {alg}")
                ax[0, col].semilogy(c["t"], np.maximum(c["error"], 1e-12), **kw)
                ax[1, col].semilogy(c["t"], np.maximum(c["p_error"], 1e-12), **kw)
                if "obs_error" in c:
                    ax[2, col].semilogy(c["t"], np.maximum(_rms(c["obs_error"], 50), 1e-12), **kw)
        refused = [f"{n} ({alg})" for n in sets for alg in ALGS if curves[(P, alg, n)]["status"] == "refused"]
        ax[0, col].set(title=P + (f"\nrefused: {', '.join(refused)}" if refused else ""),
                       ylabel="|q_ld - q_l| [rad]", ylim=(1e-5, None))
        ax[1, col].set(ylabel="|p_hat - p| / |p|")
        ax[2, col].set(ylabel="observer |q_hat - q| [rad]\n(RMS over 50 samples)", xlabel="t [s]")
        for a in ax[:, col]:
            a.grid(True, which="both", alpha=0.3)
    figure_legend(fig, ax[0], 3)           # every line once (a refused set has none on some plants)
    title(fig, exp)
    return _save(fig, path)
