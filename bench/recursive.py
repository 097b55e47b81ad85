"""Matrix-free controllers of URDF arms: operations of the exact adaptive controller
of generated spatial chains of 2 to 12 elastic joints and of the elastic Panda, the recursive
programs beside the matrix-based ones (``codegen.spatial.model.RECURSIVE = False``: H, C and
W_r formed), and the Panda's controllers timed side by side in one compiled driver.

Nothing here writes a library: the programs of both forms are CasADi functions in memory, and
the timing driver is compiled into the benchmark's scratch folder.
"""
from __future__ import annotations

import subprocess

import numpy as np

from runtime.results import legible


IN = ["t", "x", "z", "theta", "h"]


def _forms(par, variant, forms=("recursive", "matrix")):
    """{"recursive" | "matrix": (ideal controller, deployed controller, their programs)}."""
    from codegen.derive.controller import Derivation
    from codegen.emit.translate import program_function
    from codegen.spatial import model as spatial
    out, saved = {}, spatial.RECURSIVE
    try:
        for form in forms:
            spatial.RECURSIVE = form == "recursive"
            d = Derivation(par, variant)
            c, dep = d.controller(), d.controller(deployed=True)
            out[form] = (program_function("ctrl", c, IN, ["u", "y", "z_next"]),
                         program_function("dep", dep, list(dep.inputs), ["u", "y", "z_next", "xc_dot"]),
                         c, dep)
    finally:
        spatial.RECURSIVE = saved
    return out


def bench_chains(work, quick):
    """Operations of the exact adaptive controller (with the simulated sensors, and deployed:
    measurements as inputs) of spatial chains, both forms, with fitted exponents from n = 4."""
    from codegen.derive.controller import Variant
    from codegen.emit.build import derive_plant
    from codegen.plant import config
    from codegen.plant.chain import write_spatial_chain
    ns = [2, 3, 4] if quick else [2, 3, 4, 6, 8, 10, 12]
    rows = []
    for n in ns:
        cfg = config.load(str(write_spatial_chain(n, work / "spatial_chains")))
        _, _, par = derive_plant(cfg, None, None)
        f = _forms(par, Variant("exact", True))
        rows.append({"n": n, **{f"{form}_{k}": f[form][i].n_instructions()
                                for form in f for i, k in ((0, "ctrl"), (1, "deployed"))}})
    fit = {}
    big = [r for r in rows if r["n"] >= 4]
    if len(big) >= 2:
        lnn = np.log([r["n"] for r in big])
        for k in rows[0]:
            if k != "n":
                fit[k] = float(np.polyfit(lnn, np.log([r[k] for r in big]), 1)[0])
    return {"rows": rows, "fit": fit}


# the elastic Panda's whole export on a Cortex-M4 at commit dc347e6 (before issue 31), from its
# docs/benchmarks.md (git show dc347e6:docs/benchmarks.md): (algorithm, precision) -> (code, stack of step)
BEFORE_M4 = {("exact", "double"): (302575, 19536), ("exact", "single"): (172535, 10232),
             ("approximated", "double"): (144867, 11560), ("approximated", "single"): (73175, 5808)}

PLANAR = [("rr_elastic", "planar TOML, energy path", "m_p"),
          ("tests/data/rr_elastic_urdf.toml", "the same arm as a URDF, recursive", "the payload's 10")]   # from the repo's root


def bench_planar():
    """Requirement 3: the planar two-link elastic arm's energy path (its TOML plant) beside the same
    arm as a URDF plant through the recursive programs; operations, both algorithms."""
    from codegen.derive.controller import Variant
    from codegen.emit.build import derive_plant
    from codegen.plant import config
    rows = []
    for name, path, estimated in PLANAR:
        where = config.ROOT / name
        _, _, par = derive_plant(config.load(str(where) if where.is_file() else name), None, None)
        for alg in ("exact", "approximated"):
            ctrl, dep, _, _ = _forms(par, Variant(alg, True), ("recursive",))["recursive"]
            rows.append({"plant": path, "estimated": estimated, "algorithm": alg,
                         "ctrl_ops": ctrl.n_instructions(), "deployed_ops": dep.n_instructions()})
    return rows


def _values(prog, known: dict, x, z, order):
    """The inputs of ``prog`` in the function's ``order`` of input names: theta block by block
    from ``known`` ((block, element) -> value, the ideal controller's), x and z as given,
    measurements zero."""
    vals = {"t": 0.3, "h": 1e-3, "x": x, "z": z}
    for name in prog.inputs:
        if name in vals:
            continue
        vals[name] = np.array([known.get((blk, n), 0.0) for blk, names in prog.signature[name]
                               for n in names])
    return [np.atleast_1d(np.asarray(vals[n], float)) for n in order]


