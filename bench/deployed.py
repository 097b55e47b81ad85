"""The exported controller: its step against the law it wraps, the pure C loop, and its targets
(example --bench, single precision, Cortex-M size and stack)."""
from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np


from runtime import prepare, simulate
from runtime.compiled.library import get_library

from .common import Driver, _dbl, _interleaved, _time


def bench_deployed(work, quick):
    """ns per exported step against the law alone; the example's closed loop against the C loops."""
    T, h = (2.0, 1e-3) if quick else (60.0, 1e-3)
    N = int(round(T / h))
    rows = []
    for alg in ("exact", "approximated"):
        s, d, cd = compiled_export("flexible_tr", alg, work / f"export_{alg}")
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


def compiled_export(plant: str, alg: str, folder: Path, law: str = "gradient", friction=None):
    """(prepared run, export folder, ctypes library) of the adaptive controller's export with the
    bench driver (templates/bench_deployed.c: ``bench_step``, ``bench_law``, ``bench_closed_loop``)
    compiled in, -O2 (``friction``: its compensation, default the plant file's)."""
    import casadi as ca
    from codegen.emit.csource import render
    from runtime.standalone.export import export
    s = prepare(plant, alg, True, adaptation=law, friction=friction)
    d = export(plant, alg, True, out=folder, adaptation=law, friction=friction)
    dep = s.lib.meta["variants"][s.name]["deployed"]
    P, M = dep["prefix"], dep["prefix"].upper()
    dl = ca.external(f"{P}_dctrl", str(s.lib.path))
    nth = sum(b["size"] for b in dep["signature"]["theta"])
    src = render("bench_deployed.c", P=P, M=M, exact=s.variant.capabilities["takes_measurements"],
                 nl=len(s.lib.meta["links"]), sz_arg=max(dl.sz_arg(), 6), sz_res=max(dl.sz_res(), 4),
                 sz_iw=max(dl.sz_iw(), 1), sz_w=max(dl.sz_w(), 1), nx=dl.size1_in(1), nz1=max(dl.size1_in(2), 1),
                 nmeas1=max(dl.size1_in(3), 1), nth=nth, ny1=max(dl.size1_out(1), 1), nxc1=max(dl.size1_out(3), 1))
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
    return s, d, cd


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
    from codegen.plant.config import data_dir
    from runtime.standalone.export import export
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
            algs = ["exact", "approximated"] if prepare(plant, "exact", True).cfg.elastic else ["exact"]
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
