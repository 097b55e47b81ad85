"""Generate and compile a plant's library under ``generated/``, atomically and reproducibly.

The library directory is named by a hash of what determines it
(:mod:`codegen.emit.fingerprint`); it is built in a temporary directory, its
``meta.json`` written last, then renamed into place, so an interrupted build
leaves nothing that loads and two concurrent builds cannot corrupt each other.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache
from pathlib import Path

import casadi as ca
import sympy as sp

from codegen.plant import config as cfgmod
from codegen.plant.config import law_refusal
from codegen.derive.controller import Derivation, Variant
from codegen.emit.csource import STATUS, c_prefix, loop_source, loops_header, loops_source, render, variable_source
from codegen.derive.reference import CAP, DEGREE_1, table_size
from codegen.emit.deploy import DeployedVariant
from codegen.emit.reference import evaluator, external, ref_offset, tabled
from codegen.emit.translate import Translator, program_function, rk4_step, stage_rhs
from codegen.errors import ToolchainError
from codegen.files import atomic_path
from codegen.derive.names import MODES, algorithm, algorithms_for, step_name
from codegen.processes import build_lock, pid_alive
from codegen.emit.fingerprint import (cflags, host_target, file_sha256, is_valid, library_dir, same_content,
                          library_options, write_meta)
from codegen.derive.dynamics import derive_plant

INLINE_LIMIT = 5000         # controller operations above which the continuous step calls it
LAST_TIMINGS: dict = {}      # seconds spent deriving, generating C and compiling, last build


def variants(model, par=None, measurement="plant", remedies=False, table=False, law="gradient", friction=(),
             friction_estimates=(), friction_coulomb=None):
    """Controller variants generated for a plant (no approximated k estimation).

    ``measurement="model"`` adds the exact variants with qdd_l, q3_l from the model;
    ``remedies``: every variant with its remedies (projection, freezing, low-pass); ``law``:
    the adaptive variants' law (codegen.derive.adaptation.LAWS); a law's library holds its
    adaptive variants only (a fixed run always takes the gradient law's library, whose fixed
    variants are the same). ``friction_estimates``: the rotors whose friction the adaptive
    variants estimate (a library of adaptive variants only: the fixed ones cannot estimate).
    """
    k_est = bool(par and par.stiffness_estimates)
    friction, fe = tuple(friction), tuple(friction_estimates)
    fcoul = friction if friction_coulomb is None else tuple(friction_coulomb)
    kinds = (True,) if law != "gradient" or fe else (False, True)
    out = [Variant(a, ad, remedies=remedies, table=table, law=law if ad else "gradient", friction=friction,
                   friction_estimates=fe if ad else (), friction_coulomb=fcoul)
           for a in algorithms_for(model.elastic) for ad in kinds
           if not (k_est and ad and algorithm(a).differences)]
    if measurement == "model" and model.elastic:
        out += [Variant("exact", ad, "model", remedies, table, law if ad else "gradient", friction,
                        fe if ad else (), fcoul)
                for ad in kinds]
    return [v for v in out if not v.adaptive or law_refusal(v.law, v.algorithm, algorithm(v.algorithm).accelerations,
                                                            v.measurement, model.elastic, k_est) is None]


def build(plant: str, config_dir=None, out_dir=None, log=None, estimate=None,
          measurement="plant", remedies=False, reference="expression", law="gradient",
          observer=False) -> Path:
    """Generate and compile the library of ``plant`` if needed; returns its directory.

    ``estimate``: names of physical parameters to estimate instead of the plant's
    default parameterization (for example ``["k"]``); ``remedies``: the variants with their
    remedies (a separate library; the plain one carries none); ``reference="table"``: the
    desired path read at run time from a table (:mod:`codegen.derive.reference`; a separate
    library), not compiled in; ``law``: the adaptive variants' law (a separate library unless
    "gradient"); ``observer``: the deployed variants with the observer of a sensor set (issue 32;
    a separate library).
    """
    return build_config(cfgmod.load(plant, config_dir), out_dir, log, estimate,
                        measurement=measurement, remedies=remedies, reference=reference, law=law,
                        observer=observer)


def build_config(cfg: cfgmod.PlantConfig, out_dir=None, log=None, estimate=None, only=None,
                 measurement="plant", remedies=False, reference="expression", law="gradient",
                 observer=False) -> Path:
    """:func:`build` for a config already loaded (or made, as the benchmark chains are).

    ``only``: generate just these variant names (e.g. ``["exact_adaptive"]``).
    """
    opts = library_options(cfg, estimate, only, measurement, remedies, reference, law, observer)
    dest, fp = library_dir(cfg, cfgmod.generated_dir(out_dir), estimate, only, measurement, remedies,
                           reference, law, observer)
    if is_valid(dest, fp):
        return dest
    with build_lock(dest):      # two processes asking for one library: one builds, the other waits
        return _build_locked(cfg, dest, fp, log, opts)


def _build_locked(cfg, dest: Path, fp: str, log, opts) -> Path:
    """`build_config` with the build lock of ``dest`` held: built by now, or build it."""
    if is_valid(dest, fp):
        return dest
    same = same_content(dest.parent, fp)          # the same model under another file name
    if same is not None:
        return same
    remove_stale_temporaries(dest.parent)
    tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{os.getpid()}-{dest.name}-", dir=dest.parent))
    try:
        _generate(cfg, tmp, fp, log or (lambda s: None), opts)
        _publishable(tmp)
        if dest.exists():          # stale or broken (hash matched, files did not), or a race
            if is_valid(dest, fp):
                shutil.rmtree(tmp, ignore_errors=True)
                return dest
            shutil.rmtree(dest, ignore_errors=True)
        try:
            os.rename(tmp, dest)
        except OSError:
            if not is_valid(dest, fp):
                raise
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return dest


def remove_stale_temporaries(folder: Path):
    """Remove ``.tmp-<pid>-*`` build folders whose building process is gone (an interrupted build)."""
    for d in Path(folder).glob(".tmp-*"):
        pid = d.name.split("-")[1]
        if not pid.isdigit() or not pid_alive(int(pid)):
            shutil.rmtree(d, ignore_errors=True)


def _publishable(tmp: Path):
    """Ordinary permissions for what is installed: folders 0755, files 0644 (libraries 0755)."""
    os.chmod(tmp, 0o755)
    for f in tmp.rglob("*"):
        os.chmod(f, 0o755 if f.is_dir() or f.suffix == ".so" else 0o644)


def _generate(cfg, tmp: Path, fp: str, log, options):
    """Derive, generate C, compile and write ``meta.json`` (last) into ``tmp``."""
    name = cfg.name
    timings = {}
    t0 = time.perf_counter()
    model, dyn, par = derive_plant(cfg, options["parameterization"], options["unknown"])
    programs = _derive_variants(model, par, options)
    table = options.get("reference") == "table"
    J = len(model.links)
    ref_eval = evaluator(J) if table else None
    deployed = _deployable(model, programs, options.get("observer", False))
    timings["derive_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    groups = {"plant": _plant_functions(model, dyn, par, ref_eval)}     # one C file each, compiled in parallel
    steps, variable, meta_variants, parts = [], [], {}, {}
    for vname, (d, cprog, dprog) in programs.items():
        vfuncs, vsteps, vvar, vparts = _variant_functions(vname, d, cprog, dprog, ref_eval)
        parts.update(vparts)
        groups[vname] = vfuncs
        steps += vsteps
        variable.append(vvar)
        meta_variants[vname] = {
            "capabilities": algorithm(d.v.algorithm).capabilities(d.v.adaptive, model.elastic, d.v.measurement,
                                                                  d.v.remedy_names(), d.v.law),
            "signature": {**_signature(external(cprog.signature, J)), "xdot": _signature(dprog.signature)["xdot"]},
            "n_instructions": {f.name(): f.n_instructions() for f in vfuncs},
            "substeps": {k: {"ctrl": v["ctrl"].name(), "dyn": v["dyn"].name(), "continuous": v["continuous"],
                             "proj": v["proj"].name() if v["proj"] is not None else None,
                             "rows": list(v["rows"]) if v["rows"] else None}
                         for k, v in vparts.items()},
            "loops": {**{m: f"run_{step_name(vname, m)}" for m in MODES
                         if step_name(vname, m) in {s.name() for s in vsteps} and not MODES[m].deployed},
                      "variable": f"run_{vvar[3]}",
                      **({"deployed": f"run_deployed_{vname}"} if vname in deployed else {})},
            "deployed": {"prefix": deployed[vname].P, "folder": f"deploy/{vname}",
                         "signature": _signature(deployed[vname].dprog.signature),
                         "observer": ({"sensors": {g: n for g, n in deployed[vname].sensor_groups},
                                       "npp": sum(len(n) for _, n in deployed[vname].pprog.signature["pp"])}
                                      if deployed[vname].observer else None)} if vname in deployed else None,
        }
    sources = _write_sources(tmp, name, groups, steps, variable, meta_variants, deployed, parts)
    timings["codegen_s"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    lib = _compile(tmp, name, sources)
    timings["compile_s"] = time.perf_counter() - t2
    log(f"{name}: derived in {timings['derive_s']:.1f} s, generated C in "
        f"{timings['codegen_s']:.1f} s, compiled in {timings['compile_s']:.1f} s")
    meta = {
        "plant": name, "fingerprint": fp, "library": lib, "library_sha256": file_sha256(tmp / lib),
        "parameterization": par.kind, "p": par.names, "varying": model.unknown,
        "coordinates": model.coordinates, "links": model.links, "motors": model.motors,
        "transmissions": [[tr.link, tr.motor] for tr in model.transmissions],
        "inputs": list(model.inputs), "parameters": model.parameters, "units": model.units,
        "trajectory": [] if table else model.traj_parameters, "variants": meta_variants, "cflags": cflags(),
        "reference": ({"kind": "table", "segments": CAP, "size": table_size(J), "degree": DEGREE_1 - 1}
                      if table else {"kind": "expression"}),
        "status": {k.lower(): v for k, v in STATUS.items()}, "header": f"{name}_loops.h",
        "casadi_sources": [f"{name}_{g}.c" for g in groups],
    }
    LAST_TIMINGS.clear()
    LAST_TIMINGS.update(timings)
    write_meta(tmp / "meta.json", meta)


def _derive_variants(model, par, options) -> dict:
    """variant name -> (derivation, controller program, dynamics program)."""
    programs = {}
    for v in variants(model, par, options.get("measurement", "plant"), options.get("remedies", False),
                      options.get("reference") == "table", options.get("law", "gradient"),
                      options.get("friction", ()), options.get("friction_estimates", ()),
                      options.get("friction_coulomb")):
        if options.get("only") and v.name not in options["only"]:
            continue
        d = Derivation(par, v)
        programs[v.name] = (d, d.controller(), d.dynamics())
    return programs


def _deployable(model, programs, observer=False) -> dict:
    """variant name -> DeployedVariant, for the variants with ideal (measurable) measurements;
    ``observer``: with the observer of a sensor set (issue 32;
    a library of its own)."""
    return {vname: DeployedVariant(model.name, vname, d, cprog, d.controller(deployed=True),
                                   d.plant_dynamics(), observer)
            for vname, (d, cprog, _) in programs.items() if d.v.measurement == "plant"}


DESIRED = ["q_ld", "qd_ld", "qdd_ld", "q3_ld", "q4_ld"]      # the desired path and derivatives 1 to 4


def _plant_functions(model, dyn, par, ref_eval=None) -> list:
    """True-plant matrices ``model``, the estimates' values ``to_p`` and the ``desired`` path
    (with ``ref_eval``, the reference table's: its ``traj`` input is the table)."""
    th = ca.SX.sym("params", len(model.parameters))
    q, qd = ca.SX.sym("q", len(model.coordinates)), ca.SX.sym("qd", len(model.coordinates))
    tr = Translator({**dict(zip(model.param_symbols(), [th[i] for i in range(th.numel())])),
                     **dict(zip(model.q, [q[i] for i in range(q.numel())])),
                     **dict(zip(model.deriv(1), [qd[i] for i in range(qd.numel())]))})
    funcs = [ca.Function("model", [q, qd, th], [tr.matrix(dyn.H), tr.matrix(dyn.C),
                         tr.matrix(dyn.g), tr.matrix(dyn.K)],
                         ["q", "qd", "params"], ["H", "C", "g", "K"], {"cse": True}),
             ca.Function("to_p", [th], [tr.matrix(sp.Matrix(par.to_p))],
                         ["params"], ["p"], {"cse": True})]
    tsym = ca.SX.sym("t")
    if ref_eval is not None:
        tab = ca.SX.sym("traj", ref_eval.size1_in(1))
        J = len(model.links)
        ref = ref_eval(tsym, tab)
        funcs.append(ca.Function("desired", [tsym, th, tab], [ref[k * J:(k + 1) * J] for k in range(5)],
                                 ["t", "params", "traj"], DESIRED, {"cse": True}))
        return funcs
    trj = ca.SX.sym("traj", len(model.traj_parameters))
    tr.env[model.syms["t"]] = tsym
    tr.env.update({model.syms[n]: trj[i] for i, n in enumerate(model.traj_parameters)})
    qld = sp.Matrix([model.desired[c] for c in model.links])
    t_s = model.syms["t"]
    funcs.append(ca.Function("desired", [tsym, th, trj],
                             [tr.matrix(qld.diff(t_s, k) if k else qld) for k in range(5)],
                             ["t", "params", "traj"], DESIRED, {"cse": True}))
    return funcs


def _variant_functions(vname, d, cprog, dprog, ref_eval=None):
    """(functions, RK4 step functions, (stage rhs, held stage rhs, projection, variable loop
    name), each step's substep parts (`codegen.emit.csource.loop_source`)) of one variant: controller, dynamics, the estimates' projection, steps and stage
    right-hand side. ``ref_eval``: every function reads the desired path from theta's table
    block (:func:`codegen.emit.reference.tabled`); the steps and stages compose the
    programs' own functions, the path evaluated once per stage time (``theta_at``)."""
    J, at = len(d.L), ref_offset(cprog.signature) if ref_eval is not None else None

    def fn(name, prog, ins, outs):
        """(the library's function, the one the steps compose)."""
        f = program_function(name, prog, ins, outs)
        return (f, f) if at is None else (tabled(f, at, J, ref_eval), f)
    kw = {}
    if at is not None:
        nt = ref_eval.size1_in(1)

        def theta_at(tt, th):
            return ca.vertcat(th[:at], ref_eval(tt, th[at:at + nt]), th[at + nt:])
        kw = {"theta_at": theta_at, "nth": _theta_size(cprog) - 5 * J + nt}
    ctrl, ctrl_i = fn(f"ctrl_{vname}", cprog, ["t", "x", "z", "theta", "h"], ["u", "y", "z_next"])
    dynf, dyn_i = fn(f"dyn_{vname}", dprog, ["t", "x", "u", "theta"], ["xdot"])
    extra = []
    if "WtW" in cprog.outputs:         # the regressor's excitation along a run (identifiability)
        extra.append(fn(f"wtw_{vname}", cprog, ["t", "x", "z", "theta", "h"], ["WtW"])[0])
    proj = fn(f"proj_{vname}", d.projection(), ["x", "theta"], ["x_proj"])[0]
    project = proj if d.v.adaptive and d.v.remedies else None
    inline = ctrl_i.n_instructions() < INLINE_LIMIT
    rows = _held_rows(cprog.signature)
    kw["rows"] = rows
    steps = [rk4_step(step_name(vname, "sampled"), ctrl_i, dyn_i, continuous=False, project=project, **kw)]
    if "continuous" in algorithm(d.v.algorithm).modes:     # four controllers per step: inline only while small
        steps.append(rk4_step(step_name(vname, "continuous"), ctrl_i, dyn_i, continuous=True,
                              inline=inline, project=project, **kw))
    parts = {s.name(): {"ctrl": ctrl, "dyn": dynf, "proj": proj if project is not None else None,
                        "continuous": i > 0, "rows": rows} for i, s in enumerate(steps)}     # the loops' substeps
    rhs = stage_rhs(f"rhs_{vname}", ctrl_i, dyn_i, inline=inline, **kw)
    rhsh = rhs
    if d.v.differences:     # stages with the differences held (variable mode)
        ctrlh = fn(f"ctrlh_{vname}", d.controller(hold=True), ["t", "x", "z", "theta", "h"],
                   ["u", "y", "z_next"])[1]
        rhsh = stage_rhs(f"rhsh_{vname}", ctrlh, dyn_i, inline=inline, **kw)
        extra.append(rhsh)
    return ([ctrl, dynf, proj, rhs] + extra + steps, steps,
            (rhs, rhsh, proj, step_name(vname, "variable")), parts)


def _held_rows(signature) -> tuple | None:
    """(x offset, y offset, n) of the states whose rate the controller gives (``fr_hat``, its
    y block ``fr_hat_dot``), or None."""
    def offset(vec, block):
        off = 0
        for b, names in signature[vec]:
            if b == block:
                return off, len(names)
            off += len(names)
        return None, 0
    xo, n = offset("x", "fr_hat")
    return None if xo is None else (xo, offset("y", "fr_hat_dot")[0], n)


def _theta_size(prog) -> int:
    """Length of a program's theta."""
    return sum(len(names) for _, names in prog.signature["theta"])


def _signature(signature) -> dict:
    """A program's named blocks with offsets: vector -> [{block, offset, size, names}]."""
    out = {}
    for vec, blocks in signature.items():
        off, rows = 0, []
        for block, names in blocks:
            rows.append({"block": block, "offset": off, "size": len(names), "names": names})
            off += len(names)
        out["z" if vec == "z_next" else vec] = rows
    return out


def _write_sources(tmp: Path, name: str, groups: dict, steps, variable, meta_variants, deployed,
                   parts) -> list[str]:
    """The CasADi C files (one per group: the plant's functions, each variant's) with their
    headers and ``<name>.h`` including them all, the loops, the layout header and the
    deployable C of every variant (``deploy/<variant>/``) into ``tmp``; returns the C files
    to compile."""
    for g, funcs in groups.items():
        cg = ca.CodeGenerator(f"{name}_{g}.c", {"with_header": True})
        for f in funcs:
            cg.add(f)
        cg.generate(str(tmp) + os.sep)
    (tmp / f"{name}.h").write_text(render("casadi_all.h", plant=name, PREFIX=c_prefix(name),
                                           headers=[f"{name}_{g}.h" for g in groups]))
    sigs = {v: {k: b for k, b in m["signature"].items() if k != "xdot"} for v, m in meta_variants.items()}
    loop_names = [s.name() for s in steps] + [v[3] for v in variable] + [f"deployed_{v}" for v in deployed]
    (tmp / f"{name}_loops.h").write_text(loops_header(name, sigs, loop_names))
    loops = [loop_source(s, name, parts[s.name()]) for s in steps]
    loops += [variable_source(rhs, rhsh, proj, step, step[len("stepv_"):], name)
              for rhs, rhsh, proj, step in variable]
    (tmp / "loops.c").write_text(loops_source(name, loops, bool(variable)))
    sources = [f"{name}_{g}.c" for g in groups] + ["loops.c"]
    for vname, dv in deployed.items():
        folder = Path("deploy") / vname
        sources += [str(folder / f) for f in dv.write(tmp / folder)]
    observed = [dv for dv in deployed.values() if dv.observer]
    if observed:                        # the library's observer, shared by its variants
        from codegen.emit.observer import write
        folder = Path("deploy") / "observer"
        sources += [str(folder / f) for f in write(tmp / folder, observed[0])]
    return sources


LARGE_SOURCE = 500_000      # bytes: generated files this large compile at -O1 (measured: the Panda's
                            # exact adaptive controller, 2.1 MB, 35 s against 49 s at -O2, and its
                            # evaluation 0.82 of the -O2 time side by side; every thesis plant's
                            # and rr_elastic's files are smaller and keep -O2)


OBJECT_CACHE = True         # reuse objects by content from generated/.objects (off: the old way)


def opt_flags(size: int) -> list[str]:
    """gcc's optimization level for a generated file of ``size`` bytes (cflags()' -O2 below
    LARGE_SOURCE, -O1 above: CasADi's CSE has done the work; -O2 only costs compile time)."""
    base = [f for f in cflags() if f != "-shared"]
    return base if size < LARGE_SOURCE else ["-O1" if f == "-O2" else f for f in base]


def _compile(tmp: Path, name: str, sources) -> str:
    """Compile every source to an object, as many at once as there are cores, then link the
    shared library (the sources in the order given, so the result is the same each time).
    Objects are reused by content (the preprocessed source and the flags) from
    ``generated/.objects``: the plain and remedies libraries of a plant share their plant
    functions, and a generator change that leaves a file's C alone recompiles nothing."""
    lib = f"lib{name}.so"
    objs = [str(Path(src).with_suffix(".o")) for src in sources]
    jobs = max(1, min(len(sources), os.cpu_count() or 1))
    cache = tmp.parent / ".objects"
    with ThreadPoolExecutor(jobs) as pool:          # largest first: the others fill the other cores
        order = sorted(zip(sources, objs), key=lambda so: -(tmp / so[0]).stat().st_size)
        done = list(pool.map(lambda so: (so[0], _object(tmp, so[0], so[1], cache)), order))
    for src, proc in done:
        if proc.returncode != 0:
            raise ToolchainError(f"compiling the generated code of '{name}' failed ({src}):\n{proc.stderr[-2000:]}")
    proc = subprocess.run(["gcc", *cflags(), "-o", lib, *objs, "-lm"], cwd=tmp, capture_output=True, text=True)
    if proc.returncode != 0:
        raise ToolchainError(f"linking the generated code of '{name}' failed:\n{proc.stderr[-2000:]}")
    for obj in objs:
        (tmp / obj).unlink()
    _prune(cache)
    return lib


def _object(tmp: Path, src: str, obj: str, cache: Path):
    """gcc -c of one source into ``obj``, or a copy of the cached object of the same content."""
    flags = opt_flags((tmp / src).stat().st_size)
    if src.startswith("deploy") and (tmp / "deploy" / "observer").is_dir():   # the observer's headers
        flags = flags + ["-Ideploy/observer"]
    pre = subprocess.run(["gcc", *flags, "-E", "-P", src], cwd=tmp, capture_output=True)
    if pre.returncode != 0:
        return subprocess.run(["gcc", *flags, "-c", "-o", obj, src], cwd=tmp, capture_output=True, text=True)
    key = hashlib.sha256(" ".join(flags + [_gcc_version(), host_target()]).encode() + b"\0"
                         + pre.stdout).hexdigest()
    hit = cache / f"{key}.o"
    if OBJECT_CACHE and hit.is_file():
        shutil.copyfile(hit, tmp / obj)
        os.utime(hit)                                   # recently used: kept by _prune
        return subprocess.CompletedProcess([], 0, "", "")
    proc = subprocess.run(["gcc", *flags, "-c", "-o", obj, src], cwd=tmp, capture_output=True, text=True)
    if proc.returncode == 0 and OBJECT_CACHE:
        cache.mkdir(exist_ok=True)
        with atomic_path(hit) as part:                   # whole or absent: renamed into place
            shutil.copyfile(tmp / obj, part)
    return proc


def _prune(cache: Path, keep: int = 256):
    """Keep the ``keep`` most recently used objects of the cache. Another process may prune the
    same cache at once: an object gone between the listing and its stat is skipped."""
    if not cache.is_dir():
        return
    aged = []
    for f in cache.glob("*.o"):
        try:
            aged.append((f.stat().st_mtime, f))
        except FileNotFoundError:
            continue
    for _, f in sorted(aged, key=lambda a: a[0], reverse=True)[keep:]:
        f.unlink(missing_ok=True)


@lru_cache(maxsize=1)
def _gcc_version() -> str:
    return subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
