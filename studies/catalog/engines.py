"""Issue 26's study: the controllers against MuJoCo, a physics engine they were not derived
from. First with nothing left out (the MuJoCo loop must be the deployed run), then with motor
friction and motor damping the controllers are not told of, of increasing size, on the
project's sweep machinery: tracking error and estimates against the level, and where each
controller stops tracking. The rigid Slotine-Li law runs on the elastic arm through the
engine option ``plant`` (its torques on the rotors, its measurements the links)."""
from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from codegen.errors import SimulationError

from runtime import metrics, simulate

from .base import Outcome, _fig_path, _save, title

KINDS = {"motor_friction": ("motor Coulomb friction", "Nm"), "motor_damping": ("motor viscous damping", "Nm s/rad")}


def _controllers(arm: dict) -> list[tuple[str, str, str, dict]]:
    """(label, plant, algorithm, fixed engine options) of the controllers run on an arm."""
    out = [("exact ACTCRC", arm["plant"], "exact", {}), ("approximated ACTCRC", arm["plant"], "approximated", {})]
    if arm.get("rigid"):
        out.append(("rigid Slotine-Li law", arm["rigid"], "exact", {"plant": arm["plant"]}))
    return out


def _agreement(plant: str, T: float) -> tuple[dict, dict]:
    """Largest |q_l| difference [rad] between the deployed run on the model and on MuJoCo
    with nothing left out, per algorithm; and the MuJoCo runs' rows (:func:`_row`)."""
    out, rows = {}, {}
    for alg in ("exact", "approximated"):
        a = simulate(plant, alg, True, T=T, mode="deployed")
        b = simulate(plant, alg, True, T=T, mode="deployed", engine="mujoco")
        links = [a.state_names.index(c) for c in a.meta["links"]]
        out[alg] = float(np.abs(a.x[:, links] - b.x[:, links]).max())
        rows[alg] = _row(b)
    return out, rows


def _row(r) -> dict:
    return {"status": "ok", "final_error": metrics.final_error(r), "p_true": dict(zip(r.meta["p"], r.p_true)),
            **{f"p_hat.{p}": float(r.p_hat[-1, j]) for j, p in enumerate(r.meta["p"])}}


def _levels_sweep(plant, alg, fixed, kind, levels, T, workdir, client):
    """One sweep (studies.sweep, on ``client``) of ``kind`` over ``levels``: rows by level."""
    from studies.sweep import make_sweep, run_sweep
    data = {"plant": plant, "algorithm": alg, "adaptive": True, "T": T, "engine": "mujoco",
            "set": {f"engine_options.{k}": v for k, v in fixed.items()},
            "grid": {f"engine_options.{kind}": list(levels)}}
    sw = make_sweep(data, f"{plant}-{alg}-{kind}")
    rows = run_sweep(sw, Path(workdir) / f"{plant}-{alg}-{kind}", progress=False, client=client)
    return {float(r[f"engine_options.{kind}"]): r for r in rows}


def _nominal(plant, alg, fixed, T):
    """The row of the run with nothing left out (a rigid law's on the elastic arm too)."""
    try:
        return _row(simulate(plant, alg, True, T=T, mode="deployed", engine="mujoco", engine_options=fixed or None))
    except SimulationError as e:
        return {"status": str(e).split(": ", 1)[-1], "final_error": math.nan,
                "stopped_at": float(e.result.t[-1]) if len(e.result.t) else 0.0}


def _estimate_error(row, p_true) -> float:
    """|p_hat(T) - p| / |p| of a sweep row (nan where the run stopped)."""
    if row["status"] != "ok" or not p_true:
        return math.nan
    d = [row[f"p_hat.{k}"] - v for k, v in p_true.items()]
    return float(np.linalg.norm(d) / max(np.linalg.norm(list(p_true.values())), 1e-300))


def _tracks(row, tol) -> bool:
    return row["status"] == "ok" and math.isfinite(row["final_error"]) and row["final_error"] <= tol


