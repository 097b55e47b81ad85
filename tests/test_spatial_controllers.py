"""The controllers of a URDF plant (issue 19): rr_elastic written as a URDF (tests/data) gives
the same controllers as its plant file's energy path, through the recursive terms."""
from pathlib import Path

import numpy as np
import pytest

import runtime

pytestmark = pytest.mark.slow         # builds the URDF plant's library (about 35 s cold)
URDF_PLANT = str(Path(__file__).parent / "data" / "rr_elastic_urdf.toml")
MODES = {"exact": ("sampled", "continuous", "deployed", "variable"), "approximated": ("sampled", "deployed", "variable")}


@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_fixed_controllers_of_both_paths_run_the_same_closed_loop(algorithm):
    for mode in MODES[algorithm]:
        kw = dict(rtol=1e-8) if mode == "variable" else {}
        a = runtime.simulate(URDF_PLANT, algorithm, False, T=3.0, mode=mode, **kw)
        b = runtime.simulate("rr_elastic", algorithm, False, T=3.0, mode=mode, **kw)
        assert a.x.shape == b.x.shape      # the same layout; the motors are named q_e1_m, not q_m1
        # variable steps: the step sizes follow the rounding of the error estimate (they differ by
        # 3e-9 s for the approximated algorithm), and the two-point differences divide by them
        tol = {"sampled": 1e-12, "continuous": 1e-12, "deployed": 1e-12}.get(
            mode, 1e-11 if algorithm == "exact" else 1e-8)
        assert np.abs(a.u - b.u).max() <= tol * np.abs(b.u).max(), mode
        assert np.abs(a.x - b.x).max() <= tol * np.abs(b.x).max(), mode


@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_adaptive_controllers_of_both_paths_give_the_same_outputs(algorithm):
    """The URDF plant estimates the payload's 10 parameters, the plant file its mass m_p. With
    the other nine held (Gamma 1e-300: their rates vanish), at states where the payload is a
    point mass at the tip (first moments and inertia zero), u, q_mr and its derivatives, and
    the mass's rate agree to 1e-12."""
    a = runtime.load_controller(URDF_PLANT, algorithm, True, gains={"Gamma": [20.0] + [1e-300] * 9})
    b = runtime.load_controller("rr_elastic", algorithm, True)
    sa, sb = a.signature, b.signature
    ia = sa.y["p_hat_dot"].names.index("payload_m_hat_dot")
    rng = np.random.default_rng(11)
    for _ in range(20):
        xb = b.initial_state() + rng.normal(0, 0.3, sb.x.size)
        xb[sb.x["p_hat"].slice] = rng.uniform(0.2, 2.0)
        xa = np.zeros(sa.x.size)
        for blk in ("q", "qd", "q_lr"):
            xa[sa.x[blk].slice] = xb[sb.x[blk].slice]
        xa[sa.x["p_hat"].slice.start + sa.x["p_hat"].names.index("payload_m_hat")] = xb[sb.x["p_hat"].slice][0]
        assert sa.z.size == sb.z.size
        z = None
        if sb.z.size:                       # a memory of earlier samples, started = 1
            z = rng.normal(0, 0.5, sb.z.size)
            z[sb.z.names.index("started")] = 1.0
        t = rng.uniform(0, 10)
        ya, yb = a.evaluate(t, xa, z), b.evaluate(t, xb, z)
        for k in ("u", "q_mr", "qd_mr", "qdd_mr"):
            assert np.abs(ya[k] - yb[k]).max() <= 1e-12 * max(1.0, np.abs(yb[k]).max()), k
        # Gamma of the mass is 20 on both sides
        assert abs(ya["p_hat_dot"][ia] - yb["p_hat_dot"][0]) <= 1e-12 * max(1.0, abs(yb["p_hat_dot"][0]))


def test_a_runs_figure_puts_estimates_of_different_units_on_their_own_panels(tmp_path):
    """The payload's mass, first moments and inertia: kg, kg m and kg m^2 panels; legends beside."""
    r = runtime.simulate(URDF_PLANT, "exact", True, T=0.5)
    fig = r.plot(tmp_path / "run.png")
    labels = [a.get_ylabel() for a in fig.axes]
    assert [lab for lab in labels if lab.startswith("estimates")] == \
        ["estimates\n[kg]", "estimates\n[kg m]", "estimates\n[kg m^2]"]
    for a in fig.axes:                  # every legend sits right of its axes
        leg = a.get_legend()
        assert leg is not None and leg._loc == 2 and leg.get_bbox_to_anchor().x0 >= a.get_position().x1 * fig.bbox.width - 1
