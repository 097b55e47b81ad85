"""SymPy programs -> CasADi functions -> C -> a compiled shared library.

Every plant gets one library holding all its controller variants, the closed
loop RK4 step of each (sampled: held input; continuous: controller in every
stage); :mod:`codegen.emit.csource` writes the C loop over the step, so that a whole run
is compiled code.
"""
from __future__ import annotations

import casadi as ca
import sympy as sp

from codegen.spatial import opaque
from codegen.errors import ModelError
from codegen.derive.program import Program

_FUNCS = {sp.sin: ca.sin, sp.cos: ca.cos, sp.tan: ca.tan, sp.asin: ca.asin, sp.acos: ca.acos,
          sp.atan: ca.atan, sp.exp: ca.exp, sp.log: ca.log, sp.sinh: ca.sinh,
          sp.cosh: ca.cosh, sp.tanh: ca.tanh}


class Translator:
    """Translate SymPy expressions to CasADi SX, sharing repeated subexpressions."""

    def __init__(self, env):
        self.env = dict(env)
        self.memo = {}
        self.calls = {}          # (opaque function, arguments) -> its CasADi result

    def __call__(self, e):
        hit = self.memo.get(e)
        if hit is not None:
            return hit
        r = self._tr(e)
        self.memo[e] = r
        return r

    def _tr(self, e):
        if e.is_Symbol:
            try:
                return self.env[e]
            except KeyError:
                raise KeyError(f"symbol {e} has no value") from None
        if e.is_Number or e is sp.pi or e.is_NumberSymbol:
            return ca.SX(float(e))
        if e.is_Add:
            args = [self(a) for a in e.args]
            out = args[0]
            for a in args[1:]:
                out = out + a
            return out
        if e.is_Mul:
            args = [self(a) for a in e.args]
            out = args[0]
            for a in args[1:]:
                out = out * a
            return out
        if e.is_Pow:
            b, x = e.args
            bb = self(b)
            if x == sp.Rational(1, 2):
                return ca.sqrt(bb)
            if x == sp.Rational(-1, 2):
                return 1 / ca.sqrt(bb)
            if x.is_Integer:
                k = int(x)
                if k == 2:
                    return bb * bb
                if k == -1:
                    return 1 / bb
                if k == -2:
                    return 1 / (bb * bb)
                return ca.constpow(bb, k)
            if x.is_Rational:
                return ca.power(bb, float(x))
            return ca.power(bb, self(x))
        if e is sp.nan:
            return ca.SX(float("nan"))
        if isinstance(e, sp.Piecewise):              # first branch whose condition holds
            *rest, (out, last) = e.args
            out = self(out) if last == sp.true else ca.if_else(self(last), self(out), ca.SX(float("nan")))
            for a, cond in reversed(rest):
                out = ca.if_else(self(cond), self(a), out)
            return out
        if e == sp.true or e == sp.false:
            return ca.SX(1.0 if e == sp.true else 0.0)
        if isinstance(e, (sp.And, sp.Or)):
            f = ca.logic_and if isinstance(e, sp.And) else ca.logic_or
            out = self(e.args[0])
            for a in e.args[1:]:
                out = f(out, self(a))
            return out
        if isinstance(e, sp.core.relational.Relational):
            ops = {sp.StrictGreaterThan: lambda x, y: x > y, sp.StrictLessThan: lambda x, y: x < y,
                   sp.GreaterThan: lambda x, y: x >= y, sp.LessThan: lambda x, y: x <= y}
            return ops[type(e)](self(e.lhs), self(e.rhs))
        hit = opaque.entry(e)
        if hit is not None:                          # a registered CasADi function, inlined
            return self._opaque(e, *hit)
        if e.func is sp.atan2:
            return ca.atan2(self(e.args[0]), self(e.args[1]))
        if e.func is sp.Abs:
            return ca.fabs(self(e.args[0]))
        if e.func in (sp.Min, sp.Max):
            f = ca.fmin if e.func is sp.Min else ca.fmax
            out = self(e.args[0])
            for a in e.args[1:]:
                out = f(out, self(a))
            return out
        f = _FUNCS.get(e.func)
        if f is not None:
            return f(self(e.args[0]))
        raise NotImplementedError(f"cannot translate {e.func} to CasADi")

    def _opaque(self, e, name, i, j):
        """Entry (i, j) of a registered CasADi function at ``e``'s arguments (one call per
        distinct argument list)."""
        key = (name, e.args)
        res = self.calls.get(key)
        if res is None:
            res = self.calls[key] = opaque.REGISTRY[name](ca.vertcat(*[self(a) for a in e.args]))
        return res[i, j]

    def matrix(self, M):
        M = sp.Matrix(M)
        out = ca.SX(M.shape[0], M.shape[1])
        for i in range(M.shape[0]):
            for j in range(M.shape[1]):
                out[i, j] = self(M[i, j])
        return out


