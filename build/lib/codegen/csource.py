"""C sources from the template files in ``codegen/templates``: the whole-run loops, the
library's header (layout contract, run status codes, prototypes) and the bench driver.

Templates use ``string.Template`` placeholders (``${name}``), so C braces need no escaping.
"""
from __future__ import annotations

import re
from pathlib import Path
from string import Template

TEMPLATES = Path(__file__).resolve().parent / "templates"

# status of a whole run (info[1] of every run_* loop); meta.json carries the same table
STATUS = {"OK": 0, "NON_FINITE": 1, "BOUND": 2, "EVAL_ERROR": 3, "STEP_SIZE": 4, "MAX_STEPS": 5}

# every whole-run loop: opt (nopt numbers) are the mode's options, out (nout doubles) its
# extra output or work space (the variable-step statistics, the sensors' delay line)
LOOP_ARGS = ("long long N, double h, const double* x0, const double* z0, const double* theta, "
             "double bound_x, double bound_u, double* X, double* U, double* Y, long long* info, "
             "const double* opt, double* out, long long nout")


def render(name: str, **values) -> str:
    """Template file ``name`` with its placeholders filled (every one must be given)."""
    return Template((TEMPLATES / name).read_text()).substitute(values)


def c_prefix(plant: str) -> str:
    return re.sub(r"[^A-Za-z0-9]", "_", plant).upper()


def loop_source(step, plant: str) -> str:
    """C source of the whole-run loop over a generated step function (a CasADi Function)."""
    nz, ny = step.size1_in(2), step.size1_out(2)
    return render("loop.c", args=LOOP_ARGS, step=step.name(), PREFIX=c_prefix(plant), plant=plant,
                  sz_arg=max(step.sz_arg(), 5), sz_res=max(step.sz_res(), 4),
                  sz_iw=max(step.sz_iw(), 1), sz_w=max(step.sz_w(), 1), nx=step.size1_in(1),
                  nz=nz, nz1=max(nz, 1), nu=step.size1_out(1), ny=ny, ny1=max(ny, 1))


def variable_source(rhs, rhsh, project, step: str, variant: str, plant: str) -> str:
    """C source of the variable-step (Dormand-Prince 5(4)) loop over a stage right-hand side
    ``rhs`` and the one with the differences held, ``rhsh`` (the same for the exact algorithm)."""
    nz, ny = rhs.size1_in(2), rhs.size1_out(2)
    fs = (rhs, rhsh)
    return render("variable.c", args=LOOP_ARGS, step=step, variant=variant, rhs=rhs.name(),
                  rhsh=rhsh.name(), project=project.name(), PREFIX=c_prefix(plant),
                  sz_arg=max(max(f.sz_arg() for f in fs), 5), sz_res=max(max(f.sz_res() for f in fs), 4),
                  sz_iw=max(max(f.sz_iw() for f in fs), 1), sz_w=max(max(f.sz_w() for f in fs), 1),
                  p_sz_arg=max(project.sz_arg(), 2), p_sz_res=max(project.sz_res(), 1),
                  p_sz_iw=max(project.sz_iw(), 1), p_sz_w=max(project.sz_w(), 1),
                  nx=rhs.size1_in(1), nz=nz, nz1=max(nz, 1), nu=rhs.size1_out(1), ny=ny,
                  ny1=max(ny, 1))


def loops_source(plant: str, sources: list[str], variable: bool) -> str:
    """loops.c: includes, the sensors' noise generator, the Dormand-Prince tables, the loops."""
    from .dopri import c_tables
    head = (f'#include <float.h>\n#include <math.h>\n#include "{plant}.h"\n#include "{plant}_loops.h"\n\n'
            + render("noise.c"))
    return head + (c_tables() + "\n\n" if variable else "") + "\n".join(sources)


def loops_header(plant: str, signatures: dict, steps: list[str]) -> str:
    """The library's header: status enum, block offsets of every variant, loop prototypes.

    ``signatures``: variant name -> {vector: [{"block", "offset", "size", "names"}]}.
    """
    P = c_prefix(plant)
    status = ",\n".join(f"  {P}_{k} = {v}" for k, v in STATUS.items())
    lines = []
    for vname, sig in signatures.items():
        V = f"{P}_{vname.upper()}"
        lines.append(f"/* variant {vname} */")
        for vec, blocks in sig.items():
            W = f"{V}_{vec.upper()}"
            size = sum(b["size"] for b in blocks)
            lines.append(f"#define {W}_LEN {size}")
            for b in blocks:
                lines.append(f"#define {W}_{b['block'].upper()} {b['offset']}   "
                             f"/* {', '.join(b['names'])} */")
                lines.append(f"#define {W}_{b['block'].upper()}_LEN {b['size']}")
        lines.append("")
    protos = "\n".join(f"long long run_{s}({LOOP_ARGS});" for s in steps)
    protos += ("\n\n/* a standard normal number from the counter-based generator of the sensors */\n"
               "double actcrc_normal(unsigned long long seed, unsigned long long counter);")
    return render("loops.h", plant=plant, PREFIX=P, status=status, layout="\n".join(lines),
                  prototypes=protos)


def bench_driver(plant: str, ctrl, step_name: str) -> str:
    """Timing driver of ``make bench`` for controller function ``ctrl`` and loop ``step_name``."""
    return render("bench_driver.c", plant=plant, fn=ctrl.name(), step=step_name,
                  nx=ctrl.size1_in(1), nu=ctrl.size1_out(0), ny_run=max(ctrl.size1_out(1), 1),
                  sz_arg=max(ctrl.sz_arg(), 5), sz_res=max(ctrl.sz_res(), 3),
                  sz_iw=max(ctrl.sz_iw(), 1), sz_w=max(ctrl.sz_w(), 1),
                  ny=max(ctrl.size1_out(1), 1), nz=max(ctrl.size1_out(2), 1))
