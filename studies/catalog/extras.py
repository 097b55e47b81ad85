"""What the thesis does not have: model-based measurements, realistic sensors for the deployed
controller, and the elastic Panda with an unknown payload against the rigid law."""
from __future__ import annotations

import math

import numpy as np

from codegen.errors import SimulationError

from runtime import Run, initial_state, metrics, prepare, simulate

from .base import Outcome, _fig_path, _figure, _rms_error, _save, _verdict, figure_legend, run_all, steady, title


ALGS = (("exact", "exact", None), ("approximated", "approximated", None),
        ("approximated, low-pass", "approximated", "lowpass"))


def _activity(r: Run, last=10.0):
    """RMS of the input's increments u_n+1 - u_n over the last ``last`` seconds, per input."""
    return metrics.activity(r, metrics.last_seconds(r, last))


def sensor_study(exp, out, T=None):
    """Tracking and input activity of both algorithms against encoder resolution and noise."""
    T = T or exp.T
    o = exp.options
    meta_q = prepare(exp.plant, "exact", False).lib.meta["coordinates"]
    travel = float(o["travel_per_turn"])
    h = 1e-3

    def quantum(bits):
        return [travel / 2 ** bits if c == meta_q[0] else 2 * math.pi / 2 ** bits for c in meta_q]
    conditions = [("ideal", None)]
    conditions += [(f"{b} bits", {"quantum": {"q": quantum(b)}}) for b in o["bits"]]
    conditions += [(f"qd noise {s:g}", {"noise": {"qd": s}}) for s in o["qd_noise"]]
    accel = [(f"qdd noise {s:g}", {"noise": {"qdd": s, "q3": math.sqrt(2) * s / h}}) for s in o["accel_noise"]]
    v = {"conditions": [c for c, _ in conditions], "accel_conditions": [c for c, _ in accel]}
    rows = []
    for adaptive in (False, True):
        key = "adaptive" if adaptive else "fixed"
        res = {}
        for name, alg, extra in ALGS:
            reads_accel = prepare(exp.plant, alg, adaptive).variant.capabilities["takes_measurements"]
            cond = conditions + (accel if reads_accel else [])
            res[name] = {}
            for cname, sens in cond:
                kw = dict(T=T, h=h, mode="deployed")
                if sens is not None:
                    kw["sensors"] = {"seed": int(o["seed"]), **sens}
                if extra:
                    kw["lowpass"] = float(o["lowpass_hz"])
                try:
                    r = simulate(exp.plant, alg, adaptive, **kw)
                    res[name][cname] = {"rms_error": _rms_error(r), "activity": _activity(r).tolist()}
                except SimulationError as e:
                    res[name][cname] = {"rms_error": None, "activity": None,
                                        "stopped_at": float(e.result.t[-1]) if len(e.result.t) else 0.0}
        best = {}        # exact against the better approximated one: 10 % better wins
        for cname, _ in conditions:
            e_ex = res["exact"][cname]["rms_error"]
            e_ap = [res[n][cname]["rms_error"] for n in ("approximated", "approximated, low-pass")]
            e_ap = min([e for e in e_ap if e is not None], default=None)
            best[cname] = ("none ran" if e_ex is None and e_ap is None else
                           "exact" if e_ap is None or (e_ex is not None and e_ex * 1.1 < e_ap) else
                           "approximated" if e_ex is None or e_ap * 1.1 < e_ex else "within 10 %")
        ratio = {c: [a / e for a, e in zip(res["approximated"][c]["activity"], res["exact"][c]["activity"])]
                 for c, _ in conditions if res["approximated"][c]["activity"] and res["exact"][c]["activity"]}
        v[key] = {"results": res, "best": best, "activity_ratio": ratio}
        for cname, _ in conditions + accel:
            cells = []
            for n, _, _ in ALGS:
                rr = res[n].get(cname)
                if rr is None:
                    continue
                cells.append(f"{n}: " + ("stopped" if rr["rms_error"] is None else
                             f"{rr['rms_error']:.2e} / " + ", ".join(f"{a:.2g}" for a in rr["activity"])))
            rows.append((f"{key}, {cname}: RMS error [m or rad] / RMS input increment per input "
                         "[N, Nm]", "; ".join(cells)))
    v["inputs"] = ["u_s", "u_e"]
    st = _sensor_statement(v, o)
    return Outcome(exp, v, rows, "measured", st, _draw_sensors(exp, v, o, _fig_path(out, exp)))


