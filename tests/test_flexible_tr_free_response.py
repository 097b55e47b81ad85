"""Thesis example 3.1: linearization at rest and the free, undamped response."""
import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from conftest import derived


def _free_dynamics(k_value):
    cfg, model, dyn, _ = derived("flexible_tr")
    vals = dict(cfg.parameters, k=k_value)
    sub = {model.syms[p]: v for p, v in vals.items()}
    q, qd = model.q, model.deriv(1)
    H = dyn.H.subs(sub)
    n = dyn.n_vec().subs(sub)
    acc = H.LUsolve(-n)
    f = sp.lambdify([q, qd], acc, "numpy")
    V = (model.potential + sum((tr.stiffness * (model.syms[tr.link] - model.syms[tr.motor]) ** 2 / 2
                                for tr in model.transmissions), 0)).subs(sub)
    E = sp.lambdify([q, qd], (model.kinetic.subs(sub) + V), "numpy")
    return model, dyn, vals, f, E, acc


def test_linearized_characteristic_polynomial_is_exact():
    """det(lambda I - A) = lambda^4 (lambda^2 + k (I + J) / (I J)), symbolically.

    (The four zero eigenvalues form Jordan blocks, so a floating-point eigen-solver
    returns them only to sqrt(machine eps); the polynomial is checked exactly.)
    """
    _, model, dyn, _ = derived("flexible_tr")
    q, qd = model.q, model.deriv(1)
    acc = dyn.H.LUsolve(-dyn.n_vec())
    x = sp.Matrix(list(q) + list(qd))
    A = sp.Matrix(list(qd) + list(acc)).jacobian(x).subs({s: 0 for s in x})
    lam = sp.Symbol("lambda")
    S = model.syms
    I = (S["m_e1"] + S["m_e2"] / 3) * S["l"] ** 2
    expected = lam**4 * (lam**2 + S["k"] * (I + S["J"]) / (I * S["J"]))
    assert sp.simplify((lam * sp.eye(6) - A).det() - expected) == 0


@pytest.mark.parametrize("k_value, period", [(4980.0, 0.1), (199.2, 0.5)])
def test_linearized_oscillation_period(k_value, period):
    model, dyn, vals, f, E, acc = _free_dynamics(k_value)
    q, qd = model.q, model.deriv(1)
    x = sp.Matrix(list(q) + list(qd))
    A = np.array(sp.Matrix(list(qd) + list(acc)).jacobian(x).subs({s: 0 for s in x}), dtype=float)
    ev = np.linalg.eigvals(A)
    osc = ev[np.argsort(-np.abs(ev))][:2]
    I = (vals["m_e1"] + vals["m_e2"] / 3) * vals["l"] ** 2
    omega = np.sqrt(k_value * (I + vals["J"]) / (I * vals["J"]))
    assert np.allclose(np.sort(osc.imag), [-omega, omega], rtol=1e-12)
    assert np.allclose(osc.real, 0, atol=1e-9 * omega)
    assert 2 * np.pi / omega == pytest.approx(period, rel=2e-3)


def _spectrum(sig, fs):
    spec = np.abs(np.fft.rfft((sig - sig.mean()) * np.hanning(sig.size)))
    return np.fft.rfftfreq(sig.size, 1 / fs), spec / spec.max()


def test_free_response_conserves_energy_and_shows_the_20_hz_content():
    """From [q, qd] = [0, 1, 0, 0, 0, 0]: energy conserved; the spectrum's high end near 20 Hz.

    Measured: the carriage q_s (the thesis's fig. 3.5a) is dominated by 20.6 Hz, the
    second harmonic of the 10.3 Hz elastic mode, with nothing above 5 % of its peak
    beyond it. The deflection q_m - q_e is dominated by the 10.3 Hz mode itself; its
    components near 20 Hz (19.3 and 21.9 Hz) are under 1 % of that peak.
    """
    model, dyn, vals, f, E, _ = _free_dynamics(4980.0)

    def rhs(t, x):
        return np.concatenate([x[3:], np.ravel(f(x[:3], x[3:]))])

    x0 = np.array([0, 1.0, 0, 0, 0, 0])
    T, fs = 20.0, 1000.0
    t_eval = np.arange(0, T, 1 / fs)
    sol = solve_ivp(rhs, (0, T), x0, method="DOP853", rtol=1e-11, atol=1e-11, t_eval=t_eval)
    assert sol.success
    energy = np.array([E(sol.y[:3, i], sol.y[3:, i]) for i in range(0, sol.y.shape[1], 50)])
    assert np.max(np.abs(energy - energy[0])) < 1e-7 * abs(energy[0])

    freqs, q_s = _spectrum(sol.y[0], fs)
    assert freqs[np.argmax(q_s)] == pytest.approx(20.6, abs=0.5)
    assert freqs[q_s > 0.05].max() == pytest.approx(20.6, abs=0.5)

    freqs, defl = _spectrum(sol.y[2] - sol.y[1], fs)
    assert freqs[np.argmax(defl)] == pytest.approx(10.3, abs=0.3)
    near_20 = defl[(freqs > 18) & (freqs < 23)]
    assert 0.003 < near_20.max() < 0.02
    assert defl[freqs > 12].max() < 0.02
