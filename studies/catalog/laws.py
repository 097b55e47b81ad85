"""Issue 27's study: the adaptive laws on the same robots. Every law (gradient, sigma- and
e-modification, desired compensation, composite adaptation, least squares with bounded-gain
forgetting), the exact and the approximated algorithm, on the thesis's case 3.5, on 2.2's input
that is not persistently exciting and on the elastic Panda's unknown payload; each run is the
deployed controller (the exported C), with exact measurements and with noisy ones. Measured: when
the estimates settle within 1 % of their true values, tracking error, motor torque, operations
and time per step, and how far the noise moves the estimates."""
from __future__ import annotations

import math

import numpy as np

from codegen.errors import ConfigError, SimulationError
from codegen.plant.config import LAW_GAINS, load

from runtime import simulate

from .base import Outcome, _fig_path, _save, figure_legend, title

LAWS = tuple(LAW_GAINS)
ALGS = ("exact", "approximated")


def settle_time(t, p_hat, p, tol=0.01) -> tuple[float, float]:
    """(each, norm): the first time from which every estimate stays within ``tol`` of its true
    value (a true value of 0: within ``tol`` |p|), and from which |p_hat - p| <= tol |p|; inf: not
    within the run."""
    scale = np.maximum(np.abs(p), tol * np.linalg.norm(p))
    each = (np.abs(p_hat - p) / scale).max(axis=1) > tol
    norm = np.linalg.norm(p_hat - p, axis=1) > tol * np.linalg.norm(p)

    def first(bad):
        idx = np.flatnonzero(bad)
        if not len(idx):
            return 0.0
        return math.inf if idx[-1] == len(t) - 1 else float(t[idx[-1] + 1])
    return first(each), first(norm)


def _sensors(o: dict, alg: str, h: float) -> dict:
    """The deployed mode's noise: positions, velocities and (the exact algorithm's sensors) link
    accelerations, and jerks as a difference of two readings (sqrt(2) sigma / h)."""
    noise = {"q": float(o["position_noise"]), "qd": float(o["velocity_noise"])}
    if alg == "exact":
        noise.update(qdd=float(o["accel_noise"]), q3=math.sqrt(2) * float(o["accel_noise"]) / h)
    return {"seed": int(o["seed"]), "noise": noise}


def _one(case: dict, law: str, alg: str, o: dict, T: float, noisy: bool) -> dict:
    """One run's curves and numbers, or why it was refused or stopped."""
    h = 1e-3
    kw = dict(T=T, h=h, adaptation=law, mode="deployed",
              **{k: case[k] for k in ("q0", "trajectory") if k in case})
    if noisy:
        kw["sensors"] = _sensors(o, alg, h)
    try:
        r = simulate(case["plant"], alg, True, **kw)
    except ConfigError as e:
        return {"status": "refused", "why": str(e).split(": ", 1)[-1]}
    except SimulationError as e:
        return {"status": "stopped", "stopped_at": float(e.result.t[-1]) if len(e.result.t) else 0.0}
    e = np.linalg.norm(r.link_error, axis=1)
    drives = load(case["plant"]).model["inputs"]          # input -> the coordinate it drives
    um = r.u[:, [i for i, u in enumerate(r.input_names) if drives[u] in r.meta["motors"]]]
    each, norm = settle_time(r.t, r.p_hat, r.p_true)
    ops = r.meta["variants"][r.variant]["n_instructions"].get(f"ctrl_{r.variant}", 0)
    return {"status": "ok", "t": r.t, "p_hat": r.p_hat, "p_true": r.p_true,
            "p_error": np.linalg.norm(r.p_hat - r.p_true, axis=1) / np.linalg.norm(r.p_true),
            "settle_each": each, "settle_norm": norm, "e_rms": float(np.sqrt(np.mean(e ** 2))),
            "p_error_T": float(np.linalg.norm(r.p_hat[-1] - r.p_true) / np.linalg.norm(r.p_true)),
            "e_peak": float(e.max()), "u_peak": float(np.abs(um).max()), "u_rms": float(np.sqrt(np.mean(um ** 2))),
            "ops": int(ops), "us_per_step": 1e6 * r.wall_time / len(r.t)}


def law_study(exp, out, T=None):
    """Every case, law and algorithm, ideal and noisy: numbers, table rows and the figure."""
    o = exp.options
    runs, v = {}, {"laws": list(LAWS)}
    for case in o["cases"]:
        Tc = float(T or case["T"])
        for law in LAWS:
            for alg in ALGS:
                for noisy in (False, True):
                    c = runs[(case["name"], law, alg, noisy)] = _one(case, law, alg, o, Tc, noisy)
                    v[f"{case['name']}|{law}|{alg}|{'noisy' if noisy else 'ideal'}"] = {
                        k: c[k] for k in ("status", "why", "stopped_at", "settle_each", "settle_norm", "e_rms",
                                          "e_peak", "u_peak", "u_rms", "ops", "us_per_step", "p_error_T") if k in c}
                clean, noise = runs[(case["name"], law, alg, False)], runs[(case["name"], law, alg, True)]
                if clean["status"] == noise["status"] == "ok":
                    v[f"{case['name']}|{law}|{alg}|noisy"]["noise_shift"] = float(
                        np.max(np.abs(noise["p_hat"] - clean["p_hat"]).max(axis=1)) / np.linalg.norm(clean["p_true"]))
    rows = [_row(case, law, alg, v) for case in o["cases"] for law in LAWS for alg in ALGS]
    return Outcome(exp, v, rows, "measured", _statement(o, v), _draw(exp, o, runs, _fig_path(out, exp)))


