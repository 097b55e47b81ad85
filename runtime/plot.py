"""The figure of one run: desired and actual link positions, tracking errors, inputs,
estimates against their true values, spring torques. matplotlib is imported only here,
only when a figure is asked for."""
from __future__ import annotations

import numpy as np


def spring_forces(run):
    """(N+1, n_transmissions) spring force on each motor, (K_k q)_motor, of the true plant."""
    from .library import _load
    meta = run.meta
    if not meta.get("transmissions"):
        return None
    lib = _load(run.lib_dir, meta["fingerprint"]) if run.lib_dir else None
    if lib is None:
        return None
    n = len(meta["coordinates"])
    K = np.array(lib.function("model")(np.zeros(n), np.zeros(n),
                                       [run.plant_params[p] for p in meta["parameters"]])[3])
    q = run.signature.x.get(run.x, "q")
    rows = [meta["coordinates"].index(m) for _, m in meta["transmissions"]]
    return q @ K[rows].T


def robust_ylim(ax, series, t, true=()):
    """y-limits from the run after its first tenth (so a start transient does not squash it)."""
    late = t >= t[0] + 0.1 * (t[-1] - t[0])
    vals = np.concatenate([np.ravel(s[late]) for s in series] + [np.ravel(true)])
    vals = vals[np.isfinite(vals)]
    if vals.size:
        lo, hi = np.percentile(vals, [0.5, 99.5])
        pad = 0.15 * max(hi - lo, 1e-9 * max(abs(hi), 1.0))
        ax.set_ylim(lo - pad, hi + pad)


def plot_run(run, path=None):
    """One figure per run, titled with the case; saved to ``path`` if given. Returns the Figure."""
    import matplotlib
    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    meta, t = run.meta, run.t
    springs = spring_forces(run)
    panels = ["pos", "err", "u"] + (["p"] if run.adaptive else []) + (["spring"] if springs is not None else [])
    fig, axes = plt.subplots(len(panels), 1, figsize=(10, 2.4 * len(panels)), sharex=True,
                             constrained_layout=True)
    ax = dict(zip(panels, np.atleast_1d(axes)))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    links = meta["links"]
    q = run.signature.x.get(run.x, "q")
    for j, c in enumerate(links):
        col = colors[j % len(colors)]
        ax["pos"].plot(t, run.q_d[:, j], "--", color=col, lw=1.0, label=f"{c} desired")
        ax["pos"].plot(t, q[:, meta["coordinates"].index(c)], color=col, lw=1.2, label=f"{c}")
        ax["err"].semilogy(t, np.abs(run.link_error[:, j]) + 1e-16, color=col, lw=1.0,
                           label=f"|{c}_d - {c}|")
    ax["pos"].set(ylabel="link position\n[m] or [rad]")
    ax["err"].set(ylabel="tracking error\n[m] or [rad]")
    for j, u in enumerate(run.input_names):
        col = colors[j % len(colors)]
        ax["u"].plot(t, run.u[:, j], color=col, lw=1.0, label=u)
        if u in run.saturation:
            for sgn in (1, -1):
                ax["u"].axhline(sgn * run.saturation[u], color=col, ls=":", lw=0.8,
                                label=f"limit of {u}" if sgn > 0 else None)
    ax["u"].set(ylabel="input (held)\n[N] or [Nm]")
    robust_ylim(ax["u"], [run.u], t, [v for v in run.saturation.values()] +
                 [-v for v in run.saturation.values()])
    if "p" in ax:
        for j, name in enumerate(meta["p"]):
            col = colors[j % len(colors)]
            ax["p"].plot(t, run.p_hat[:, j], color=col, lw=1.0, label=f"{name}_hat")
            ax["p"].axhline(run.p_true[j], color=col, ls=":", lw=1.0, label=f"{name} true = {run.p_true[j]:.4g}")
        ax["p"].set(ylabel="estimates\n(units of p)")
        robust_ylim(ax["p"], [run.p_hat], t, run.p_true)
    if "spring" in ax:
        for j, (link, motor) in enumerate(meta["transmissions"]):
            ax["spring"].plot(t, springs[:, j], color=colors[j % len(colors)], lw=1.0,
                              label=f"spring on {motor} (K_k q)")
        ax["spring"].set(ylabel="spring force\n[Nm] or [N]")
    ax[panels[-1]].set_xlabel("t [s]")
    for a in ax.values():
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="upper right", ncol=2)
    kind = "adaptive" if run.adaptive else "non-adaptive"
    fig.suptitle(f"{run.plant}: {run.algorithm} {kind}, {run.mode}, h = {run.h:g} s, T = {run.T:g} s")
    if path is not None:
        fig.savefig(path, dpi=100)
        plt.close(fig)
    return fig
