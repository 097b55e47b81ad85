"""``make bench``: exact against approximated, compiled against naive, measured side by side.

Every figure is the median of repeated runs after a warm-up, in one invocation;
ratios are taken pair by pair. Writes ``results/bench.json``,
``docs/benchmarks.md`` and ``results/bench_scaling.png``.
"""
from __future__ import annotations

import ctypes
import json
import os
import platform
import shutil
import statistics
import subprocess
import tempfile
import time
from datetime import date
from pathlib import Path

import numpy as np

from codegen.config import ROOT

from codegen.csource import bench_driver
from runtime import initial_state, prepare, simulate
from runtime.library import get_library
from runtime.prepare import plain_law

PLAIN_OPS = {"exact": 545, "approximated": 260}   # the adaptive laws' operations before the remedies
NS_PER_OP = 0.45                       # casadi-notes.md: generated C on this kind of machine
OPT_LEVELS = {"-O0": ["-O0"], "-O1": ["-O1"], "-O2": ["-O2"], "-O3 -march=native": ["-O3", "-march=native"]}
_dbl = ctypes.POINTER(ctypes.c_double)

def _round_robin(cases, reps, rounds):
    """Median ns per call of each (driver, setup), measured in interleaved rounds, so that a
    burst of load on this shared machine hits every case alike."""
    samples = [[] for _ in cases]
    for d, s in cases:
        d.eval_ns(s, reps=reps, repeat=1)                 # warm-up
    for _ in range(rounds):
        for i, (d, s) in enumerate(cases):
            samples[i].append(d.eval_ns(s, reps=reps, repeat=1, warm=False))
    return [statistics.median(x) for x in samples]


def _median(f, repeat, warm=True):
    if warm:
        f()                                      # warm-up
    return statistics.median(f() for _ in range(repeat))


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


class Driver:
    """The generated C of a library compiled with a timing driver, at one optimization level."""

    def __init__(self, lib, variant: str, flags, workdir: Path):
        import casadi as ca
        meta = lib.meta
        self.lib = lib
        fn, step = f"ctrl_{variant}", f"step_{variant}"
        f = lib.function(fn)
        self.fn, self.step = fn, step
        src = bench_driver(meta["plant"], f, step)
        d = Path(tempfile.mkdtemp(dir=workdir))
        csrc = meta["casadi_sources"]
        for name in [*csrc, *(c[:-2] + ".h" for c in csrc), f"{meta['plant']}.h", meta["header"], "loops.c"]:
            shutil.copy(lib.dir / name, d / name)
        (d / "driver.c").write_text(src)
        t0 = time.perf_counter()
        subprocess.run(["gcc", *flags, "-fPIC", "-shared", "-fno-semantic-interposition", "-o",
                        "bench.so", *csrc, "loops.c", "driver.c", "-lm"],
                       cwd=d, check=True, capture_output=True)
        self.compile_s = time.perf_counter() - t0
        self.cdll = ctypes.CDLL(str(d / "bench.so"))
        del ca

    def eval_ns(self, setup, reps=200_000, repeat=7, warm=True):
        """Median ns per controller evaluation at a state near the start of the run."""
        fn = getattr(self.cdll, f"bench_{self.fn}")
        fn.restype = ctypes.c_double
        fn.argtypes = [ctypes.c_longlong, ctypes.c_double, _dbl, _dbl, _dbl, ctypes.c_double, _dbl]
        sig = setup.variant.signature
        x = np.zeros(sig.x.size)
        x[:3] = [0.1, 0.2, 0.25] if x.size > 3 else x[:3]
        z = np.zeros(max(sig.z.size, 1))
        out = np.zeros(8)
        th = np.ascontiguousarray(setup.theta)
        ptr = lambda a: a.ctypes.data_as(_dbl)  # noqa: E731
        return _median(lambda: fn(reps, 0.3, ptr(x), ptr(z), ptr(th), 1e-3, ptr(out)), repeat, warm)

    def run_ns(self, setup, N, h, repeat=5, fresh=False):
        """Median ns of one whole run in C; ``fresh``: into newly allocated result buffers."""
        fn = getattr(self.cdll, f"bench_run_{self.step}")
        fn.restype = ctypes.c_double
        fn.argtypes = [ctypes.c_longlong, ctypes.c_double] + [_dbl] * 6 + [ctypes.c_int]
        sig = setup.variant.signature
        X, U, Y = (np.empty((N + 1, max(n, 1))) for n in (sig.x.size, sig.u.size, sig.y.size))
        x0 = initial_state(setup)
        z0 = np.zeros(max(sig.z.size, 1))
        ptr = lambda a: np.ascontiguousarray(a).ctypes.data_as(_dbl)  # noqa: E731
        return _median(lambda: fn(N, h, ptr(x0), ptr(z0), ptr(setup.theta), ptr(X), ptr(U), ptr(Y),
                                  int(fresh)), repeat)


