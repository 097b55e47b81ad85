"""The figure of one run: desired and actual link positions, tracking errors, inputs,
estimates against their true values, spring torques. matplotlib is imported only here,
only when a figure is asked for."""
from __future__ import annotations

import numpy as np

from codegen.derive.names import mode as mode_of

from ..compiled.metrics import spring_forces
from . import legible


def robust_ylim(ax, series, t, true=()):
    """y-limits from the run after its first tenth (so a start transient does not squash it).
    Returns (low, high) of the values left off the axes, or None if nothing is clipped."""
    late = t >= t[0] + 0.1 * (t[-1] - t[0])
    vals = np.concatenate([np.ravel(s[late]) for s in series] + [np.ravel(true)])
    vals = vals[np.isfinite(vals)]
    if not vals.size:
        return None
    lo, hi = np.percentile(vals, [0.5, 99.5])
    pad = 0.15 * max(hi - lo, 1e-9 * max(abs(hi), 1.0))
    lo, hi = lo - pad, hi + pad
    ax.set_ylim(lo, hi)
    every = np.concatenate([np.ravel(s) for s in series])
    every = every[np.isfinite(every)]
    if every.size and (every.min() < lo or every.max() > hi):
        return float(every.min()), float(every.max())
    return None


def _note_clipped(ax, clipped, unit=""):
    """Say on the axes that values are off them (with their range)."""
    if clipped:
        u = f" {unit}" if unit else ""
        ax.text(0.01, 0.04, f"axis clipped: values from {clipped[0]:.4g} to {clipped[1]:.4g}{u} "
                "(start transient)", transform=ax.transAxes, fontsize=9, color="0.3",
                bbox=dict(facecolor="white", edgecolor="none", alpha=0.8, pad=1))


def _units(names, units):
    """'[m]', '[m, rad]' or '' for the unit labels of ``names``."""
    us = list(dict.fromkeys(units.get(n, "") for n in names))
    return f"[{', '.join(u or '-' for u in us)}]" if any(us) else ""


def _log_ylim(ax, err, t):
    """A log axis that shows the error's range after its start (the error is exactly 0 at t = 0)."""
    late = err[t > t[0]]
    pos = late[np.isfinite(late) & (late > 0)]
    if pos.size:
        ax.set_ylim(max(np.percentile(pos, 0.5) / 3, 1e-300), pos.max() * 3)


def plot_run(run, path=None):
    """One figure per run, titled with the case; saved to ``path`` if given. Returns the Figure."""
    import matplotlib
    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pathlib import Path
    meta, t = run.meta, run.t
    units = meta.get("units", {})
    springs = spring_forces(run)
    # the estimates: one panel per unit (a kg estimate and a kg m^2 one do not share a scale)
    groups = {}
    for j, name in enumerate(meta["p"] if run.adaptive else []):
        groups.setdefault(units.get(name, ""), []).append(j)
    pkeys = [f"p{i}" for i in range(len(groups))]
    panels = ["pos", "err", "u"] + pkeys + (["spring"] if springs is not None else [])
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.3 * len(panels) + 0.6), sharex=True,
                             layout="constrained")          # the labels and the legends beside the panels fit
    ax = dict(zip(panels, np.atleast_1d(axes)))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    links = meta["links"]
    q = run.signature.x.get(run.x, "q")
    err = np.abs(run.link_error)
    for j, c in enumerate(links):
        col = colors[j % len(colors)]
        u = f" [{units[c]}]" if units.get(c) else ""
        ax["pos"].plot(t, run.q_d[:, j], "--", color=col, lw=1.0, label=f"{c} desired")
        ax["pos"].plot(t, q[:, meta["coordinates"].index(c)], color=col, lw=1.2, label=f"{c}{u}")
        ax["err"].semilogy(t, err[:, j], color=col, lw=1.0, label=f"|{c}_d - {c}|{u}")
    _log_ylim(ax["err"], err, t)
    ax["pos"].set(ylabel=f"link position\n{_units(links, units)}")
    ax["err"].set(ylabel=f"tracking error\n{_units(links, units)}")
    for j, u in enumerate(run.input_names):
        col = colors[j % len(colors)]
        ax["u"].plot(t, run.u[:, j], color=col, lw=1.0, label=f"{u} [{units[u]}]" if units.get(u) else u)
        if u in run.saturation:
            for sgn in (1, -1):
                ax["u"].axhline(sgn * run.saturation[u], color=col, ls=":", lw=0.8,
                                label=f"limit of {u}" if sgn > 0 else None)
    held = " (held)" if mode_of(run.mode).held_input else ""
    ax["u"].set(ylabel=f"input{held}\n{_units(run.input_names, units)}")
    iu = list(dict.fromkeys(units.get(u, "") for u in run.input_names))
    _note_clipped(ax["u"], robust_ylim(ax["u"], [run.u], t, [v for v in run.saturation.values()] +
                                       [-v for v in run.saturation.values()]), iu[0] if len(iu) == 1 else "")
    _estimates(ax, run, pkeys, groups, colors)
    if "spring" in ax:
        for j, (link, motor) in enumerate(meta["transmissions"]):
            ax["spring"].plot(t, springs[:, j], color=colors[j % len(colors)], lw=1.0,
                              label=f"spring on {motor} (K_k q)")
        su = ["Nm" if units.get(m) == "rad" else "N" for _, m in meta["transmissions"]]
        ax["spring"].set(ylabel=f"spring force\n[{', '.join(dict.fromkeys(su))}]")
    ax[panels[-1]].set_xlabel("t [s]")
    for a in ax.values():
        a.grid(True, alpha=0.3)
        # beside the panel, never over its data
        a.legend(fontsize=9, loc="upper left", bbox_to_anchor=(1.005, 1.0), borderaxespad=0.0)
    kind = "adaptive" if run.adaptive else "non-adaptive"
    name = Path(run.plant).stem if str(run.plant).endswith(".toml") else run.plant
    fig.suptitle(f"{name}: {run.algorithm} {kind}, {run.mode}, h = {run.h:g} s, T = {run.T:g} s")
    fig.align_ylabels()
    if path is not None:
        try:
            legible.save(fig, path, dpi=100)
        finally:
            plt.close(fig)
    return fig


