"""Friction (issue 42) side by side: the friction-compensated controllers (``model`` and
``adaptive``) against the frictionless one, operations and ns of the deployed law and step; and
the model plant's cost per sample with its automatic substeps against one RK4 step."""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

from runtime import simulate

from .common import _interleaved
from .deployed import compiled_export

# rotor Coulomb and viscous friction of the size Gaz et al. (2019) identified on the Panda
FRICTION = (1.0, 0.3, 0.01)


def _with_friction(plant: str, folder: Path) -> str:
    from codegen.plant import config
    from studies.catalog.friction import plant_with_friction
    motors = [tr["motor"] for tr in config.load(plant).model["transmissions"]]
    return str(plant_with_friction(plant, {m: FRICTION for m in motors}, folder))


def bench_friction(work, quick):
    """``controllers``: rows (plant, algorithm, compensation) with operations, ns of the deployed
    law and step (interleaved over the compensations of one plant and algorithm) and their ratios
    to the frictionless controller; ``substeps``: rows (plant, substeps, ns per sample of a
    deployed run, its ratio to one substep). ``quick`` (the test): the flexible TR-robot, the
    exact algorithm, adaptive compensation only."""
    plants = ("flexible_tr",) if quick else ("panda_elastic",)
    algs = ("exact",) if quick else ("exact", "approximated")
    comps = ("adaptive",) if quick else ("model", "adaptive")
    rows = []
    folder = Path(tempfile.mkdtemp(dir=work))
    for plant in plants:
        fplant = _with_friction(plant, folder)
        for alg in algs:
            cases, ops = {}, {}
            for comp in ("frictionless",) + comps:
                p, fr = (plant, None) if comp == "frictionless" else (fplant, comp)
                s, _, cd = compiled_export(p, alg, work / f"friction_{plant}_{alg}_{comp}", friction=fr)
                ops[comp] = s.lib.meta["variants"][s.name]["n_instructions"][f"ctrl_{s.name}"]
                reps = 200 if quick else 20_000
                cases[f"{comp}|law"] = lambda cd=cd, r=reps: cd.bench_law(r)
                cases[f"{comp}|step"] = lambda cd=cd, r=reps: cd.bench_step(r)
            med = _interleaved(cases, 3 if quick else 7)
            for comp in comps:
                rows.append({"plant": plant, "algorithm": alg, "compensation": comp, "ops": ops[comp],
                             "ops_ratio": ops[comp] / ops["frictionless"],
                             "law_ns": med[f"{comp}|law"], "step_ns": med[f"{comp}|step"],
                             "law_ratio": med[f"{comp}|law"] / med["frictionless|law"],
                             "step_ratio": med[f"{comp}|step"] / med["frictionless|step"]})
    return {"controllers": rows, "substeps": bench_substeps(quick)}


def bench_substeps(quick):
    """The model plant's cost per sample of a deployed run (controller and plant, in C) with the
    rule's substeps against one RK4 step per sample, interleaved."""
    out = []
    for plant in ("flexible_tr",) if quick else ("flexible_tr", "panda_elastic"):
        T = 0.2 if quick else (2.0 if plant == "panda_elastic" else 10.0)
        m = simulate(plant, "exact", True, T=0.01, mode="deployed").substeps

        def run(n):
            t0 = time.perf_counter()
            r = simulate(plant, "exact", True, T=T, mode="deployed", plant_substeps=n)
            return (time.perf_counter() - t0) / (r.t.size - 1) * 1e9
        med = _interleaved({"auto": lambda: run(None), "one": lambda: run(1)}, 3 if quick else 5)
        out.append({"plant": plant, "substeps": m, "ns_auto": med["auto"], "ns_one": med["one"],
                    "ratio": med["auto"] / med["one"]})
    return out


def report(res) -> list:
    """The benchmark page's section."""
    L = ["## Friction", "",
         "The friction-compensated adaptive controllers (rotor friction 1 Nm Coulomb, 0.3 Nm s/rad "
         "viscous on every joint; `model`: the law cancels the friction it is told, `adaptive`: it "
         "estimates the rotors' coefficients online) against the same plant's frictionless "
         "controller, exported and compiled at -O2 with the bench driver: `law` the deployed "
         "function alone, `step` the exported `*_step`. Timings interleaved; ratios against the "
         "frictionless controller of the same run.", "",
         "| plant | algorithm | compensation | operations | / frictionless | law [ns] | / frictionless | step [ns] | / frictionless |",
         "|---|---|---|---|---|---|---|---|---|"]
    for r in res["controllers"]:
        L.append(f"| {r['plant']} | {r['algorithm']} | {r['compensation']} | {r['ops']} | {r['ops_ratio']:.3f} | "
                 f"{r['law_ns']:.0f} | {r['law_ratio']:.2f} | {r['step_ns']:.0f} | {r['step_ratio']:.2f} |")
    L += ["", "The model plant's substeps (`runtime.simulation.substeps`: the fewest RK4 substeps with "
          "h/m |lambda|_max <= 0.2): a deployed run's time per sample (controller and plant, in C) "
          "with the rule's substeps against one RK4 step per sample, interleaved.", "",
          "| plant | substeps | ns per sample | one substep [ns] | ratio |", "|---|---|---|---|---|"]
    for r in res["substeps"]:
        L.append(f"| {r['plant']} | {r['substeps']} | {r['ns_auto']:.0f} | {r['ns_one']:.0f} | {r['ratio']:.2f} |")
    return L
