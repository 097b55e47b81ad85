"""An identification's report (`Identified.report`): a markdown page and a figure beside it,
what a reader checks before trusting the numbers: each fit's rows, condition number and residual;
every parameter with its standard error; the validation log's torque prediction per joint
against the floor the logs show (the link fit's residual per joint) and the sensor's noise where
it is given."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

SIDES = (("links", "link side: inertial parameters"), ("friction", "friction"),
         ("springs", "springs"), ("rotors", "rotor inertias"))


def _side(name: str, r) -> str:
    """Which fit a parameter belongs to."""
    if "coulomb" in name or "viscous" in name:
        return "friction"
    if name.startswith("k_") and name not in r.estimated:
        return "springs"
    if name.startswith("J_m_") and name not in r.estimated:
        return "rotors"
    return "links"


def write_report(r, path, noise: float | None = None) -> tuple[Path, Path]:
    """(markdown, figure) of ``r`` (an `Identified`) at ``path`` (``.md``) and beside it
    (``.png``); ``noise`` the torque sensors' noise [Nm] (1 sigma), drawn where given."""
    from codegen.files import write_text
    from codegen.plant.config import ConfigError
    path = Path(path)
    if path.suffix != ".md":
        raise ConfigError(f"report: a markdown file (.md), got {path.name!r}")
    if noise is not None and not (isinstance(noise, (int, float)) and math.isfinite(noise) and noise >= 0):
        raise ConfigError(f"report: noise is a torque [Nm] of at least 0, got {noise!r}")
    png = path.with_suffix(".png")
    _figure(r, png, noise)
    band = "noise-free logs, unfiltered" if r.cutoff is None else f"zero-phase low-pass at {r.cutoff:g} Hz"
    lines = [f"# Identification of {r.plant}", "",
             f"From the logs by weighted least squares ({band}; standard errors scaled by {r.se_scale:.3g} for "
             "the filter's correlation).", "", f"![identification]({png.name})", "",
             "| fit | rows | condition number | residual RMS |", "|---|---|---|---|"]
    for side, s in r.sides.items():
        cond = f"{s['condition']:.3g}" if "condition" in s else "one column per joint" if side == "springs" else \
            "per joint"
        res = f"{s['residual_rms']:.3g}" if "residual_rms" in s else ""
        lines.append(f"| {side} | {s['rows']} | {cond} | {res} |")
    lines += ["", "| parameter | value | standard error | relative |", "|---|---|---|---|"]
    for n, v in r.values.items():
        e = r.se[n]
        rel = f"{100 * e / abs(v):.2g} %" if math.isfinite(v) and v != 0 and math.isfinite(e) else ""
        val = f"{v:.6g}" if math.isfinite(v) else "not identified"
        lines.append(f"| `{n}` | {val} | {e:.3g} | {rel} |")
    if r.full:
        lines += ["", "Every link's ten parameters, recovered from the base ones with each link's pseudo-inertia "
                  "positive definite (`Identified.full`):", "", "| link parameter | value |", "|---|---|"]
        lines += [f"| `{n}` | {v:.6g} |" for n, v in r.full.items()]
    if r.validation is not None:
        floor = r.sides["links"].get("joint_residual")
        lines += ["", "Validation log: the link torques predicted by the identified model.", "",
                  "| joint | RMS error [Nm] | relative to the torque's RMS | the fit's residual [Nm] |",
                  "|---|---|---|---|"]
        for j, (a, rel) in enumerate(zip(r.validation["rms"], r.validation["relative"])):
            lines.append(f"| {j + 1} | {a:.3g} | {100 * rel:.2g} % | {floor[j]:.3g} |" if floor else
                         f"| {j + 1} | {a:.3g} | {100 * rel:.2g} % | |")
        if noise is not None:
            lines.append(f"\nThe torque sensors' noise: {noise:g} Nm (1 sigma, unfiltered).")
    write_text(path, "\n".join(lines) + "\n")
    return path, png


def _figure(r, png: Path, noise):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from runtime.results import legible
    val = r.validation is not None
    fig, ax = plt.subplots(1, 2 if val else 1, figsize=(8, 4.2) if val else (6.5, 4.4), layout="constrained",
                           squeeze=False)
    a = ax[0, 0]
    names = [n for n, v in r.values.items() if math.isfinite(v) and math.isfinite(r.se[n])]
    for k, (side, label) in enumerate(SIDES):
        idx = [i for i, n in enumerate(names) if _side(n, r) == side]
        if idx:
            a.semilogy(idx, [max(abs(r.values[names[i]]), 1e-300) for i in idx], "o", ms=4, color=f"C{k}", label=label)
    a.semilogy(range(len(names)), [r.se[n] for n in names], "k_", ms=7, label="its standard error")
    a.set(xlabel="parameter (the report's order)", ylabel="|value| and standard error [SI]",
          title=f"{len(names)} parameters identified")
    fig.legend(*a.get_legend_handles_labels(), loc="outside lower center", ncol=5 if val else 3, fontsize=9)
    a.grid(True, alpha=0.3)
    if val:
        a = ax[0, 1]
        j = np.arange(1, len(r.validation["rms"]) + 1)
        a.bar(j, r.validation["rms"], color="C0", label="RMS error of the prediction")
        floor = r.sides["links"].get("joint_residual")
        if floor:
            a.plot(j, floor, "k_", ms=16, mew=1.5, label="the fit's residual")
        if noise:
            a.axhline(noise, color="C3", ls="--", label=f"sensor noise {noise:g} Nm")
        a.set(xlabel="joint", ylabel="link torque error [Nm]", title="validation log: predicted torques")
        a.legend(fontsize=9)
        a.grid(True, alpha=0.3)
    fig.suptitle(f"identification of {r.plant}", fontsize=10)
    try:
        legible.save(fig, png, dpi=96)
    finally:
        plt.close(fig)