def _c(a) -> str:
    """A double as a C literal (an infinite limit as HUGE_VAL)."""
    a = float(a)
    return repr(a) if np.isfinite(a) else ("HUGE_VAL" if a > 0 else "-HUGE_VAL")


def time_functions(work, funcs, reps, rounds):
    """Median ns per call of each (name, casadi.Function, inputs[, gcc flags]), over interleaved
    rounds in one compiled driver (codegen/emit/templates/bench_functions.c); each function in
    its own C file, at the flags given or else the library's flags for its size."""
    import casadi as ca
    from codegen.emit.build import opt_flags
    from codegen.emit.csource import render
    folder = work / "recursive_timing"
    folder.mkdir(parents=True, exist_ok=True)
    rows, objs, nw, niw, nout = [], [], 1, 1, 1
    for name, f, ins, *flags in funcs:
        if [len(v) for v in ins] != [f.nnz_in(i) for i in range(f.n_in())]:     # C would read past them
            raise ValueError(f"{name}: inputs of sizes {[len(v) for v in ins]}, the function takes "
                             f"{[f.nnz_in(i) for i in range(f.n_in())]}")
        g = ca.Function(name, f.sx_in(), f.call(f.sx_in()), {"cse": True})     # renamed, same graph
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": True})
        cg.add(g)
        cg.generate(str(folder) + "/")
        flags = flags[0] if flags else opt_flags((folder / f"{name}.c").stat().st_size)
        subprocess.run(["gcc", *flags, "-c", f"{name}.c"],
                       cwd=folder, check=True, capture_output=True)
        objs.append(f"{name}.o")
        nw, niw = max(nw, g.sz_w()), max(niw, g.sz_iw())
        nout = max(nout, max(g.nnz_out(i) for i in range(g.n_out())))
        rows.append({"name": name, "n_out": g.n_out(),
                     "inputs": [", ".join(_c(a) for a in v) or "0" for v in ins]})
    (folder / "driver.c").write_text(render("bench_functions.c", funcs=rows, reps=reps, rounds=rounds,
                                            nw=nw, niw=niw, nout=nout))
    subprocess.run(["gcc", "-O2", "-o", "timing", "driver.c", *objs, "-lm"], cwd=folder, check=True,
                   capture_output=True)
    out = subprocess.run(["./timing"], cwd=folder, check=True, capture_output=True, text=True).stdout
    return [float(v) for v in out.split()]


def bench_panda(work, quick):
    """The elastic Panda's adaptive controllers, exact and approximated, both forms: operations
    (with the simulated sensors, and deployed) and ns per call, side by side in one driver."""
    from codegen.derive.controller import Variant
    from codegen.emit.build import derive_plant
    from codegen.emit.fingerprint import PORTABLE_CFLAGS
    from codegen.plant import config
    from runtime import prepare
    from runtime.simulation.controller import initial_state
    # quick mode (the suite's, which checks the plumbing): the two-link URDF arm in the Panda's
    # place, so that no Panda is derived or compiled for it
    arm = str(config.ROOT / PLANAR[1][0]) if quick else "panda_elastic"
    cfg = config.load(arm)
    _, _, par = derive_plant(cfg, None, None)
    rows, funcs = [], []
    for alg in ("exact", "approximated"):
        s = prepare(arm, alg, True)
        x = initial_state(s)
        # quick mode (the suite's): the recursive form alone, at the library's flags (the plumbing;
        # the matrix form and the portable flags are a third of the compiles each)
        f = _forms(par, Variant(alg, True), ("recursive",) if quick else ("recursive", "matrix"))
        th, zl = s.signature.theta, s.signature.z      # the library's layout is the programs'
        known = {(b.name, n): v for b in th for n, v in zip(b.names, s.theta[b.slice])}
        z = np.zeros(zl.size)
        if "started" in zl:                            # a memory of earlier samples
            z[zl["started"].slice] = 1.0
        for form, (ctrl, dep, cprog, dprog) in f.items():
            rows.append({"algorithm": alg, "form": form, "ctrl_ops": ctrl.n_instructions(),
                         "deployed_ops": dep.n_instructions()})
            funcs.append((f"{alg}_{form}_ctrl", ctrl, _values(cprog, known, x, z, IN)))
            funcs.append((f"{alg}_{form}_deployed", dep, _values(dprog, known, x, z, list(dprog.inputs))))
        if quick:
            continue
        # the recursive form at the portable flags (no -march=native), side by side
        ctrl, dep, cprog, dprog = f["recursive"]
        portable = [fl for fl in PORTABLE_CFLAGS if fl != "-shared"]
        rows.append({"algorithm": alg, "form": "recursive, portable flags", "ctrl_ops": ctrl.n_instructions(),
                     "deployed_ops": dep.n_instructions()})
        funcs.append((f"{alg}_portable_ctrl", ctrl, _values(cprog, known, x, z, IN), portable))
        funcs.append((f"{alg}_portable_deployed", dep, _values(dprog, known, x, z, list(dprog.inputs)), portable))
    ns = time_functions(work, funcs, 200 if quick else 20_000, 3 if quick else 9)
    for r, (a, b) in zip(rows, zip(ns[0::2], ns[1::2])):
        r["ctrl_ns"], r["deployed_ns"] = a, b
    return rows


