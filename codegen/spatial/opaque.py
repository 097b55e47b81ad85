"""CasADi functions inside SymPy programs: an entry ``name__i_j(*args)`` of an undefined SymPy
function stands for entry (i, j) of a registered CasADi Function called on the vertical
concatenation of ``args``. The derivation treats it as any expression of its arguments
(free symbols, substitution, linear solves); the translator (codegen.emit.translate) inlines the
CasADi expression graph, so forward-mode AD and the C code go through it. This is how the
recursive dynamics of a URDF arm (codegen/spatial/rnea.py) enter the law without a SymPy closed form.
"""
from __future__ import annotations

import casadi as ca
import sympy as sp
from sympy.core.function import AppliedUndef

REGISTRY: dict[str, ca.Function] = {}


def register(name: str, fn: ca.Function) -> str:
    """Register ``fn`` (one vector input, one matrix output) under ``name``; returns the name."""
    if "__" in name:
        raise ValueError(f"opaque function names may not contain '__': {name!r}")
    REGISTRY[name] = fn
    return name


def matrix(name: str, args) -> sp.Matrix:
    """SymPy matrix of entries standing for ``REGISTRY[name](vertcat(args))``."""
    fn = REGISTRY[name]
    rows, cols = fn.size_out(0)
    args = [sp.sympify(a) for a in args]
    if fn.size1_in(0) != len(args):
        raise ValueError(f"{name}: expects {fn.size1_in(0)} arguments, got {len(args)}")
    return sp.Matrix(rows, cols, lambda i, j: sp.Function(f"{name}__{i}_{j}", real=True)(*args))


def entry(e) -> tuple[str, int, int] | None:
    """(function name, i, j) if ``e`` is an opaque entry, else None."""
    if not isinstance(e, AppliedUndef):
        return None
    name, _, ij = e.func.__name__.rpartition("__")
    if name not in REGISTRY:
        return None
    i, j = ij.split("_")
    return name, int(i), int(j)
