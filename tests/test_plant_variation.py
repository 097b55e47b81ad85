"""A payload that changes at a time (grasped or released): steps and ramps of the true plant's
parameters, for the plant only, beside the sinusoid (issue 30.9)."""
import numpy as np
import pytest

import runtime
from codegen.errors import ConfigError


@pytest.mark.parametrize("mode", ["sampled", "deployed", "variable"])
def test_a_step_at_zero_is_the_changed_plant_and_before_a_step_nothing_changes(mode):
    kw = dict(T=2.0, mode=mode)
    m = runtime.prepare("flexible_tr", "exact", True).plant_params["m_e1"]
    a = runtime.simulate("flexible_tr", "exact", True, plant_variation={"m_e1": {"change": 1.5, "at": 0.0}}, **kw)
    b = runtime.simulate("flexible_tr", "exact", True, plant_params={"m_e1": m + 1.5}, **kw)
    np.testing.assert_array_equal(a.x, b.x)
    c = runtime.simulate("flexible_tr", "exact", True, plant_variation={"m_e1": {"change": 1.5, "at": 1.0}}, **kw)
    d = runtime.simulate("flexible_tr", "exact", True, **kw)
    # before it nothing changes (variable steps: before the step that spans it, whose dense
    # output already sees the change)
    before = c.t < (0.9 if mode == "variable" else 1.0 - 1e-9)
    np.testing.assert_array_equal(c.x[before], d.x[before])
    assert np.abs(c.x[-1] - d.x[-1]).max() > 1e-6          # after it, the heavier plant


def test_a_ramp_lies_between_no_change_and_the_step():
    kw = dict(T=3.0)
    step = runtime.simulate("flexible_tr", "exact", False, plant_variation={"m_e1": {"change": 2.0, "at": 1.0}}, **kw)
    ramp = runtime.simulate("flexible_tr", "exact", False,
                            plant_variation={"m_e1": {"change": 2.0, "at": 1.0, "over": 1.0}}, **kw)
    none = runtime.simulate("flexible_tr", "exact", False, **kw)
    i = np.searchsorted(ramp.t, 1.5)
    e = lambda r: np.abs(r.link_error[i]).max()            # noqa: E731 (the change disturbs the tracking)
    assert e(none) < e(ramp) < e(step)
    np.testing.assert_array_equal(ramp.x[ramp.t < 1.0 - 1e-9], none.x[none.t < 1.0 - 1e-9])


@pytest.mark.parametrize("value, message", [
    ({"change": 1.0}, "a change needs 'at'"),
    ({"change": 1.0, "at": -1.0}, "at: must not be negative"),
    ({"change": 1.0, "at": 1.0, "over": float("nan")}, "over"),
    ({"chang": 1.0, "at": 1.0}, "unknown key(s) ['chang']"),
])
def test_bad_variations_are_refused_in_one_line(value, message):
    with pytest.raises(ConfigError) as exc:
        runtime.simulate("flexible_tr", "exact", True, T=0.1, plant_variation={"m_e1": value})
    assert message in str(exc.value) and "\n" not in str(exc.value)
