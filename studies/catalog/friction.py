"""Issue 42's study: the elastic arms with the friction every real arm has, on the model plant
(its smooth Coulomb term, the law's own form) and on MuJoCo (dry friction, as real gears have),
along a pick-and-place path through waypoints within Franka's limits: the law told nothing
(``none``), told the truth (``model``), or estimating the rotors' friction online
(``adaptive``), exact and approximated. Measured: the tracking error along the path and at
rest after it, the payload estimate and the friction estimates against the truth."""
from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from codegen.errors import SimulationError
from codegen.files import write_text
from codegen.plant import config

from runtime import limits, simulate
from runtime.paths.trajectory import Trajectory

from .base import Outcome, _fig_path, _save, title

COMPENSATIONS = ("none", "model", "adaptive")
# Gaz et al. (IEEE RA-L 2019), the Panda's identified joint friction
# tau_f = phi1 / (1 + exp(-phi2 (qd + phi3))) - phi1 / (1 + exp(-phi2 phi3)); as this project's
# smooth Coulomb term, f_c tanh(qd / v_s) with f_c = phi1 / 2 and v_s = 2 / phi2 (the same
# height and slope at qd = -phi3; the offset phi3, at most 0.046 rad/s, is left out)
GAZ_PHI1 = (0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489)
GAZ_PHI2 = (5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336)


def _case_friction(case: dict, motors: list) -> dict:
    """coordinate -> (f_c [Nm], f_v [Nm s/rad], v_s [rad/s]) of one case on these rotors."""
    if case.get("gaz"):
        return {m: (p1 / 2, 0.0, 2 / p2) for m, p1, p2 in zip(motors, GAZ_PHI1, GAZ_PHI2)}
    return {m: (float(case["coulomb"]), float(case["viscous"]), float(case.get("velocity_scale", 0.01)))
            for m in motors}


def plant_with_friction(arm: str, fr: dict, folder: Path) -> Path:
    """The arm's plant file with a [friction] table of these values (one file per case; the
    library is the same for every case: the values are parameters)."""
    from studies.sweep import companions
    src = Path(config.load(arm).where)
    for name, content in companions(src).items():         # the files it names beside it (a URDF)
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        write_text(folder / name, content)
    table = lambda i: "{ " + ", ".join(f"{m} = {v[i]!r}" for m, v in fr.items()) + " }"   # noqa: E731
    f = folder / f"{Path(arm).stem}_friction.toml"
    write_text(f, src.read_text() + f"\n[friction]\nmotor_coulomb = {table(0)}\nmotor_viscous = "
               f"{table(1)}\nvelocity_scale = {table(2)}\n")
    return f


def _path(arm: str, waypoints, franka: str) -> Trajectory:
    """Rest to rest through the arm's waypoints within Franka's rate limits (joint by joint;
    an arm with fewer joints takes the first ones')."""
    fl, own = limits(franka), limits(arm)
    n = len(own["joints"])
    lim = {k: list(fl[k])[:n] for k in ("velocity", "acceleration", "jerk")}
    tr = Trajectory.rest_to_rest(np.asarray(waypoints, float), lim, joints=own["joints"])
    tr.check(lim, f"{arm} pick-and-place path")
    return tr


def _measure(r, dur: float, settle: float, fr: dict) -> dict:
    """Tracking error along the path after ``settle`` s and at rest (the last second), the
    payload mass estimate, and the friction estimates' relative errors (adaptive)."""
    e = np.abs(r.link_error).max(axis=1)
    out = {"status": "ok", "path_error": float(e[(r.t >= settle) & (r.t <= dur)].max()),
           "rest_error": float(e[r.t >= r.t[-1] - 1.0].max())}
    p = r.meta["p"]
    out["payload_m"] = float(r.p_hat[-1][p.index("payload_m")]) if "payload_m" in p else math.nan
    names = r.signature.x["fr_hat"].names if "fr_hat" in r.signature.x else ()
    if names:
        est = dict(zip(names, r.signature.x.get(r.x, "fr_hat")[-1]))
        out["coulomb_err"] = max(abs(est[f"{m}_coulomb_hat"] - v[0]) / v[0] for m, v in fr.items())
        out["coulomb_hat"] = [float(est[f"{m}_coulomb_hat"]) for m in fr]
        out["viscous_hat"] = [float(est[f"{m}_viscous_hat"]) for m in fr]
    return out


