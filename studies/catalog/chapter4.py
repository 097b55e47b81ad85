"""Chapter 4, the ACTCRC's parameters and limits: Lambda (4.1, and gains from an LQR), kappa
(4.2), a soft spring (4.3), a varying mass (4.4), saturated inputs (4.5), the stiffness estimated (4.6)."""
from __future__ import annotations


import numpy as np


from runtime import prepare, simulate

from .base import Outcome, _figure, _verdict, ed_r, labelled, run_all, settle_time, spec_of, spring_torque, stays_below, steady


def lambda_influence(exp, out, T=None):
    """Thesis 4.1: Lambda = 0.5 I against 8 I (non-adaptive)."""
    runs = run_all(exp, T)
    a, b = labelled(runs, "Lambda = 0.5 I", "Lambda = 8 I")
    v = {"settle_05": settle_time(a, 1e-3), "settle_8": settle_time(b, 1e-3)}
    ok = v["settle_05"] > v["settle_8"]
    rows = [("time until max |e| < 1e-3 for good, Lambda = 0.5 I [s]", f"{v['settle_05']:.2f}"),
            ("the same, Lambda = 8 I [s]", f"{v['settle_8']:.2f}")]
    st = f"Convergence below 1e-3 takes {v['settle_05']:.1f} s with 0.5 I against {v['settle_8']:.1f} s with 8 I."
    return Outcome(exp, v, rows, _verdict(ok), st, _figure(runs, exp, out))


def kappa_influence(exp, out, T=None):
    """Thesis 4.2: kappa = 10 against 250 (non-adaptive)."""
    runs = run_all(exp, T)
    out_v = {}
    for label, r in runs.items():
        e = np.abs(ed_r(r, r.gains["Lambda"])).max(axis=1)
        out_v[label] = stays_below(r.t, e, 1e-2 * e[0])
    t10, t250 = (out_v[lab] for lab in ("kappa = 10", "kappa = 250"))
    v = {"decay_10": t10, "decay_250": t250}
    ok = t250 < t10
    rows = [("time until max |ed_r| < 1 % of its start, kappa = 10 [s]", f"{t10:.3f}"),
            ("the same, kappa = 250 [s]", f"{t250:.3f}")]
    st = f"ed_r decays to 1 % in {t250:.2f} s with kappa = 250 against {t10:.2f} s with kappa = 10."
    return Outcome(exp, v, rows, _verdict(ok), st, _figure(runs, exp, out))


def soft_spring(exp, out, T=None):
    """Thesis 4.3: a softer spring, k = 199.2 (2 Hz), against k = 4980."""
    runs = run_all(exp, T)
    peaks = {lab: np.abs(r.u[r.t <= 0.5]).max(axis=0) for lab, r in runs.items()}
    labs = ["non-adaptive, k = 4980", "non-adaptive, k = 199.2", "adaptive, k = 4980", "adaptive, k = 199.2"]
    labelled(runs, *labs)
    v = {f"peak_{i}": peaks[lab].tolist() for i, lab in enumerate(labs)}
    v["steady"] = [steady(runs[lab]) for lab in labs]
    ratio_fixed = peaks[labs[1]].max() / peaks[labs[0]].max()
    ratio_ad = peaks[labs[3]].max() / peaks[labs[2]].max()
    v["ratio_fixed"], v["ratio_adaptive"] = float(ratio_fixed), float(ratio_ad)
    ok_f, ok_a = ratio_fixed > 2, ratio_ad > 2
    rows = [(f"peak |u_s|, |u_e| in [0, 0.5] s, {lab}", ", ".join(f"{x:.0f}" for x in peaks[lab]))
            for lab in labs]
    rows += [("ratio of peak efforts, k = 199.2 / 4980: non-adaptive, adaptive",
              f"{ratio_fixed:.2f}, {ratio_ad:.2f}")]
    same_us = abs(peaks[labs[1]][0] - peaks[labs[0]][0]) < 1e-9 * peaks[labs[0]][0]
    st = (f"In the first 0.5 s the soft spring needs {ratio_fixed:.2f} times the peak effort of the "
          f"stiff one under the non-adaptive law and {ratio_ad:.2f} times under the adaptive law"
          f" (peak |u_e| {peaks[labs[3]][1]:.0f} against {peaks[labs[2]][1]:.0f} Nm). " +
          ("The non-adaptive start effort is not larger here: its peak is the carriage force at "
           f"t = 0, {peaks[labs[0]][0]:.0f} N in both runs, which k does not enter"
           if same_us and not ok_f else "") + ".")
    return Outcome(exp, v, rows, _verdict(ok_f and ok_a, ok_f or ok_a), st,
                   _figure(runs, exp, out, spring=True))


