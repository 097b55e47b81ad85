"""A straight-line program of SymPy assignments: the derived controller's IR.

Each step assigns a vector of symbols either an expression column or the
solution of a linear system ``A x = b`` (kept unsolved, so that the inverse of
an inertia matrix never swells the expressions). The same program is emitted
to CasADi and evaluated numerically from SymPy for verification.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp


@dataclass
class Step:
    target: list[sp.Symbol]
    expr: sp.Matrix | None = None      # column, same length as target
    A: sp.Matrix | None = None         # or: target = A^-1 b
    b: sp.Matrix | None = None


@dataclass
class Program:
    """Inputs (name -> symbols), ordered steps, outputs (name -> column expression)."""
    inputs: dict[str, list[sp.Symbol]] = field(default_factory=dict)
    steps: list[Step] = field(default_factory=list)
    outputs: dict[str, sp.Matrix] = field(default_factory=dict)

    def assign(self, target, expr):
        expr = sp.Matrix(expr)
        assert len(target) == len(expr), (target, expr)
        self.steps.append(Step(list(target), expr=expr))
        return sp.Matrix(target)

    def solve(self, target, A, b):
        self.steps.append(Step(list(target), A=sp.Matrix(A), b=sp.Matrix(b)))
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
            if st.expr is not None:
                val = num(st.expr).ravel()
            else:
                val = np.linalg.solve(num(st.A), num(st.b).ravel())
            env.update(zip(st.target, val))
        return {k: num(v).ravel() for k, v in self.outputs.items()}
