"""Sensors of the deployed runs: the counter-based noise generator, reproducibility from the
seed, and zero noise, no quantum and no delay giving the plain run bit for bit."""
import ctypes

import numpy as np
import pytest

from codegen.plant.config import ConfigError
from runtime import prepare, simulate

M64 = (1 << 64) - 1


def _mix64(z):
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & M64
    return z ^ (z >> 31)


def _normal(seed, counter):
    """The generator of codegen/emit/templates/noise.c, written again in Python."""
    def uniform(c):
        r = _mix64((_mix64(seed) + (c + 1) * 0x9E3779B97F4A7C15) & M64)
        return ((r >> 11) + 0.5) * 2.0 ** -53
    u1, u2 = uniform(2 * counter), uniform(2 * counter + 1)
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(6.283185307179586 * u2)


@pytest.fixture(scope="module")
def c_normal():
    lib = prepare("flexible_tr", "exact", False).lib
    f = lib._cdll.actcrc_normal
    f.restype, f.argtypes = ctypes.c_double, [ctypes.c_ulonglong, ctypes.c_ulonglong]
    return f


def test_noise_is_a_function_of_seed_and_counter_only(c_normal):
    for seed, c in ((0, 0), (1, 0), (12345, 987654321), (2**53 - 1, 2**40 + 3)):
        assert c_normal(seed, c) == _normal(seed, c)
    draws = np.array([c_normal(7, c) for c in range(100_000)])
    assert abs(draws.mean()) < 0.02 and abs(draws.std() - 1.0) < 0.02
    assert abs(np.corrcoef(draws[:-1], draws[1:])[0, 1]) < 0.02
    assert c_normal(7, 5) == c_normal(7, 5) != c_normal(8, 5)


@pytest.mark.parametrize("algorithm,adaptive", [("exact", False), ("exact", True),
                                                ("approximated", True)])
def test_ideal_sensors_give_the_plain_deployed_run(algorithm, adaptive):
    plain = simulate("flexible_tr", algorithm, adaptive, T=1.0, mode="deployed")
    ideal = simulate("flexible_tr", algorithm, adaptive, T=1.0, mode="deployed",
                     sensors=dict(seed=3, noise={"q": 0.0, "qd": 0.0}, delay=0))
    assert np.array_equal(plain.x, ideal.x) and np.array_equal(plain.u, ideal.u)


def test_noisy_runs_are_reproducible_from_their_seed():
    kw = dict(T=1.0, mode="deployed", sensors=dict(seed=11, noise={"qd": 1e-3},
                                                   quantum={"q": 2 * np.pi / 2**14}))
    a = simulate("flexible_tr", "approximated", False, **kw)
    b = simulate("flexible_tr", "approximated", False, **kw)
    c = simulate("flexible_tr", "approximated", False, **{**kw, "sensors": {**kw["sensors"], "seed": 12}})
    plain = simulate("flexible_tr", "approximated", False, T=1.0, mode="deployed")
    assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u)
    assert not np.array_equal(a.u, c.u)
    assert np.abs(a.u - plain.u).max() > 1.0         # velocity noise differentiated: visible


def test_delay_and_quantum_act_on_what_the_controller_reads():
    plain = simulate("flexible_tr", "exact", False, T=0.5, mode="deployed")
    late = simulate("flexible_tr", "exact", False, T=0.5, mode="deployed", sensors=dict(delay=2))
    # the first samples read the first reading: u at n = 0 is the plain one, later ones differ
    assert np.array_equal(late.u[0], plain.u[0]) and not np.array_equal(late.u[5], plain.u[5])
    fine = simulate("flexible_tr", "exact", False, T=0.5, mode="deployed",
                    sensors=dict(quantum={"q": 1e-12}))
    coarse = simulate("flexible_tr", "exact", False, T=0.5, mode="deployed",
                      sensors=dict(quantum={"q": 1e-3}))
    d_fine, d_coarse = (np.abs(r.link_error - plain.link_error).max() for r in (fine, coarse))
    assert 0 < d_fine < 1e-8 < 1e-5 < d_coarse


def test_bad_sensors_are_refused():
    with pytest.raises(ConfigError, match="use mode='deployed'"):
        simulate("flexible_tr", "exact", False, T=0.1, sensors=dict(seed=1))
    with pytest.raises(ConfigError, match="measures positions and velocities only"):
        simulate("flexible_tr", "approximated", False, T=0.1, mode="deployed",
                 sensors=dict(noise={"qdd": 1.0}))
    with pytest.raises(ConfigError, match="3 numbers"):
        simulate("flexible_tr", "exact", False, T=0.1, mode="deployed", sensors=dict(noise={"q": [1, 2]}))
    with pytest.raises(ConfigError, match="not negative"):
        simulate("flexible_tr", "exact", False, T=0.1, mode="deployed", sensors=dict(noise={"q": -1}))
    with pytest.raises(ConfigError, match="unknown key"):
        simulate("flexible_tr", "exact", False, T=0.1, mode="deployed", sensors=dict(sigma=1))
    with pytest.raises(ConfigError, match="whole number"):
        simulate("flexible_tr", "exact", False, T=0.1, mode="deployed", sensors=dict(delay=1.5))
