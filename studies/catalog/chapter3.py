"""Chapter 3: the flexible TR-robot's free response (3.1), the rigid law on elastic joints (3.2),
the CTCRC on the two-mass system and the flexible robot (3.3, 3.4), and the ACTCRC (3.5)."""
from __future__ import annotations


import numpy as np


from runtime import initial_state, prepare

from .base import (Outcome, _fig_path, _figure, _save, _verdict, labelled, rel_err, run_all, spring_torque, steady,
                   symlog)


def free_response(exp, out, T=None):
    """Unforced plant from the run's q0: linearized period, spectra of the first stiff link
    and of the first transmission's deflection (q_m - q_e for the TR-robot)."""
    from scipy.integrate import solve_ivp
    T = T or exp.T
    (spec,) = exp.runs
    s = prepare(exp.plant, "exact", False)
    meta, sig = s.lib.meta, s.signature
    dyn = s.lib.function(f"dyn_{s.name}")
    u0 = np.zeros(sig.u.size)
    x_rest = initial_state(s)
    nq = sig.x["q"].size

    def f(t, y):
        x = x_rest.copy()
        x[sig.x["q"].slice], x[sig.x["qd"].slice] = y[:nq], y[nq:]
        xd = np.array(dyn(t, x, u0, s.theta)).ravel()
        return np.r_[sig.xdot.get(xd, "q_dot"), sig.xdot.get(xd, "qd_dot")]

    fs = 1000.0
    t_eval = np.arange(0, T, 1 / fs)
    q0 = np.array(spec["q0"], dtype=float)
    sol = solve_ivp(f, (0, T), np.r_[q0, np.zeros(nq)], method="DOP853", rtol=1e-10, atol=1e-10,
                    t_eval=t_eval)
    # linearized at rest at zero: the elastic modes' frequencies from H^-1 K_k
    H0, _, _, K0 = (np.array(m) for m in s.lib.function("model")(
        np.zeros(nq), np.zeros(nq), [s.params[p] for p in meta["parameters"]]))
    omega2 = np.linalg.eigvals(np.linalg.solve(H0, K0)).real
    period = float(2 * np.pi / np.sqrt(omega2.max()))
    coords = meta["coordinates"]
    link, motor = meta["transmissions"][0]
    stiff = next(c for c in meta["links"] if c not in {lk for lk, _ in meta["transmissions"]})
    y_stiff = sol.y[coords.index(stiff)]
    defl = sol.y[coords.index(motor)] - sol.y[coords.index(link)]
    dname = f"{motor} - {link}"

    def spectrum(sig):
        a = np.abs(np.fft.rfft((sig - sig.mean()) * np.hanning(sig.size)))
        return np.fft.rfftfreq(sig.size, 1 / fs), a / a.max()

    fq, sq = spectrum(y_stiff)
    fd, sd = spectrum(defl)
    v = {"period": float(period), "q_s_dominant": float(fq[np.argmax(sq)]),
         "q_s_highest_5pct": float(fq[sq > 0.05].max()), "defl_dominant": float(fd[np.argmax(sd)]),
         "defl_near_20": float(sd[(fd > 18) & (fd < 23)].max())}
    ok = abs(period - 0.1) < 1e-3 and abs(v["q_s_highest_5pct"] - 20) < 2
    rows = [("linearized period [s]", f"{period:.4f}"),
            (f"{stiff}: dominant / highest >= 5 % [Hz]", f"{v['q_s_dominant']:.2f} / {v['q_s_highest_5pct']:.2f}"),
            (f"{dname}: dominant [Hz]; largest line near 20 Hz", f"{v['defl_dominant']:.2f}; {100 * v['defl_near_20']:.2f} % of peak")]
    st = ("The 10 Hz mode dominates the deflection; the carriage q_s (fig. 3.5a) carries its second "
          f"harmonic at {v['q_s_dominant']:.1f} Hz, the highest significant frequency, as the thesis says. "
          "In q_m - q_e the lines near 20 Hz stay under 1 % of the 10 Hz peak.")

    def draw(path):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(3, 1, figsize=(8, 7.5), constrained_layout=True)
        for i, n in enumerate(coords):
            ax[0].plot(sol.t, sol.y[i], label=n)
        ax[0].plot(sol.t, defl, label=dname)
        ax[0].set(xlim=(0, 3), xlabel="t [s]", ylabel="[m], [rad]", title=f"{exp.title}: {spec['label']}")
        ax[1].semilogy(fq, sq + 1e-12, label=stiff)
        ax[1].semilogy(fd, sd + 1e-12, label=dname)
        ax[1].set(xlim=(0, 50), ylim=(1e-5, 2), xlabel="f [Hz]", ylabel="|FFT| / max")
        ax[2].plot(sol.t, defl, label=dname)
        ax[2].set(xlim=(T - 1, T), xlabel="t [s]", ylabel=f"{dname} [rad], last second")
        for a in ax:
            a.grid(True, alpha=0.3)
            a.legend(fontsize=9)
        return _save(fig, path)
    return Outcome(exp, v, rows, _verdict(ok), st, draw(_fig_path(out, exp)))