def _sensor_statement(v, o) -> str:
    """The measured sentence of the sensor study (winners, input activity, accelerometers)."""
    f, a = v["fixed"], v["adaptive"]

    def wins(d):
        out = {}
        for c, b in d["best"].items():
            out.setdefault(b, []).append(c)
        return "; ".join(f"{b} at {', '.join(cs)}" for b, cs in out.items())

    def act(d):
        rs = [r[1] for c, r in d["activity_ratio"].items() if c != "ideal"]
        return f"{min(rs):.0f} to {max(rs):.0f}"
    ex = f["results"]["exact"]
    st = ("Tracking (RMS error of the worst link, last 10 s; exact against the better "
          "approximated variant, a winner 10 % better), non-adaptive: " + wins(f) + ". Adaptive: " + wins(a) + ". Input activity "
          "decides more clearly: the approximated algorithm's motor torque moves " + act(f)
          + " times more per step than the exact one's under every degraded measurement "
          "(non-adaptive; adaptive " + act(a) + "), since it differentiates the noise twice "
          "(qd_l, then qd_mr); the carriage force is the same for all. ")
    ea = [ex[c]["rms_error"] for c in v["accel_conditions"]]
    st += ("The exact algorithm reads ideal accelerations and jerks in those rows; with noisy "
           "accelerometers (jerk as their difference) its RMS error is "
           + ", ".join("stopped" if e is None else f"{e:.1e}" for e in ea) + " at qdd noise "
           + ", ".join(f"{s:g}" for s in o["accel_noise"]) + " m/s^2 or rad/s^2 (non-adaptive). ")
    ap, lp = f["results"]["approximated"], f["results"]["approximated, low-pass"]
    worst = v["conditions"][-1]
    if ap[worst]["activity"] and lp[worst]["activity"]:
        st += (f"At {worst} the low-pass ({o['lowpass_hz']:g} Hz) cuts the approximated algorithm's "
               f"input activity from {max(ap[worst]['activity']):.2g} to "
               f"{max(lp[worst]['activity']):.2g} (largest input, per step; exact "
               f"{max(ex[worst]['activity']):.2g}), while its phase lag doubles the error with ideal "
               f"sensors ({lp['ideal']['rms_error']:.1e} against {ap['ideal']['rms_error']:.1e}).")
    return st


