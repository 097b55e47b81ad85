"""The variable-step mode: the Dormand-Prince 5(4) pair, its agreement with SciPy's DOP853
and the fixed-step continuous mode, and the approximated algorithm's memory semantics
(updated at accepted steps only), against an independent Python implementation."""
from fractions import Fraction

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.integrate._ivp.rk import RK45

from codegen.emit import dopri
from codegen.plant.config import ConfigError
from codegen.errors import SimulationError
from runtime import initial_state, prepare, simulate
from runtime.simulation.controller import Controller


def test_tables_satisfy_the_order_conditions_and_equal_scipys():
    C, A, B, B4 = dopri.C, dopri.A, dopri.B, dopri.B4
    for i, row in enumerate(A):
        assert sum(row, Fraction(0)) == C[i]
    for k in range(5):                         # quadrature conditions: orders 5 and 4
        assert sum(b * c ** k for b, c in zip(B, C)) == Fraction(1, k + 1)
        if k < 4:
            assert sum(b * c ** k for b, c in zip(B4, C)) == Fraction(1, k + 1)
    # a tree condition of order 4 beyond quadrature: sum b_i c_i a_ij c_j = 1/8
    assert sum(B[i] * C[i] * sum(A[i][j] * C[j] for j in range(len(A[i]))) for i in range(7)) \
        == Fraction(1, 8)
    f = np.vectorize(float)
    assert np.array_equal(f(np.array(C[:6], dtype=object)), RK45.C)
    a = np.zeros((6, 5))
    for i in range(1, 6):
        a[i, :i] = [float(x) for x in A[i]]
    assert np.array_equal(a, RK45.A)
    assert np.array_equal(f(np.array(B[:6], dtype=object)), RK45.B)
    assert np.array_equal(-f(np.array(dopri.E, dtype=object)), RK45.E)
    assert np.array_equal(f(np.array(dopri.P, dtype=object)), RK45.P)
    # the dense output passes through both ends with the right slopes
    for i, row in enumerate(dopri.P):
        assert sum(row, Fraction(0)) == B[i]
        assert sum((k + 1) * p for k, p in enumerate(row)) == (1 if i == 6 else 0)


@pytest.fixture(scope="module")
def exact_runs():
    T = 2.0
    r = simulate("flexible_tr", "exact", True, T=T, mode="variable", rtol=1e-10, atol=1e-12)
    loose = simulate("flexible_tr", "exact", True, T=T, mode="variable", rtol=1e-6)
    c = simulate("flexible_tr", "exact", True, T=T, h=1e-4, mode="continuous")
    s = prepare("flexible_tr", "exact", True)
    f = s.lib.function("rhs_exact_adaptive")

    def rhs(t, x):
        return np.array(f(t, x, np.zeros(0), s.theta, 1e-3)[0]).ravel()
    ref = solve_ivp(rhs, (0, T), r.x[0], method="DOP853", rtol=1e-12, atol=1e-12, t_eval=r.t[::10])
    return r, loose, c, s, ref.y.T


def test_exact_at_tight_tolerance_agrees_with_dop853_and_the_continuous_mode(exact_runs):
    r, loose, c, s, ref = exact_runs
    scale = np.abs(ref).max(axis=0) + 1.0
    assert np.max(np.abs(r.x[::10] - ref) / scale) < 1e-8
    assert np.max(np.abs(c.x[::100] - ref) / scale) < 1e-8
    assert np.max(np.abs(r.x - c.x[::10]) / scale) < 1e-8
    # the error follows the tolerance: four decades looser, a much larger error
    err_loose = np.max(np.abs(loose.x[::10] - ref) / scale)
    assert err_loose > 30 * np.max(np.abs(r.x[::10] - ref) / scale)
    assert r.stats["accepted"] > loose.stats["accepted"] > 100
    assert r.steps.size == r.stats["accepted"] and abs(r.steps.sum() - 2.0) < 1e-9


def test_grid_outputs_are_the_law_at_the_grid_state(exact_runs):
    r, _, _, s, _ = exact_runs
    C = Controller(s)
    for n in (0, 1, 333, 1500, len(r.t) - 1):
        e = C.evaluate(r.t[n], r.x[n])
        assert np.array_equal(e["u"], r.u[n]) and np.array_equal(e["y"], r.y[n])