def cortex_m4(work, names):
    """Code (text) and the largest stack frame of each generated function's C for a Cortex-M4
    (arm-none-eabi-gcc -O2 -mthumb; double as generated, single with casadi_real = float)."""
    import re
    import shutil
    if not shutil.which("arm-none-eabi-gcc"):
        return []
    folder, rows = work / "recursive_timing", []
    for name in names:
        for precision, extra in (("double", []), ("single", ["-Dcasadi_real=float"])):
            obj = f"{name}_{precision}_m4.o"
            subprocess.run(["arm-none-eabi-gcc", "-O2", "-mthumb", "-mcpu=cortex-m4", "-mfloat-abi=hard",
                            "-mfpu=fpv4-sp-d16", "-fstack-usage", *extra, "-c", f"{name}.c", "-o", obj],
                           cwd=folder, check=True, capture_output=True)
            out = subprocess.run(["arm-none-eabi-size", obj], cwd=folder, check=True, capture_output=True,
                                 text=True).stdout.splitlines()[1].split()
            su = (folder / obj.replace(".o", ".su")).read_text()
            frames = [int(m) for m in re.findall(r"\t(\d+)\t", su)]
            rows.append({"function": name, "precision": precision, "text": int(out[0]),
                         "stack": max(frames) if frames else 0})
    return rows


def bench_recursive(work, quick):
    """The section on matrix-free controllers: spatial chains, the Panda timed, the Cortex-M4 sizes."""
    panda = bench_panda(work, quick)
    forms = ("recursive",) if quick else ("recursive", "matrix")      # quick: the plumbing, half the compiles
    names = [f"{r['algorithm']}_{r['form']}_deployed" for r in panda if r["form"] in forms]
    return {"quick": quick, "chains": bench_chains(work, quick), "planar": bench_planar(), "panda": panda,
            "cortex_m4": cortex_m4(work, names)}


