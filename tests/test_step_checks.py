"""The checks before a fixed-step run: the loop of the run's own mode (the deployed controller
advances its estimates by Euler), what grows, and the gain whose change restores it (issue 30)."""
import re
import warnings

import numpy as np
import pytest

import runtime
from runtime.simulation.stability import _next, step_map

G30 = [1000.0 * 30, 4500.0 * 30, 4000.0 * 30]      # flexible_tr's adaptive Gamma, thirty times


def test_the_config_gamma_is_the_one_scaled_here():
    assert runtime.prepare("flexible_tr", "exact", True).gains["Gamma"] == [1000.0, 4500.0, 4000.0]


@pytest.mark.parametrize("update", ["euler", "ab2"])
@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_the_deployed_map_the_check_linearizes_is_the_deployed_loop_bit_for_bit(algorithm, update):
    s = runtime.prepare("flexible_tr", algorithm, True)
    r = runtime.simulate("flexible_tr", algorithm, True, T=0.02, mode="deployed", update=update)
    step, euler = step_map(s, "deployed", update)
    assert euler[2] == (update == "ab2")
    x, z = r.x[0][:, None], np.zeros((s.signature.z.size, 1))
    for n in range(20):
        x, z = _next(s.lib, step, x, z, s.theta, n * r.h, r.h, euler, first=n == 0)
        np.testing.assert_array_equal(x.ravel(), r.x[n + 1])
    if update == "ab2":        # not Euler's states: the rule is the one the loop ran
        e = runtime.simulate("flexible_tr", algorithm, True, T=0.02, mode="deployed")
        assert np.abs(e.x[-1] - r.x[-1]).max() > 0


def _warned(**kw):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always", runtime.StepSizeWarning)
        try:
            r = runtime.simulate("flexible_tr", "exact", True, **kw)
        except runtime.SimulationError:
            r = None
    return r, [str(x.message) for x in w if issubclass(x.category, runtime.StepSizeWarning)]


def test_a_deployed_run_whose_euler_update_breaks_is_warned_with_the_gamma_that_fixes_it():
    sampled, ws = _warned(T=10.0, gains={"Gamma": G30})
    assert sampled is not None and not ws                        # the sampled loop is fine ...
    deployed, wd = _warned(T=10.0, gains={"Gamma": G30}, mode="deployed")
    assert deployed is None and len(wd) == 1                     # ... the deployed one diverges, said first
    m = re.search(r"lowering Gamma\[(\w+)\] from \S+ to (\S+) closes the gap", wd[0])
    assert m and "advances its estimates by Euler steps" in wd[0], wd[0]
    fixed = dict(zip(["m1", "m2", "m3"], G30))
    fixed[m.group(1)] = float(m.group(2))
    r, w = _warned(T=10.0, gains={"Gamma": list(fixed.values())}, mode="deployed")
    ref, _ = _warned(T=10.0, gains={"Gamma": list(fixed.values())})
    assert r is not None and not w                             # it runs to the end, unwarned,
    assert np.abs(r.link_error).max() <= 3.0 * np.abs(ref.link_error).max()   # as the sampled loop


def test_the_second_order_update_keeps_the_gains_euler_breaks_as_good_as_the_sampled_loop():
    """Gamma x 30 at h = 1 ms: Euler's deployed loop diverges and its warning offers the
    Adams-Bashforth update; with it the same gains run to the end unwarned, the steady error
    within the sampled loop's (measured: 2.0e-6 rad against 3.8e-5)."""
    _, wd = _warned(T=2.0, gains={"Gamma": G30}, mode="deployed")
    assert len(wd) == 1 and "update by Adams-Bashforth 2 (update='ab2', --update ab2)" in wd[0], wd
    r, w = _warned(T=10.0, gains={"Gamma": G30}, mode="deployed", update="ab2")
    ref, _ = _warned(T=10.0, gains={"Gamma": G30})
    assert r is not None and not w, w
    steady = lambda run: np.abs(run.link_error[-2000:]).max()       # the last 2 s
    assert steady(r) <= steady(ref)


def test_update_is_an_option_of_the_deployed_mode_only():
    for kw, match in (({"update": "rk4", "mode": "deployed"}, "update must be one of"),
                      ({"update": "ab2"}, "use mode='deployed'")):
        with pytest.raises(runtime.ConfigError, match=match):
            runtime.simulate("flexible_tr", "exact", True, T=0.01, **kw)


def test_the_step_warning_names_what_grows_and_a_gain_whose_safe_value_restores_the_loop():
    _, w = _warned(T=1.0, h=2e-2)
    assert len(w) == 1
    m = re.search(r"what grows: (.+?); lowering (\w+)\[(\w+)\] from \S+ to (\S+) \(its largest safe value\)", w[0])
    assert m, w[0]
    assert "the largest safe step is about" in w[0]
    gains = {k: list(v) for k, v in runtime.prepare("flexible_tr", "exact", True).gains.items()}
    names = {"Lambda": ["q_s", "q_e"], "kappa": ["q_s", "q_e", "q_m"], "Gamma": ["m1", "m2", "m3"]}
    gains[m.group(2)][names[m.group(2)].index(m.group(3))] = float(m.group(4)) * 0.99
    _, w2 = _warned(T=1.0, h=2e-2, gains=gains)
    assert not w2, w2                                              # the named value passes the check


