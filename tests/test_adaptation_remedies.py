"""Remedies of the adaptive law under actuator saturation (thesis 4.5): projection of the
estimates onto a box, and freezing the adaptation while an input is clipped."""
import numpy as np
import pytest

from codegen.plant.config import ConfigError
from runtime import prepare, simulate

from test_lyapunov import lyapunov

SAT = {"u_s": 15.0, "u_e": 10.0}
BOX = {"m1": (5.0, 30.0), "m2": (0.5, 10.0), "m3": (0.5, 10.0)}


def _inside(p_hat, box=BOX):
    lo = np.array([box[n][0] for n in ("m1", "m2", "m3")])
    hi = np.array([box[n][1] for n in ("m1", "m2", "m3")])
    return bool(np.all((p_hat >= lo) & (p_hat <= hi)))


def test_the_plain_saturated_law_leaves_the_box():
    r = simulate("flexible_tr", "exact", True, T=10.0, saturation=SAT)
    assert not _inside(r.p_hat)          # winds up: the run the projection must hold


@pytest.mark.parametrize("algorithm,mode", [("exact", "sampled"), ("exact", "continuous"),
                                            ("exact", "deployed"), ("exact", "variable"),
                                            ("approximated", "sampled")])
def test_projection_keeps_every_estimate_in_its_box(algorithm, mode):
    kw = dict(rtol=1e-6) if mode == "variable" else {}
    r = simulate("flexible_tr", algorithm, True, T=10.0, saturation=SAT, projection=BOX, mode=mode, **kw)
    assert _inside(r.p_hat)
    # and it is active: some estimate sits on a bound for a while
    lo, hi = (np.array([BOX[n][k] for n in ("m1", "m2", "m3")]) for k in (0, 1))
    assert np.mean(np.any((r.p_hat == lo) | (r.p_hat == hi), axis=1)) > 0.01


def test_freezing_holds_the_estimates_exactly_while_an_input_is_clipped():
    r = simulate("flexible_tr", "exact", True, T=10.0, saturation=SAT, freeze=True)
    umax = np.array([SAT["u_s"], SAT["u_e"]])
    clipped = np.any(np.abs(r.u[:-1]) >= umax, axis=1)
    moved = np.any(r.p_hat[1:] != r.p_hat[:-1], axis=1)
    assert clipped.sum() > 100 and (~clipped).sum() > 100
    assert not np.any(moved & clipped)           # held over every clipped step
    assert np.mean(moved[~clipped]) > 0.99       # and adapting otherwise
    p = r.signature.y.get(r.y, "p_hat_dot")
    assert np.all(p[:-1][clipped] == 0.0)


def test_inactive_remedies_change_nothing_to_the_bit():
    plain = simulate("flexible_tr", "exact", True, T=2.0)
    wide = simulate("flexible_tr", "exact", True, T=2.0, freeze=True,
                    projection={"m1": (-1e300, 1e300), "m2": (None, 1e300), "m3": (-1e300, None)})
    assert np.array_equal(plain.x, wide.x) and np.array_equal(plain.u, wide.u)


MODES = {"exact": ("sampled", "continuous", "deployed", "variable"),
         "approximated": ("sampled", "deployed", "variable")}


@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_a_run_without_remedies_does_not_pay_for_them(algorithm):
    """Without projection, freezing or low-pass a run uses the plain variant: no remedy blocks
    in theta, fewer operations, and the same closed loop to the bit as the variant generated
    with the remedies switched off, in every mode."""
    plain = prepare("flexible_tr", algorithm, True)
    guarded = prepare("flexible_tr", algorithm, True, remedies=True)
    assert plain.variant.capabilities["remedies"] == []
    assert guarded.variant.capabilities["remedies"] == (
        ["projection", "freeze"] + (["lowpass"] if algorithm == "approximated" else []))
    for b in ("p_min", "p_max", "freeze", "lowpass"):
        assert b not in plain.signature.theta
    assert ("lowpass" in guarded.signature.theta) == (algorithm == "approximated")
    ops = {k: plain.variant.n_instructions[k] for k in plain.variant.n_instructions}
    more = {k: guarded.variant.n_instructions[k] for k in ops}
    ctrl = f"ctrl_{algorithm}_adaptive"
    assert ops[ctrl] < more[ctrl]
    if algorithm == "exact":
        assert ops[ctrl] <= 545 * 1.05     # the law's cost before the remedies were added
    for mode in MODES[algorithm]:
        kw = dict(rtol=1e-6) if mode == "variable" else {}
        a = simulate("flexible_tr", algorithm, True, T=1.0, mode=mode, **kw)
        b = simulate("flexible_tr", algorithm, True, T=1.0, mode=mode, remedies=True, **kw)
        assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u), mode


def test_projection_keeps_the_lyapunov_function_from_rising():
    """With the true p inside the box, projecting only removes energy: V never rises."""
    h = 1e-4
    box = {"m1": (12.5, 15.5), "m2": (1.0, 3.7), "m3": (0.9, 3.1)}
    run = simulate("flexible_tr", "exact", True, T=4.0, h=h, mode="continuous", projection=box)
    s = prepare("flexible_tr", "exact", True, projection=box)
    lo, hi = (np.array([box[n][k] for n in ("m1", "m2", "m3")]) for k in (0, 1))
    assert np.mean(np.any((run.p_hat == lo) | (run.p_hat == hi), axis=1)) > 0.05   # active
    V, _ = lyapunov(run, s)
    assert V[0] > 1.0 and np.diff(V).max() < 1e-9 * V[0]
    free = simulate("flexible_tr", "exact", True, T=4.0, h=h, mode="continuous")
    assert not _inside(free.p_hat, box)          # the box binds: without it the estimates leave


def test_bad_remedies_are_refused():
    with pytest.raises(ConfigError, match="not adaptive"):
        simulate("flexible_tr", "exact", False, T=0.1, projection=BOX)
    with pytest.raises(ConfigError, match="unknown estimate"):
        simulate("flexible_tr", "exact", True, T=0.1, projection={"m9": (0, 1)})
    with pytest.raises(ConfigError, match="must be below"):
        simulate("flexible_tr", "exact", True, T=0.1, projection={"m1": (3, 3)})
    with pytest.raises(ConfigError, match="freeze must be True or False"):
        simulate("flexible_tr", "exact", True, T=0.1, freeze="yes")
    with pytest.raises(ConfigError, match="lowpass filters the approximated"):
        simulate("flexible_tr", "exact", False, T=0.1, lowpass=50.0)


def test_estimates_may_not_start_outside_their_box():
    with pytest.raises(ConfigError, match="start outside their projection box"):
        simulate("flexible_tr", "exact", True, T=0.1, projection={"m1": (14.0, 16.0)})   # m1_hat(0) = 13