def run_program(prog: Program, inputs: dict):
    """Evaluate ``prog`` on CasADi SX inputs (name -> SX column); returns name -> SX column."""
    env = {}
    for name, syms in prog.inputs.items():
        v = inputs[name]
        for i, s in enumerate(syms):
            env[s] = v[i]
    tr = Translator(env)
    for st in prog.steps:
        if st.deriv is not None:
            try:
                vals = _derivative(st, prog.rates, tr.env)
            except MissingRate as exc:
                raise ModelError(f"the derivative of {[s.name for s in st.target]} needs {exc.args[0]}, "
                                 "which the closed loop does not provide (an algebraic loop?)") from None
        elif st.expr is not None:
            vals = tr.matrix(st.expr)
        else:
            A, b = tr.matrix(st.A), tr.matrix(st.b)
            vals = ldl_solve(A, b) if st.symmetric else ca.solve(A, b)
        for i, s in enumerate(st.target):
            tr.env[s] = vals[i]
    return {k: tr.matrix(v) if v.shape[0] else ca.SX(0, 1) for k, v in prog.outputs.items()}


def ldl_solve(A, b):
    """x = A^-1 b for a symmetric positive definite SX matrix A (its lower triangle read) by
    A = L D L^T without pivoting: the factor n^3 / 6 products, each solve n^2."""
    n = A.size1()
    L = [[None] * n for _ in range(n)]
    D = [None] * n
    for j in range(n):
        D[j] = A[j, j] - sum((L[j][k] * L[j][k] * D[k] for k in range(j)), ca.SX(0))
        for i in range(j + 1, n):
            L[i][j] = (A[i, j] - sum((L[i][k] * L[j][k] * D[k] for k in range(j)), ca.SX(0))) / D[j]
    y = [None] * n
    for i in range(n):
        y[i] = b[i] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0))
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = y[i] / D[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), ca.SX(0))
    return ca.vertcat(*x)


class MissingRate(KeyError):
    """A derivative needs a quantity that the program does not provide."""


def _derivative(st, rates, env):
    """D_t^k of a step's expression by forward-mode AD (jtimes) in placeholder symbols."""
    syms = set(st.deriv.free_symbols) | set(rates)
    for r in rates.values():
        syms |= getattr(r, "free_symbols", set())
    syms = sorted(syms, key=lambda s: s.name)
    ph = {s: ca.SX.sym(s.name) for s in syms}
    trp = Translator(ph)
    f = trp.matrix(st.deriv)
    keys = sorted(rates, key=lambda s: s.name)
    kv = ca.vertcat(*[ph[s] for s in keys])
    rv = ca.vertcat(*[trp(sp.sympify(rates[s])) for s in keys])
    for _ in range(st.order):
        f = ca.jtimes(f, kv, rv)
    if st.zero:
        f = ca.substitute(f, ca.vertcat(*[ph[z] for z in st.zero]), ca.SX.zeros(len(st.zero)))
    by_name = {s.name: s for s in syms}
    used = sorted({by_name[v.name()] for v in ca.symvar(f)}, key=lambda s: s.name)
    missing = [s.name for s in used if s not in env]
    if missing:
        raise MissingRate(", ".join(missing))
    if not used:
        return f
    return ca.substitute(f, ca.vertcat(*[ph[s] for s in used]), ca.vertcat(*[env[s] for s in used]))


def sx_inputs(prog: Program, names):
    """SX symbols for the named inputs of a program, one column each."""
    return {n: ca.SX.sym(n, len(prog.inputs[n])) for n in names}


def program_function(name, prog: Program, in_names, out_names, opts=None):
    """CasADi Function of a program with the given input and output order."""
    ins = sx_inputs(prog, in_names)
    outs = run_program(prog, ins)
    # dense outputs: an entry that is structurally zero (say, the rate of an estimate no
    # regressor column excites) is still written, so every output keeps its layout in C
    return ca.Function(name, [ins[n] for n in in_names], [ca.densify(outs[n]) for n in out_names],
                       in_names, out_names, {"cse": True, **(opts or {})})


def _theta_at(theta_at, th):
    """Theta as the controller and dynamics see it at a stage time: ``theta_at(t, th)``
    (the desired path evaluated once per distinct time), or ``th`` itself."""
    if theta_at is None:
        return lambda tt: th
    memo = {}

    def at(tt):
        key = id(tt)
        if key not in memo:
            memo[key] = (tt, theta_at(tt, th))
        return memo[key][1]
    return at


