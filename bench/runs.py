"""Controller evaluations, whole runs (exact against approximated), the remedies, the run's
figure, the integration modes and sensors, and sweeps on Dask."""
from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np


from runtime import prepare, simulate
from runtime.compiled.library import get_library

from .common import Driver, NS_PER_OP, PLAIN_OPS, _interleaved, _median, _round_robin, _time


def bench_eval(work, quick):
    """ns per controller evaluation of the flexible and rigid TR-robots' variants, round robin."""
    cases = [("flexible_tr", "exact_fixed"), ("flexible_tr", "exact_adaptive"),
             ("flexible_tr", "approximated_adaptive"), ("rigid_tr", "exact_adaptive")]
    prepared = []
    for plant, var in cases:
        lib, _ = get_library(plant)
        alg, kind = var.split("_")
        s = prepare(plant, alg, kind == "adaptive")
        prepared.append((plant, var, lib, s, Driver(lib, var, ["-O2"], work)))
    times = _round_robin([(d, s) for _, _, _, s, d in prepared], 2000 if quick else 200_000,
                         3 if quick else 9)
    out = []
    for (plant, var, lib, _, _), ns in zip(prepared, times):
        ops = lib.meta["variants"][var]["n_instructions"][f"ctrl_{var}"]
        target = 1.5 * ops * NS_PER_OP
        out.append({"plant": plant, "variant": var, "label": "Slotine-Li" if plant == "rigid_tr" else var,
                    "ns": ns, "ops": ops, "ns_per_op": ns / ops, "target_ns": target,
                    "meets": ns <= target})
    return out


def bench_runs(work, quick):
    """Whole 60 s runs: simulate() against the pure C loop, exact and approximated."""
    T, h = (2.0, 1e-3) if quick else (60.0, 1e-3)
    N = int(round(T / h))
    rows = []
    for alg in ("exact", "approximated"):
        lib, _ = get_library("flexible_tr")
        s = prepare("flexible_tr", alg, True)
        drv = Driver(lib, f"{alg}_adaptive", ["-O2"], work)
        cases = {"c_reused": lambda: drv.run_ns(s, N, h, repeat=1) * 1e-9,
                 "c_fresh": lambda: drv.run_ns(s, N, h, repeat=1, fresh=True) * 1e-9,
                 "python": lambda a=alg: _time(lambda: simulate("flexible_tr", a, True, T=T, h=h))}
        med = _interleaved(cases, 3 if quick else 9)
        rows.append({"algorithm": alg, "T": T, "h": h, "python_s": med["python"],
                     "c_loop_s": med["c_fresh"], "c_loop_reused_s": med["c_reused"],
                     "ratio": med["python"] / med["c_fresh"],
                     "ratio_reused": med["python"] / med["c_reused"],
                     "meets": med["python"] <= 1.1 * med["c_fresh"]})
    return rows


def bench_remedies(work, quick):
    """The remedies' cost: the 60 s adaptive run of the flexible TR-robot and its controller's
    operations, plain (no projection, freezing or low-pass generated) against the variant
    generated with them, switched off; interleaved in one run."""
    T = 2.0 if quick else 60.0
    rows = []
    for alg in ("exact", "approximated"):
        var = f"{alg}_adaptive"
        libs = {k: get_library("flexible_tr", remedies=k == "remedies")[0] for k in ("plain", "remedies")}
        cases = {k: (lambda a=alg, r=k == "remedies": _time(lambda: simulate("flexible_tr", a, True, T=T,
                                                                          remedies=r)))
                 for k in libs}
        med = _interleaved(cases, 3 if quick else 9)
        ops = {k: {f: lib.meta["variants"][var]["n_instructions"][f"{f}_{var}"] for f in ("ctrl", "step")}
               for k, lib in libs.items()}
        rows.append({"algorithm": alg, "T": T, "plain_s": med["plain"], "remedies_s": med["remedies"],
                     "ops": ops, "meets": ops["plain"]["ctrl"] <= 1.05 * PLAIN_OPS[alg]})
    return rows