def _fmt_t(t: float) -> str:
    return "not within the run" if math.isinf(t) else f"{t:.2f} s"


def _row(case, law, alg, v):
    what = f"{case['name']}: {law}, {alg}"
    c, n = v[f"{case['name']}|{law}|{alg}|ideal"], v[f"{case['name']}|{law}|{alg}|noisy"]
    if c["status"] == "refused":
        return (what, f"refused: {c['why']}")
    if c["status"] == "stopped":
        return (what, f"stops at t = {c['stopped_at']:.3f} s")
    base = v[f"{case['name']}|gradient|{alg}|ideal"]
    text = (f"within 1 %: each {_fmt_t(c['settle_each'])}, norm {_fmt_t(c['settle_norm'])}; |e| RMS "
            f"{c['e_rms']:.2e}, peak {c['e_peak']:.2e} rad; motor torque peak {c['u_peak']:.3g}, RMS "
            f"{c['u_rms']:.3g}; {c['ops']} ops ({c['ops'] / base['ops']:.2f}x gradient), "
            f"{c['us_per_step']:.2f} us per step")
    if n["status"] == "ok":
        text += (f"; noisy: |e| RMS {n['e_rms']:.2e}, norm within 1 % {_fmt_t(n['settle_norm'])}, "
                 f"max |p_hat - p_hat(exact sensors)| / |p| {n['noise_shift']:.2g}")
    elif n["status"] == "stopped":
        text += f"; noisy: stops at t = {n['stopped_at']:.3f} s"
    return (what, text)


def _statement(o, v):
    parts = []
    for case in o["cases"]:
        name, T = case["name"], float(case["T"])
        bits = []
        for alg in ALGS:
            ok = {law: v[f"{name}|{law}|{alg}|ideal"] for law in LAWS
                  if v[f"{name}|{law}|{alg}|ideal"]["status"] == "ok"}
            within = sorted((c["settle_norm"], law) for law, c in ok.items() if not math.isinf(c["settle_norm"]))
            if within:
                bits.append(f"{alg}: " + ", ".join(f"{law} {t:.2f} s" for t, law in within)
                            + (", the others not within the run" if len(within) < len(ok) else ""))
            else:
                best = min(ok, key=lambda law: ok[law]["p_error_T"])
                bits.append(f"{alg}: none within the run (closest at T: {best}, {100 * ok[best]['p_error_T']:.2g} %)")
        parts.append(f"{name} ({T:g} s), |p_hat - p| <= 1 % |p| from: " + "; ".join(bits))
    return (". ".join(parts) + ". Composite adaptation and least squares need the link accelerations, so "
            "they serve the exact algorithm only, and are refused on a rigid plant.")


def _draw(exp, o, runs, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator
    cases = o["cases"]
    fig, ax = plt.subplots(2, len(cases), figsize=(8, 7.5), sharex="col", squeeze=False,
                           layout="constrained")
    ls = {"exact": "-", "approximated": "--"}
    for col, case in enumerate(cases):
        for row, noisy in enumerate((False, True)):
            a = ax[row, col]
            for k, law in enumerate(LAWS):
                for alg in ALGS:
                    c = runs[(case["name"], law, alg, noisy)]
                    if c["status"] == "ok":
                        # the gradient law wide and below: sigma's small pull often lies on it
                        a.semilogy(c["t"], np.maximum(c["p_error"], 1e-8), color="k" if law == "gradient" else f"C{k}",
                                   ls=ls[alg], lw=2.6 if law == "gradient" else 1.0, label=f"{law}, {alg}",
                                   zorder=1 if law == "gradient" else 2)
            a.axhline(0.01, color="k", lw=0.6, ls=":")
            a.set_title(f"{case['name']}\n" + ("noisy sensors" if noisy else "exact sensors"), fontsize=9)
            if col == 0:
                a.set_ylabel("|p_hat - p| / |p|")
            a.grid(True, which="both", alpha=0.3)
        ax[1, col].set(xlabel="t [s]")
        ax[1, col].xaxis.set_major_locator(MaxNLocator(4, integer=True))
    figure_legend(fig, ax.ravel(), 3)
    title(fig, exp, " (dotted: 1 %)")
    return _save(fig, path)