def trajectory_figure(tr, limits: dict, path, title: str = "desired path"):
    """Five panels (position, then velocity to snap each as a fraction of its limit where one
    is given, else in its unit) over the path's time; written to ``path`` (PNG)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from ..paths.limits import DERIVATIVES, parse_limits
    lim = parse_limits(limits, tr.joints, require=())
    t = np.linspace(tr.knots[0], tr.knots[-1], 2000)
    d = tr.evaluate(t)
    fig, axes = plt.subplots(5, 1, figsize=(8, 10), sharex=True, constrained_layout=True)
    unit = tr.units[0] if len(set(tr.units)) == 1 else "rad or m"
    for k, ax in enumerate(axes):
        name = DERIVATIVES[k]
        for j, joint in enumerate(tr.joints):
            y = d[:, k, j] / lim[name][j] if k and name in lim else d[:, k, j]
            ax.plot(t, y, label=joint, lw=1.2)
        if k and name in lim:
            ax.axhline(1.0, color="k", ls=":", lw=0.8)
            ax.axhline(-1.0, color="k", ls=":", lw=0.8)
            ax.set_ylabel(f"{name} / its limit [-]")
        else:
            ax.set_ylabel(f"{name} [{unit}{'' if k == 0 else '/s' if k == 1 else f'/s^{k}'}]")
        for x in tr.knots:
            ax.axvline(x, color="0.85", lw=0.6, zorder=0)
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"{title}: {len(tr.joints)} joints, {tr.duration:.3g} s (grey: knots)")
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9)
    try:
        legible.save(fig, path, dpi=110)
    finally:
        plt.close(fig)
    return path



def _estimates(ax, run, pkeys, groups, colors):
    """Each unit's estimates panel: p_hat and its true values (a line where the plant varies in
    time, `Run.true_estimates`), the axis over the whole convergence."""
    truth, t = run.true_estimates(), run.t
    for key, (unit, idx) in zip(pkeys, groups.items()):
        for j in idx:
            name, col = run.meta["p"][j], colors[j % len(colors)]
            ax[key].plot(t, run.p_hat[:, j], color=col, lw=1.0, label=f"{name}_hat")
            tj = truth[:, j]
            u = f" {unit}" if unit else ""
            if np.ptp(tj) > 0:
                ax[key].plot(t, tj, color=col, ls=":", lw=1.0, label=f"{name} true: {tj[0]:.4g} to {tj[-1]:.4g}{u}")
            else:
                ax[key].axhline(tj[0], color=col, ls=":", lw=1.0, label=f"{name} true = {tj[0]:.4g}{u}")
        ph, pt = run.p_hat[:, idx], truth[:, idx]
        lo = min(float(np.nanmin(ph)), float(pt.min()))     # the whole convergence
        hi = max(float(np.nanmax(ph)), float(pt.max()))
        pad = 0.08 * max(hi - lo, 1e-9 * max(abs(hi), 1.0))
        ax[key].set_ylim(lo - pad, hi + pad)
        ax[key].set(ylabel=f"estimates\n[{unit or '-'}]")
