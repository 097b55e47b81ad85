"""Exact qd_mr, qdd_mr against central differences; continuous mode against scipy."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import runtime
from runtime import prepare


@pytest.mark.parametrize("adaptive", [False, True])
def test_qd_mr_and_qdd_mr_are_the_time_derivatives_along_the_loop(adaptive):
    h = 2e-4
    r = runtime.simulate("flexible_tr", "exact", adaptive, T=3.0, h=h, mode="continuous")
    q_mr, qd_mr, qdd_mr = r["q_m_r"], r["q_m_r_dot"], r["q_m_r_ddot"]
    sl = slice(2500, -2)                          # from t = 0.5 s, past the start transient

    def check(f, df, what):
        cd = (f[2:] - f[:-2]) / (2 * h)           # central difference at the inner samples
        cd2 = (f[4:] - f[:-4]) / (4 * h)          # same with 2 h: truncation error 4x larger
        err = np.abs(cd - df[1:-1])[sl]
        err2 = np.abs(cd2 - df[2:-2])[sl]
        scale = np.abs(df).max()
        assert err.max() < 1e-5 * scale, (what, err.max(), scale)
        # the mismatch is central-difference truncation (O(h^2)), not a wrong derivative
        assert 3.0 < err2.max() / err.max() < 5.0, (what, err2.max() / err.max())

    check(q_mr, qd_mr, "qd_mr")
    check(qd_mr, qdd_mr, "qdd_mr")


@pytest.mark.parametrize("adaptive", [False, True])
def test_continuous_mode_agrees_with_adaptive_step_integrator(adaptive):
    T, h = 1.0, 2.5e-4
    r = runtime.simulate("flexible_tr", "exact", adaptive, T=T, h=h, mode="continuous")
    s = prepare("flexible_tr", "exact", adaptive)
    ctrl, dyn = s.lib.function(f"ctrl_{s.name}"), s.lib.function(f"dyn_{s.name}")
    z = np.zeros(0)

    def f(t, x):
        u = ctrl(t, x, z, s.theta, h)[0]
        return np.array(dyn(t, x, u, s.theta)).ravel()

    sol = solve_ivp(f, (0, T), r.x[0], method="DOP853", rtol=1e-11, atol=1e-11,
                    t_eval=r.t[::400])
    assert sol.success
    ref = sol.y.T
    got = r.x[::400]
    scale = np.maximum(np.abs(ref).max(axis=0), 1e-3)
    rel = np.abs(got - ref).max(axis=0) / scale
    assert rel.max() < 1e-7, dict(zip(r.state_names, rel))
