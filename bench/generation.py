"""Generation: a cold and an unchanged build, gcc's optimization levels, and the scaling of
the derivation and the controller with the number of elastic links."""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from codegen.derive.names import PLANT_BLOCKS
from runtime import prepare
from runtime.results import legible
from runtime.compiled.library import get_library
from runtime.simulation.prepare import plain_law

from .common import Driver, OPT_LEVELS, _median, _round_robin, _time


def bench_generation(work, quick):
    """Cold and unchanged builds of the flexible TR-robot, gcc's optimization levels, the Panda's cold build."""
    from codegen.emit import build as b
    from codegen.plant import config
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
    if not quick:
        out["panda"] = bench_panda_generation(work)
    return out


def bench_panda_generation(work):
    """The elastic Panda's cold build the old way (every file at -O2, no object reuse) and the
    new (files over LARGE_SOURCE at -O1, objects reused by content), side by side, each into a
    fresh folder; then its remedies library, which reuses the plain one's plant objects, and a
    rebuild after a generator change that leaves its C alone (a new fingerprint: every object
    reused)."""
    from codegen.emit import build as b
    from codegen.plant import config
    cfg = config.load("panda_elastic")
    out, saved = {}, (b.LARGE_SOURCE, b.OBJECT_CACHE)
    try:
        b.LARGE_SOURCE, b.OBJECT_CACHE = float("inf"), False
        out["old_s"] = _time(lambda: b.build_config(cfg, work / "panda_old"))
        out["old_compile_s"] = b.LAST_TIMINGS.get("compile_s")
        b.LARGE_SOURCE, b.OBJECT_CACHE = saved
        out["new_s"] = _time(lambda: b.build_config(cfg, work / "panda_new"))
        out["new_compile_s"] = b.LAST_TIMINGS.get("compile_s")
        out["remedies_s"] = _time(lambda: b.build_config(cfg, work / "panda_new", remedies=True))
        import shutil
        for d in (work / "panda_new").glob("panda_elastic-*"):
            shutil.rmtree(d)                     # as after a generator change: no library, the objects kept
        out["rebuild_cached_s"] = _time(lambda: b.build_config(cfg, work / "panda_new"))
    finally:
        b.LARGE_SOURCE, b.OBJECT_CACHE = saved
    return out


def bench_scaling(work, quick):
    """Derivation, generation and evaluation of planar chains of n elastic links."""
    from codegen.emit import build as b
    from codegen.plant.chain import chain_model, chain_values
    ns = [1, 2] if quick else [1, 2, 3, 4, 5, 6]
    rows = []
    for n in ns:
        from codegen.plant.config import PlantConfig
        cfg = PlantConfig.from_tables({"model": chain_model(n), "parameters": chain_values(n),
                                       "trajectory": {"a": 0.3, "omega": 1.0},
                                       "gains": {"adaptive": {"Lambda": [4.0] * n, "kappa": [50.0] * (2 * n),
                                                              "Gamma": [10.0]}}}, f"chain{n}")
        t0 = time.perf_counter()
        d = b.build_config(cfg, work / "chains", only=["exact_adaptive"])
        total = time.perf_counter() - t0
        meta = json.loads((d / "meta.json").read_text())
        ops = meta["variants"]["exact_adaptive"]["n_instructions"]["ctrl_exact_adaptive"]
        row = {"n": n, "total_s": total, **{k: v for k, v in b.LAST_TIMINGS.items()}, "ops": ops}
        from runtime.compiled.library import Library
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
    meta, p, g = lib.meta, cfg.parameters, cfg.gains["adaptive"]
    layout = lib.variants["exact_adaptive"].signature.theta
    return layout.pack({
        "ctrl": p, "plant": p,
        **{b: [0.0] * len(meta["varying"]) for b in PLANT_BLOCKS if b not in ("plant", "friction")}, "Lambda": g["Lambda"], "kappa": g["kappa"],
        "Gamma": g["Gamma"], "traj": cfg.trajectory, "umax": {u: 1e300 for u in meta["inputs"]},
        **plain_law(meta, layout)})


def plot_scaling(rows, path: Path):
    """Operations, evaluation time and generation time of the exact adaptive controller of
    planar chains of n elastic links (log-log)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    n = np.array([r["n"] for r in rows])
    fig, ax = plt.subplots(3, 1, figsize=(8, 9.5), constrained_layout=True)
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
        a.legend(fontsize=9)
    fig.suptitle("Scaling of planar chains, all joints elastic, exact adaptive ACTCRC (make bench)")
    legible.save(fig, path, dpi=96)
    plt.close(fig)