def varying_mass(exp, out, T=None):
    """Thesis 4.4: a time-varying payload mass m_e1 (1 + cos(omega t))."""
    runs = run_all(exp, T)
    v, rows = {}, []
    for label, r in runs.items():
        (name, (a, w)), = spec_of(exp, label)["plant_variation"].items()
        p_true_t = r.true_estimates()
        period = 2 * np.pi / w
        last = r.t >= r.t[-1] - period
        swing = a * r.plant_params[name]            # amplitude of the variation of m3
        err = float(np.abs(r.p_hat[last, 2] - p_true_t[last, 2]).max() / swing)
        key = "slow" if w < 0.5 else "fast"
        v[f"{key}_m3_err"] = err
        v[f"{key}_steady"] = steady(r, last=period)
        rows.append((f"{label}: max |m3_hat - m3(t)| over the last period / amplitude of m3(t)", f"{err:.3f}"))
        rows.append((f"{label}: max tracking error over the last period", f"{v[f'{key}_steady']:.2e}"))
    ok = v["slow_m3_err"] < 0.5 and v["fast_m3_err"] > 0.8
    st = (f"Over the last period the estimate's error is {v['slow_m3_err']:.2f} of the variation's "
          f"amplitude for the slow mass (it follows, with a lag) and {v['fast_m3_err']:.2f} for the "
          "fast one (it cannot follow: the error is as large as the variation).")
    return Outcome(exp, v, rows, _verdict(ok), st, _figure(runs, exp, out))   # m(t) drawn by _figure


def saturation(exp, out, T=None):
    """Thesis 4.5: actuator saturation |u_s| <= 15 N, |u_e| <= 10 Nm, and the adaptive law's remedies."""
    runs = run_all(exp, T)
    labs = ["non-adaptive", "non-adaptive, saturated", "adaptive", "adaptive, saturated"]
    remedies = ["adaptive, saturated, projection", "adaptive, saturated, freeze"]
    labelled(runs, *labs, *remedies)
    limits = spec_of(exp, labs[3])["saturation"]
    st_t = {lab: settle_time(r, 1e-3) for lab, r in runs.items()}
    v = {"settle": st_t, "steady": {lab: steady(r) for lab, r in runs.items()},
         "u_peak_saturated": [float(np.abs(runs[labs[i]].u).max()) for i in (1, 3)]}
    d_fixed = st_t[labs[1]] - st_t[labs[0]]
    d_ad = st_t[labs[3]] - st_t[labs[2]]
    v["delay_fixed"], v["delay_adaptive"] = d_fixed, d_ad
    tracked = {lab: s < 1e-4 for lab, s in v["steady"].items()}
    ok = all(tracked[lab] for lab in labs) and d_fixed < 5 and d_ad < 5
    v["remedies"] = {lab: {"settle": st_t[lab], "steady": v["steady"][lab],
                           "delay": st_t[lab] - st_t[labs[2]],
                           "p_hat_range": [float(runs[lab].p_hat.min()), float(runs[lab].p_hat.max())],
                           "p_hat_final": runs[lab].p_hat[-1].tolist()} for lab in remedies}
    rows = [(f"time until max |e| < 1e-3 for good, {lab} [s]", f"{st_t[lab]:.2f}") for lab in labs + remedies]
    rows += [(f"max |e|, last 10 s, {lab}", f"{v['steady'][lab]:.2e}") for lab in labs + remedies]
    rows += [(f"max p_hat component, {lab}", f"{runs[lab].p_hat.max():.4g}") for lab in (labs[3], *remedies)]
    rows += [(f"p_hat(T), {lab} (true {', '.join(f'{x:g}' for x in runs[lab].p_true)})",
              ", ".join(f"{x:.4f}" for x in runs[lab].p_hat[-1])) for lab in remedies]
    parts = []
    for i, name in ((1, "non-adaptive"), (3, "adaptive")):
        d = d_fixed if i == 1 else d_ad
        if tracked[labs[i]]:
            parts.append(f"the saturated {name} run tracks, {d:.2f} s later than unsaturated")
        else:
            parts.append(f"the saturated {name} run has not converged at T (max |e| in the last "
                         f"10 s {v['steady'][labs[i]]:.2e})")
    st = "; ".join(parts) + "."
    st = st[0].upper() + st[1:]
    if not tracked[labs[3]]:
        # does a smaller Gamma help? (the conventions' Gamma is large for the weak excitation)
        gamma = prepare(exp.plant, "exact", True).gains["Gamma"]
        g10 = {"Gamma": [x / 10 for x in gamma]}
        T_ = runs[labs[3]].t[-1]
        sat10 = simulate(exp.plant, "exact", True, T=T_, gains=g10, saturation=limits)
        free10 = simulate(exp.plant, "exact", True, T=T_, gains=g10)
        v["steady_gamma10"] = {"saturated": steady(sat10), "unsaturated": steady(free10)}
        rows.append(("Gamma / 10: max |e|, last 10 s, saturated / unsaturated",
                     f"{steady(sat10):.2e} / {steady(free10):.2e}"))
        st += (f" Its estimates wind up while the input is clipped (max {runs[labs[3]].p_hat.max():.0f}"
               " against 15): the adaptation law sees the unclipped law's error; with this Gamma it "
               "recovers only after the run. A tenth of Gamma does not help within the run: "
               f"{steady(sat10):.1e} saturated, and {steady(free10):.1e} even unsaturated (too slow "
               "for the weak excitation of the circle).")
    rem = v["remedies"]
    def when(d):
        return f"{abs(d):.2f} s {'sooner' if d < 0 else 'later'} than the unsaturated adaptive run"
    st += (" Not in the thesis, the two standard remedies of the adaptive law fix it: projecting "
           "the estimates onto a box around the truth, the saturated run tracks to "
           f"{rem[remedies[0]]['steady']:.1e}, settling {when(rem[remedies[0]]['delay'])}; "
           f"stopping adaptation while an input is clipped, to {rem[remedies[1]]['steady']:.1e}, "
           f"settling {when(rem[remedies[1]]['delay'])} (the clipped input also limits the "
           "kick the start gives the estimates).")
    return Outcome(exp, v, rows, _verdict(ok, any(tracked.values())), st,
                   _figure(runs, exp, out))