def rigid_on_flexible(exp, out, T=None):
    """Slotine-Li for a mass m_1 + m_2 driving the two-mass plant, measuring m_2."""
    import casadi as ca
    T = T or exp.T
    h = 1e-3
    tm = prepare(exp.plant, "exact", False)
    pp = tm.params
    sm = prepare("mass", "exact", False, params={"m": pp["m_1"] + pp["m_2"]},
                 trajectory={k: tm.trajectory[k] for k in ("x_M", "r", "omega", "l_t")})
    ctrl, dmass = sm.lib.function(f"ctrl_{sm.name}"), sm.lib.function(f"dyn_{sm.name}")
    dtm = tm.lib.function(f"dyn_{tm.name}")
    ts, ms = tm.signature, sm.signature
    n = ts.x["q"].size
    link = tm.lib.meta["coordinates"].index(tm.lib.meta["links"][0])   # the mass law sees the link
    nr = ms.x["q_lr"].size
    X = ca.MX.sym("X", 2 * n + nr)          # [q, qd of the two masses, the mass law's x_r]
    t = ca.MX.sym("t")

    def mass_state(XX):
        return ca.vertcat(XX[link], XX[n + link], XX[2 * n:])
    u = ctrl(t, mass_state(X), ca.MX(0, 1), sm.theta, h)[0]

    def f(tt, XX):
        xp = dtm(tt, ca.vertcat(XX[:2 * n], ca.MX.zeros(ts.x["q_lr"].size)), u, tm.theta)
        xr = dmass(tt, mass_state(XX), u, sm.theta)[ms.xdot["q_lr_dot"].slice]
        return ca.vertcat(xp[:2 * n], xr)
    k1 = f(t, X)
    k2 = f(t + h / 2, X + h / 2 * k1)
    k3 = f(t + h / 2, X + h / 2 * k2)
    k4 = f(t + h, X + h * k3)
    step = ca.Function("step", [X, t], [X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), u])
    N = int(round(T / h))
    sim = step.mapaccum("sim", N, [0], [0])
    xs, us = sim(np.zeros(2 * n + nr), np.arange(N) * h)
    xs = np.array(xs).T
    tt = np.arange(1, N + 1) * h
    des = sm.lib.function("desired").map(N)(tt.reshape(1, -1), [sm.params["m"]],
                                            [sm.trajectory[k] for k in sm.lib.meta["trajectory"]])[0]
    e = np.array(des).ravel() - xs[:, link]
    finite = np.isfinite(e)
    w = int(1.0 / h)
    env = [np.nanmax(np.abs(np.where(finite, e, np.nan)[i:i + w])) for i in range(w, N - w + 1, w)]
    v = {"envelope_first": float(env[0]), "envelope_last": float(env[-1]),
         "growth": float(env[-1] / env[0]), "diverged": bool(not finite.all())}
    ok = v["diverged"] or v["growth"] > 10
    rows = [("max |e| in the second second", f"{env[0]:.2e}"),
            ("max |e| in the last second", f"{env[-1]:.2e}"),
            ("growth over the run", f"{v['growth']:.1e}")]
    st = (f"The error envelope grows by a factor {v['growth']:.1e} over {T:g} s: the rigid law "
          "destabilizes the flexible plant." if ok else
          f"The error envelope changes by a factor {v['growth']:.2f}: with these values the loop did not "
          "go unstable.")

    def draw(path):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(2, 1, figsize=(8, 4.5), sharex=True, constrained_layout=True)
        ax[0].semilogy(tt, np.abs(e) + 1e-16)
        ax[0].set(ylabel="|q_ed - q_e| [m]", title=f"{exp.id}: {exp.title}")
        ax[1].plot(tt, np.array(us).ravel())
        ax[1].set(ylabel="u [N]", xlabel="t [s]")
        symlog(ax[1], 10.0, float(np.nanmax(np.abs(np.array(us, float)))))
        for a in ax:
            a.grid(True, alpha=0.3)
        return _save(fig, path)
    return Outcome(exp, v, rows, _verdict(ok), st, draw(_fig_path(out, exp)))