def bench_figure(work, quick):
    """Seconds to draw and save the figure of one run (the CLI's per-run PNG), after a warm-up
    (matplotlib's import and font cache excluded): a 60 s adaptive run of the flexible TR-robot."""
    import matplotlib
    matplotlib.use("Agg")
    r = simulate("flexible_tr", "exact", True, T=2.0 if quick else 60.0)
    path = Path(work) / "figure.png"
    return {"T": r.T, "seconds": _median(lambda: _time(lambda: r.plot(path)), 1 if quick else 5),
            "target_s": 1.0}


def bench_modes(work, quick):
    """Cost and accuracy of the integration modes (exact adaptive, 60 s), and the sensors' cost.

    Accuracy: max |q_l - q_l,ref| over the run against a variable-step reference at
    rtol 1e-11; times: medians of interleaved rounds of simulate()."""
    T = 2.0 if quick else 60.0
    ref = simulate("flexible_tr", "exact", True, T=T, mode="variable", rtol=1e-11)
    cases = {"sampled, h = 1 ms": dict(mode="sampled"), "continuous, h = 1 ms": dict(mode="continuous"),
             "continuous, h = 0.1 ms": dict(mode="continuous", h=1e-4),
             "variable, rtol = 1e-6": dict(mode="variable", rtol=1e-6),
             "variable, rtol = 1e-9": dict(mode="variable", rtol=1e-9)}
    sens = dict(seed=1, noise={"q": 1e-5, "qd": 1e-3}, delay=1)
    runs = {"deployed approximated": ("approximated", dict(mode="deployed")),
            "deployed approximated, sensors": ("approximated", dict(mode="deployed", sensors=sens))}
    specs = {**{k: ("exact", kw) for k, kw in cases.items()}, **runs}
    last = {k: simulate("flexible_tr", a, True, T=T, **kw) for k, (a, kw) in specs.items()}
    wall = _interleaved({k: (lambda a=a, kw=kw: _time(lambda: simulate("flexible_tr", a, True, T=T, **kw)))
                         for k, (a, kw) in specs.items()}, 2 if quick else 7)
    rows = []
    for k, r in last.items():
        err = None
        if k in cases:                      # compare on the 10 ms grid common to every case
            step = int(round(1e-2 / r.h))
            err = float(np.abs(r.link_error[::step] - ref.link_error[::10]).max())
        rows.append({"case": k, "wall_s": wall[k], "error": err,
                     "steps": r.stats.get("accepted")})
    return rows


def bench_sweep(work, quick):
    """A Monte Carlo sweep of the 10 s adaptive case on 1 and 2 local workers, against simulate()."""
    from dask.distributed import Client, LocalCluster

    from studies.sweep import make_sweep, run_sweep
    n = 40 if quick else 1000
    data = {"plant": "flexible_tr", "algorithm": "exact", "adaptive": True, "T": 10.0, "h": 1e-3,
            "random": {"n": n, "seed": 1, "plant_params.m_e1": {"uniform": [1.0, 4.0]}}}
    warm = {**data, "random": {**data["random"], "n": 4, "seed": 99}}
    res = {"runs": n}
    singles = []
    for nw in (1, 2):
        with LocalCluster(n_workers=nw, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
                Client(cl) as c:
            run_sweep(make_sweep(warm), work / f"warm{nw}", client=c, progress=False)   # libraries loaded
            sw = make_sweep(data)
            # the plain run, measured beside the sweep (the cluster idle), so load hits both alike
            singles.append(_median(lambda: _time(lambda: simulate("flexible_tr", "exact", True, T=10.0)),
                                   3 if quick else 9))
            t0 = time.perf_counter()
            run_sweep(sw, work / f"sweep{nw}", client=c, progress=False)
            res[f"workers_{nw}_s"] = time.perf_counter() - t0
    single = res["simulate_s"] = statistics.median(singles)
    res["per_run_1_s"] = res["workers_1_s"] / n
    res["per_run_over_simulate"] = res["per_run_1_s"] / single
    res["speedup_2"] = res["workers_1_s"] / res["workers_2_s"]
    res["meets"] = res["per_run_over_simulate"] <= 1.2 and res["speedup_2"] >= 1.8
    return res