def mujoco_friction(exp, out, T=None):
    """The elastic arms on MuJoCo: agreement with the model with nothing left out, then
    tracking and estimates against motor friction and damping."""
    T = T or exp.T
    o = exp.options
    tol, levels = float(o["track_tol"]), [float(x) for x in o["levels"]]
    v, rows, curves = {"levels": levels, "track_tol": tol}, [], {}
    from studies.sweep import dask_client
    client, cluster = dask_client()              # one cluster for every sweep of the study
    with tempfile.TemporaryDirectory() as work:
        try:
            for arm in o["arms"]:
                rows += _arm(arm, v, curves, levels, tol, T, work, client)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    st = _statement(o["arms"], v, levels, tol)
    return Outcome(exp, v, rows, "measured", st, _draw(exp, curves, levels, tol, o, _fig_path(out, exp)))


def _arm(arm, v, curves, levels, tol, T, work, client) -> list:
    """One arm's agreement and sweeps into ``v`` and ``curves``; returns its report rows."""
    P, rows = arm["plant"], []
    agree, agreed = _agreement(P, T)
    v[f"{P}_agreement"] = agree
    rows += [(f"{P} {alg}: max |q_l| MuJoCo - model, nothing left out [rad]", f"{e:.1e}")
             for alg, e in agree.items()]
    for label, plant, alg, fixed in _controllers(arm):
        nominal = agreed[alg] if plant == P and not fixed else _nominal(plant, alg, fixed, T)
        for kind in KINDS:
            by = _levels_sweep(plant, alg, fixed, kind, levels, T, work, client)
            curves[(P, label, kind)] = (nominal, by)
            v[f"{P}|{label}|{kind}"] = r = _summary(nominal, by, levels, tol)
            rows.append((f"{P} {label}, {KINDS[kind][0]}: tracks (max |e| last 10 % <= {tol:g} rad)",
                         _stops_text(nominal, r, levels, KINDS[kind][1])))
            if any(math.isfinite(x) for x in r["estimate_error"]):
                rows.append((f"{P} {label}, {KINDS[kind][0]}: |p_hat(T) - p| / |p| at "
                             f"{', '.join(f'{L:g}' for L in levels)} {KINDS[kind][1]}",
                             ", ".join(f"{x:.2g}" for x in r["estimate_error"])))
    return rows


def _summary(nominal, by, levels, tol) -> dict:
    """The measured numbers of one controller against one kind of friction: errors, estimates,
    ``tracks_to`` (the largest level below the first that does not track; 0 if only the
    frictionless run does; None if not even that) and ``stops_at`` (that first level)."""
    first = next((L for L in levels if not _tracks(by[L], tol)), None)
    ok = _tracks(nominal, tol)
    return {"nominal": nominal["final_error"], "nominal_status": nominal["status"],
            "stopped_at": nominal.get("stopped_at"),
            "errors": [by[L]["final_error"] if by[L]["status"] == "ok" else math.nan for L in levels],
            "status": [by[L]["status"] for L in levels],
            "m_hat": [by[L].get("p_hat.payload_m", math.nan) if by[L]["status"] == "ok" else math.nan for L in levels],
            "estimate_error": [_estimate_error(by[L], nominal.get("p_true")) for L in levels],
            "stops_at": first if ok else 0.0,
            "tracks_to": None if not ok else max([0.0] + [L for L in levels if first is None or L < first])}


def _stops_text(nominal, r, levels, unit):
    if r["tracks_to"] is None:
        why = "stops" if nominal["status"] != "ok" else f"max |e| {nominal['final_error']:.1e} rad"
        return f"not even with nothing left out ({why}"\
               + (f" at t = {nominal['stopped_at']:.3f} s)" if "stopped_at" in nominal else ")")
    if r["stops_at"] is None:
        return f"at every level (to {levels[-1]:g} {unit})"
    return f"up to {r['tracks_to']:g} {unit}; not at {r['stops_at']:g} {unit}"


