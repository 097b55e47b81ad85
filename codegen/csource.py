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
STATUS = {"OK": 0, "NON_FINITE": 1, "BOUND": 2, "EVAL_ERROR": 3}

LOOP_ARGS = ("long long N, double h, const double* x0, const double* z0, const double* theta, "
             "double bound_x, double bound_u, double* X, double* U, double* Y, long long* info")


def render(name: str, **values) -> str:
    """Template file ``name`` with its placeholders filled (every one must be given)."""
    return Template((TEMPLATES / name).read_text()).substitute(values)


def c_prefix(plant: str) -> str:
    return re.sub(r"[^A-Za-z0-9]", "_", plant).upper()


def loop_source(step, plant: str) -> str:
    """C source of the whole-run loop over a generated step function (a CasADi Function)."""
    nz, ny = step.size1_in(2), step.size1_out(2)
    return render("loop.c", step=step.name(), PREFIX=c_prefix(plant), plant=plant,
                  sz_arg=max(step.sz_arg(), 5), sz_res=max(step.sz_res(), 4),
                  sz_iw=max(step.sz_iw(), 1), sz_w=max(step.sz_w(), 1), nx=step.size1_in(1),
                  nz=nz, nz1=max(nz, 1), nu=step.size1_out(1), ny=ny, ny1=max(ny, 1))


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
    return render("loops.h", plant=plant, PREFIX=P, status=status, layout="\n".join(lines),
                  prototypes=protos)


def bench_driver(plant: str, ctrl, step_name: str) -> str:
    """Timing driver of ``make bench`` for controller function ``ctrl`` and loop ``step_name``."""
    return render("bench_driver.c", plant=plant, fn=ctrl.name(), step=step_name,
                  nx=ctrl.size1_in(1), nu=ctrl.size1_out(0), ny_run=max(ctrl.size1_out(1), 1),
                  sz_arg=max(ctrl.sz_arg(), 5), sz_res=max(ctrl.sz_res(), 3),
                  sz_iw=max(ctrl.sz_iw(), 1), sz_w=max(ctrl.sz_w(), 1),
                  ny=max(ctrl.size1_out(1), 1), nz=max(ctrl.size1_out(2), 1))
