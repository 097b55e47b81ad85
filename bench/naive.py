"""The baselines: what a user would write without this project (SymPy lambdified, stepped from
Python by RK4 or solve_ivp), against the compiled whole-run loops."""
from __future__ import annotations


import numpy as np


from runtime import initial_state, prepare

from .common import _median, _time


class Naive:
    """What a user would write without this project: SymPy lambdified, stepped from Python."""

    def __init__(self, plant, algorithm, adaptive):
        import sympy as sp
        from codegen.plant import config
        from codegen.derive.dynamics import derive_plant
        from codegen.emit.build import variants
        from codegen.derive.controller import Derivation
        cfg = config.load(plant)
        model, _, par = derive_plant(cfg)
        v = next(v for v in variants(model, par) if v.name == f"{algorithm}_{'adaptive' if adaptive else 'fixed'}")
        d = Derivation(par, v)
        self.setup = prepare(plant, algorithm, adaptive)
        self.progs = (d.controller(), d.dynamics())
        self.compiled = []
        from codegen.derive.program import total_derivative
        for prog in self.progs:
            steps = []
            for st in prog.steps:
                if st.deriv is not None:      # what a user would do: differentiate symbolically
                    d = total_derivative(st.deriv, prog.rates, st.order).subs({z: 0 for z in st.zero})
                    mats = [d]
                else:
                    mats = [st.expr] if st.expr is not None else [st.A, st.b]
                args = sorted(set().union(*(M.free_symbols for M in mats)), key=lambda s: s.name)
                fs = [sp.lambdify(args, list(M), "math") for M in mats]
                steps.append((st.target, args, fs, len(mats) == 2, [M.shape for M in mats]))
            outs = {k: (sorted(M.free_symbols, key=lambda s: s.name), sp.lambdify(
                sorted(M.free_symbols, key=lambda s: s.name), list(M), "math"))
                    for k, M in prog.outputs.items()}
            self.compiled.append((prog.inputs, steps, outs))

    def _call(self, which, values):
        inputs, steps, outs = self.compiled[which]
        env = {}
        for name, syms in inputs.items():
            env.update(zip(syms, values[name]))
        for target, args, fs, is_solve, shapes in steps:
            a = [env[s] for s in args]
            if is_solve:
                A = np.array(fs[0](*a)).reshape(shapes[0])
                val = np.linalg.solve(A, np.array(fs[1](*a), dtype=float))
            else:
                val = fs[0](*a)
            env.update(zip(target, val))
        return {k: np.array(f(*[env[s] for s in args]), dtype=float) for k, (args, f) in outs.items()}

    def ctrl(self, t, x, h):
        return self._call(0, {"t": [t], "x": x, "z": [], "theta": self.setup.theta, "h": [h]})["u"]

    def dyn(self, t, x, u):
        return self._call(1, {"t": [t], "x": x, "u": u, "theta": self.setup.theta})["xdot"]

    def rk4(self, T, h):
        """Fixed-step loop as docs/conventions.md (controller once per step, held input)."""
        x = initial_state(self.setup)
        N = int(round(T / h))
        X = np.empty((N + 1, x.size))
        X[0] = x
        for n in range(N):
            t = n * h
            u = self.ctrl(t, x, h)
            k1 = self.dyn(t, x, u)
            k2 = self.dyn(t + h / 2, x + h / 2 * k1, u)
            k3 = self.dyn(t + h / 2, x + h / 2 * k2, u)
            k4 = self.dyn(t + h, x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            X[n + 1] = x
        return X

    def solve_ivp(self, T, rtol=1e-8, atol=1e-10):
        """scipy's adaptive integrator with the controller in the right-hand side."""
        from scipy.integrate import solve_ivp
        return solve_ivp(lambda t, x: self.dyn(t, x, self.ctrl(t, x, 1e-3)), (0, T),
                         initial_state(self.setup), method="RK45", rtol=rtol, atol=atol)


def bench_naive(runs, quick):
    """The naive baselines (SymPy lambdified, CasADi's virtual machine) against the compiled runs."""
    Tn = 0.05 if quick else 1.0
    naive = Naive("flexible_tr", "exact", True)
    rk4 = _median(lambda: _time(lambda: naive.rk4(Tn, 1e-3)), 1 if quick else 3) / Tn
    ivp = _median(lambda: _time(lambda: naive.solve_ivp(Tn)), 1 if quick else 3) / Tn
    exact = next(r for r in runs if r["algorithm"] == "exact")
    per_s = {"project simulate() exact adaptive": exact["python_s"] / exact["T"],
             "project C loop exact adaptive": exact["c_loop_s"] / exact["T"]}
    appr = next(r for r in runs if r["algorithm"] == "approximated")
    per_s["project simulate() approximated adaptive"] = appr["python_s"] / appr["T"]
    return {"simulated_s": Tn, "naive_rk4_s_per_sim_s": rk4, "naive_solve_ivp_s_per_sim_s": ivp,
            "speedups": {k: {"over_rk4": rk4 / v, "over_solve_ivp": ivp / v} for k, v in per_s.items()},
            "meets": rk4 / per_s["project simulate() exact adaptive"] >= 300}