# -- the approximated algorithm's memory: an independent Python Dormand-Prince --------

def _python_dopri(s, T, h, rtol, atol, memory_on_rejected=False, held=False, max_tries=20000):
    """The documented semantics, written again in Python over the library's stage rhs
    (``held``: the stages on the held-difference rhs, the major output at each accepted point
    on the differencing one)."""
    f = s.lib.function(f"rhs_{s.name}")
    fs = s.lib.function(f"rhsh_{s.name}") if held else f
    A = [[float(a) for a in row] for row in dopri.A]
    C = [float(c) for c in dopri.C]
    E = np.array([float(e) for e in dopri.E])
    x = np.array(initial_state(s))
    z = np.zeros(s.signature.z.size)

    def ev(t, x, z, hd, fn=f):
        xd, u, y, zn = fn(t, x, z, s.theta, hd)
        return np.array(xd).ravel(), np.array(zn).ravel()
    k0, z = ev(0.0, x, z, h)                 # major output at 0; memory of t = 0
    t, dt, acc, rej, rejected = 0.0, h, [], 0, False
    xs_out = {0.0: x.copy()}
    while t < T and len(acc) + rej < max_tries:
        if t + dt >= T or T - (t + dt) < 1e-12 * dt:
            dt = T - t
        K = [k0]
        for i in range(1, 7):
            xi = x + dt * sum(A[i][j] * K[j] for j in range(i))
            ki, zi = ev(t + C[i] * dt, xi, z, C[i] * dt, fs)
            K.append(ki)
        xn = xi
        sc = atol + rtol * np.maximum(np.abs(x), np.abs(xn))
        err = np.sqrt(np.mean((dt * sum(E[j] * K[j] for j in range(7)) / sc) ** 2))
        if not err <= 1.0:
            if memory_on_rejected:       # the wrong semantics: the memory moves anyway
                z = ev(t, x, z, dt)[1]
            dt *= max(0.2, 0.9 * err ** -0.2)
            rej += 1
            rejected = True
            continue
        t = T if dt == T - t else t + dt
        acc.append(dt)
        x, k0, z = (xn, *ev(t, xn, z, dt)) if held else (xn, K[6], zi)
        xs_out[t] = x.copy()
        fac = 10.0 if err == 0 else min(10.0, 0.9 * err ** -0.2)
        if rejected:
            fac = min(fac, 1.0)
        rejected = False
        dt *= fac
    return np.array(acc), rej, x


@pytest.mark.parametrize("adaptive", [False, True])
def test_memory_moves_only_at_accepted_steps(adaptive):
    T, rtol = 0.2, 1e-3
    s = prepare("flexible_tr", "approximated", adaptive)
    r = simulate("flexible_tr", "approximated", adaptive, T=T, mode="variable", rtol=rtol,
                 differences="stage")
    acc, rej, xT = _python_dopri(s, T, 1e-3, rtol, 1e-3 * rtol)
    assert rej >= 1 and r.stats["rejected"] == rej          # the run has rejected steps
    assert r.stats["accepted"] == acc.size
    # the step sizes follow err^(-1/5), and err is a cancelling sum over the stages (its
    # round-off ~1e-16 |k| / |sum E k|, ~1e-11 here): equal to round-off, summed in another order
    np.testing.assert_allclose(r.steps, acc, rtol=1e-9)
    assert np.max(np.abs(r.x[-1] - xT)) < 1e-9
    # updating the memory at rejected steps as well gives another run: the test can tell
    acc_w, _, xT_w = _python_dopri(s, T, 1e-3, rtol, 1e-3 * rtol, memory_on_rejected=True)
    assert np.max(np.abs(xT_w - xT)) > 1e-6 or acc_w.size != acc.size


