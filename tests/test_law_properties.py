"""What the adaptive laws are known for (issue 27), each as a measured property: with a
persistently exciting path composite adaptation and least squares converge faster than the gradient
law with the same Gamma; least squares' P stays symmetric, positive definite and below k_0;
sigma-modification keeps the estimate bounded under a constant input disturbance where the plain
law wanders; under the deployed mode's sensor noise desired compensation's estimates stay closer
to their noise-free run than the gradient law's on the TR-robot (1.39x), not on the Panda."""
import numpy as np
import pytest

import runtime

pytestmark = pytest.mark.slow      # every test builds a law's library (make test-fast skips them)


def _P(x, sig, n):
    P = np.zeros((n, n))
    P[np.triu_indices(n)] = x[sig.x["P"].slice]
    return P + np.triu(P, 1).T


def _settle(r, tol=0.01):
    """First time from which every estimate stays within ``tol`` of its true value (inf: never)."""
    rel = np.abs(r.p_hat - r.p_true) / np.abs(r.p_true)
    bad = np.flatnonzero(rel.max(axis=1) > tol)
    if not len(bad):
        return 0.0
    return np.inf if bad[-1] == len(r.t) - 1 else float(r.t[bad[-1] + 1])


def test_with_a_persistently_exciting_path_prediction_laws_converge_faster():
    """Case 3.5's path (the flexible TR-robot's circle) is persistently exciting: with the same
    Gamma (and P(0) = diag(Gamma)) composite adaptation and least squares reach 1 % of every
    true value sooner than the gradient law, which does not within the run."""
    T = 30.0
    t = {law: _settle(runtime.simulate("flexible_tr", "exact", True, T=T, adaptation=law))
         for law in ("gradient", "composite", "least_squares")}
    print(t)
    assert t["composite"] < T and t["least_squares"] < T
    assert t["least_squares"] < t["composite"] < t["gradient"]


def test_P_stays_symmetric_positive_definite_and_below_k_0():
    """Forgetting faster than the path excites (lambda_0 = 5 1/s, R small) drives |P|_F up to its
    bound k_0 and not beyond; P stays positive definite (its upper triangle is the state, so it is
    symmetric by construction)."""
    k_0 = 2e4
    r = runtime.simulate("flexible_tr", "exact", True, T=10.0, adaptation="least_squares",
                         gains={"R": [1e-7, 1e-7], "lambda_0": 5.0, "k_0": k_0})
    sig, n = r.signature, len(r.p_true)
    Ps = [_P(x, sig, n) for x in r.x[::50]]
    norms = np.array([np.linalg.norm(P) for P in Ps])
    assert norms.max() <= k_0 * (1 + 1e-9), norms.max()
    assert norms[-1] > 0.99 * k_0                       # the bound is reached: it is what holds P
    assert min(np.linalg.eigvalsh(P).min() for P in Ps) > 0


DISTURBED = "tests/data/mass_disturbed.toml"       # m x'' = u - d, the controller told d = 0


def test_sigma_modification_keeps_the_estimate_bounded_under_a_constant_disturbance():
    """A constant force d = 20 N on 2.2's mass (15 kg, persistently exciting path): the gradient
    law's estimate, which settles at the true mass without it, wanders over tens of kilograms (it
    absorbs the disturbance the regressor cannot represent); sigma-modification (Gamma sigma = 15
    1/s towards p_prior = 15 kg) keeps it within a few kilograms of its prior, and tracks."""
    T, late = 60.0, slice(10_000, None)                   # from t = 10 s
    kw = dict(T=T)
    clean = runtime.simulate(DISTURBED, "exact", True, **kw)
    plain = runtime.simulate(DISTURBED, "exact", True, plant_params={"d": 20.0}, **kw)
    sigma = runtime.simulate(DISTURBED, "exact", True, adaptation="sigma", plant_params={"d": 20.0},
                             gains={"sigma": [0.05], "p_prior": [15.0]}, **kw)
    m_clean, m_plain, m_sigma = (r.p_hat[late, 0] for r in (clean, plain, sigma))
    print(f"m_hat from 10 s: clean [{m_clean.min():.3f}, {m_clean.max():.3f}], plain "
          f"[{m_plain.min():.2f}, {m_plain.max():.2f}], sigma [{m_sigma.min():.2f}, {m_sigma.max():.2f}] kg")
    assert np.ptp(m_clean) < 0.1                          # without the disturbance: settled
    assert np.ptp(m_plain) > 50.0                         # measured 93 kg
    assert np.abs(m_sigma - 15.0).max() < 5.0             # measured 3.9 kg
    assert np.abs(sigma.link_error[late]).max() < 2 * np.abs(plain.link_error[late]).max()


def test_desired_compensation_keeps_sensor_noise_out_of_the_estimates():
    """Deployed, with noisy positions, velocities, link accelerations and jerks against the same
    run with exact ones, the largest shift of the estimates |p_hat - p_hat(exact)| / |p|: on the
    flexible TR-robot desired compensation's (its regressor reads the desired path, not the
    measured state) is 1.39x smaller than the gradient law's. On the Panda it is not (measured
    1.03x): there the noise reaches the estimates through ed_r, which both laws read, and the
    fact is pinned as measured."""
    h = 1e-3
    sensors = {"seed": 1, "noise": {"q": 1e-5, "qd": 1e-3, "qdd": 1e-2, "q3": np.sqrt(2) * 1e-2 / h}}
    ratio = {}
    for plant in ("flexible_tr", "panda_elastic"):
        shift = {}
        for law in ("gradient", "desired_compensation"):
            a, b = (runtime.simulate(plant, "exact", True, T=4.0, h=h, mode="deployed", adaptation=law, **kw)
                    for kw in ({}, {"sensors": sensors}))
            shift[law] = np.abs(b.p_hat - a.p_hat).max() / np.linalg.norm(a.p_true)
        ratio[plant] = shift["gradient"] / shift["desired_compensation"]
    print(ratio)
    assert ratio["flexible_tr"] > 1.3
    assert 0.9 < ratio["panda_elastic"] < 1.1
