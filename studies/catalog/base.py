"""The catalog's frame: experiments read from configs/experiments.toml, their runs, the
outcome of an analysis, and the helpers every chapter's analyses share (figures, verdicts)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from codegen.plant.config import ConfigError, data_dir

from runtime import Run, metrics, simulate
from runtime.results import legible
from runtime.results.plot import robust_ylim as _robust_ylim


CATALOG = data_dir() / "experiments.toml"


_RUN_KEYS = {"label", "algorithm", "adaptive", "params", "plant_params", "gains", "saturation",
             "trajectory", "q0", "p_hat0", "estimate", "plant_variation", "mode", "h", "T",
             "projection", "freeze", "lowpass", "sensors", "rtol", "atol"}


_EXP_KEYS = {"id", "title", "claim", "plant", "analysis", "T", "runs", "steps", "options"}


@dataclass
class Experiment:
    """One experiment of the catalog: its id, title, the thesis's claim and the function that runs it."""
    id: str
    title: str
    claim: str
    plant: str
    analysis: str
    T: float
    runs: list
    steps: list = field(default_factory=list)
    options: dict = field(default_factory=dict)


@dataclass
class Outcome:
    """What an experiment measured: its numbers, verdict against the claim and figure."""
    experiment: Experiment
    values: dict                 # measured numbers, by name
    rows: list                   # (quantity, measured) for the report table
    agrees: str                  # "agrees", "partly", "disagrees"; "measured" (no thesis claim)
    statement: str
    figure: Path | None = None


def spec_of(exp: Experiment, label: str) -> dict:
    """The run of an experiment called ``label`` (its TOML table)."""
    for spec in exp.runs:
        if spec["label"] == label:
            return spec
    raise ConfigError(f"experiment {exp.id}: no run labelled {label!r} "
                      f"(runs: {[r['label'] for r in exp.runs]})")


def labelled(runs: dict, *labels):
    """The runs called ``labels``, in that order (an analysis names the runs it reads)."""
    missing = [lab for lab in labels if lab not in runs]
    if missing:
        raise ConfigError(f"the analysis needs runs labelled {missing}; the catalog has {list(runs)}")
    return [runs[lab] for lab in labels]


def run_all(exp: Experiment, T=None, h=None) -> dict[str, Run]:
    """Simulate every run of an experiment; returns label -> Run."""
    runs = {}
    for spec in exp.runs:
        kw = {k: v for k, v in spec.items() if k not in ("label", "adaptive", "algorithm")}
        kw.setdefault("T", T or exp.T)
        if h:
            kw.setdefault("h", h)
        if "plant_variation" in kw:
            kw["plant_variation"] = {k: tuple(v) if isinstance(v, list) else v
                                     for k, v in kw["plant_variation"].items()}
        runs[spec["label"]] = simulate(exp.plant, spec.get("algorithm", "exact"),
                                       spec.get("adaptive", False), **kw)
    return runs


steady = metrics.steady_error          # the catalog's names for the shared measures


stays_below = metrics.stays_below


settle_time = metrics.settle_time


def ed_r(run: Run, Lambda):
    """(N+1, n_links) reference velocity errors qd_lr - qd_l."""
    li = [run.meta["coordinates"].index(c) for c in run.meta["links"]]
    q, qd = (run.signature.x.get(run.x, b)[:, li] for b in ("q", "qd"))
    return run.qd_d + np.asarray(Lambda) * (run.q_d - q) - qd


def spring_torque(run: Run):
    """(N+1,) the first transmission's spring force on its motor, (K_k q)_motor, of the true
    plant (k (q_m - q_e) for the TR-robot) [Nm or N]."""
    return metrics.spring_forces(run)[:, 0]


def spring_label(run: Run) -> str:
    """Axis label of :func:`spring_torque`."""
    link, motor = run.meta["transmissions"][0]
    return f"spring (K_k q) on {motor} (N or Nm)"


def rel_err(a, b):
    """max |a - b| / max |b| (relative error of arrays)."""
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)) / np.abs(np.asarray(b))))