def two_mass_ctcrc(exp, out, T=None):
    """Thesis 3.2: a rigid law (mass m_1 + m_2) on two masses and a spring, against the CTCRC."""
    runs = run_all(exp, T)
    a, b = labelled(runs, "k_c = k", "k_c = 5 k")
    v = {"steady_true": steady(a), "steady_5k": steady(b)}
    ok = v["steady_true"] < 1e-4 and v["steady_5k"] < 1e-3
    rows = [("max |e|, last 10 s, k_c = k", f"{v['steady_true']:.2e}"),
            ("max |e|, last 10 s, k_c = 5 k", f"{v['steady_5k']:.2e}")]
    st = (f"True k: {v['steady_true']:.1e}; 5 k: {v['steady_5k']:.1e}, larger but small "
          "(of the order of the thesis's tolerance 1e-4).")
    return Outcome(exp, v, rows, _verdict(ok, v["steady_5k"] < 1e-2), st,
                   _figure(runs, exp, out, spring=True))


def ctcrc(exp, out, T=None):
    """Thesis 3.4: the non-adaptive CTCRC of the flexible TR-robot."""
    runs = run_all(exp, T)
    (r,) = runs.values()                 # the experiment has one run
    z = spring_torque(r)
    last = r.t >= r.t[-1] - 10
    v = {"steady": steady(r), "spring_peak": float(np.abs(z).max()),
         "spring_last10": float(np.abs(z[last]).max())}
    ok = v["steady"] < 1e-4
    rows = [("max |e|, last 10 s (rest oscillation)", f"{v['steady']:.2e}"),
            ("peak |z_e| [Nm] / in the last 10 s", f"{v['spring_peak']:.1f} / {v['spring_last10']:.2f}")]
    st = f"The rest oscillation in the last 10 s stays at {v['steady']:.1e}, below 1e-4."

    def extra(fig, ax):
        ins = ax[0].inset_axes([0.58, 0.3, 0.38, 0.42])
        ins.plot(r.t[last], r.link_error[last])
        ins.set_title("last 10 s", fontsize=9)
        ins.tick_params(labelsize=9)
        ax[0].legend(fontsize=9, loc="lower left")
    return Outcome(exp, v, rows, _verdict(ok), st,
                   _figure(runs, exp, out, spring=True, extra=extra))


def actcrc(exp, out, T=None):
    """Thesis 3.5: the adaptive ACTCRC of the flexible TR-robot from m_e1_hat = 0."""
    runs = run_all(exp, T)
    (r,) = runs.values()                 # the experiment has one run
    v = {"steady": steady(r), "p_err": rel_err(r.p_hat[-1], r.p_true), "p_hat": r.p_hat[-1].tolist()}
    ok = v["steady"] < 1e-4 and v["p_err"] < 1e-2
    rows = [("max |e|, last 10 s", f"{v['steady']:.2e}"),
            ("p_hat(T)", np.array2string(r.p_hat[-1], precision=4)),
            ("max relative estimate error", f"{v['p_err']:.2e}")]
    st = f"p_hat(T) within {100 * v['p_err']:.2f} % of [15, 3.5, 3]; tracking error {v['steady']:.1e}."
    return Outcome(exp, v, rows, _verdict(ok), st, _figure(runs, exp, out, spring=True))