@pytest.mark.slow                   # compiles nothing, but prepares an export
def test_export_warns_as_the_deployed_run_does(tmp_path, cfg_dir):
    from conftest import edit
    from runtime.standalone.export import export
    edit(cfg_dir, "flexible_tr", "Gamma = [1000.0, 4500.0, 4000.0]", f"Gamma = {G30}")
    with pytest.warns(runtime.StepSizeWarning, match="closes the gap"):
        export("flexible_tr", "exact", True, out=tmp_path / "c", config_dir=cfg_dir)


@pytest.mark.slow                   # rr_elastic's library; a dozen linearizations per gain
def test_a_gain_a_thousand_times_too_large_is_named_with_its_factor():
    """Issue 45.10: rr_elastic with its adaptive Gamma a thousand times too large diverges at
    once; no gain lowered tenfold restores its loop, and the warning no longer says so and blames
    h: it searches each gain down to a thousandfold, then each group (every Gamma, kappa or
    Lambda entry), and names what restores the loop. The named change passes the check."""
    g = runtime.prepare("rr_elastic", "exact", True).gains
    big = {"Lambda": list(g["Lambda"]), "kappa": list(g["kappa"]), "Gamma": [v * 1000 for v in g["Gamma"]]}
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        with pytest.raises(runtime.SimulationError):
            runtime.simulate("rr_elastic", "exact", True, T=1.0, gains=big)
    msg = [str(x.message) for x in w if isinstance(x.message, runtime.StepSizeWarning)]
    assert len(msg) == 1 and "no gain or group" not in msg[0], msg
    single = re.search(r"lowering (\w+)\[(\w+)\] from (\S+) to (\S+) \(its largest safe value, (\S+) times lower\)", msg[0])
    group = re.search(r"lowering every (\w+) entry (\d+) times lower", msg[0])
    assert single or group, msg[0]
    fixed = {k: list(v) for k, v in big.items()}
    if single:
        names = runtime.prepare("rr_elastic", "exact", True).signature.theta[single.group(1)].names
        fixed[single.group(1)][list(names).index(single.group(2))] = float(single.group(4)) * 0.99
        assert float(single.group(5)) > 10
    else:
        fixed[group.group(1)] = [v / float(group.group(2)) for v in fixed[group.group(1)]]
    s = runtime.prepare("rr_elastic", "exact", True, gains=fixed)
    from runtime.simulation.controller import initial_state
    from runtime.simulation.stability import diagnose
    assert diagnose(s, initial_state(s), 1e-3, "sampled") is None


def _named_fix(s, msg: str, gains: dict) -> dict:
    """``gains`` with the change a step warning names applied (a gain to 0.99 of its largest safe
    value, or a group lowered by its factor)."""
    single = re.search(r"lowering (\w+)\[(\w+)\] from (\S+) to (\S+) \(its largest safe value", msg)
    group = re.search(r"lowering every (\w+) entry (\d+) times lower", msg)
    assert single or group, msg
    fixed = {k: list(v) for k, v in gains.items()}
    if single:
        names = list(s.signature.theta[single.group(1)].names)
        fixed[single.group(1)][names.index(single.group(2))] = float(single.group(4)) * 0.99
    else:
        fixed[group.group(1)] = [v / float(group.group(2)) for v in fixed[group.group(1)]]
    return fixed


@pytest.mark.slow                   # the elastic Panda's library; a few dozen linearizations of 45 states
@pytest.mark.parametrize("gain, expect", [("Gamma", "Gamma[payload_m]"), ("kappa", "every kappa entry")])
def test_the_step_check_names_a_thousandfold_gain_on_a_stiff_7_axis_arm(gain, expect):
    """Issue 45.10 on a 7-axis arm: the elastic Panda (stiffness 1e4 Nm/rad, 3 substeps) with
    one gain group a thousand times too large. Its kappa so large that steps of h / 10 grow
    nearly as fast as h had passed the check (the loop diverged at 2 ms with no warning): the
    reference step is now refined to h / 1000. The check names the gain and the factor that
    restore the loop, and the named change passes it."""
    from runtime.simulation.controller import initial_state
    from runtime.simulation.stability import diagnose
    g = runtime.prepare("panda_elastic", "exact", True).gains
    big = {k: list(v) for k, v in g.items()}
    big[gain] = [v * 1000 for v in g[gain]]
    s = runtime.prepare("panda_elastic", "exact", True, gains=big)
    msg = diagnose(s, initial_state(s), 1e-3, "sampled")
    assert msg is not None and expect in msg and "no gain or group" not in msg, msg
    fixed = runtime.prepare("panda_elastic", "exact", True, gains=_named_fix(s, msg, big))
    assert diagnose(fixed, initial_state(fixed), 1e-3, "sampled") is None

