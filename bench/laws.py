"""The adaptive laws side by side: each law's controller (exact and approximated,
flexible TR-robot and elastic Panda), its CasADi operations, ns per evaluation of the deployed
law and of the exported step that wraps it, against the gradient law's."""
from __future__ import annotations

from codegen.derive.names import algorithm
from codegen.plant.config import LAW_GAINS, law_refusal, load

from .common import _interleaved
from .deployed import compiled_export

LAWS = tuple(LAW_GAINS)
PLANTS = ("flexible_tr", "panda_elastic")


def bench_laws(work, quick):
    """Rows (plant, algorithm, law): operations, ns of the deployed law and step (interleaved
    over the laws of one plant and algorithm), or why the law is refused. ``quick`` (the test):
    flexible_tr and two laws only (each law's export builds a library of its own)."""
    rows = []
    plants, laws = (PLANTS[:1], ("gradient", "composite")) if quick else (PLANTS, LAWS)
    for plant in plants:
        elastic = load(plant).elastic
        for alg in ("exact", "approximated"):
            cases, ops, refused = {}, {}, {}
            for law in laws:
                why = law_refusal(law, alg, algorithm(alg).accelerations, "plant", elastic)
                if why:
                    refused[law] = {"plant": plant, "algorithm": alg, "law": law, "refused": why}
                    continue
                s, _, cd = compiled_export(plant, alg, work / f"laws_{plant}_{alg}_{law}", law)
                ops[law] = s.lib.meta["variants"][s.name]["n_instructions"][f"ctrl_{s.name}"]
                reps = 200 if quick else (20_000 if plant == "panda_elastic" else 200_000)
                cases[f"{law}|law"] = lambda cd=cd, r=reps: cd.bench_law(r)
                cases[f"{law}|step"] = lambda cd=cd, r=reps: cd.bench_step(r)
            med = _interleaved(cases, 3 if quick else 7)
            for law in laws:
                if law in refused:
                    rows.append(refused[law])
                    continue
                rows.append({"plant": plant, "algorithm": alg, "law": law, "ops": ops[law],
                             "law_ns": med[f"{law}|law"], "step_ns": med[f"{law}|step"],
                             "ops_ratio": ops[law] / ops["gradient"],
                             "law_ratio": med[f"{law}|law"] / med["gradient|law"],
                             "step_over_law": med[f"{law}|step"] / med[f"{law}|law"]})
    return rows


def report(rows) -> list:
    """The benchmark page's section."""
    L = ["## Adaptive laws side by side", "",
         "Each law's adaptive controller, exported and compiled at -O2 with the bench driver: `law` "
         "the generated deployed function alone, `step` one call of the exported `*_step` that wraps "
         "it (checks, packing, clipping, the Euler step of its states, the filters and P included). "
         "Operations: the sampled controller's (`Function.n_instructions`). Timings interleaved "
         "over the laws of one plant and algorithm; ratios against the gradient law of the same run.",
         "", "| plant | algorithm | law | operations | / gradient | law [ns] | / gradient | step [ns] | step / law |",
         "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "refused" in r:
            L.append(f"| {r['plant']} | {r['algorithm']} | {r['law']} | refused: "
                     f"{r['refused'].split(': ', 1)[-1]} | | | | | |")
            continue
        L.append(f"| {r['plant']} | {r['algorithm']} | {r['law']} | {r['ops']} | {r['ops_ratio']:.2f} | "
                 f"{r['law_ns']:.0f} | {r['law_ratio']:.2f} | {r['step_ns']:.0f} | {r['step_over_law']:.2f} |")
    return L