def tuned(o: dict) -> tuple[str, float, float, str]:
    """(label, rotors' kappa scale, friction gain, law) of the study's tuned adaptive column:
    the composite law (its prediction error is the joint torque sensors' link-side equation, which
    the motors' friction does not enter), the rotors' damping gains scaled, the friction
    estimates' gain raised."""
    scale, gf = float(o.get("kappa_m_scale", 30.0)), float(o.get("friction_gain", 1000.0))
    law = str(o.get("law", "composite"))
    return f"adaptive, {law} law, kappa_m x{scale:g}, Gamma_f {gf:g}", scale, gf, law


def _run(f, alg, comp, engine, tr, T, gains, dur, settle, fr, law=None) -> dict:
    try:
        r = simulate(str(f), alg, True, T=T, mode="deployed", reference=tr, engine=engine,
                     friction=comp, gains=gains, adaptation=law)
    except SimulationError as err:
        t = err.result.t
        return {"status": f"stops at t = {t[-1]:.3f} s" if len(t) else "stops", "path_error": math.nan,
                "rest_error": math.nan, "payload_m": math.nan}
    return _measure(r, dur, settle, fr)


def friction_study(exp, out, T=None):
    """Every arm and friction case, on the model plant and MuJoCo, with every compensation
    and both algorithms (and adaptive tuned: `tuned`)."""
    o = exp.options
    settle, hold = float(o.get("settle", 2.0)), float(o.get("hold", 2.0))
    label, scale, gf, law = tuned(o)
    engines = o.get("engines", ["model", "mujoco"])
    v, rows = {"cases": [c["name"] for c in o["cases"]], "engines": engines}, []
    with tempfile.TemporaryDirectory() as work:
        for arm in o["arms"]:
            P = arm["plant"]
            tr = _path(P, arm["waypoints"], o["limits"])
            dur = tr.duration
            TT = T or round(dur + hold, 3)
            cfg = config.load(P)
            kappa = list(cfg.gains["adaptive"]["kappa"])
            nl = len(cfg.gains["adaptive"]["Lambda"])
            strong = {"kappa": kappa[:nl] + [scale * k for k in kappa[nl:]]}
            v[f"{P}|duration"] = dur
            for engine in engines:               # the same path without friction: the baseline
                for alg in ("exact", "approximated"):
                    v[f"{P}|frictionless|{engine}|{alg}"] = m = _run(
                        P, alg, None, None if engine == "model" else engine, tr, TT, None, dur, settle, {})
                    rows.append((f"{P}, no friction, {engine}, {alg}: max |e| along the path / at rest "
                                 "[rad], payload [kg]", _row_text(m)))
            for case in o["cases"]:
                if case.get("gaz") and P != o["limits"]:
                    continue                       # Gaz et al. identified the Panda
                folder = Path(work) / f"{Path(P).stem}-{case['name'].replace(' ', '_').replace('/', '_')}"
                folder.mkdir()
                motors = [tr["motor"] for tr in cfg.model["transmissions"]]
                fr = _case_friction(case, motors)
                f = plant_with_friction(P, fr, folder)
                f_tuned = write_text(folder / f"{f.stem}_tuned.toml",
                                     f.read_text() + f"\n[gains.friction]\nGamma = {gf!r}\n")
                for engine in engines:
                    for comp in COMPENSATIONS + (label,):
                        for alg in ("exact", "approximated"):
                            t = comp == label
                            key = f"{P}|{case['name']}|{engine}|{comp}|{alg}"
                            v[key] = m = _run(f_tuned if t else f, alg, comp.split(",")[0],
                                              None if engine == "model" else engine, tr, TT, strong if t else None,
                                              dur, settle, fr, law if t else None)
                            rows.append((f"{P}, {case['name']}, {engine}, {comp}, {alg}: max |e| along the "
                                         "path / at rest [rad], payload [kg]" + (", max f_c error" if "coulomb_err" in m else ""),
                                         _row_text(m)))
    st = _statement(o, v)
    return Outcome(exp, v, rows, "measured", st, _draw(exp, o, v, _fig_path(out, exp)))


def _row_text(m):
    if m["status"] != "ok":
        return m["status"]
    pay = "-" if math.isnan(m["payload_m"]) else f"{m['payload_m']:.3f}"
    s = f"{m['path_error']:.2e} / {m['rest_error']:.2e}, {pay}"
    return s + (f", {100 * m['coulomb_err']:.0f} %" if "coulomb_err" in m else "")