# -- the naive baseline ------------------------------------------------------------------

class Naive:
    """What a user would write without this project: SymPy lambdified, stepped from Python."""

    def __init__(self, plant, algorithm, adaptive):
        import sympy as sp
        from codegen import config
        from codegen.build import derive_plant, variants
        from codegen.controller import Derivation
        cfg = config.load(plant)
        model, _, par = derive_plant(cfg)
        v = next(v for v in variants(model, par) if v.name == f"{algorithm}_{'adaptive' if adaptive else 'fixed'}")
        d = Derivation(par, v)
        self.setup = prepare(plant, algorithm, adaptive)
        self.progs = (d.controller(), d.dynamics())
        self.compiled = []
        from codegen.program import total_derivative
        for prog in self.progs:
            steps = []
            for st in prog.steps:
                if st.deriv is not None:      # what a user would do: differentiate symbolically
                    d = total_derivative(st.deriv, prog.rates, st.order).subs({z: 0 for z in st.zero})
                    mats = [d]
                else:
                    mats = [st.expr] if st.expr is not None else [st.A, st.b]
                args = sorted(set().union(*(M.free_symbols for M in mats)), key=lambda s: s.name)
                fs = [sp.lambdify(args, list(M), "math") for M in mats]
                steps.append((st.target, args, fs, len(mats) == 2, [M.shape for M in mats]))
            outs = {k: (sorted(M.free_symbols, key=lambda s: s.name), sp.lambdify(
                sorted(M.free_symbols, key=lambda s: s.name), list(M), "math"))
                    for k, M in prog.outputs.items()}
            self.compiled.append((prog.inputs, steps, outs))

    def _call(self, which, values):
        inputs, steps, outs = self.compiled[which]
        env = {}
        for name, syms in inputs.items():
            env.update(zip(syms, values[name]))
        for target, args, fs, is_solve, shapes in steps:
            a = [env[s] for s in args]
            if is_solve:
                A = np.array(fs[0](*a)).reshape(shapes[0])
                val = np.linalg.solve(A, np.array(fs[1](*a), dtype=float))
            else:
                val = fs[0](*a)
            env.update(zip(target, val))
        return {k: np.array(f(*[env[s] for s in args]), dtype=float) for k, (args, f) in outs.items()}

    def ctrl(self, t, x, h):
        return self._call(0, {"t": [t], "x": x, "z": [], "theta": self.setup.theta, "h": [h]})["u"]

    def dyn(self, t, x, u):
        return self._call(1, {"t": [t], "x": x, "u": u, "theta": self.setup.theta})["xdot"]

    def rk4(self, T, h):
        """Fixed-step loop as docs/conventions.md (controller once per step, held input)."""
        x = initial_state(self.setup)
        N = int(round(T / h))
        X = np.empty((N + 1, x.size))
        X[0] = x
        for n in range(N):
            t = n * h
            u = self.ctrl(t, x, h)
            k1 = self.dyn(t, x, u)
            k2 = self.dyn(t + h / 2, x + h / 2 * k1, u)
            k3 = self.dyn(t + h / 2, x + h / 2 * k2, u)
            k4 = self.dyn(t + h, x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            X[n + 1] = x
        return X

    def solve_ivp(self, T, rtol=1e-8, atol=1e-10):
        """scipy's adaptive integrator with the controller in the right-hand side."""
        from scipy.integrate import solve_ivp
        return solve_ivp(lambda t, x: self.dyn(t, x, self.ctrl(t, x, 1e-3)), (0, T),
                         initial_state(self.setup), method="RK45", rtol=rtol, atol=atol)


# -- the benchmark -----------------------------------------------------------------------

def _time(f):
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def _interleaved(cases: dict, rounds: int) -> dict:
    """Median of each measurement (a function returning a number) over interleaved rounds,
    after one warm-up call each, so that a burst of load on this shared machine hits all alike."""
    for f in cases.values():
        f()
    samples = {k: [] for k in cases}
    for _ in range(rounds):
        for k, f in cases.items():
            samples[k].append(f())
    return {k: statistics.median(v) for k, v in samples.items()}


def bench_eval(work, quick):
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


def bench_deployed(work, quick):
    """ns per exported step against the law alone; the example's closed loop against the C loops."""
    from codegen.csource import render
    from runtime.export import export
    T, h = (2.0, 1e-3) if quick else (60.0, 1e-3)
    N = int(round(T / h))
    rows = []
    for alg in ("exact", "approximated"):
        s = prepare("flexible_tr", alg, True)
        d = export("flexible_tr", alg, True, out=work / f"export_{alg}")
        dep = s.lib.meta["variants"][s.name]["deployed"]
        P, M = dep["prefix"], dep["prefix"].upper()
        import casadi as ca
        dl = ca.external(f"{P}_dctrl", str(s.lib.path))
        exact = s.variant.capabilities["takes_measurements"]
        nth = sum(b["size"] for b in dep["signature"]["theta"])
        src = render("bench_deployed.c", P=P, M=M, exact=exact, nl=len(s.lib.meta["links"]),
                     sz_arg=max(dl.sz_arg(), 6), sz_res=max(dl.sz_res(), 4), sz_iw=max(dl.sz_iw(), 1),
                     sz_w=max(dl.sz_w(), 1), nx=dl.size1_in(1), nz1=max(dl.size1_in(2), 1),
                     nmeas1=max(dl.size1_in(3), 1), nth=nth, ny1=max(dl.size1_out(1), 1),
                     nxc1=max(dl.size1_out(3), 1))
        (d / "bench_deployed.c").write_text(src)
        srcs = [str(f) for f in d.glob("*.c") if f.name not in ("example.c", "controller.c")]
        proc = subprocess.run(["gcc", "-O2", "-fPIC", "-shared", "-o", "bench.so", *srcs, "-lm"],
                              cwd=d, capture_output=True, text=True)
        if proc.returncode:
            raise RuntimeError(f"compiling the deployed bench driver failed:\n{proc.stderr[-3000:]}")
        cd = ctypes.CDLL(str(d / "bench.so"))
        for fn in ("bench_step", "bench_law"):
            getattr(cd, fn).restype = ctypes.c_double
            getattr(cd, fn).argtypes = [ctypes.c_longlong]
        cd.bench_closed_loop.restype = ctypes.c_double
        cd.bench_closed_loop.argtypes = [ctypes.c_longlong, ctypes.c_double, _dbl]
        lib, _ = get_library("flexible_tr")
        drv = Driver(lib, s.name, ["-O2"], work)
        reps = 2000 if quick else 100_000
        last = np.zeros(3)
        cases = {"step": lambda: cd.bench_step(reps), "law": lambda: cd.bench_law(reps),
                 "sampled_ctrl": lambda: drv.eval_ns(s, reps=reps, repeat=1, warm=False),
                 "example_loop": lambda: cd.bench_closed_loop(N, h, last.ctypes.data_as(_dbl)) * 1e-9,
                 "runtime_sampled_loop": lambda: drv.run_ns(s, N, h, repeat=1) * 1e-9,
                 "runtime_deployed": lambda a=alg: _time(lambda: simulate("flexible_tr", a, True, T=T,
                                                                          h=h, mode="deployed"))}
        med = _interleaved(cases, 3 if quick else 7)
        rows.append({"algorithm": alg, "T": T, "h": h, **med,
                     "step_over_law": med["step"] / med["law"],
                     "meets": med["step"] <= 1.2 * med["law"]})
    return rows


def example_errors(d: Path, s, T: float):
    """(max |q_ld - q_l| over the last 10 s, max relative estimate error at T) of ``./example``."""
    out = subprocess.run(["./example", f"{T:g}", "1e-3"], cwd=d, check=True, capture_output=True, text=True).stdout
    X = np.loadtxt(out.splitlines()[1:], delimiter=",")
    meta, t = s.lib.meta, X[:, 0]
    des = np.array(s.lib.function("desired").map(len(t))(
        t.reshape(1, -1), [s.params[k] for k in meta["parameters"]],
        [s.trajectory[k] for k in meta["trajectory"]])[0]).T
    li = [meta["coordinates"].index(c) for c in meta["links"]]
    e = float(np.abs(des - X[:, 1:][:, li])[t >= T - min(10.0, T / 2)].max())
    p_hat = X[-1, 1:][s.signature.x["p_hat"].slice]
    return e, float(np.abs(p_hat - s.p_true).max() / np.abs(s.p_true).max())


def bench_targets(work, quick):
    """The exported controllers on their targets: ``./example --bench`` (median and maximum
    step) in double and single precision with their 60 s closed loops' errors, and the
    Cortex-M4F / M7 builds (code size, stack of init and step) of every shipped plant's
    adaptive controllers (not in quick mode)."""
    import re
    from codegen.config import data_dir
    from runtime.export import export
    T = 4.0 if quick else 60.0
    rows, arm = [], []
    for alg in ("exact", "approximated"):
        s = prepare("flexible_tr", alg, True)
        for precision in ("double", "single"):
            d = export("flexible_tr", alg, True, out=work / f"target_{alg}_{precision}", precision=precision)
            subprocess.run(["make", "-s", "example"], cwd=d, check=True, capture_output=True)
            r = subprocess.run(["./example", "--bench", str(2000 if quick else 100_000)], cwd=d, check=True,
                               capture_output=True, text=True).stdout
            med, mx = (float(x) for x in re.search(r"median (\d+) ns, max (\d+) ns", r).groups())
            e, p_err = example_errors(d, s, T)
            rows.append({"algorithm": alg, "precision": precision, "median_ns": med, "max_ns": mx,
                         "steady": e, "p_err": p_err, "T": T})
    plants = [] if quick else sorted(p.stem for p in (data_dir() / "plants").glob("*.toml"))
    if shutil.which("arm-none-eabi-gcc"):          # quick (the tests): tests/test_targets.py builds them
        for plant in plants:
            algs = ["exact", "approximated"] if prepare(plant, "exact", True).cfg["model"].get("transmissions") else ["exact"]
            for alg in algs:
                for precision in ("double", "single"):
                    d = export(plant, alg, True, out=work / f"arm_{plant}_{alg}_{precision}", remedies=False,
                               precision=precision)
                    for cpu in ("cortex-m4", "cortex-m7"):
                        out = subprocess.run(["make", "-s", cpu], cwd=d, check=True, capture_output=True,
                                             text=True).stdout
                        text, data = re.search(r"^\s*(\d+)\s+(\d+)\s+\d+\s+\d+\s+\w+\s+\(TOTALS\)", out, re.M).groups()
                        st = dict(re.findall(r"stack of \w+_(init|step): (\d+) bytes", out))
                        arm.append({"plant": plant, "algorithm": alg, "precision": precision, "cpu": cpu,
                                    "text": int(text), "data": int(data), "stack_init": int(st["init"]),
                                    "stack_step": int(st["step"])})
    return {"example": rows, "arm": arm}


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


def bench_naive(runs, quick):
    Tn = 0.05 if quick else 1.0
    naive = Naive("flexible_tr", "exact", True)
    rk4 = _median(lambda: _time(lambda: naive.rk4(Tn, 1e-3)), 1 if quick else 3) / Tn
    ivp = _median(lambda: _time(lambda: naive.solve_ivp(Tn)), 1 if quick else 3) / Tn
    exact = next(r for r in runs if r["algorithm"] == "exact")
    per_s = {"project simulate() exact adaptive": exact["python_s"] / exact["T"],
             "project C loop exact adaptive": exact["c_loop_s"] / exact["T"]}
    appr = next(r for r in runs if r["algorithm"] == "approximated")
    per_s["project simulate() approximated adaptive"] = appr["python_s"] / appr["T"]
    return {"simulated_s": Tn, "naive_rk4_s_per_sim_s": rk4, "naive_solve_ivp_s_per_sim_s": ivp,
            "speedups": {k: {"over_rk4": rk4 / v, "over_solve_ivp": ivp / v} for k, v in per_s.items()},
            "meets": rk4 / per_s["project simulate() exact adaptive"] >= 300}


def bench_generation(work, quick):
    from codegen import build as b
    from codegen import config
    out = {}
    cfg = config.load("flexible_tr")
    gen = work / "gen"
    cold = _time(lambda: b.build_config(cfg, gen))
    out["cold_s"] = cold
    out["cold_parts_s"] = dict(b.LAST_TIMINGS)
    out["unchanged_s"] = _median(lambda: _time(lambda: b.build_config(cfg, gen)), 3)
    lib, _ = get_library("flexible_tr")
    s = prepare("flexible_tr", "exact", True)
    drivers = {name: Driver(lib, "exact_adaptive", flags, work) for name, flags in OPT_LEVELS.items()}
    times = _round_robin([(d, s) for d in drivers.values()], 2000 if quick else 100_000,
                         3 if quick else 9)
    levels = {name: {"compile_s": d.compile_s, "eval_ns": ns}
              for (name, d), ns in zip(drivers.items(), times)}
    out["levels"] = levels
    out["meets"] = cold < 15 and out["unchanged_s"] < 1
    return out


def bench_scaling(work, quick):
    from codegen import build as b
    from codegen.chain import chain_model, chain_values
    ns = [1, 2] if quick else [1, 2, 3, 4, 5, 6]
    rows = []
    for n in ns:
        cfg = {"name": f"chain{n}", "path": f"chain{n}", "model": chain_model(n),
               "parameters": chain_values(n), "trajectory": {"a": 0.3, "omega": 1.0},
               "gains": {"adaptive": {"Lambda": [4.0] * n, "kappa": [50.0] * (2 * n), "Gamma": [10.0]}}}
        t0 = time.perf_counter()
        d = b.build_config(cfg, work / "chains", only=["exact_adaptive"])
        total = time.perf_counter() - t0
        meta = json.loads((d / "meta.json").read_text())
        ops = meta["variants"]["exact_adaptive"]["n_instructions"]["ctrl_exact_adaptive"]
        row = {"n": n, "total_s": total, **{k: v for k, v in b.LAST_TIMINGS.items()}, "ops": ops}
        from runtime.library import Library
        lib = Library(d)
        theta = _chain_theta(lib, cfg)
        drv = Driver(lib, "exact_adaptive", ["-O2"], work)

        class S:                          # the few fields eval_ns needs
            variant = lib.variants["exact_adaptive"]
        S.theta = theta
        row["eval_ns"] = drv.eval_ns(S, reps=1000 if quick else 20_000, repeat=3)
        rows.append(row)
    if len(rows) >= 3:
        lnn = np.log([r["n"] for r in rows])
        for key in ("ops", "eval_ns", "total_s"):
            rows_fit = np.polyfit(lnn[1:], np.log([r[key] for r in rows][1:]), 1)[0]
            for r in rows:
                r.setdefault("fit", {})
            rows[-1]["fit"][key] = float(rows_fit)
    return rows


def _chain_theta(lib, cfg):
    meta, p, g = lib.meta, cfg["parameters"], cfg["gains"]["adaptive"]
    layout = lib.variants["exact_adaptive"].signature.theta
    return layout.pack({
        "ctrl": p, "plant": p, "vary_amp": [0.0] * len(meta["varying"]),
        "vary_omega": [0.0] * len(meta["varying"]), "Lambda": g["Lambda"], "kappa": g["kappa"],
        "Gamma": g["Gamma"], "traj": cfg["trajectory"], "umax": {u: 1e300 for u in meta["inputs"]},
        **plain_law(meta, layout)})


def plot_scaling(rows, path: Path):
    """Operations, evaluation time and generation time of the exact adaptive controller of
    planar chains of n elastic links (log-log)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    n = np.array([r["n"] for r in rows])
    fig, ax = plt.subplots(1, 3, figsize=(13, 4.3), constrained_layout=True)
    ax[0].loglog(n, [r["ops"] for r in rows], "o-", label="controller operations")
    ax[0].loglog(n, rows[1]["ops"] * (n / 2.0) ** 3, "k:", label="n^3 (through n = 2)")
    ax[1].loglog(n, [r["eval_ns"] for r in rows], "o-", label="one controller evaluation")
    for key, lab in (("derive_s", "derive (SymPy)"), ("codegen_s", "generate C (CasADi)"),
                     ("compile_s", "compile (gcc)"), ("total_s", "total")):
        ax[2].loglog(n, [r[key] for r in rows], "o-", label=lab)
    for a, t, y in zip(ax, ("operation count", "evaluation time", "generation time"),
                       ("CasADi operations", "time per evaluation [ns]", "time [s]")):
        a.set(xlabel="elastic links n", ylabel=y, title=t)
        a.set_xticks(n, [str(k) for k in n])
        a.minorticks_off()
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle("Scaling of planar chains, all joints elastic, exact adaptive ACTCRC (make bench)")
    fig.savefig(path, dpi=90)
    plt.close(fig)


def bench(out=ROOT / "results", docs=ROOT / "docs", quick=False):
    """Run every benchmark in this one invocation; write JSON and the Markdown table."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    out, docs = Path(out), Path(docs)
    out.mkdir(parents=True, exist_ok=True)
    docs.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as w:
        work = Path(w)
        res = {"date": date.today().isoformat(), "cpu": cpu_model(), "quick": quick}
        print("controller evaluations ...", flush=True)
        res["eval"] = bench_eval(work, quick)
        print("whole runs ...", flush=True)
        res["runs"] = bench_runs(work, quick)
        print("remedies ...", flush=True)
        res["remedies"] = bench_remedies(work, quick)
        print("deployed controllers ...", flush=True)
        res["deployed"] = bench_deployed(work, quick)
        print("targets (example --bench, single precision, Cortex-M) ...", flush=True)
        res["targets"] = bench_targets(work, quick)
        print("integration modes and sensors ...", flush=True)
        res["modes"] = bench_modes(work, quick)
        print("figures ...", flush=True)
        res["figure"] = bench_figure(work, quick)
        print("sweeps ...", flush=True)
        res["sweep"] = bench_sweep(work, quick)
        print("naive baselines ...", flush=True)
        res["naive"] = bench_naive(res["runs"], quick)
        print("generation ...", flush=True)
        res["generation"] = bench_generation(work, quick)
        print("scaling ...", flush=True)
        res["scaling"] = bench_scaling(work, quick)
    (out / "bench.json").write_text(json.dumps(res, indent=1))
    plot_scaling(res["scaling"], out / "bench_scaling.png")
    if not quick:
        shutil.copy(out / "bench_scaling.png", docs / "bench_scaling.png")
    md = markdown(res)
    (docs / "benchmarks.md" if not quick else out / "benchmarks-quick.md").write_text(md)
    print(md)
    return res


def _yes(ok):
    return "yes" if ok else "**no**"


def _md_runs(res) -> list:
    L = []
    L += ["", "## Whole run: adaptive ACTCRC of the flexible TR-robot, h = 1 ms", "",
          "`simulate()` from its Python call to the result arrays, against the same run in a C "
          "program: into result buffers it allocates per run (as `simulate()` does, so both pay "
          "the first touch of every page) and into buffers reused from the previous run.", "",
          "| algorithm | simulated [s] | simulate() [ms] | C, fresh buffers [ms] | ratio | target <= 1.1 | "
          "C, reused buffers [ms] | ratio |",
          "|---|---|---|---|---|---|---|---|"]
    for r in res["runs"]:
        L.append(f"| {r['algorithm']} | {r['T']:g} | {1e3 * r['python_s']:.1f} | {1e3 * r['c_loop_s']:.1f} | "
                 f"{r['ratio']:.2f} | {_yes(r['meets'])} | {1e3 * r['c_loop_reused_s']:.1f} | "
                 f"{r['ratio_reused']:.2f} |")
    return L


def _md_remedies(res) -> list:
    L = ["", "## What the remedies cost (adaptive, flexible TR-robot, h = 1 ms)", "",
         "The plain variant has no projection, freezing or low-pass; the other is generated with "
         "them and runs with them switched off (the same closed loop to the bit). `simulate()` of "
         "the whole run, interleaved; CasADi operations of the controller and of one sampled step. "
         "Target: the plain controller within 5 % of its operations before the remedies were added "
         f"({PLAIN_OPS['exact']} exact, {PLAIN_OPS['approximated']} approximated).", "",
         "| algorithm | simulated [s] | plain [ms] | with remedies [ms] | ratio | controller ops plain / with | "
         "step ops plain / with | within 5 % |", "|---|---|---|---|---|---|---|---|"]
    for r in res.get("remedies", []):
        o = r["ops"]
        L.append(f"| {r['algorithm']} | {r['T']:g} | {1e3 * r['plain_s']:.1f} | {1e3 * r['remedies_s']:.1f} | "
                 f"{r['remedies_s'] / r['plain_s']:.2f} | {o['plain']['ctrl']} / {o['remedies']['ctrl']} | "
                 f"{o['plain']['step']} / {o['remedies']['step']} | {_yes(r['meets'])} |")
    return L


def _md_deployed(res) -> list:
    L = []
    L += ["", "## Deployed controller (the exported C of `actcrc export`, flexible TR-robot, adaptive)", "",
          "`step`: one call of the exported `*_step` (packing, checks, the law, clipping, Euler "
          "step of its states); `law`: the generated law it wraps, alone; `sampled ctrl`: the "
          "simulator's controller, which also computes the ideal measurements. Closed loops over "
          "the same run: the exported example's loop (ideal sensor, step, plant RK4; no output), "
          "the simulator's sampled C loop, and `simulate(mode=\"deployed\")`.", "",
          "| algorithm | step [ns] | law [ns] | step / law | target <= 1.2 | sampled ctrl [ns] | "
          "example loop [ms] | sampled C loop [ms] | simulate deployed [ms] |",
          "|---|---|---|---|---|---|---|---|---|"]
    for r in res["deployed"]:
        L.append(f"| {r['algorithm']} | {r['step']:.0f} | {r['law']:.0f} | {r['step_over_law']:.2f} | "
                 f"{_yes(r['meets'])} | {r['sampled_ctrl']:.0f} | {1e3 * r['example_loop']:.1f} | "
                 f"{1e3 * r['runtime_sampled_loop']:.1f} | {1e3 * r['runtime_deployed']:.1f} |")
    return L


def _md_targets(res) -> list:
    t = res.get("targets")
    if not t:
        return []
    law = {r["algorithm"]: r["law"] for r in res.get("deployed", [])}
    L = ["", "## The exported controller on its targets (flexible TR-robot, adaptive)", "",
         "`./example --bench`: each call of `step` timed over the closed loop (1e5 samples at 1 ms; "
         "host), beside the law inside it (`law`, the deployed section's). Steady error: max |q_ld - q_l| "
         "over the last 10 s of the example's closed loop (float controller, double plant for the "
         "single build); estimate error: max relative |p_hat - p| at T.", "",
         "| algorithm | precision | step median [ns] | step max [ns] | law [ns] | steady error | estimate error |",
         "|---|---|---|---|---|---|---|"]
    for r in t["example"]:
        L.append(f"| {r['algorithm']} | {r['precision']} | {r['median_ns']:.0f} | {r['max_ns']:.0f} | "
                 f"{law.get(r['algorithm'], float('nan')):.0f} | {r['steady']:.2e} | {r['p_err']:.2e} |")
    by = {(r["algorithm"], r["precision"]): r for r in t["example"]}
    for alg in ("exact", "approximated"):
        if (alg, "double") in by and (alg, "single") in by:
            L.append(f"\nSingle precision, {alg}: steady error {by[alg, 'single']['steady'] / by[alg, 'double']['steady']:.3f} "
                     "times the double build's.")
    if t["arm"]:
        L += ["", "### Cortex-M builds (`make cortex-m4`, `make cortex-m7` of `actcrc export --no-remedies`; -O2 -mthumb)", "",
              "Code and data of the controller library (`arm-none-eabi-size`), stack depth of init and step "
              "summed along the call tree (`-fcallgraph-info=su`; libgcc's soft-float helpers and libm "
              "counted 0). A Cortex-M4F has no double-precision FPU: its double build calls soft-float.", "",
              "| plant | algorithm | precision | target | code [bytes] | data [bytes] | stack init [bytes] | stack step [bytes] |",
              "|---|---|---|---|---|---|---|---|"]
        for r in t["arm"]:
            L.append(f"| {r['plant']} | {r['algorithm']} | {r['precision']} | {r['cpu']} | {r['text']} | {r['data']} | "
                     f"{r['stack_init']} | {r['stack_step']} |")
    return L


def _md_modes(res) -> list:
    L = []
    L += ["", "## Integration modes and sensors (adaptive, flexible TR-robot, 60 s)", "",
          "`simulate()` wall time, medians of interleaved rounds; error: max |q_l - q_l,ref| over "
          "the run against a variable-step run at rtol 1e-11 (exact algorithm). The sampled mode's "
          "error is the held input's, not the integrator's.", "",
          "| case | wall [ms] | / sampled | error vs reference [m or rad] | accepted steps |",
          "|---|---|---|---|---|"]
    base = next(r["wall_s"] for r in res["modes"] if r["case"].startswith("sampled"))
    dep = next(r["wall_s"] for r in res["modes"] if r["case"] == "deployed approximated")
    for r in res["modes"]:
        deployed = r["case"].startswith("deployed")
        rel = f"{r['wall_s'] / dep:.2f} (of deployed)" if deployed else f"{r['wall_s'] / base:.2f}"
        err = "" if r["error"] is None else f"{r['error']:.1e}"
        L.append(f"| {r['case']} | {1e3 * r['wall_s']:.1f} | {rel} | {err} | {r['steps'] or ''} |")
    return L


def _md_figure(res) -> list:
    L = []
    fg = res["figure"]
    L += ["", "## The figure of a run", "",
          f"`Run.plot(path)` of a {fg['T']:g} s adaptive run (five panels, PNG at 100 dpi; the CLI "
          f"draws one per run unless `--no-plot`): {fg['seconds']:.2f} s, target under "
          f"{fg['target_s']:g} s: {_yes(fg['seconds'] < fg['target_s'])}."]
    return L


def _md_sweeps(res) -> list:
    L = []
    sw = res["sweep"]
    L += ["", f"## Sweeps on Dask ({sw['runs']} Monte Carlo runs of the 10 s adaptive case, local cluster)", "",
          "Wall time of `run_sweep` on a running local cluster whose workers have loaded the library "
          "(cluster start-up, about 2 s, not included), against one plain `simulate()` of the same case.", "",
          "| simulate() [ms] | 1 worker [s] | per run [ms] | per run / simulate() | target <= 1.2 | "
          "2 workers [s] | speed-up | target >= 1.8 |", "|---|---|---|---|---|---|---|---|",
          f"| {1e3 * sw['simulate_s']:.1f} | {sw['workers_1_s']:.2f} | {1e3 * sw['per_run_1_s']:.1f} | "
          f"{sw['per_run_over_simulate']:.2f} | {_yes(sw['per_run_over_simulate'] <= 1.2)} | "
          f"{sw['workers_2_s']:.2f} | {sw['speedup_2']:.2f} | {_yes(sw['speedup_2'] >= 1.8)} |"]
    return L


def _md_naive(res) -> list:
    L = []
    nv = res["naive"]
    L += ["", f"## Against the naive baseline (SymPy lambdified to `math`, stepped from Python; "
          f"measured over {nv['simulated_s']:g} s of simulated time)", "",
          f"Naive fixed-step RK4: {nv['naive_rk4_s_per_sim_s']:.2f} s per simulated second; "
          f"naive solve_ivp (RK45, rtol 1e-8): {nv['naive_solve_ivp_s_per_sim_s']:.2f} s per simulated second.", "",
          "| project variant | speed-up over naive RK4 | over naive solve_ivp |", "|---|---|---|"]
    for k, v in nv["speedups"].items():
        L.append(f"| {k} | {v['over_rk4']:.0f} | {v['over_solve_ivp']:.0f} |")
    L.append(f"\nTarget: at least 300 times faster than the naive fixed-step loop: {_yes(nv['meets'])}.")
    return L


def _md_generation(res) -> list:
    L = []
    g = res["generation"]
    L += ["", "## Generation (flexible TR-robot, all variants)", "",
          f"Cold: {g['cold_s']:.2f} s (derive {g['cold_parts_s'].get('derive_s', 0):.2f} s, generate C "
          f"{g['cold_parts_s'].get('codegen_s', 0):.2f} s, compile {g['cold_parts_s'].get('compile_s', 0):.2f} s); "
          f"rerun with nothing changed: {1e3 * g['unchanged_s']:.1f} ms. Targets 15 s and 1 s: {_yes(g['meets'])}.", "",
          "| gcc flags | compile [s] | exact adaptive controller [ns / call] |", "|---|---|---|"]
    for k, v in g["levels"].items():
        L.append(f"| {k} | {v['compile_s']:.2f} | {v['eval_ns']:.0f} |")
    first = next((r for r in res["eval"] if r["variant"] == "exact_adaptive"), None)
    if first and "-O2" in g["levels"]:
        a, b = first["ns"], g["levels"]["-O2"]["eval_ns"]
        L.append(f"\nThe -O2 row and the exact adaptive row of the first table time the same function "
                 f"in the same run: {a:.0f} against {b:.0f} ns ({abs(a - b) / min(a, b) * 100:.0f} % "
                 "apart), a measure of this shared machine's run-to-run spread.")
    return L


def _md_scaling(res) -> list:
    L = []
    L += ["", "## Scaling: planar chains of n links, all joints elastic, under gravity (exact adaptive)", "",
          "| n | derive [s] | generate C [s] | compile [s] | total [s] | operations | ns / call |",
          "|---|---|---|---|---|---|---|"]
    for r in res["scaling"]:
        L.append(f"| {r['n']} | {r['derive_s']:.2f} | {r['codegen_s']:.2f} | {r['compile_s']:.2f} | "
                 f"{r['total_s']:.2f} | {r['ops']} | {r['eval_ns']:.0f} |")
    fit = res["scaling"][-1].get("fit")
    if fit:
        L.append(f"\nFitted growth from n = 2 on: operations ~ n^{fit['ops']:.2f}, evaluation time ~ "
                 f"n^{fit['eval_ns']:.2f}, generation time ~ n^{fit['total_s']:.2f}.")
        last = res["scaling"][-1]
        first = res["scaling"][1]
        L += ["", f"Targets: generation for n = {last['n']} under 2 minutes: "
              f"{_yes(last['total_s'] < 120)} ({last['total_s']:.0f} s); operations growing no faster "
              f"than about n^3: {_yes(fit['ops'] < 3.5)} (n^{fit['ops']:.2f}).", "",
              "Where the cost comes from as n grows: H and C have n^2 entries, each a sum over up to "
              "n bodies, and C needs n^3 Christoffel terms; the controller evaluates the law, its "
              "elastic-row solution q_mr and that solution's first and second time derivatives. "
              "The derivatives are taken by CasADi's forward-mode AD (jtimes), which costs a "
              "constant factor per order, so operations follow the size of H and C (about n^3). "
              "An earlier version differentiated the SymPy expressions: at n = 6 that gave 46269 "
              "operations instead of 29052, and 92 s instead of about 1 s for the derivation of "
              "the chain (measured during development, not by this run). At n = "
              f"{last['n']} the generation time splits into derivation {last['derive_s']:.0f} s "
              f"(SymPy: Lagrange's equations and the regressor), C generation {last['codegen_s']:.0f} s "
              f"and gcc {last['compile_s']:.0f} s. The time per operation rises from "
              f"{first['eval_ns'] / first['ops']:.2f} ns (n = {first['n']}) to "
              f"{last['eval_ns'] / last['ops']:.2f} ns (n = {last['n']}), so evaluation time grows "
              "faster than the operation count; a likely cause (not verified) is code size: the "
              "straight-line C of the large controllers is megabytes, more than the instruction "
              "caches hold."]
    L += ["", "![scaling](bench_scaling.png)", ""]
    return L


def markdown(res) -> str:
    L = ["# Benchmarks", "", f"Measured {res['date']} on {res['cpu']} (2 cores, shared), in one "
         "invocation of `make bench`; medians after a warm-up (controller timings: medians of "
         "interleaved rounds); ratios pair by pair."
         + (" QUICK MODE (tests): tiny repetitions, not representative." if res["quick"] else ""), "",
         "## Controller evaluation (compiled C, timing loop in C, -O2)", "",
         "| controller | ns / call | CasADi operations | ns / op | target 1.5 x ops x 0.45 ns | met |",
         "|---|---|---|---|---|---|"]
    for r in res["eval"]:
        miss = "" if r["meets"] else f" (missed by {r['ns'] / r['target_ns']:.2f}x)"
        L.append(f"| {r['label']} ({r['plant']}) | {r['ns']:.0f} | {r['ops']} | {r['ns_per_op']:.2f} | "
                 f"{r['target_ns']:.0f} | {_yes(r['meets'])}{miss} |")
    L.append("\nOperations: CasADi's instruction count of the generated controller function "
             "(`Function.n_instructions`, assignments included).")
    L += _md_runs(res)
    L += _md_remedies(res)
    L += _md_deployed(res)
    L += _md_targets(res)
    L += _md_modes(res)
    L += _md_figure(res)
    L += _md_sweeps(res)
    L += _md_naive(res)
    L += _md_generation(res)
    L += _md_scaling(res)
    return "\n".join(L)


