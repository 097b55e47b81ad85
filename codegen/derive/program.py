"""A straight-line program of SymPy assignments: the derived controller's IR.

Each step assigns a vector of symbols an expression column, the solution of
a linear system ``A x = b`` (kept unsolved, so that the inverse of an inertia
matrix never swells the expressions), or a total time derivative ``D_t^k E``
along the closed loop, given by the program's ``rates`` (symbol -> its time
derivative). Derivatives are taken by CasADi's forward-mode AD when emitted,
so no expression is ever differentiated symbolically on the way to C; the
SymPy reference evaluation (for tests) differentiates symbolically.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp


@dataclass
class Step:
    """One step of a program: an assignment, a linear solve or a total time derivative."""
    target: list[sp.Symbol]
    expr: sp.Matrix | None = None      # column, same length as target
    A: sp.Matrix | None = None         # or: target = A^-1 b
    b: sp.Matrix | None = None
    symmetric: bool = False            # A symmetric positive definite: an LDL^T solve
    deriv: sp.Matrix | None = None     # or: target = D_t^order deriv, with `zero` set to 0
    order: int = 1
    zero: tuple = ()


def _layout(name, blocks: Blocks):
    seen = set()
    for block, names, items in blocks:
        assert len(names) == len(items), (name, block, names, items)
        assert block not in seen, (name, block)
        seen.add(block)
    return [(block, list(names)) for block, names, _ in blocks]


def total_derivative(e, rates, order=1):
    """Symbolic total time derivative (SymPy; reference only)."""
    if isinstance(e, sp.MatrixBase):
        return e.applyfunc(lambda x: total_derivative(x, rates, order))
    for _ in range(order):
        syms = sorted(e.free_symbols & set(rates), key=lambda s: s.name)
        e = sum((sp.diff(e, s) * rates[s] for s in syms), sp.Integer(0))
    return e


Blocks = list[tuple[str, list[str], list]]      # (block name, element names, symbols or expressions)


@dataclass
class Program:
    """Inputs (name -> symbols), ordered steps, outputs (name -> column expression).

    ``signature`` holds the named blocks of every vector input and output
    (name -> [(block, element names)]): the layout contract that the library's
    ``meta.json``, its C header and every consumer read.
    """
    inputs: dict[str, list[sp.Symbol]] = field(default_factory=dict)
    steps: list[Step] = field(default_factory=list)
    outputs: dict[str, sp.Matrix] = field(default_factory=dict)
    rates: dict = field(default_factory=dict)
    signature: dict[str, list[tuple[str, list[str]]]] = field(default_factory=dict)

    def block_input(self, name, blocks: Blocks):
        """Declare input ``name`` as the concatenation of named blocks of symbols."""
        self.signature[name] = _layout(name, blocks)
        self.inputs[name] = [s for _, _, syms in blocks for s in syms]

    def block_output(self, name, blocks: Blocks):
        """Declare output ``name`` as the concatenation of named blocks of expressions."""
        self.signature[name] = _layout(name, blocks)
        exprs = [e for _, _, es in blocks for e in es]
        self.outputs[name] = sp.Matrix(exprs) if exprs else sp.zeros(0, 1)

    def derivative(self, target, expr, order=1, zero=()):
        """target = D_t^order expr (then the symbols ``zero`` set to 0)."""
        expr = sp.Matrix(expr)
        assert len(target) == len(expr), (target, expr)
        self.steps.append(Step(list(target), deriv=expr, order=order, zero=tuple(zero)))
        return sp.Matrix(target)

    def assign(self, target, expr):
        expr = sp.Matrix(expr)
        assert len(target) == len(expr), (target, expr)
        self.steps.append(Step(list(target), expr=expr))
        return sp.Matrix(target)

    def solve(self, target, A, b, symmetric=False):
        """target = A^-1 b; ``symmetric``: A is symmetric positive definite (an inertia), solved
        by LDL^T (n^3 / 6 products, no pivoting) instead of CasADi's general solve."""
        self.steps.append(Step(list(target), A=sp.Matrix(A), b=sp.Matrix(b), symmetric=symmetric))
        return sp.Matrix(target)

    def evaluate(self, values: dict):
        """Evaluate numerically from the SymPy expressions (reference, slow).

        ``values`` maps input names to sequences; returns output name -> numpy array.
        """
        import numpy as np
        env = {}
        for name, syms in self.inputs.items():
            v = np.asarray(values[name], dtype=float).ravel()
            assert v.size == len(syms), (name, v.size, len(syms))
            env.update(zip(syms, v))

        import mpmath

        def num(M):
            if M.shape[0] * M.shape[1] == 0:
                return np.zeros(M.shape)
            args = sorted(M.free_symbols, key=lambda s: s.name)
            f = sp.lambdify(args, list(M), "mpmath")
            with mpmath.workdps(30):
                r = f(*[mpmath.mpf(env[a]) for a in args])
                return np.array([float(x) for x in r]).reshape(M.shape)

        for st in self.steps:
            if st.deriv is not None:
                d = total_derivative(st.deriv, self.rates, st.order)
                val = num(d.subs({z: 0 for z in st.zero})).ravel()
            elif st.expr is not None:
                val = num(st.expr).ravel()
            else:
                val = np.linalg.solve(num(st.A), num(st.b).ravel())
            env.update(zip(st.target, val))
        return {k: num(v).ravel() for k, v in self.outputs.items()}
