"""``actcrc export``: a self-contained C99 folder of one controller, copied from its library.

The controller and plant sources are the library's ``deploy/<variant>/`` (the same code
``simulate(mode="deployed")`` runs); the export adds the TOML's numbers as defaults, the
example, a Makefile, a CMakeLists.txt and a README. The folder is written under a
temporary name and renamed: an interrupted export leaves no half folder.
"""
from __future__ import annotations

import math
import os
import shutil
import tempfile
from pathlib import Path

from codegen.plant.config import ConfigError
from codegen.derive.names import PLANT_BLOCKS, UPDATES
from codegen.emit.csource import c_prefix, render

from ..simulation.controller import initial_state
from ..simulation.prepare import prepare
from ..simulation.spec import RunSpec


PRECISIONS = ("double", "single")


def _c(v: float, single: bool = False) -> str:
    """A C literal of ``v``: double, or with ``single`` float (suffix f, HUGE_VALF)."""
    if math.isinf(v):
        return ("HUGE_VALF" if single else "HUGE_VAL") if v > 0 else ("-HUGE_VALF" if single else "-HUGE_VAL")
    return repr(float(v)) + ("f" if single else "")


def export(plant, algorithm, adaptive, estimate=None, out=None, config_dir=None, remedies=True,
           precision="double", update="euler", reference=None, adaptation=None, sensors=None,
           friction=None) -> Path:
    """Write the C folder of one controller variant (C99, no heap, no Python, no CasADi).

    Parameters
    ----------
    plant : str
        A plant name or the path of a plant file.
    algorithm : str
        "exact" or "approximated" (on a rigid plant, "exact" is the Slotine-Li law).
    adaptive : bool
        The adaptive controller (estimates p_hat) or the fixed one.
    estimate : list of str, optional
        The parameters the adaptive controller estimates (default: the plant file's).
    out : path, optional
        The folder to write (default ``exports/<P>`` of the working directory).
    config_dir : path, optional
        Where plant names are looked up.
    remedies : bool
        True: the controller carries the projection box, freezing (adaptive) and the low-pass
        (approximated) as parameters a target may switch on; False: the plain law, without
        their operations or fields.
    precision : str
        "double", or "single" (the controller computes in float; the example's plant stays in
        double).
    update : str
        The default rule advancing the controller's own states, "euler" or "ab2"
        (Adams-Bashforth 2; the params field ``update``, changeable on the target).
    reference : Trajectory or path, optional
        A `runtime.Trajectory` (or its ``.npz``): the controller of the plant's table library,
        whose init and step take the desired path from the caller (``<P>_reference`` evaluates
        a table), and the path's table as ``reference.txt``, which the example reads.
    adaptation : str, optional
        The adaptive law (default the gradient law).
    sensors : dict, optional
        A sensor set (``measured = [...]``) and its observer's options: the controller with
        the observer of that set.
    friction : {"none", "model", "adaptive"}, optional
        What the law does with the plant's ``[friction]`` (default its ``compensate``): the
        params carry the model's numbers (``friction_model_*``), the example's plant the truth's.

    Returns
    -------
    pathlib.Path
        The folder written.
    """
    if precision not in PRECISIONS:
        raise ConfigError(f"precision must be 'single' or 'double', got {precision!r}")
    if update not in UPDATES:
        raise ConfigError(f"update must be one of {list(UPDATES)}, got {update!r}")
    if sensors is not None and (not isinstance(sensors, dict) or "measured" not in sensors):
        raise ConfigError(f"sensors: a mapping with a sensor set (measured = [...]) and its observer's "
                          f"options, got {sensors!r}")
    if sensors is not None:               # before anything is built
        from codegen.plant.config import load
        from ..simulation.sensors import check_set
        check_set(sensors, load(plant, config_dir).elastic)
    s = prepare(RunSpec(plant, algorithm, adaptive, estimate=estimate, config_dir=config_dir,
                        remedies=remedies, reference=reference, adaptation=adaptation,
                        observer=sensors is not None, friction=friction))
    observer = _observer_defaults(s, sensors) if sensors is not None else None
    dep = s.lib.meta["variants"][s.name].get("deployed")
    if not dep or not s.variant.capabilities["deployable"]:
        raise ConfigError(f"{plant} {s.name}: no deployable controller (the model-based variant is "
                          "not exported)")
    _warn_deployed_step(s, update)
    P, M = dep["prefix"], c_prefix(dep["prefix"])
    src = s.lib.dir / dep["folder"]
    dest = Path(out) if out else Path("exports") / P
    if dest.exists() and not dest.is_dir():
        raise ConfigError(f"--out {dest}: is a file, not a folder")
    _write_folder(s, src, dest, (P, M), precision == "single", update, observer)
    return dest