def _draw_sensors(exp, v, o, path):
    """The figure of the sensor study: tracking and input activity against each degradation."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 3, figsize=(8, 7.5), layout="constrained", sharey="row")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    groups = (("encoder resolution\n[bits per turn]", [c for c in v["conditions"] if c.endswith("bits")],
               o["bits"], False),
              ("velocity noise sigma\n[m/s or rad/s]", [c for c in v["conditions"] if c.startswith("qd")],
               o["qd_noise"], True),
              ("exact: accelerometer noise\nsigma [m/s^2 or rad/s^2]", v["accel_conditions"],
               o["accel_noise"], True))
    for col, (xlabel, conds, xs, logx) in enumerate(groups):
        for i, (n, _, _) in enumerate(ALGS):
            for key, ls, mk in (("fixed", "-", "o"), ("adaptive", "--", "s")):
                res = v[key]["results"][n]
                if conds[0] not in res:
                    continue
                ys = [res[c]["rms_error"] for c in conds]
                acts = [max(res[c]["activity"]) if res[c]["activity"] else None for c in conds]
                lab = f"{n}, {'non-adaptive' if key == 'fixed' else 'adaptive'}"
                for axx, vals in ((ax[0, col], ys), (ax[1, col], acts)):
                    pts = [(x, y) for x, y in zip(xs, vals) if y is not None]
                    if pts:
                        axx.plot(*zip(*pts), ls=ls, marker=mk, color=colors[i], label=lab)
                ideal = res["ideal"]
                if ideal["rms_error"] is not None:
                    ax[0, col].axhline(ideal["rms_error"], color=colors[i], ls=ls, lw=0.6, alpha=0.5)
        for r_, ylabel in ((0, "RMS |e|, last 10 s [m] or [rad]"),
                           (1, "RMS input increment per step,\nlargest input [N] or [Nm]")):
            a_ = ax[r_, col]
            a_.set_yscale("log")
            if logx:
                a_.set_xscale("log")
            a_.set(xlabel=xlabel)
            if col == 0:
                a_.set_ylabel(ylabel)
            a_.grid(True, which="both", alpha=0.3)
        ax[0, col].set_title("tracking\n(thin lines: ideal sensors)", fontsize=9)
        ax[1, col].set_title("input activity", fontsize=9)
    figure_legend(fig, ax.ravel(), 2)
    title(fig, exp)
    return _save(fig, path)


def model_based(exp, out, T=None):
    """Not in the thesis: accelerations and jerks from the model instead of ideal measurements."""
    from codegen.errors import SimulationError
    T = T or exp.T
    ideal = simulate(exp.plant, "exact", True, T=T)
    fixed = simulate(exp.plant, "exact", False, T=T, measurement="model")
    try:
        simulate(exp.plant, "exact", True, T=T, measurement="model")
        diverged_at, msg = math.inf, ""
    except SimulationError as err:
        diverged_at, msg = len(err.result.t) * err.result.h, str(err)
    v = {"ideal_steady": steady(ideal), "fixed_model_steady": steady(fixed),
         "adaptive_model_diverged_at": diverged_at}
    ok = math.isfinite(diverged_at) and v["ideal_steady"] < 1e-4
    rows = [("adaptive, ideal measurements: max |e|, last 10 s", f"{v['ideal_steady']:.2e}"),
            ("non-adaptive, model = plant, model-based: max |e|, last 10 s", f"{v['fixed_model_steady']:.2e}"),
            ("adaptive, model-based: run stopped at t [s]", f"{diverged_at:.3f}")]
    st = ("With the true parameters the model-based measurements equal the ideal ones; from "
          f"m_e1_hat = 0 the adaptive model-based loop diverges at t = {diverged_at:.3f} s ({msg[:80]}...), "
          "while the ideal one converges: qd_mr must be the true derivative of q_mr for the Lyapunov "
          "argument, as docs/conventions.md says.")
    return Outcome(exp, v, rows, _verdict(ok), st, _figure({"ideal": ideal, "model-based, fixed": fixed},
                                                         exp, out))


def _rigid_law_on_elastic(rigid: str, elastic: str, T: float, h: float = 1e-3) -> dict:
    """The rigid arm's adaptive Slotine-Li law (plant ``rigid``) on the elastic arm ``elastic``:
    its torques are the elastic arm's motor inputs, its q, qd the elastic arm's links; sampled
    at h, RK4 with the input held (the thesis's setting). Returns t, link error, the payload
    mass estimate and where the run stopped being finite."""
    import casadi as ca
    el, rg = prepare(elastic, "exact", False), prepare(rigid, "exact", True)
    ctrl, drg = rg.lib.function(f"ctrl_{rg.name}"), rg.lib.function(f"dyn_{rg.name}")
    dela = el.lib.function(f"dyn_{el.name}")
    es, rs = el.signature, rg.signature
    n = es.x["q"].size
    links = [el.lib.meta["coordinates"].index(c) for c in el.lib.meta["links"]]
    own = slice(rs.x["p_hat"].slice.start, rs.x.size)        # p_hat, q_lr: the law's own states
    X = ca.MX.sym("X", 2 * n + (own.stop - own.start))
    t = ca.MX.sym("t")

    def law_state(XX):
        return ca.vertcat(*[XX[i] for i in links], *[XX[n + i] for i in links], XX[2 * n:])
    u = ctrl(t, law_state(X), ca.MX(0, 1), rg.theta, h)[0]

    def f(tt, XX):
        xp = dela(tt, ca.vertcat(XX[:2 * n], ca.MX.zeros(es.x["q_lr"].size)), u, el.theta)[:2 * n]
        return ca.vertcat(xp, drg(tt, law_state(XX), u, rg.theta)[own])
    k1 = f(t, X)
    k2 = f(t + h / 2, X + h / 2 * k1)
    k3 = f(t + h / 2, X + h / 2 * k2)
    k4 = f(t + h, X + h * k3)
    N = int(round(T / h))
    sim = ca.Function("step", [X, t], [X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)]).mapaccum("sim", N, [0], [0])
    x0 = np.concatenate([initial_state(el)[:2 * n], initial_state(rg)[own]])   # both at the start pose
    xs = np.vstack([x0, np.array(sim(x0, np.arange(N) * h)).T])
    tt = np.arange(N + 1) * h
    des = np.array(rg.lib.function("desired").map(N + 1)(tt.reshape(1, -1), [rg.params[k] for k in rg.lib.meta["parameters"]],
                                                           [rg.trajectory[k] for k in rg.lib.meta["trajectory"]])[0]).T
    e = des - xs[:, links]
    bad = ~np.all(np.isfinite(xs), axis=1) | (np.abs(xs).max(axis=1) > 1e6)
    stop = int(np.argmax(bad)) if bad.any() else None
    m_hat = xs[:, 2 * n + rs.x["p_hat"].names.index("payload_m_hat")]
    if stop is not None:
        e[stop:], m_hat = np.nan, np.where(np.arange(N + 1) >= stop, np.nan, m_hat)
    return {"t": tt, "e": e, "m_hat": m_hat, "diverged_at": None if stop is None else float(tt[stop])}


def arm_payload(exp, out, T=None):
    """The elastic arm with an unknown payload: the two ACTCRC algorithms against the rigid
    Slotine-Li law on the same arm; payload mass estimates and tracking errors."""
    T = T or exp.T
    runs = run_all(exp, T)
    sl = _rigid_law_on_elastic(exp.options["rigid"], exp.plant, T)
    true_m = next(iter(runs.values())).p_true[0]
    v, rows = {"true_mass": float(true_m)}, []
    for label, r in runs.items():
        key = r.algorithm
        v[f"steady_{key}"], v[f"m_hat_{key}"] = steady(r, last=min(2.0, T / 2)), float(r.p_hat[-1, 0])
        rows += [(f"{label}: max |q_ld - q_l|, last {min(2.0, T / 2):g} s [rad]", f"{v[f'steady_{key}']:.2e}"),
                 (f"{label}: payload mass estimate at T [kg]", f"{v[f'm_hat_{key}']:.4f}")]
    tail = sl["t"] >= sl["t"][-1] - min(2.0, T / 2)
    v["steady_rigid"] = float(np.nanmax(np.abs(sl["e"][tail]))) if sl["diverged_at"] is None else float("inf")
    v["rigid_diverged_at"] = sl["diverged_at"]
    rows.append(("rigid Slotine-Li law on the elastic arm",
                 f"diverges at t = {sl['diverged_at']:.3f} s" if sl["diverged_at"] is not None else
                 f"max |e| last 2 s {v['steady_rigid']:.2e} rad, m_hat(T) = {sl['m_hat'][-1]:.4f} kg"))
    ok = all(v[f"steady_{a}"] < 1e-2 and abs(v[f"m_hat_{a}"] - true_m) < 0.1 * true_m for a in ("exact", "approximated"))
    st = (f"Both ACTCRC algorithms track (steady errors {v['steady_exact']:.1e} and {v['steady_approximated']:.1e} rad) "
          f"and estimate the {true_m:g} kg payload ({v['m_hat_exact']:.3f} and {v['m_hat_approximated']:.3f} kg); "
          + (f"the rigid law diverges at t = {sl['diverged_at']:.3f} s." if sl["diverged_at"] is not None else
             f"the rigid law keeps an error of {v['steady_rigid']:.1e} rad."))
    return Outcome(exp, v, rows, "measured" if ok else "disagrees", st,
                   _draw_arm(exp, runs, sl, true_m, _fig_path(out, exp)))


def _mass_and_error_axes(runs):
    """A figure of two panels, each run's payload mass estimate above, its largest link error
    below (the arm's figures); returns (fig, axes)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True, constrained_layout=True)
    for (label, r), ls in zip(runs.items(), ("-", "--")):
        ax[0].plot(r.t, r.p_hat[:, 0], ls=ls, label=label)
        ax[1].semilogy(r.t, np.abs(r.link_error).max(axis=1), ls=ls, label=label)
    return fig, ax


def _finish(fig, ax, exp, path, **legend):
    """Grid, legends (``legend``: where) and the experiment's title; the figure saved."""
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=9, **legend)
    title(fig, exp)
    return _save(fig, path)


def _draw_arm(exp, runs, sl, true_m, path):
    fig, ax = _mass_and_error_axes(runs)
    gone = "" if sl["diverged_at"] is None else f" (diverges at t = {sl['diverged_at']:.2f} s)"
    ax[0].plot(sl["t"], sl["m_hat"], color="C2", label="rigid Slotine-Li law" + gone)
    ax[1].semilogy(sl["t"], np.abs(sl["e"]).max(axis=1), color="C2", label="rigid Slotine-Li law" + gone)
    ax[0].axhline(true_m, color="k", ls=":", lw=0.8, label=f"true payload mass ({true_m:g} kg)")
    ax[0].set(ylabel="payload mass estimate [kg]", ylim=(-0.5 * true_m, 2.5 * true_m))
    ax[1].set(ylabel="max over joints |q_ld - q_l| [rad]", xlabel="t [s]", ylim=(1e-6, 10.0))
    if sl["diverged_at"] is not None:
        for a in ax:
            a.axvline(sl["diverged_at"], color="C2", ls=":", lw=0.8)
    return _finish(fig, ax, exp, path, loc="upper right")


def grasp(exp, out, T=None):
    """The elastic arm picks up its payload at t = at (the plant's parameters step; the
    controllers start knowing none): how fast each ACTCRC algorithm re-learns it, and what the
    grasp costs in tracking."""
    T = T or exp.T
    at = float(exp.options["at"])
    runs = run_all(exp, T)
    true_m = float(exp.options["mass"])
    v, rows = {"true_mass": true_m, "at": at}, []
    for label, r in runs.items():
        key, after = r.algorithm, r.t >= at
        m = r.p_hat[:, 0]
        off = np.flatnonzero(after & (np.abs(m - true_m) > 0.05 * true_m))
        settle = float(r.t[off[-1]] - at + r.h) if off.size else 0.0
        v[f"m_hat_{key}"], v[f"settle_{key}"] = float(m[-1]), settle if off.size == 0 or off[-1] < len(m) - 1 else math.inf
        v[f"peak_after_{key}"] = float(np.abs(r.link_error[after]).max())
        v[f"steady_{key}"] = steady(r, last=min(2.0, (T - at) / 2))
        rows += [(f"{label}: payload mass estimate at T [kg]", f"{v[f'm_hat_{key}']:.4f}"),
                 (f"{label}: time after the grasp until within 5 % of {true_m:g} kg [s]",
                  f"{v[f'settle_{key}']:.2f}" if math.isfinite(v[f"settle_{key}"]) else "not within T"),
                 (f"{label}: peak max |q_ld - q_l| after the grasp [rad]", f"{v[f'peak_after_{key}']:.2e}"),
                 (f"{label}: max |q_ld - q_l|, last {min(2.0, (T - at) / 2):g} s [rad]", f"{v[f'steady_{key}']:.2e}")]
    st = (f"After the {true_m:g} kg grasp at t = {at:g} s, the exact ACTCRC's estimate is within 5 % in "
          f"{v['settle_exact']:.2f} s and the approximated one's in {v['settle_approximated']:.2f} s; the "
          f"grasp costs a peak error of {v['peak_after_exact']:.1e} and {v['peak_after_approximated']:.1e} rad.")
    return Outcome(exp, v, rows, "measured", st, _draw_grasp(exp, runs, true_m, at, _fig_path(out, exp)))


def _draw_grasp(exp, runs, true_m, at, path):
    fig, ax = _mass_and_error_axes(runs)
    t = next(iter(runs.values())).t
    ax[0].plot(t, np.where(t >= at, true_m, 0.0), color="k", ls=":", lw=0.8, label="true payload mass")
    ax[0].set(ylabel="payload mass estimate [kg]")
    ax[1].set(ylabel="max over joints |q_ld - q_l| [rad]", xlabel="t [s]")
    for a in ax:
        a.axvline(at, color="C3", ls=":", lw=0.8)
    return _finish(fig, ax, exp, path, loc="upper left", bbox_to_anchor=(1.005, 1.0), borderaxespad=0.0)
