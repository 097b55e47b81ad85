"""The main job: adaptive ACTCRC of the flexible TR-robot, exact and approximated.

Prints a table, writes the runs (NPZ) and PNG plots under ``results/``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from runtime import Run, simulate
from runtime.results import legible
from runtime.results.outputs import staged

PLANT = "flexible_tr"


def summary(run: Run, window: float = 5.0) -> dict:
    """Key numbers of a run: final errors, estimates, peaks, wall time."""
    last = run.t >= run.t[-1] - window
    e = np.abs(run.link_error)
    i_e, i_m = run.state_names.index("q_e"), run.state_names.index("q_m")
    spring = (run.x[:, i_m] - run.x[:, i_e])
    return {
        "e_final": e[-1], "e_last_max": e[last].max(axis=0), "p_hat": run.p_hat[-1],
        "p_true": run.p_true, "spring_defl_peak": np.abs(spring).max(), "u_peak": np.abs(run.u).max(axis=0),
        "wall": run.wall_time,
    }


def _save_npz(path: Path, run: Run):
    run.save(path)


def plot_runs(runs: dict, out: Path, k: float):
    """The headline figure: one colour per signal, solid exact, dashed approximated."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    style = {"exact": dict(ls="-", lw=2.2, alpha=0.55), "approximated": dict(ls="--", lw=1.1)}
    r0 = runs["exact"]
    T = r0.T
    t1, t10 = min(1.0, T / 2), min(10.0, T / 2)    # split points (shorter runs: halves)
    fig, ax = plt.subplots(3, 2, figsize=(8, 10), constrained_layout=True)
    for alg, r in runs.items():
        e = np.abs(r.link_error)
        for j, c in enumerate(r.meta["links"]):
            ax[0, 0].semilogy(r.t, e[:, j] + 1e-16, color=colors[j], **style[alg], label=f"|e| of {c}" if alg == "exact" else None)
        ax[0, 1].plot(r.t, k * (r["q_m"] - r["q_e"]), color=colors[2], **style[alg])
        first = r.t <= t1
        for j, u in enumerate(r.input_names):
            ax[1, 0].plot(r.t[first], r.u[first, j], color=colors[3 + j], **style[alg], label=u if alg == "exact" else None)
            ax[1, 1].plot(r.t[~first], r.u[~first, j], color=colors[3 + j], **style[alg], label=u if alg == "exact" else None)
        late = r.t >= t10
        for j, p in enumerate(r.meta["p"]):
            ax[2, 0].plot(r.t, r.p_hat[:, j], color=colors[j], **style[alg], label=f"{p}_hat" if alg == "exact" else None)
            ax[2, 1].plot(r.t[late], r.p_hat[late, j] - r.p_true[j], color=colors[j], **style[alg],
                          label=f"{p}_hat - {p}" if alg == "exact" else None)
    for j, (p, v) in enumerate(zip(r0.meta["p"], r0.p_true)):
        ax[2, 0].axhline(v, color=colors[j], lw=0.8, ls=":")
    ax[2, 1].axhline(0.0, color="k", lw=0.6)
    ax[0, 0].set(title="tracking errors |q_ld - q_l|", ylabel="q_s [m], q_e [rad]")
    ax[0, 1].set(title="spring torque z_e = k (q_m - q_e)", ylabel="z_e [Nm]")
    ax[1, 0].set(title=f"inputs (held), first {t1:g} s", ylabel="u_s [N], u_e [Nm]")
    ax[1, 1].set(title=f"inputs (held), {t1:g} s to {T:g} s", ylabel="u_s [N], u_e [Nm]")
    ax[2, 0].set(title="estimates (dotted: true values)", ylabel="p_hat [kg]")
    ax[2, 1].set(title=f"estimate errors after {t10:g} s", ylabel="p_hat - p [kg]")
    _robust = [(ax[0, 1], [k * (r["q_m"] - r["q_e"]) for r in runs.values()], t1)]
    for a, series, start in _robust:          # the start transient is in the first second
        vals = np.concatenate([s_[r0.t >= start] for s_ in series])
        lo, hi = vals.min(), vals.max()
        a.set_ylim(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo))
        a.text(0.01, 0.97, f"axis fits t >= {start:g} s\n(peak {max(abs(s_).max() for s_ in series):.0f} Nm "
               "before)", transform=a.transAxes, fontsize=9, va="top",
               bbox=dict(facecolor="white", alpha=0.85, lw=0))
    ax[2, 0].set_ylim(min(r0.p_true) - 10, max(r0.p_true) + 10)
    ax[2, 0].text(0.01, 0.04, "axis clipped to true +-10 kg\n(the first second leaves it)",
                  transform=ax[2, 0].transAxes, fontsize=9, bbox=dict(facecolor="white", alpha=0.85, lw=0))
    for a, where in zip(ax.ravel(), ("upper right", None, "upper right", "lower right", "right", "lower right")):
        a.set_xlabel("t [s]")
        a.grid(True, alpha=0.3)
        if where:
            a.legend(fontsize=9, ncol=1, loc=where)
    fig.legend([plt.Line2D([], [], color="0.3", **style[alg]) for alg in runs], list(runs),
               loc="outside lower center", ncol=len(runs), fontsize=9)
    fig.suptitle(f"Adaptive ACTCRC of the flexible TR-robot from m_e1_hat = 0\nexact (solid) and "
                 f"approximated (dashed), T = {T:g} s, h = {r0.h:g} s", fontsize=11)
    path = out / "headline.png"
    try:
        legible.save(fig, path, dpi=110)
    finally:
        plt.close(fig)
    plt.close(fig)
    return path


