"""The thesis's experiments (configs/experiments.toml), as measured numbers.

Where the measurement disagrees with the thesis, the test pins the measured
fact and the report says so; nothing here asserts the thesis's number itself.
"""
import math

import numpy as np
import pytest

from studies.experiments import get, load_catalog, run_experiment
from studies.report import write_report

_cache = {}


def outcome(eid, tmp_path_factory):
    if eid not in _cache:
        _cache[eid] = run_experiment(get(eid), tmp_path_factory.mktemp("fig"))
    o = _cache[eid]
    assert o.figure is not None and o.figure.stat().st_size > 10_000
    return o.values


def test_catalog_is_valid_and_complete():
    ids = [e.id for e in load_catalog()]
    for eid in ["2.1", "2.2", "3.1", "3.2", "3.3", "3.4", "3.5", "4.1", "4.1-lqr", "4.2", "4.3",
                "4.4", "4.5", "4.6", "4.7-4.10", "extra-model"]:
        assert eid in ids


def test_2_1_rigid(tmp_path_factory):
    v = outcome("2.1", tmp_path_factory)
    assert v["steady_true"] < 1e-4 and v["steady_adaptive"] < 1e-4
    assert v["steady_5m"] > 10 * 1e-4
    assert v["p_err_adaptive"] < 1e-2


def test_2_2_mass_gamma(tmp_path_factory):
    v = outcome("2.2", tmp_path_factory)
    assert v["high_overshoot"] > 5 * v["proper_overshoot"]
    assert max(v["high_peak_times"]) - min(v["high_peak_times"]) < 0.2     # peaks coincide
    assert v["proper_final"] == pytest.approx(15.0, rel=1e-2)
    assert v["low_final"] < 0.5 * 15.0                                    # not settled
    assert v["nonpe_error"] < 1e-6 and abs(v["nonpe_final"] - 15.0) > 1.5  # error 0, estimate not


def test_3_1_free_response(tmp_path_factory):
    v = outcome("3.1", tmp_path_factory)
    assert v["period"] == pytest.approx(0.1, rel=2e-3)
    assert v["q_s_highest_5pct"] == pytest.approx(20.6, abs=0.5)
    assert v["defl_dominant"] == pytest.approx(10.3, abs=0.3)


def test_3_2_rigid_law_destabilizes_two_masses(tmp_path_factory):
    v = outcome("3.2", tmp_path_factory)
    assert v["diverged"] or v["growth"] > 10


def test_3_3_two_mass_ctcrc(tmp_path_factory):
    v = outcome("3.3", tmp_path_factory)
    assert v["steady_true"] < 1e-5
    assert v["steady_true"] < v["steady_5k"] < 1e-3


def test_3_4_and_3_5_flexible_tr(tmp_path_factory):
    assert outcome("3.4", tmp_path_factory)["steady"] < 1e-4
    v = outcome("3.5", tmp_path_factory)
    assert v["steady"] < 1e-4 and v["p_err"] < 1e-2


def test_4_1_lambda_and_4_2_kappa(tmp_path_factory):
    v = outcome("4.1", tmp_path_factory)
    assert v["settle_05"] > 5 * v["settle_8"]
    v = outcome("4.2", tmp_path_factory)
    assert v["decay_250"] < v["decay_10"] / 5


def test_4_1_lqr_gains_give_a_working_start(tmp_path_factory):
    v = outcome("4.1-lqr", tmp_path_factory)
    assert all(x > 0 for x in v["Lambda"] + v["kappa"])
    assert v["steady"] < 1e-3


def test_4_3_soft_spring(tmp_path_factory):
    v = outcome("4.3", tmp_path_factory)
    assert v["ratio_adaptive"] > 2                   # the adaptive start effort is much larger
    assert v["ratio_fixed"] < 1.2                    # measured: the non-adaptive one is not


def test_4_4_varying_mass(tmp_path_factory):
    v = outcome("4.4", tmp_path_factory)
    assert v["slow_m3_err"] < 0.5 < 0.8 < v["fast_m3_err"]


def test_4_5_saturation(tmp_path_factory):
    v = outcome("4.5", tmp_path_factory)
    assert v["steady"]["non-adaptive, saturated"] < 1e-4
    assert v["u_peak_saturated"] == [15.0, 15.0]
    # measured: with the conventions' Gamma the saturated adaptive run winds up its estimates
    assert v["steady"]["adaptive, saturated"] > 1e-2 and math.isinf(v["delay_adaptive"])


def test_4_6_stiffness_estimate(tmp_path_factory):
    v = outcome("4.6", tmp_path_factory)
    assert v["steady"] < 1e-3
    assert abs(v["k_hat_final"] - 4980.0) > 1000


def test_4_7_to_4_10_orders_and_ratios(tmp_path_factory):
    v = outcome("4.7-4.10", tmp_path_factory)
    f = v["fixed"]
    assert v["links"] == ["q_s", "q_e"]
    for j in range(2):
        assert 0.8 < f["order_exact"][j] < 1.2          # held input: first order in h
        assert 0.8 < f["order_approximated"][j] < 1.2
        assert f["order_continuous"][j] > 3             # continuous exact: RK4 error only
    ratio = np.array(f["ratio"])
    assert np.all((0.8 < ratio[:, 0]) & (ratio[:, 0] < 1.25))   # q_s: same error
    assert np.all(ratio[:, 1] < 0.5)                            # q_e: approximated smaller
    assert np.min(f["ratio_to_continuous"]) > 1e3
    for alg in ("exact", "approximated"):
        # non-adaptive: q_lr cancels from u, so the Euler step of the deployed controller
        # changes nothing but round-off; adaptive: the Euler step of p_hat, first order in h
        assert np.max(f[f"deployed_gap_{alg}"]) < 1e-12
        assert all(0.8 < o < 1.2 for o in v["adaptive"][f"order_deployed_gap_{alg}"]), alg


def test_report_lists_every_experiment(tmp_path, tmp_path_factory):
    outs = [run_experiment(get(e), tmp_path / "figures") for e in ("3.4", "4.2")]
    path = write_report(outs, tmp_path, {"3.4": 1.0, "4.2": 2.0})
    text = path.read_text()
    assert "## 3.4" in text and "## 4.2" in text and "*Thesis:*" in text and "agrees" in text
    assert (tmp_path / "experiments.json").is_file()


def test_extra_model_based_measurements_break_the_adaptive_loop(tmp_path_factory):
    v = outcome("extra-model", tmp_path_factory)
    assert v["ideal_steady"] < 1e-4 and v["fixed_model_steady"] < 1e-4
    assert v["adaptive_model_diverged_at"] < 1.0       # stopped and reported, not run on


def test_4_5_smaller_gamma_does_not_rescue_the_saturated_adaptive_run(tmp_path_factory):
    v = outcome("4.5", tmp_path_factory)
    assert v["steady_gamma10"]["saturated"] > 1e-3
    assert v["steady_gamma10"]["unsaturated"] > 1e-4     # too slow within the run even unsaturated