def _statement(o, v):
    P = o["arms"][0]["plant"]
    case = o["cases"][min(1, len(o["cases"]) - 1)]["name"]
    label = tuned(o)[0]
    comps = COMPENSATIONS + (label,)
    parts = []
    for engine in v["engines"]:
        e = {c: v[f"{P}|{case}|{engine}|{c}|exact"] for c in comps}
        txt = ", ".join(f"{'tuned' if c == label else c} {e[c]['path_error']:.1e}" if e[c]["status"] == "ok"
                        else f"{c} {e[c]['status']}" for c in comps)
        base = v[f"{P}|frictionless|{engine}|exact"]["path_error"]
        parts.append(f"on {'the model plant' if engine == 'model' else 'MuJoCo'}: {txt} rad "
                     f"(without friction {base:.1e})")
    return (f"{P} with motor friction {case}, the exact ACTCRC's max |e| along the path after "
            f"{o.get('settle', 2.0):g} s, " + "; ".join(parts) + f" (tuned: {label}). On the model plant the "
            "smooth friction is the law's own form, and told the truth the law cancels it; on MuJoCo the "
            "friction is dry and sticks at every waypoint, where no smooth term follows it. The gradient "
            "law's payload estimate takes the motors' lag for the payload's; the composite law's "
            "prediction error, on the joint torque sensors' link-side equation, does not see the motors' friction.")


def _draw(exp, o, v, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    arms = [a["plant"] for a in o["arms"]]
    engines = v["engines"]
    fig, ax = plt.subplots(len(arms) + 1, len(engines), figsize=(8, 3.2 * (len(arms) + 1)),
                           squeeze=False, layout="constrained", sharey="row")
    comps = COMPENSATIONS + (tuned(o)[0],)
    colors = dict(zip(comps, ("C3", "C0", "C2", "C4")))
    cases = v["cases"]
    for col, engine in enumerate(engines):
        for row, P in enumerate(arms + [arms[0]]):
            a = ax[row, col]
            shown = [c for c in cases if f"{P}|{c}|{engine}|none|exact" in v]
            for comp in comps:
                for alg, ls, mk in (("exact", "-", "o"), ("approximated", "--", "s")):
                    keys = [f"{P}|{c}|{engine}|{comp}|{alg}" for c in shown]
                    x = [i for i, k in enumerate(keys) if k in v]
                    what = "payload_m" if row == len(arms) else "path_error"
                    y = [v[keys[i]][what] for i in x]
                    a.plot(x, y, ls=ls, marker=mk, color=colors[comp], mfc="none" if alg != "exact" else colors[comp],
                           label=f"{comp}, {alg}")
                    stop = [i for i in x if v[keys[i]]["status"] != "ok"]
                    if stop and row < len(arms):
                        a.plot(stop, [1.0] * len(stop), "x", color=colors[comp], ms=8)
            if row < len(arms):
                base = v[f"{P}|frictionless|{engine}|exact"]
                a.axhline(base["path_error"], color="k", ls=":", lw=0.8, label="without friction (exact)")
            a.set_xticks(range(len(shown)), shown, fontsize=9)
            a.grid(True, alpha=0.3)
            if row < len(arms):
                a.set_yscale("log")
                where = "the model plant\n(smooth friction)" if engine == "model" else "MuJoCo\n(dry friction)"
                a.set_title(f"{Path(P).stem} on {where}", fontsize=9)
                a.set_ylabel(f"max |q_ld - q_l| along the path\nafter {o.get('settle', 2.0):g} s [rad]")
            else:
                a.axhline(1.0, color="k", ls=":", lw=0.8)
                a.set_title(f"{Path(P).stem}: payload mass at the end\n(true 1 kg, dotted)", fontsize=9)
                a.set_ylabel("payload mass estimate [kg]")
                a.set_xlabel("rotor friction f_c [Nm] / f_v [Nm s/rad]")
    if any(isinstance(m, dict) and m.get("status", "ok") != "ok" for m in v.values()):
        ax[0, 0].plot([], [], "x", color="k", label="the run stops (plotted at 1 rad)")
    fig.legend(*ax[0, 0].get_legend_handles_labels(), loc="outside lower center", ncol=2, fontsize=9)
    title(fig, exp)
    return _save(fig, path)