def _figure(runs: dict, exp: Experiment, out, spring=False, extra=None):
    """The catalog's figure of an experiment: one colour per run, one line style per signal."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    path = _fig_path(out, exp)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    styles = ["-", "--", ":", "-."]
    any_adaptive = any(r.adaptive for r in runs.values())
    n = 2 + any_adaptive + bool(spring)
    fig, ax = plt.subplots(n, 1, figsize=(8, 2.4 * n), sharex=True, constrained_layout=True)
    col = {label: colors[i % len(colors)] for i, label in enumerate(runs)}
    for label, r in runs.items():
        ax[0].semilogy(r.t, np.abs(r.link_error).max(axis=1) + 1e-16, color=col[label], label=label)
    ax[0].set(ylabel="max |q_ld - q_l|\n[m] or [rad]")
    k = 1
    if any_adaptive:
        est = []
        for label, r in runs.items():
            if r.adaptive:
                truth = r.true_estimates()           # a varying plant's change in time
                for j, p in enumerate(r.meta["p"]):
                    ax[k].plot(r.t, r.p_hat[:, j], color=col[label], ls=styles[j % 4],
                               label=label if j == 0 else None)
                    ax[k].plot(r.t, truth[:, j], color="k", lw=0.5, ls=":")
                est.append(r.p_hat)
                names = r.meta["p"]
        true = np.concatenate([r.p_true for r in runs.values() if r.adaptive])
        big = max(float(np.nanmax(np.abs(e))) for e in est)
        if big > 20 * np.abs(true).max():        # wound-up estimates: log beyond twice the truth
            symlog(ax[k], 2 * float(np.abs(true).max()), big)
        else:
            _robust_ylim(ax[k], est, next(iter(runs.values())).t, true)
        for j, p in enumerate(names):                  # the line styles' key
            ax[k].plot([], [], color="k", ls=styles[j % 4], label=f"{p}_hat")
        ax[k].plot([], [], color="k", ls=":", lw=0.5, label="true values")
        ax[k].set(ylabel="estimates\n(units of p)")
        k += 1
    for label, r in runs.items():
        for j, u in enumerate(r.input_names):
            ax[k].plot(r.t, r.u[:, j], color=col[label], ls=styles[j % 4], lw=1.0,
                       label=label if j == 0 else None)
    inputs = next(iter(runs.values())).input_names
    _robust_ylim(ax[k], [r.u for r in runs.values()], next(iter(runs.values())).t)
    ax[k].set(ylabel="inputs (held)\n[N] or [Nm]")
    for j, u in enumerate(inputs):
        ax[k].plot([], [], color="k", ls=styles[j % 4], label=u)
    ax[k].set_title("the axis shows the run after its first tenth", fontsize=9, loc="left")
    k += 1
    if spring:
        for label, r in runs.items():
            ax[k].plot(r.t, spring_torque(r), color=col[label], label=label)
        ax[k].set(ylabel=spring_label(next(iter(runs.values()))).replace(" (", "\n("))
        symlog(ax[k], 1.0, max(float(np.nanmax(np.abs(spring_torque(r)))) for r in runs.values()))
    ax[-1].set_xlabel("t [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=9, loc="upper right", ncol=2)
    title(fig, exp)
    if extra:
        extra(fig, ax)
    return _save(fig, path)


def symlog(ax, lin: float, big: float) -> None:
    """A symmetric log y axis, linear within +-``lin``, ticked at 0 and at most four decades a
    side up to ``big`` (none inside the linear band, where labels would collide)."""
    ax.set_yscale("symlog", linthresh=lin)
    big = big if np.isfinite(big) else 1e3 * lin
    lo, hi = np.ceil(np.log10(lin)), max(np.ceil(np.log10(max(big, lin))), np.ceil(np.log10(lin)))
    step = max(1, int(np.ceil((hi - lo + 1) / 4)))
    exps = [e for e in np.arange(hi, lo - 1, -step) if step == 1 or e - lo >= step / 2]   # none by the band
    decades = 10.0 ** np.array(sorted(exps))
    ax.set_yticks(np.concatenate([-decades[::-1], [0.0], decades]))
    ax.minorticks_off()


def figure_legend(fig, axes, ncol: int) -> None:
    """One legend for the figure, under its panels: every label of ``axes`` once."""
    seen = {}
    for a in axes:
        for hnd, lab in zip(*a.get_legend_handles_labels()):
            seen.setdefault(lab, hnd)
    fig.legend(list(seen.values()), list(seen), loc="outside lower center", ncol=ncol, fontsize=9)


def title(fig, exp, extra: str = "") -> None:
    """The figure's title: the experiment's id and title (and ``extra``), wrapped to the page."""
    import textwrap
    fig.suptitle("\n".join(textwrap.wrap(f"{exp.id}: {exp.title}{extra}", 90)), fontsize=10)


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        legible.save(fig, path, dpi=96)
    finally:
        plt.close(fig)
    return path


def _fig_path(out, exp):
    return Path(out) / f"exp_{exp.id.replace('.', '_')}.png"


def _verdict(ok: bool, partly=False):
    return "agrees" if ok else ("partly" if partly else "disagrees")


_rms_error = metrics.rms_error