@pytest.mark.parametrize("adaptive", [False, True])
def test_held_differences_follow_the_documented_semantics(adaptive):
    """Held (the default): stages on the held-difference rhs, the major output at every
    accepted point formed anew; an independent Python loop gives the same steps and state."""
    T, rtol = 0.3, 1e-6
    s = prepare("flexible_tr", "approximated", adaptive)
    r = simulate("flexible_tr", "approximated", adaptive, T=T, mode="variable", rtol=rtol)
    acc, rej, xT = _python_dopri(s, T, 1e-3, rtol, 1e-3 * rtol, held=True)
    assert r.stats["accepted"] == acc.size and r.stats["rejected"] == rej
    np.testing.assert_allclose(r.steps, acc, rtol=1e-9)
    assert np.max(np.abs(r.x[-1] - xT)) < 1e-9
    # the per-stage semantics is another run (at this tolerance its step collapses): the test
    # can tell them apart
    acc_s, rej_s, xT_s = _python_dopri(s, T, 1e-3, rtol, 1e-3 * rtol, max_tries=2000)
    assert acc_s.size != acc.size or rej_s != rej or np.max(np.abs(xT_s - xT)) > 1e-6


def test_approximated_collapses_its_step_at_tight_tolerance_per_stage_not_held():
    # per stage, the motor reference's difference quotient differentiates a quantity that itself
    # holds a difference over the previous step: the stages' right-hand side varies like
    # dt_prev / (c_i dt), the error estimate cannot fall with dt, and the step collapses
    with pytest.raises(SimulationError, match="step size fell below the smallest step after t = "):
        simulate("flexible_tr", "approximated", False, T=1.0, mode="variable", rtol=1e-5,
                 differences="stage")
    # held, the right-hand side is smooth inside a step: the same tolerance is met
    r = simulate("flexible_tr", "approximated", False, T=1.0, mode="variable", rtol=1e-5)
    assert r.stats["accepted"] > 0 and np.all(np.isfinite(r.x))
    with pytest.raises(ConfigError, match="differences must be one of"):
        simulate("flexible_tr", "approximated", False, T=1.0, mode="variable", differences="mid")
    with pytest.raises(ConfigError, match="options of mode='variable'"):
        simulate("flexible_tr", "approximated", False, T=1.0, differences="held")


def test_variable_mode_options_are_checked():
    with pytest.raises(ConfigError, match="options of mode='variable'"):
        simulate("flexible_tr", "exact", False, T=0.1, rtol=1e-6)
    with pytest.raises(ConfigError, match="rtol must be between"):
        simulate("flexible_tr", "exact", False, T=0.1, mode="variable", rtol=1.0)
    with pytest.raises(SimulationError, match="more than 20 steps"):
        from runtime.simulation.simulate import run
        from runtime.simulation.spec import SimOptions
        run(prepare("flexible_tr", "exact", False), SimOptions(T=1.0, mode="variable", max_steps=20))


def test_a_saved_variable_run_keeps_its_accepted_steps(tmp_path, exact_runs):
    from runtime.results.reader import load_run
    _, loose, _, _, _ = exact_runs
    loose.save(tmp_path / "v.npz")
    d = load_run(tmp_path / "v.npz")
    assert np.array_equal(d.steps, loose.steps) and d.metadata["mode"] == "variable"
    assert d.metadata["step_stats"]["accepted"] == loose.stats["accepted"]


def test_the_called_stage_function_of_large_plants_equals_the_inlined_one():
    """Large plants get the stage rhs as an MX function calling controller and dynamics
    (codegen.emit.build.INLINE_LIMIT); it computes what the inlined one of the library does."""
    from codegen.emit.translate import stage_rhs
    s = prepare("flexible_tr", "approximated", True)
    lib, v = s.lib, s.name
    called = stage_rhs("rhs_called", lib.function(f"ctrl_{v}"), lib.function(f"dyn_{v}"), inline=False)
    inlined = lib.function(f"rhs_{v}")
    rng = np.random.default_rng(3)
    x0 = initial_state(s)
    for _ in range(5):
        x = x0 + rng.normal(0, 0.1, x0.size)
        z = np.r_[rng.normal(0, 0.1, 3), 1.0, rng.normal(0, 0.1, 3)]
        a = [np.array(o).ravel() for o in called(0.3, x, z, s.theta, 2e-3)]
        b = [np.array(o).ravel() for o in inlined(0.3, x, z, s.theta, 2e-3)]
        for p, q in zip(a, b):
            np.testing.assert_allclose(p, q, rtol=1e-12, atol=1e-12)