def _statement(arms, v, levels, tol):
    parts = []
    for arm in arms:
        P = arm["plant"]
        ag = v[f"{P}_agreement"]
        parts.append(f"{P}: with nothing left out the MuJoCo loop is the model's to "
                     f"{max(ag.values()):.0e} rad")
        for kind, (name, unit) in KINDS.items():
            e = v[f"{P}|exact ACTCRC|{kind}"]
            parts.append(f"with {name} the exact ACTCRC tracks within {tol:g} rad "
                         + (f"up to {e['tracks_to']:g} {unit}, not at {e['stops_at']:g}" if e["stops_at"] is not None
                            else f"at every level to {levels[-1]:g} {unit}"))
        if arm.get("rigid"):
            rg = v[f"{P}|rigid Slotine-Li law|motor_friction"]
            parts.append("the rigid Slotine-Li law on the elastic arm stops even with nothing left out"
                         + (f" (t = {rg['stopped_at']:.2f} s)" if rg["stopped_at"] is not None else "")
                         if rg["tracks_to"] is None else "the rigid law tracks with nothing left out")
    m = v[f"{arms[0]['plant']}|exact ACTCRC|motor_friction"]["m_hat"]
    return ("; ".join(parts) + ". Friction the law is not told of is a torque its model lacks: the payload "
            f"estimate drifts from the true 1 kg to {m[0]:.3f} kg at {levels[0]:g} Nm and {m[-1]:.2f} kg at "
            f"{levels[-1]:g} Nm.")


def _draw(exp, curves, levels, tol, o, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 2, figsize=(8, 7.5), sharex="col", layout="constrained")
    styles = ["-", "--", ":"]
    for col, (kind, (name, unit)) in enumerate(KINDS.items()):
        for (P, label, k), (nominal, by) in curves.items():
            if k != kind:
                continue
            arm = [a["plant"] for a in o["arms"]].index(P)
            color = {"exact ACTCRC": "C0", "approximated ACTCRC": "C1", "rigid Slotine-Li law": "C2"}[label]
            err = [by[L]["final_error"] if by[L]["status"] == "ok" else math.nan for L in levels]
            ls, mk = styles[arm], {"exact ACTCRC": "o", "approximated ACTCRC": "s"}.get(label, "^")
            mfc = "none" if label == "approximated ACTCRC" else color
            if np.isfinite(err).any():
                ax[0, col].loglog(levels, err, ls=ls, marker=mk, mfc=mfc, ms=6, color=color, label=f"{P}, {label}")
            stopped = [L for L in levels if by[L]["status"] != "ok"]
            if stopped:
                ax[0, col].plot(stopped, [1.0] * len(stopped), "x", color=color, ms=8,
                                label=f"{P}, {label}: the run stops (plotted at 1 rad)")
            m = [by[L].get("p_hat.payload_m", math.nan) if by[L]["status"] == "ok" else math.nan for L in levels]
            if np.isfinite(m).any():
                ax[1, col].semilogx(levels, m, ls=ls, marker=mk, mfc=mfc, ms=6, color=color, label=f"{P}, {label}")
        ax[0, col].axhline(tol, color="k", ls=":", lw=0.8, label=f"tracking threshold {tol:g} rad")
        ax[0, col].set(ylabel="max |q_ld - q_l|, last 10 % of T [rad]", title=f"{name} on every rotor",
                       xscale="log", yscale="log")
        ax[1, col].axhline(float(o["true_mass"]), color="k", ls=":", lw=0.8, label=f"true payload ({o['true_mass']:g} kg)")
        ax[1, col].set(ylabel="Panda's payload mass estimate at T [kg]", xlabel=f"{name} [{unit}]")
        for a in ax[:, col]:
            a.grid(True, which="both", alpha=0.3)
        ax[1, col].legend(fontsize=9, loc="upper left")
    fig.legend(*ax[0, 0].get_legend_handles_labels(), loc="outside lower center", ncol=2, fontsize=9)
    title(fig, exp)
    return _save(fig, path)
