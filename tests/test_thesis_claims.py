"""The thesis's claims of chapters 2 and 3, as measured numbers (sampled loop, h = 1 ms)."""
import numpy as np
import pytest

import runtime


def steady_error(run, last=10.0):
    return np.abs(run.link_error[run.t >= run.t[-1] - last]).max()


@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_3_5_adaptive_actcrc_estimates_converge_to_true_lumped_masses(algorithm):
    run = runtime.simulate("flexible_tr", algorithm, True, T=60.0)
    assert np.allclose(run.p_true, [15.0, 3.5, 3.0])
    assert np.allclose(run.p_hat[0], [13.0, 1.5, 1.0])          # m_e1_hat(0) = 0
    assert np.allclose(run.p_hat[-1], run.p_true, rtol=1e-2)
    assert steady_error(run) < 1e-4


def test_3_4_non_adaptive_ctcrc_with_true_parameters_holds_error_below_1e_4():
    run = runtime.simulate("flexible_tr", "exact", False, T=60.0)
    assert np.abs(run.link_error[0]).max() > 0.4                # starts far off the path
    assert steady_error(run) < 1e-4


def test_2_1_rigid_tr_slotine_li():
    true = runtime.simulate("rigid_tr", "exact", False, T=60.0)
    assert steady_error(true) < 1e-4
    wrong = runtime.simulate("rigid_tr", "exact", False, T=60.0, params={"m_e1": 10.0},
                             plant_params={"m_e1": 2.0})
    assert steady_error(wrong) > 1e-4 * 5                       # far above the tolerance
    adaptive = runtime.simulate("rigid_tr", "exact", True, T=60.0)
    assert steady_error(adaptive) < 1e-4
    assert np.allclose(adaptive.p_hat[-1], adaptive.p_true, rtol=1e-2)