def plot(res, path):
    """Operations against n (log-log) of both forms, with and without the simulated sensors."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = res["chains"]["rows"]
    n = np.array([r["n"] for r in rows])
    fig, ax = plt.subplots(figsize=(6.4, 4.3), constrained_layout=True)
    for key, lab, style in (("matrix_ctrl", "H, C, W_r as matrices, with the simulated sensors", "s--"),
                            ("recursive_ctrl", "recursive, with the simulated sensors", "o-"),
                            ("matrix_deployed", "H, C, W_r as matrices, deployed", "s:"),
                            ("recursive_deployed", "recursive, deployed (measurements as inputs)", "o-.")):
        ax.loglog(n, [r[key] for r in rows], style, label=lab)
    ax.loglog(n, rows[0]["recursive_deployed"] * n / n[0], "k:", lw=0.8, label="n (through n = 2)")
    ax.set(xlabel="elastic joints n", ylabel="CasADi operations",
           title="Exact adaptive ACTCRC of spatial chains (make bench)")
    ax.set_xticks(n, [str(k) for k in n])
    ax.minorticks_off()
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=9)
    legible.save(fig, path, dpi=96)
    plt.close(fig)


def report(res) -> list:
    """The benchmark page's section."""
    ch, fit = res["chains"], res["chains"]["fit"]
    L = ["## Matrix-free controllers of URDF arms", "",
         "The exact adaptive ACTCRC of spatial serial chains (`codegen.plant.chain.write_spatial_chain`: "
         "joint axes z, y, x in turn, every joint elastic, the tip payload's 10 parameters estimated). "
         "*recursive*: the law, q_mr and its derivatives through one passivity-RNEA call and forward "
         "passes through it, the simulated sensors' inverse dynamics as one RNEA call, W_r^T v as one "
         "reverse pass. *matrix*: the same programs with the sensors' H qdd + n and W_r formed as "
         "matrices (`codegen.spatial.model.RECURSIVE = False`; the RNEA itself is the same). "
         "*ctrl*: the controller with the simulated sensors (the library's `ctrl`, which solves the "
         "plant's H for qdd_l and q3_l); *deployed*: the controller that runs on the robot "
         "(measurements as inputs).", "",
         "| n | recursive ctrl | matrix ctrl | recursive deployed | matrix deployed |", "|---|---|---|---|---|"]
    for r in ch["rows"]:
        L.append(f"| {r['n']} | {r['recursive_ctrl']} | {r['matrix_ctrl']} | {r['recursive_deployed']} | "
                 f"{r['matrix_deployed']} |")
    if fit:
        L.append(f"\nFitted growth from n = 4 on: recursive deployed n^{fit['recursive_deployed']:.2f}, matrix deployed "
                 f"n^{fit['matrix_deployed']:.2f}; with the simulated sensors recursive n^{fit['recursive_ctrl']:.2f}, "
                 f"matrix n^{fit['matrix_ctrl']:.2f} (their H solve is O(n^3)).")
    if res.get("planar"):
        L += ["", "The planar plants' energy path against the recursive programs, on the one arm both can "
              "describe (the two-link elastic arm: `configs/plants/rr_elastic.toml` and "
              "`tests/data/rr_elastic_urdf.toml`); operations:", "",
              "| plant | estimated | algorithm | ctrl operations | deployed operations |", "|---|---|---|---|---|"]
        L += [f"| {r['plant']} | {r['estimated']} | {r['algorithm']} | {r['ctrl_ops']} | {r['deployed_ops']} |"
              for r in res["planar"]]
        e = {r["plant"]: r for r in res["planar"] if r["algorithm"] == "exact"}
        toml, urdf = (e[path] for _, path, _ in PLANAR)
        L.append(f"\nThe recursive programs against the energy path, exact: {urdf['ctrl_ops'] / toml['ctrl_ops']:.2f} "
                 f"of the operations with the simulated sensors, {urdf['deployed_ops'] / toml['deployed_ops']:.2f} "
                 "deployed (with ten estimates against one). The planar plants keep the energy path: no "
                 "cheaper form to gain at their size, and their dynamics are given as energies, with no "
                 "kinematic tree to recurse over.")
    L += ["", "![recursive](bench_recursive.png)", "",
          ("QUICK MODE: the two-link URDF arm (tests/data/rr_elastic_urdf.toml) in the Panda's place. " if res.get("quick") else "") +
          "The elastic Panda's adaptive controllers, both forms, timed side by side in one compiled driver "
          "(each function in its own file at the library's flags for its size, which take the host's "
          "instruction set without fused multiply-adds, `-march=native -ffp-contract=off`: the same "
          "arithmetic to the bit; *portable flags*: the recursive form at `-O2` alone; medians of "
          "interleaved rounds):", "",
          "| algorithm | form | ctrl operations | ctrl [ns] | deployed operations | deployed [ns] |",
          "|---|---|---|---|---|---|"]
    for r in res["panda"]:
        L.append(f"| {r['algorithm']} | {r['form']} | {r['ctrl_ops']} | {r['ctrl_ns']:.0f} | "
                 f"{r['deployed_ops']} | {r['deployed_ns']:.0f} |")
    by = {(r["algorithm"], r["form"]): r for r in res["panda"]}
    if ("exact", "recursive") in by:
        e, a = by["exact", "recursive"], by["approximated", "recursive"]
        L.append(f"\nThe exact adaptive controller: deployed {e['deployed_ops']} operations and "
                 f"{e['deployed_ns'] / 1e3:.1f} us, with the simulated sensors {e['ctrl_ops']} and "
                 f"{e['ctrl_ns'] / 1e3:.1f} us; the approximated one {a['ctrl_ops']} operations. With the "
                 "old RNEA on 6x6 matrices (URDF round-off kept; H, C and W_r formed) they were 29303 and 8522 "
                 "operations; with the recursive programs before the body force was written as spatial "
                 "products, 14968 and 5400.")
        p = by.get(("exact", "recursive, portable flags"))
        if p:
            L.append(f"\nThe library's flags against the portable ones, exact with the simulated sensors: "
                     f"{e['ctrl_ns'] / p['ctrl_ns']:.2f} of the time; deployed {e['deployed_ns'] / p['deployed_ns']:.2f}.")
    if res.get("cortex_m4"):
        L += ["", "The deployed controllers' generated C for a Cortex-M4 (`arm-none-eabi-gcc -O2 -mthumb "
              "-mcpu=cortex-m4 -mfpu=fpv4-sp-d16`, the CasADi function alone; single: `casadi_real` = float; "
              "stack: its largest frame, `-fstack-usage`). The whole export with its loop, defaults and "
              "helpers is in the Cortex-M table above; before the controllers were matrix-free (the same "
              "`make bench`, at the version with H, C and W_r formed) that table read, for the elastic Panda "
              "on a Cortex-M4, code / stack of step in bytes: " + "; ".join(f"{a} {pr} {c} / {st}" for (a, pr), (c, st) in BEFORE_M4.items())
              + ".", "",
              "| controller | precision | code [bytes] | largest stack frame [bytes] |", "|---|---|---|---|"]
        for r in res["cortex_m4"]:
            L.append(f"| {r['function'].replace('_', ' ')} | {r['precision']} | {r['text']} | {r['stack']} |")
    return L
