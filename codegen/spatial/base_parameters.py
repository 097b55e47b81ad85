"""Base (identifiable) inertial parameters of an arm, after Gautier and Khalil: the regressor
stacked at random states, its QR decomposition with column pivoting, the rank r, and the
regrouping of the dependent columns into the independent ones:

    W = [W_1 W_2] P^T,  W_2 = W_1 beta,  so  W phi = W_1 (phi_1 + beta phi_2) = W_base p_base.

numpy and scipy only; the regressor is a callable (q, qd, qd_r, qdd_r) -> (n, m).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sl

RANK_TOL = 1e-8          # relative to the largest |R_kk|
TIE_TOL = 1e-9           # residual column norms^2 this close (relative) are a tie


def pivoted_qr(W, tol: float = TIE_TOL):
    """(R, piv) of W P = Q R by Householder reflections with column pivoting (Businger and
    Golub), the residual norms recomputed at each step and a tie (several columns within
    ``tol`` of the largest) broken towards the first in the list: the choice of base
    parameters then does not hang on round-off (the UR5 has three such ties, which LAPACK's
    pivoting broke by the last bits of the regressor)."""
    A = np.array(W, dtype=float)
    m, n = A.shape
    piv = np.arange(n)
    for k in range(min(m, n)):
        res = np.sum(A[k:, k:] ** 2, axis=0)
        if res.max() == 0.0:
            break
        j = k + int(np.flatnonzero(res >= res.max() * (1.0 - tol))[0])
        A[:, [k, j]], piv[[k, j]] = A[:, [j, k]], piv[[j, k]]
        v = A[k:, k].copy()
        v[0] += np.copysign(np.linalg.norm(v), v[0])
        v /= np.linalg.norm(v)
        A[k:, k:] -= 2.0 * np.outer(v, v @ A[k:, k:])
    return np.triu(A[:min(m, n)]), piv


@dataclass
class BaseParameters:
    """``index``: the independent columns (of the full parameter list); ``beta``: (r, m - r)
    regrouping matrix; ``dependent``: the other columns; ``names``: the base parameters' names
    (each named by its leading full parameter); ``regrouped``: base name -> [(coefficient,
    full name)] that it absorbs (beyond itself)."""
    full: list[str]
    index: list[int]
    dependent: list[int]
    beta: np.ndarray

    @property
    def names(self) -> list[str]:
        return [self.full[i] for i in self.index]

    def map(self) -> np.ndarray:
        """(r, m) matrix K with p_base = K phi."""
        r, m = len(self.index), len(self.full)
        K = np.zeros((r, m))
        K[np.arange(r), self.index] = 1.0
        K[:, self.dependent] = self.beta
        return K

    def values(self, phi) -> np.ndarray:
        return self.map() @ np.asarray(phi, float)

    def regrouped(self, tol=1e-10) -> dict:
        out = {}
        for a, i in enumerate(self.index):
            terms = [(float(self.beta[a, b]), self.full[j]) for b, j in enumerate(self.dependent)
                     if abs(self.beta[a, b]) > tol]
            if terms:
                out[self.full[i]] = terms
        return out

    def report(self) -> str:
        """Lines for ``actcrc show``: the rank and what was regrouped into what."""
        unused = [self.full[j] for b, j in enumerate(self.dependent)]
        lines = [f"base parameters: {len(self.index)} of {len(self.full)} inertial parameters are "
                 f"identifiable (QR with column pivoting of the stacked regressor)"]
        for name, terms in self.regrouped().items():
            lines.append(f"  {name}_base = {name} " + " ".join(
                f"{'+' if c >= 0 else '-'} {abs(c):.6g} {n}" for c, n in terms))
        lines.append(f"  not identifiable alone (absorbed or without effect): {', '.join(unused) or 'none'}")
        return "\n".join(lines)


def identifiable_columns(A, tol: float = 1e-6) -> np.ndarray:
    """The columns of ``A`` its rows determine, in order: QR with column pivoting (Gautier's
    numerical base parameters), those whose pivot |R_ii| is at least ``tol`` times the largest;
    the others are linear combinations of them, or never excited."""
    _, R, piv = sl.qr(np.asarray(A, float), mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    rank = int(np.sum(d > tol * d[0])) if d.size and d[0] > 0 else 0
    return np.sort(piv[:rank])


def base_parameters(regressor, n: int, names: list[str], samples: int = 60, seed: int = 0,
                    q_range=np.pi, v_range=2.0) -> BaseParameters:
    """Base parameters of a regressor of ``n`` joints over the full parameters ``names``,
    from ``samples`` random states (deterministic for a seed)."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(samples):
        q, qd, qd_r, qdd_r = (rng.uniform(-r, r, n) for r in (q_range, v_range, v_range, v_range))
        rows.append(np.asarray(regressor(q, qd, qd_r, qdd_r), float))
    W = np.vstack(rows)
    R, piv = pivoted_qr(W)
    d = np.abs(np.diag(R))
    r = int(np.sum(d > RANK_TOL * d[0])) if d.size and d[0] > 0 else 0
    R1, R2 = R[:r, :r], R[:r, r:]
    beta = sl.solve_triangular(R1, R2) if r else np.zeros((0, len(names) - r))
    beta[np.abs(beta) < 1e-12] = 0.0
    # keep the independent columns in the full list's order (beta's rows follow)
    order = np.argsort(piv[:r])
    index = [int(piv[:r][k]) for k in order]
    dep_order = np.argsort(piv[r:])
    dependent = [int(piv[r:][k]) for k in dep_order]
    beta = beta[order][:, dep_order]
    return BaseParameters(list(names), index, dependent, beta)
