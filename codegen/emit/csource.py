"""C sources from the template files in ``codegen/emit/templates``: the whole-run loops, the
library's header (layout contract, run status codes, prototypes) and the bench driver.

Templates are Jinja2 (``{{ name }}``, loops and conditions in the template), rendered with
StrictUndefined: a value the template names but the caller does not give is an error, never
an empty string. No C is written in Python strings.
"""
from __future__ import annotations

import re
from pathlib import Path
from functools import lru_cache

import jinja2

TEMPLATES = Path(__file__).resolve().parent / "templates"

# status of a whole run (info[1] of every run_* loop); meta.json carries the same table
STATUS = {"OK": 0, "NON_FINITE": 1, "BOUND": 2, "EVAL_ERROR": 3, "STEP_SIZE": 4, "MAX_STEPS": 5}

# every whole-run loop: opt (nopt numbers) are the mode's options, out (nout doubles) its
# extra output or work space (the variable-step statistics, the sensors' delay line)
LOOP_ARGS = ("long long N, double h, const double* x0, const double* z0, const double* theta, "
             "double bound_x, double bound_u, double* X, double* U, double* Y, long long* info, "
             "const double* opt, double* out, long long nout")


@lru_cache(maxsize=1)
def _environment() -> jinja2.Environment:
    return jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)), undefined=jinja2.StrictUndefined,
                              keep_trailing_newline=True, trim_blocks=True, lstrip_blocks=True,
                              autoescape=False)


def render(name: str, **values) -> str:
    """Template file ``name`` rendered over ``values`` (every name it uses must be given)."""
    return _environment().get_template(name).render(**values)


def c_prefix(plant: str) -> str:
    """The C identifier prefix of a plant's generated functions."""
    return re.sub(r"[^A-Za-z0-9]", "_", plant).upper()


def loop_source(step, plant: str, parts: dict) -> str:
    """C source of the whole-run loop over a generated step function (a CasADi Function), with
    its substeps (``parts``: the library's ``ctrl``, ``dyn`` and ``proj`` (or None) Functions the
    sampled step composes, ``continuous``: the step is its own substep)."""
    nz, ny = step.size1_in(2), step.size1_out(2)
    fs = [step] + [f for f in (parts["ctrl"], parts["dyn"], parts["proj"]) if f is not None]
    assert parts["ctrl"].size1_in(3) == step.size1_in(3)        # umax: the last nu of theta
    return render("loop.c", args=LOOP_ARGS, step=step.name(), PREFIX=c_prefix(plant), plant=plant,
                  sz_arg=max(max(f.sz_arg() for f in fs), 5), sz_res=max(max(f.sz_res() for f in fs), 4),
                  sz_iw=max(max(f.sz_iw() for f in fs), 1), sz_w=max(max(f.sz_w() for f in fs), 1),
                  nx=step.size1_in(1), nz=nz, nz1=max(nz, 1), nu=step.size1_out(1),
                  nu1=max(step.size1_out(1), 1), ny=ny, ny1=max(ny, 1), nth=step.size1_in(3),
                  continuous=parts["continuous"], ctrl=parts["ctrl"].name(), dyn=parts["dyn"].name(),
                  rows=parts["rows"],
                  proj=parts["proj"].name() if parts["proj"] is not None else None)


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
    from codegen.emit.dopri import tables
    return render("loops_head.c", plant=plant, tables=tables() if variable else None, loops=sources)


def loops_header(plant: str, signatures: dict, steps: list[str]) -> str:
    """The library's header: status enum, block offsets of every variant, loop prototypes.

    ``signatures``: variant name -> {vector: [{"block", "offset", "size", "names"}]}.
    """
    return render("loops.h", plant=plant, PREFIX=c_prefix(plant), status=list(STATUS.items()),
                  signatures=[(v, list(sig.items())) for v, sig in signatures.items()], steps=steps,
                  args=LOOP_ARGS)


def bench_driver(plant: str, ctrl, step_name: str) -> str:
    """Timing driver of ``make bench`` for controller function ``ctrl`` and loop ``step_name``."""
    return render("bench_driver.c", plant=plant, fn=ctrl.name(), step=step_name,
                  nx=ctrl.size1_in(1), nu=ctrl.size1_out(0), ny_run=max(ctrl.size1_out(1), 1),
                  sz_arg=max(ctrl.sz_arg(), 5), sz_res=max(ctrl.sz_res(), 3),
                  sz_iw=max(ctrl.sz_iw(), 1), sz_w=max(ctrl.sz_w(), 1),
                  ny=max(ctrl.size1_out(1), 1), nz=max(ctrl.size1_out(2), 1))