def headline(T=None, h=None, out=Path("results"), config_dir=None):
    """Run the headline case and report it (prints; returns the runs)."""
    with staged(out) as tmp:
        return _headline(T, h, Path(out), tmp, config_dir)


def _headline(T, h, out: Path, tmp: Path, config_dir):
    runs = {}
    for alg in ("exact", "approximated"):
        runs[alg] = simulate(PLANT, alg, True, T=T, h=h, config_dir=config_dir)
        _save_npz(tmp / f"headline_{alg}.npz", runs[alg])
    from codegen.plant.config import load
    k = load(PLANT, config_dir).parameters["k"]
    rows = []
    hdr = (f"{'algorithm':<13}{'|e_s(T)| [m]':>14}{'|e_e(T)| [rad]':>16}{'max|e| last 5 s':>17}"
           f"{'p_hat(T) [m1 m2 m3]':>28}{'peak |z_e| [Nm]':>17}{'peak |u_s| [N]':>16}"
           f"{'peak |u_e| [Nm]':>17}{'wall [ms]':>11}")
    rows.append(hdr)
    for alg, r in runs.items():
        s = summary(r)
        ph = " ".join(f"{v:.4f}" for v in s["p_hat"])
        rows.append(f"{alg:<13}{s['e_final'][0]:>14.3e}{s['e_final'][1]:>16.3e}"
                    f"{s['e_last_max'].max():>17.3e}{ph:>28}{k * s['spring_defl_peak']:>17.2f}"
                    f"{s['u_peak'][0]:>16.2f}{s['u_peak'][1]:>17.2f}{1e3 * s['wall']:>11.1f}")
    p_true = " ".join(f"{v:.4f}" for v in runs["exact"].p_true)
    T, h = runs["exact"].T, runs["exact"].h
    text = (f"Adaptive ACTCRC, flexible TR-robot, m_e1_hat(0) = 0, T = {T:g} s, h = {h:g} s "
            f"(sampled, held input)\n" + "\n".join(rows) + f"\ntrue p = [{p_true}]\n")
    print(text, end="")
    (tmp / "headline.txt").write_text(text)
    plot_runs(runs, tmp, k)
    print(f"wrote {out}/headline_exact.npz, {out}/headline_approximated.npz, {out}/headline.png, "
          f"{out}/headline.txt")
    return runs
