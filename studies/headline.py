"""The main job: adaptive ACTCRC of the flexible TR-robot, exact and approximated.

Prints a table, writes the runs (NPZ) and PNG plots under ``results/``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from runtime import Run, simulate
from runtime.outputs import staged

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
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 2, figsize=(12, 8), constrained_layout=True)
    for label, r in runs.items():
        e = np.abs(r.link_error)
        ls = "-" if label == "exact" else "--"
        ax[0, 0].semilogy(r.t, e[:, 0] + 1e-16, ls, label=f"|e_s| {label}")
        ax[0, 0].semilogy(r.t, e[:, 1] + 1e-16, ls, label=f"|e_e| {label}")
        for j, p in enumerate(r.meta["p"]):
            ax[0, 1].plot(r.t, r.p_hat[:, j], ls, label=f"{p}_hat {label}")
        for j, u in enumerate(r.input_names):
            ax[1, 0].plot(r.t, r.u[:, j], ls, label=f"{u} {label}")
        z = k * (r["q_m"] - r["q_e"])
        ax[1, 1].plot(r.t, z, ls, label=f"z_e {label}")
    for v in next(iter(runs.values())).p_true:
        ax[0, 1].axhline(v, color="k", lw=0.6, ls=":")
    ax[0, 0].set(title="tracking errors |q_ld - q_l|", xlabel="t [s]", ylabel="[m], [rad]")
    ax[0, 1].set(title="estimates p_hat (dotted: true)", xlabel="t [s]")
    ax[1, 0].set(title="inputs (held)", xlabel="t [s]", ylabel="u_s [N], u_e [Nm]")
    ax[1, 1].set(title="spring torque z_e = k (q_m - q_e)", xlabel="t [s]", ylabel="[Nm]")
    ax[1, 0].set_yscale("symlog", linthresh=10)      # start transient and steady state both visible
    ax[1, 1].set_yscale("symlog", linthresh=1)
    for a in ax.ravel():
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    path = out / "headline.png"
    fig.savefig(path, dpi=110)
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
    from codegen.config import load
    k = load(PLANT, config_dir)["parameters"]["k"]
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
