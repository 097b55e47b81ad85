"""Lagrange's equations: H, Christoffel C, g, K_k and D of a plant, generically.

    H(q) qdd + C(q, qd) qd + g(q) + K_k q = D u
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from codegen.errors import ModelError
from codegen.energy.model import PlantModel


@dataclass
class Dynamics:
    """Derived matrices of a plant in its physical parameters (n = number of coordinates)."""
    model: PlantModel
    H: sp.Matrix      # n x n, symmetric inertia matrix
    C: sp.Matrix      # n x n, Christoffel Coriolis matrix (dH/dt - 2C skew)
    g: sp.Matrix      # n x 1, potential (gravity) forces
    K: sp.Matrix      # n x n, stiffness matrix of the elastic transmissions
    D: sp.Matrix      # n x m, input distribution matrix

    # the plant's H solved by LDL^T (Program.solve's ``symmetric``); False: CasADi's general
    # solve, as the planar plants' generated code always has (their numbers unchanged)
    SPD_SOLVE = False

    @property
    def n(self):
        """The number of coordinates."""
        return self.H.shape[0]

    def n_vec(self):
        """n(q, qd) = C qd + g + K_k q (everything but inertia and input)."""
        return self.C * self.model.deriv(1) + self.g + self.K * self.model.q

    def rows(self, qdd):
        """H qdd + n(q, qd): the inverse dynamics at the accelerations ``qdd`` (column over
        every coordinate)."""
        return self.H * sp.Matrix(qdd) + self.n_vec()


def canonical_trig(e):
    """Products of sines and cosines rewritten as sums (a canonical Fourier form).

    Terms like cos(a) cos(b) + sin(a) sin(b) collapse to cos(a - b) by plain
    addition, so no general (slow) simplification is needed.
    """
    from sympy.simplify.fu import TR8
    return sp.expand(TR8(sp.expand(e)))


def christoffel(H: sp.Matrix, q: sp.Matrix, qd: sp.Matrix) -> sp.Matrix:
    """Coriolis matrix from Christoffel symbols of the first kind (n x n)."""
    n = H.shape[0]
    dH = [H.diff(q[k]) for k in range(n)]
    C = sp.zeros(n, n)
    for i in range(n):
        for j in range(n):
            C[i, j] = sp.factor_terms(sp.expand(sum(
                (dH[k][i, j] + dH[j][i, k] - dH[i][j, k]) * qd[k] for k in range(n)) / 2))
    return C


def _is_quadratic_form(T, H, model, samples=3) -> bool:
    """T == 1/2 qd^T H qd at random numeric points (cheap, no expansion of T)."""
    import random
    rng = random.Random(0)
    qd = list(model.deriv(1))
    syms = sorted((T.free_symbols | H.free_symbols), key=lambda s: s.name)
    for _ in range(samples):
        vals = {s: rng.uniform(0.3, 1.7) for s in syms}
        Tn = float(T.evalf(subs=vals))
        v = sp.Matrix([vals.get(s, 0.0) for s in qd])
        Hn = H.evalf(subs=vals)
        quad = float((v.T * Hn * v)[0] / 2)
        if abs(Tn - quad) > 1e-9 * max(1.0, abs(Tn)):
            return False
    return True


def derive(model: PlantModel) -> Dynamics:
    """Derive H, C, g, K_k and D of ``model`` by Lagrange's equations."""
    q, qd = model.q, model.deriv(1)
    T = model.kinetic
    # differentiate the unexpanded energy (product rule keeps it small), then canonicalize
    H = sp.hessian(T, qd).applyfunc(lambda e: sp.factor_terms(canonical_trig(e)))
    if any(s in H.free_symbols for s in qd) or not _is_quadratic_form(T, H, model):
        raise ModelError(f"plant '{model.name}': kinetic energy is not a quadratic form "
                         "in the velocities")
    C = christoffel(H, q, qd)
    g = sp.Matrix([sp.factor_terms(canonical_trig(sp.diff(model.potential, c))) for c in q])
    V_spring = sum((tr.stiffness * (model.syms[tr.link] - model.syms[tr.motor]) ** 2 / 2
                    for tr in model.transmissions), sp.Integer(0))
    K = sp.hessian(V_spring, q) if model.transmissions else sp.zeros(len(q), len(q))
    D = sp.zeros(len(q), len(model.inputs))
    for j, c in enumerate(model.inputs.values()):
        D[model.coordinates.index(c), j] = 1
    dyn = Dynamics(model, H, C, g, K, D)
    _check_structure(dyn)
    return dyn


def _check_structure(dyn: Dynamics):
    """Refuse plants outside the class the controllers handle, naming the reason."""
    m = dyn.model
    where = f"plant '{m.name}'"
    if any(s in dyn.K.free_symbols for s in m.q):
        raise ModelError(f"{where}: a stiffness depends on the coordinates")
    driven = set(m.inputs.values())
    for c in m.coordinates:
        if c in m.motors and c not in driven:
            raise ModelError(f"{where}: motor coordinate '{c}' is not driven by any input")
        if c in m.stiff_links and c not in driven:
            raise ModelError(f"{where}: coordinate '{c}' is neither driven nor elastically driven")
        if c in m.elastic_links and c in driven:
            raise ModelError(f"{where}: elastic link '{c}' is also driven directly")
    if len(set(m.motors)) != len(m.motors) or len(set(m.elastic_links)) != len(m.elastic_links):
        raise ModelError(f"{where}: a coordinate appears in two transmissions")
    if set(m.motors) & set(m.elastic_links):
        raise ModelError(f"{where}: a coordinate is both a motor and an elastic link")
    li, mi = m.index(m.links), m.index(m.motors)
    for i in li:
        for j in mi:
            if sp.simplify(dyn.H[i, j]) != 0:
                raise ModelError(f"{where}: inertial coupling H[{i},{j}] = {dyn.H[i, j]} between "
                                 f"link '{m.coordinates[i]}' and motor '{m.coordinates[j]}'; "
                                 "the controllers need H block-diagonal between links and motors")
    for j in mi:
        if sp.simplify(dyn.g[j]) != 0:
            raise ModelError(f"{where}: motor coordinate '{m.coordinates[j]}' has a potential force")


def check_positive_definite(dyn: Dynamics, values: dict, samples: int = 20, seed: int = 0):
    """Check H > 0 numerically at random configurations for parameter ``values``."""
    import numpy as np
    m = dyn.model
    rng = np.random.default_rng(seed)
    Hf = sp.lambdify([m.q, m.param_symbols()], dyn.H, "numpy", dummify=True)  # user names are data
    pv = [values[p] for p in m.parameters]
    for _ in range(samples):
        qv = rng.uniform(-np.pi, np.pi, len(m.coordinates))
        Hn = np.array(Hf(qv, pv), dtype=float)
        ev = np.linalg.eigvalsh((Hn + Hn.T) / 2)
        if not np.all(np.isfinite(ev)) or ev.min() <= 1e-12 * max(1.0, abs(ev).max()):
            raise ModelError(f"plant '{m.name}': inertia matrix H is not positive definite at "
                             f"q = {np.round(qv, 4).tolist()} (eigenvalues {np.round(ev, 6).tolist()})")
