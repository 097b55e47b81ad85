"""Excitation design and identification (``make bench``): the elastic Panda's exciting path at
the designer's defaults, and the identification of 60 s of 1 kHz logs with each stage's share
(reading the CSV, filtering and differentiating, the least-squares fits, the consistency step)."""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

from codegen.plant.config import ROOT

NOISE = {"q": 1e-5, "q_m": 1e-5, "tau": 0.05, "u": 0.05}      # encoders [rad], torques [Nm]


def bench_identification(work, quick):
    """``design``: the Panda's excitation (10 s, 5 harmonics, 200 samples) [s], its condition
    number against a random feasible path's; ``identify``: seconds of logs and rows, and the
    seconds of each stage (one run each: these are seconds, not nanoseconds). ``quick`` (the
    test): a short design on the Panda's model (no library), and 2 s of logs of the two-link
    URDF arm (the library the recursive section builds)."""
    import runtime
    from runtime.identification import fit
    from runtime.identification.logs import read_log, write_log
    from runtime.paths.excitation import excitation
    plant = "panda_elastic"
    kw = dict(samples=20, maxiter=3) if quick else {}
    t0 = time.perf_counter()
    ex = excitation(plant, duration=10.0, harmonics=5, seed=0, **kw)
    design_s = time.perf_counter() - t0
    if quick:                   # the test: logs of the two-link URDF arm (its library the recursive section's)
        plant = str(ROOT / "tests" / "data" / "rr_elastic_urdf.toml")
        run = runtime.simulate(plant, "exact", False, T=1.0, mode="deployed")
    else:
        run = runtime.simulate(plant, "exact", False, T=ex.T, mode="deployed", reference=ex.trajectory())
    folder = Path(tempfile.mkdtemp(dir=work))
    copies = 2 if quick else 6                      # six 10 s logs (noise seeds 0-5): 60 s at 1 kHz
    logs = [write_log(run, folder / f"log{i}.csv", noise=NOISE, seed=i) for i in range(copies)]
    joints = run.meta["links"]
    t0 = time.perf_counter()
    raw = [read_log(p, joints) for p in logs]
    read_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for p, x in zip(logs, raw):
        fit._prepared(x, 10.0, 10, p)
    prepare_s = time.perf_counter() - t0
    from runtime.identification import consistent
    spent = {"fit": 0.0, "consistent": 0.0}

    def timed(f, key):
        def run(*a, **k):
            t = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                spent[key] += time.perf_counter() - t
        return run
    saved = {n: getattr(fit, n) for n in ("_links", "_springs", "_rotors")} | {"solve": consistent.solve}
    try:            # each stage timed where it runs (a difference of two whole runs is noise at these sizes)
        for n in ("_links", "_springs", "_rotors"):
            setattr(fit, n, timed(saved[n], "fit"))
        consistent.solve = timed(saved["solve"], "consistent")
        t0 = time.perf_counter()
        runtime.identify(plant, logs, consistent=True)
        consistent_s = time.perf_counter() - t0
    finally:
        for n, f in saved.items():
            setattr(consistent if n == "solve" else fit, n, f)
    fit_s = spent["fit"] - spent["consistent"]          # _links calls the consistency step
    return {"design": {"plant": plant, "seconds": design_s, "condition": ex.condition,
                       "random_condition": ex.random_condition, "quick": quick},
            "identify": {"log_seconds": float(copies * run.t[-1]), "rows": int(copies * run.t.size),
                         "signals": 4 * len(joints), "logs": copies,
                         "read_s": read_s, "prepare_s": prepare_s, "fit_s": fit_s,
                         "consistent_s": spent["consistent"], "total_s": consistent_s}}


def report(r) -> list:
    """The section of docs/benchmarks.md."""
    d, i = r["design"], r["identify"]
    total = i["total_s"]
    share = {k: i[f"{k}_s"] / total for k in ("read", "prepare", "fit", "consistent")}
    other = max(total - sum(i[f"{k}_s"] for k in ("read", "prepare", "fit", "consistent")), 0.0)   # read and prepare are timed apart
    return ["## Excitation design and identification (elastic Panda, its 1 kg payload)", "",
            f"Designing the exciting path (`runtime.excitation`, 10 s, 5 harmonics, 200 samples, SLSQP): "
            f"{d['seconds']:.1f} s; the condition number of the links' fit (the payload and the links' friction) "
            f"{d['condition']:.2f} against {d['random_condition']:.2f} for a random feasible path.", "",
            f"Identifying from {i['log_seconds']:.0f} s of 1 kHz logs ({i['rows']} rows of {i.get('signals', 28)} "
            f"signals: {i.get('logs', 6)} logs of one deployed run, each with its own sensor noise), "
            "`runtime.identify(..., consistent=True)`, one run each:", "",
            "| stage | seconds | share |", "|---|---|---|",
            f"| reading the CSV files | {i['read_s']:.2f} | {100 * share['read']:.0f} % |",
            f"| zero-phase filtering and differentiation | {i['prepare_s']:.2f} | {100 * share['prepare']:.0f} % |",
            f"| regressors and weighted least squares (links, springs, rotors) | {i['fit_s']:.2f} | "
            f"{100 * share['fit']:.0f} % |",
            f"| the consistency step (pseudo-inertia LMI, CVXPY with Clarabel) | {i['consistent_s']:.2f} | "
            f"{100 * share['consistent']:.0f} % |",
            f"| the rest (loading the plant, the regressor function) | {other:.2f} | {100 * other / total:.0f} % |",
            f"| total | {total:.2f} | |"]