def _patch(xdot, y, held):
    """x' with the rows ``held`` = (x offset, y offset, n) taken from the controller's y (the
    rates the plant's stages cannot form: the friction estimates', which need qd_mr)."""
    if held is None:
        return xdot
    xo, yo, n = held
    return ca.vertcat(xdot[:xo], y[yo:yo + n], xdot[xo + n:])


def rk4_step(name, ctrl: ca.Function, dyn: ca.Function, continuous: bool, inline: bool = True,
             project: ca.Function | None = None, theta_at=None, nth: int | None = None, rows=None):
    """One fixed step: controller at t_n held over the step (sampled) or in every stage.

    ``inline``: expand the controller and plant into one SX function (fastest, the
    default); otherwise an MX function that calls them (a fraction of the C, for
    large plants: measured 2x slower per step on the flexible TR-robot, but the
    continuous step of a 6-link chain compiles in a fraction of the time).
    ``project``: (x, theta) -> x applied to the step's result (estimates kept in their box).
    ``theta_at``: (t, theta) -> the theta ``ctrl`` and ``dyn`` take at t (a table library: its
    desired path evaluated there, once per stage time), theta ``nth`` long; else theta itself.
    ``rows`` = (x offset, y offset, n): states whose rate is the controller's (the friction
    estimates'): in every stage where the controller is (continuous), else its rate at t_n held
    over the step (an Euler step, as the deployed controller takes it).
    """
    nx, nz = ctrl.size1_in(1), ctrl.size1_in(2)
    nth = nth or ctrl.size1_in(3)
    X = ca.SX if inline else ca.MX
    t, h = X.sym("t"), X.sym("h")
    x, z, th = X.sym("x", nx), X.sym("z", nz), X.sym("theta", nth)
    umax = th[nth - ctrl.size1_out(0):]
    at = _theta_at(theta_at, th)

    def held(tt, xx):
        u, y, zn = ctrl(tt, xx, z, at(tt), h)
        return ca.fmin(ca.fmax(u, -umax), umax), y, zn

    u0, y0, zn = held(t, x)
    if continuous:
        def f(tt, xx):
            uu, yy, _ = held(tt, xx)
            return _patch(dyn(tt, xx, uu, at(tt)), yy, rows)
    else:
        def f(tt, xx):
            return dyn(tt, xx, u0, at(tt))
    t2, t4 = t + h / 2, t + h
    k1 = f(t, x)
    k2 = f(t2, x + h / 2 * k1)
    k3 = f(t2, x + h / 2 * k2)
    k4 = f(t4, x + h * k3)
    xn = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    if rows is not None and not continuous:
        xo, yo, n = rows
        xn = ca.vertcat(xn[:xo], x[xo:xo + n] + h * y0[yo:yo + n], xn[xo + n:])
    if project is not None:
        xn = project(xn, th)
    return ca.Function(name, [t, x, z, th, h], [ca.densify(v) for v in (xn, u0, y0, zn)],
                       ["t", "x", "z", "theta", "h"], ["x_next", "u", "y", "z_next"],
                       {"cse": True} if inline else {})


def stage_rhs(name, ctrl: ca.Function, dyn: ca.Function, inline: bool = True, theta_at=None,
              nth: int | None = None, rows=None):
    """The closed loop's right-hand side in one stage of a variable-step integrator:
    (t, x, z, theta, hdiv) -> (xdot, u, y, z_next), the controller evaluated at (t, x) with
    the memory z and the difference quotient's divisor hdiv, its input clipped to umax.

    ``inline`` as in :func:`rk4_step`: one expanded SX function (controller and dynamics
    share subexpressions), or an MX function calling them (less C for large plants);
    ``theta_at``, ``nth``, ``rows`` as in :func:`rk4_step` (the stage's own controller's rates)."""
    nx, nz = ctrl.size1_in(1), ctrl.size1_in(2)
    nth = nth or ctrl.size1_in(3)
    X = ca.SX if inline else ca.MX
    t, hd = X.sym("t"), X.sym("hdiv")
    x, z, th = X.sym("x", nx), X.sym("z", nz), X.sym("theta", nth)
    umax = th[nth - ctrl.size1_out(0):]
    thi = _theta_at(theta_at, th)(t)
    u, y, zn = ctrl(t, x, z, thi, hd)
    u = ca.fmin(ca.fmax(u, -umax), umax)
    xdot = _patch(dyn(t, x, u, thi), y, rows)
    return ca.Function(name, [t, x, z, th, hd], [ca.densify(v) for v in (xdot, u, y, zn)],
                       ["t", "x", "z", "theta", "hdiv"], ["xdot", "u", "y", "z_next"],
                       {"cse": True} if inline else {})
