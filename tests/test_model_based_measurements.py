"""The model-based variant: qdd_l, q3_l from the controller's model instead of the true plant."""
import numpy as np
import pytest

import runtime
from codegen.errors import ConfigError


def test_model_based_equals_ideal_when_the_model_is_true():
    a = runtime.simulate("flexible_tr", "exact", False, T=5.0)
    b = runtime.simulate("flexible_tr", "exact", False, T=5.0, measurement="model")
    assert np.abs(a.x - b.x).max() < 1e-12


def test_model_based_differs_when_the_model_is_wrong():
    kw = dict(T=5.0, params={"m_e1": 10.0}, plant_params={"m_e1": 2.0})
    a = runtime.simulate("flexible_tr", "exact", False, **kw)
    b = runtime.simulate("flexible_tr", "exact", False, measurement="model", **kw)
    assert np.abs(a.u - b.u).max() > 1e-3


def test_singular_model_inertia_is_reported_not_divided_by():
    with pytest.raises(runtime.SimulationError) as exc:
        runtime.simulate("flexible_tr", "exact", True, T=5.0, measurement="model",
                         p_hat0=[0.0, 1.5, 1.0])                 # m1_hat = 0: H_ll singular at q = 0
    msg = str(exc.value)
    assert "link inertia matrix singular" in msg and "at t = 0 s" in msg and "p_hat = [0.0, 1.5, 1.0]" in msg


def test_model_based_only_for_the_exact_algorithm():
    with pytest.raises(ConfigError, match="exact algorithm"):
        runtime.simulate("flexible_tr", "approximated", False, T=1.0, measurement="model")