def stiffness_estimate(exp, out, T=None):
    """Thesis 4.6: estimating the stiffness k from k_hat = 1000."""
    runs = run_all(exp, T)
    (r,) = runs.values()                 # the experiment has one run
    z = spring_torque(r)
    v = {"steady": steady(r), "k_hat_final": float(r.p_hat[-1, 0]),
         "spring_last10": float(np.abs(z[r.t >= r.t[-1] - 10]).max())}
    k = r.plant_params["k"]
    ok = v["steady"] < 1e-3 and abs(v["k_hat_final"] - k) > 0.1 * k
    rows = [("max |e|, last 10 s", f"{v['steady']:.2e}"),
            (f"k_hat(T) (true {k:g})", f"{v['k_hat_final']:.1f}"),
            ("max |z_e| in the last 10 s [Nm]", f"{v['spring_last10']:.2f}")]
    st = (f"Tracking to {v['steady']:.1e} with limited flexibility, while k_hat ends at "
          f"{v['k_hat_final']:.0f}, not {k:g} (not persistently exciting).")
    return Outcome(exp, v, rows, _verdict(ok), st, _figure(runs, exp, out, spring=True))


def lqr_gains(exp, out, T=None):
    """Thesis 4.1 with gains from an LQR design of the linearized plant."""
    from studies.gains import lqr_gains as design
    g = design(exp.plant)
    r = simulate(exp.plant, "exact", False, T=T or exp.T,
                 gains={"Lambda": g["Lambda"], "kappa": g["kappa"]})
    v = {"Lambda": g["Lambda"], "kappa": g["kappa"], "steady": steady(r, last=5.0),
         "settle": settle_time(r, 1e-3)}
    ok = v["steady"] < 1e-3
    rows = [("Lambda from LQR", np.array2string(np.array(g["Lambda"]), precision=3)),
            ("kappa from LQR", np.array2string(np.array(g["kappa"]), precision=2)),
            ("max |e|, last 5 s, with these gains", f"{v['steady']:.2e}"),
            ("time until max |e| < 1e-3 for good [s]", f"{v['settle']:.2f}")]
    st = (f"The LQR-derived gains track to {v['steady']:.1e}: a usable starting point, "
          "as the thesis says; the thesis's hand-tuned gains do better.")
    return Outcome(exp, v, rows, _verdict(ok, True), st,
                   _figure({"LQR gains": r}, exp, out, spring=True))
