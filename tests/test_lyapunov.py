"""The exact adaptive loop's Lyapunov function never rises; dV/dt = -ed_r^T kappa ed_r.

    V = 1/2 (ed_r^T H ed_r + e_r^T K_k e_r + p~^T Gamma^-1 p~),  p~ = p_hat - p
"""
import numpy as np

import runtime
from runtime import prepare


def lyapunov(run, s):
    meta, sx = s.lib.meta, s.signature.x
    n = len(meta["coordinates"])
    q, qd, p_hat, q_lr = (sx.get(run.x, b) for b in ("q", "qd", "p_hat", "q_lr"))
    Lam = np.array(s.gains["Lambda"])
    li = [meta["coordinates"].index(c) for c in meta["links"]]
    qd_lr = run.qd_d + Lam * (run.q_d - q[:, li])
    motors = meta["motors"]
    q_r = np.column_stack([q_lr] + [run[f"{c}_r"] for c in motors])
    qd_r = np.column_stack([qd_lr] + [run[f"{c}_r_dot"] for c in motors])
    e, ed = q_r - q, qd_r - qd
    model = s.lib.function("model").map(len(run.t))
    params = [s.plant_params[p] for p in meta["parameters"]]
    H, _, _, K = model(q.T, qd.T, params)
    H = np.array(H).reshape(n, len(run.t), n).transpose(1, 0, 2)   # (N, n, n)
    K = np.array(K)[:, :n]
    pt = p_hat - s.p_true
    V = 0.5 * (np.einsum("ni,nij,nj->n", ed, H, ed) + np.einsum("ni,ij,nj->n", e, K, e)
               + np.einsum("ni,i,ni->n", pt, 1 / np.array(s.gains["Gamma"]), pt))
    Vdot = -np.einsum("ni,i,ni->n", ed, np.array(s.gains["kappa"]), ed)
    return V, Vdot


def test_lyapunov_function_never_increases_and_matches_its_derivative():
    h = 1e-4
    run = runtime.simulate("flexible_tr", "exact", True, T=4.0, h=h, mode="continuous")
    s = prepare("flexible_tr", "exact", True)
    V, Vdot = lyapunov(run, s)
    assert V[0] > 1.0                                  # a real transient: 0.75 m off the path
    dV = np.diff(V)
    # never rises beyond integration round-off
    assert dV.max() < 1e-9 * V[0], dV.max()
    # V(t) - V(0) equals the integral of -ed_r^T kappa ed_r (trapezoidal rule)
    integral = np.concatenate([[0], np.cumsum(0.5 * h * (Vdot[1:] + Vdot[:-1]))])
    assert np.abs(V - V[0] - integral).max() < 1e-5 * V[0]
    assert V[-1] < 0.5 * V[0]


def test_lyapunov_rises_when_the_controller_stiffness_is_wrong():
    """The check can fail: with k_c = 5 k the Lyapunov argument no longer holds."""
    h = 1e-4
    run = runtime.simulate("flexible_tr", "exact", True, T=4.0, h=h, mode="continuous",
                           params={"k": 5 * 4980.0}, plant_params={"k": 4980.0})
    s = prepare("flexible_tr", "exact", True, params={"k": 5 * 4980.0}, plant_params={"k": 4980.0})
    V, Vdot = lyapunov(run, s)
    integral = np.concatenate([[0], np.cumsum(0.5 * h * (Vdot[1:] + Vdot[:-1]))])
    assert np.abs(V - V[0] - integral).max() > 1e-3 * V[0]


def test_slotine_li_lyapunov_function_on_the_rigid_robot():
    """V = 1/2 (ed_r^T H ed_r + p~^T Gamma^-1 p~) with dV/dt = -ed_r^T kappa ed_r (thesis 2.1)."""
    h = 1e-4
    run = runtime.simulate("rigid_tr", "exact", True, T=4.0, h=h, mode="continuous")
    s = prepare("rigid_tr", "exact", True)
    V, Vdot = lyapunov(run, s)
    assert np.diff(V).max() < 1e-9 * V[0]
    integral = np.concatenate([[0], np.cumsum(0.5 * h * (Vdot[1:] + Vdot[:-1]))])
    assert np.abs(V - V[0] - integral).max() < 1e-5 * V[0]
