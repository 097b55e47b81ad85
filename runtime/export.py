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

from codegen.config import ConfigError
from codegen.csource import c_prefix, render

from .controller import initial_state
from .prepare import prepare
from .spec import RunSpec


def _c(v: float) -> str:
    if math.isinf(v):
        return "HUGE_VAL" if v > 0 else "-HUGE_VAL"
    return repr(float(v))


def export(plant, algorithm, adaptive, estimate=None, out=None, config_dir=None) -> Path:
    """Write the C folder of one controller variant; returns its path (default ``exports/<P>``
    of the working directory)."""
    s = prepare(RunSpec(plant, algorithm, adaptive, estimate=estimate, config_dir=config_dir))
    dep = s.lib.meta["variants"][s.name].get("deployed")
    if not dep:
        raise ConfigError(f"{plant} {s.name}: no deployable controller (the model-based variant is "
                          "not exported)")
    P, M = dep["prefix"], c_prefix(dep["prefix"])
    src = s.lib.dir / dep["folder"]
    dest = Path(out) if out else Path("exports") / P
    if dest.exists() and not dest.is_dir():
        raise ConfigError(f"--out {dest}: is a file, not a folder")
    previous = _previous_export(dest, P)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".tmp-export-{os.getpid()}-", dir=dest.parent))
    try:
        for f in sorted(src.iterdir()):
            if f.name != "deployed_loop.c":
                shutil.copy(f, tmp / f.name)
        _write_generated(tmp, s, P, M)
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
    return dest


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


def _source(cfg: dict) -> str:
    """The plant file as given, with its SHA-256: what the defaults were taken from."""
    from codegen.fingerprint import file_sha256
    path = cfg.get("path")
    return f"{path} (sha256 {file_sha256(path)[:16]})" if path else cfg["name"]


def _write_generated(tmp: Path, s, P: str, M: str):
    from codegen.deploy import field      # no SymPy: the deploy module's naming helper only
    sig, meta = s.signature, s.lib.meta
    th = sig.theta.unpack(s.theta)
    dsig = s.lib.meta["variants"][s.name]["deployed"]["signature"]
    exact = "meas" in dsig and any(b["size"] for b in dsig["meas"])
    source = _source(s.cfg)
    lines = [f"/* {P}: defaults from {source} at export time. */",
             "#include <math.h>", '#include "controller.h"', '#include "plant.h"', "",
             f"void {P}_default_params({P}_params* p) {{"]
    for b in dsig["theta"]:
        vals = th[b["block"]]
        lines += [f"  p->{field(b['block'], n)} = {_c(v)};" for n, v in zip(b["names"], vals)]
    x0 = initial_state(s)
    p_hat0 = sig.x.get(x0, "p_hat")
    if p_hat0 is not None:
        lines += [f"  p->p_hat0_{n} = {_c(v)};" for n, v in zip(meta["p"], p_hat0)]
    lines += ["}", "", f"void {P}_plant_default_params({P}_plant_params* pp) {{"]
    for blk in ("plant", "vary_amp", "vary_omega"):
        b = sig.theta[blk]
        lines += [f"  pp->{field(blk, n)} = {_c(v)};" for n, v in zip(b.names, th[blk])]
    lines.append("}")
    (tmp / "defaults.c").write_text("\n".join(lines) + "\n")
    nl = len(meta["links"])
    meas_decl = f", qdd_l[{nl}], q3_l[{nl}]" if exact else ""
    meas_call = ", qdd_l, q3_l" if exact else ""
    own = [(b.name, n, b.offset + i) for b in sig.x if b.name not in ("q", "qd")
           for i, n in enumerate(b.names)]
    nq = len(meta["coordinates"])
    row = [f"    double row[{sig.x.size}];"]
    row += [f"    for (i = 0; i < {nq}; ++i) {{ row[i] = q[i]; row[{nq} + i] = qd[i]; }}"]
    row += [f"    row[{off}] = s.{n};" for _, n, off in own]
    if exact:
        sense = (f"    rc = {P}_plant_sense(&pp, &p, &s, t, q, qd, qdd_l, q3_l);\n"
                 f"    if (rc) {{\n      fprintf(stderr, \"error: sensor at t = %.17g s: %s\\n\", t, "
                 f"{P}_status_message(rc));\n      return 1;\n    }}")
    else:
        sense = ""
    init = f"  rc = {P}_init(&p, &s, h, 0.0, q, qd);"
    header = ",".join(["t"] + sig.x.names + sig.u.names)
    (tmp / "example.c").write_text(render("export/example.c", P=P, M=M, meas_decl=meas_decl,
                                          meas_call=meas_call, init_call=init, header=header,
                                          row_state="\n".join(row), sense_call=sense, nx=sig.x.size))
    (tmp / "Makefile").write_text(render("export/Makefile", P=P))
    (tmp / "CMakeLists.txt").write_text(render("export/CMakeLists.txt", P=P))
    meas_text = ("\n\nThe exact algorithm also needs `qdd_l` and `q3_l`: the accelerations of the links "
                 f"{', '.join(meta['links'])} and their time derivatives (jerks), at `t`. The thesis's "
                 "Lyapunov argument needs them to be the true ones; on real hardware they come from "
                 "accelerometers (and a differentiated or model-observed jerk) or an observer, and "
                 "their noise and delay enter the law directly. In the example they are ideal: "
                 f"`{P}_plant_sense` computes them from the plant model. The approximated algorithm "
                 "(`--algorithm approximated`) needs only `q` and `qd`: it differentiates the link "
                 "velocities and the motor reference velocity over `h` itself."
                 if exact else
                 "\n\nThat is all this controller reads: it needs no accelerations or jerks.")
    (tmp / "README.md").write_text(render(
        "export/README.md", P=P, M=M, plant=s.cfg["name"], source=source, algorithm=s.spec.algorithm,
        plant_arg=s.spec.plant,
        kind="adaptive" if s.spec.adaptive else "non-adaptive",
        adaptive_flag="" if s.spec.adaptive else " --fixed", fingerprint=meta["fingerprint"][:16],
        meas_read=", qdd_l, q3_l" if exact else "", meas_call=meas_call,
        mr_note=" (and the integrated motor reference `q_mr`)" if "q_mr" in sig.x else "",
        coords=", ".join(f"`{c}`" for c in meta["coordinates"]), meas_text=meas_text,
        gamma_note=((", `Gamma_*`, the projection box `p_min_*`, `p_max_*` (`-HUGE_VAL`, `HUGE_VAL`: "
                     "none) and `freeze` (nonzero: hold the estimates while an input is clipped)"
                     if s.spec.adaptive else "")
                    + (", the low-pass time constant `lowpass_tau_f` of the two-point differences "
                       "(0: none)" if s.spec.algorithm == "approximated" else "")),
        p_hat0_note=" and the initial estimates `p_hat0_*` (read by init)" if s.spec.adaptive else ""))