def _write_folder(s, src: Path, dest: Path, prefixes, single: bool, update: str, observer):
    """Write the export's files into a new folder beside ``dest`` and move them in: a new
    ``dest`` is renamed into place; a previous export of this controller has only its own files
    replaced (and those the new one no longer has removed)."""
    P, M = prefixes
    previous = _previous_export(dest, P)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".tmp-export-{os.getpid()}-", dir=dest.parent))
    try:
        for f in sorted(src.iterdir()):
            if f.is_file() and f.name != "deployed_loop.c":
                shutil.copy(src / "single" / f.name if single and (src / "single" / f.name).exists() else f,
                            tmp / f.name)
        if observer is not None:             # the library's observer (deploy/observer)
            osrc = s.lib.dir / "deploy" / "observer"
            for f in sorted(osrc.iterdir()):
                if f.is_file():
                    shutil.copy(osrc / "single" / f.name if single and (osrc / "single" / f.name).exists()
                                else f, tmp / f.name)
        _write_generated(tmp, s, P, M, single, update, observer)
        written = sorted(f.name for f in tmp.iterdir())
        (tmp / MARKER).write_text(f"{P}\n" + "\n".join(written) + "\n")
        for f in tmp.iterdir():
            os.chmod(f, 0o644)
        os.chmod(tmp, 0o755)
        if previous is None:
            os.rename(tmp, dest)
        else:                 # a previous export of this controller: replace only its own files
            for name in written + [MARKER]:
                os.replace(tmp / name, dest / name)
            for name in set(previous) - set(written):
                (dest / name).unlink(missing_ok=True)
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


CORTEX = {"cortex-m4": "-mcpu=cortex-m4 -mfpu=fpv4-sp-d16 -mfloat-abi=hard -mthumb",
          "cortex-m7": "-mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard -mthumb"}
MARKER = ".actcrc-export"          # in an exported folder: the controller's prefix, then its files


def _previous_export(dest: Path, P: str):
    """None for a folder to create (absent or empty); the files of a previous export of the
    same controller ``P`` to replace; anything else is refused (nothing of the user's is deleted)."""
    if not dest.exists() or not any(dest.iterdir()):
        if dest.exists():
            dest.rmdir()
        return None
    marker = dest / MARKER
    lines = marker.read_text().split() if marker.is_file() else []
    if not lines:
        raise ConfigError(f"--out {dest}: the folder is not empty and is not an export; choose "
                          "an empty or new folder (nothing was written)")
    if lines[0] != P:
        raise ConfigError(f"--out {dest}: holds the export of another controller ({lines[0]}); "
                          f"choose another folder for {P} (nothing was written)")
    return [n for n in lines[1:] if "/" not in n and n not in (".", "..")]


def _warn_deployed_step(s, update="euler"):
    """The exported controller's loop at the plant file's step (its default): warn as a
    deployed run does when that step makes it grow (runtime.simulation.stability)."""
    from ..simulation.simulate import warn_step
    from ..simulation.spec import SimOptions
    h, T = float(s.cfg.simulation.get("h", 1e-3)), float(s.cfg.simulation.get("T", 10.0))
    warn_step(s, initial_state(s, h=h), SimOptions(mode="deployed", update=update), h, T, stacklevel=4)


def _substeps(s) -> int:
    """The example plant's RK4 substeps per sample: the plant file's ``[simulation]
    plant_substeps``, else the rule's (`runtime.simulation.substeps`) at its step h."""
    from ..simulation.substeps import substeps
    h = float(s.cfg.simulation.get("h", 1e-3))
    return substeps(s, initial_state(s, h=h), h, s.cfg.simulation.get("plant_substeps"))[0]


def _source(cfg) -> str:
    """The plant file as given, with its SHA-256: what the defaults were taken from."""
    from codegen.emit.fingerprint import file_sha256
    path = cfg.path
    return f"{path} (sha256 {file_sha256(path)[:16]})" if path else cfg.name


def _observer_defaults(s, sensors: dict) -> dict:
    """The observer's defaults of an export: those of a deployed run of the plant file's step
    from its start state with these ``sensors`` (runtime.simulation.sensors.observed), by field."""
    from ..simulation.sensors import observed
    from ..simulation.loop_options import nominal_plant as _nominal_plant
    obs = s.lib.meta["variants"][s.name]["deployed"]["observer"]
    h = float(s.cfg.simulation.get("h", 1e-3))
    nq = len(s.lib.meta["coordinates"])
    nys = sum(len(v) for v in obs["sensors"].values())
    tail, _, _, algebraic = observed(sensors, s.lib, obs, list(s.signature.x.blocks), initial_state(s, h=h),
                                     h, 1, _nominal_plant(s))
    no = 2 * nq
    parts, k = {}, 2
    for name, size in (("mask", nys), ("sigma", nys), ("quantum", nys), ("R", nys), ("Q", no), ("x0", no),
                       ("P0", no), ("pp", int(obs["npp"])), ("feed", 1), ("gain", 2)):
        parts[name] = tail[k:k + size]
        k += size
    return {**parts, "algebraic": float(algebraic), "measured": list(sensors["measured"]),
            "substeps": _substeps(s),
            "groups": obs["sensors"], "plant": s.lib.meta["plant"]}


def _write_generated(tmp: Path, s, P: str, M: str, single: bool = False, update: str = "euler",
                     observer=None):
    from codegen.emit.deploy import field      # no SymPy: the deploy module's naming helper only
    sig, meta = s.signature, s.lib.meta
    th = sig.theta.unpack(s.theta)
    dsig = s.lib.meta["variants"][s.name]["deployed"]["signature"]
    exact = s.variant.capabilities["takes_measurements"]
    source = _source(s.cfg)
    params = [(field(b["block"], n), _c(v, single)) for b in dsig["theta"] if b["block"] != "ref"
              for n, v in zip(b["names"], th[b["block"]])]
    p_hat0 = sig.x.get(initial_state(s), "p_hat")
    if p_hat0 is not None:
        params += [(f"p_hat0_{n}", _c(v, single)) for n, v in zip(meta["p"], p_hat0)]
    params += [("update", _c(UPDATES[update], single))]
    plant = [(field(blk, n), _c(v)) for blk in PLANT_BLOCKS if blk in sig.theta.blocks
             for n, v in zip(sig.theta[blk].names, th[blk])]
    obs = None
    if observer is not None:
        obs = {k: [_c(v, single) for v in observer[k]] for k in ("mask", "R", "Q", "x0", "P0", "pp", "gain")}
        obs.update(algebraic=_c(observer["algebraic"], single), plant=observer["plant"], substeps=observer["substeps"],
                   measured=observer["measured"], pp_double=[v for _, v in plant])
    (tmp / "defaults.c").write_text(render("export/defaults.c", P=P, source=source, params=params,
                                           plant_params=plant, obs=obs, real="float" if single else "double"))
    own = [(n, b.offset + i) for b in sig.x if b.name not in ("q", "qd") for i, n in enumerate(b.names)]
    table = s.reference is not None
    nq = len(meta["coordinates"])
    q0 = [_c(v) for v in initial_state(s)[:nq]] if table else ["0"]
    if table:
        tab = th["table"]
        (tmp / "reference.txt").write_text("".join(f"{float(v)!r}\n" for v in tab))
    (tmp / "example.c").write_text(render(
        "export/example.c", P=P, M=M, exact=exact, real="float" if single else "double", nl=len(meta["links"]), nq=nq,
        nx=sig.x.size, own=own, header=["t"] + sig.x.names + sig.u.names, table=table, q0=q0,
        tsize=meta["reference"]["size"] if table else 0, obs=obs, nu=len(meta["inputs"]),
        npp=len(plant), substeps=_substeps(s)))
    (tmp / "Makefile").write_text(render("export/Makefile", P=P, obs=obs, exact=exact))
    (tmp / "stack.awk").write_text(render("export/stack.awk"))
    (tmp / "CMakeLists.txt").write_text(render("export/CMakeLists.txt", P=P, obs=obs))
    for cpu, flags in CORTEX.items():
        (tmp / f"toolchain-{cpu}.cmake").write_text(render("export/toolchain.cmake", cpu=cpu, flags=flags))
    (tmp / "README.md").write_text(render(
        "export/README.md", P=P, M=M, plant=s.cfg.name, source=source, algorithm=s.spec.algorithm,
        plant_arg=s.spec.plant, kind="adaptive" if s.spec.adaptive else "non-adaptive",
        adaptive=s.spec.adaptive, fingerprint=meta["fingerprint"][:16], exact=exact, table=table,
        differences=s.variant.capabilities["differences"], single=single, remedies=bool(s.variant.capabilities["remedies"]),
        integrated_mr="q_mr" in sig.x, update=UPDATES[update], coords=meta["coordinates"], links=meta["links"]))
