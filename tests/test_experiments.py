"""The thesis's experiments (configs/experiments.toml), as measured numbers.

Where the measurement disagrees with the thesis, the test pins the measured
fact and the report says so; nothing here asserts the thesis's number itself.
"""
import math

import numpy as np
import pytest

from studies.catalog import get, load_catalog, run_experiment
from studies.report import write_report

from conftest import ROOT

pytestmark = pytest.mark.slow     # runs the thesis's catalog (make test-fast skips it)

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
                "4.4", "4.5", "4.6", "4.7-4.10", "4.7-4.10-variable", "extra-model",
                "extra-sensors", "extra-panda", "extra-grasp", "extra-references", "extra-mujoco",
                "extra-observer", "extra-adaptation", "extra-friction"]:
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


def test_4_5_remedies_make_the_saturated_adaptive_run_track(tmp_path_factory):
    v = outcome("4.5", tmp_path_factory)
    proj, frz = (v["remedies"][f"adaptive, saturated, {k}"] for k in ("projection", "freeze"))
    # measured: 8.5e-6 and 6.9e-6 (the plain saturated law: 1.6e-1), settling 3.8 and 5.8 s
    # sooner than the unsaturated adaptive run
    assert proj["steady"] < 2e-5 and frz["steady"] < 2e-5
    assert proj["delay"] < 0 and frz["delay"] < 0
    assert proj["p_hat_range"][0] >= 0.5 and proj["p_hat_range"][1] <= 30.0
    assert np.allclose(proj["p_hat_final"], [15, 3.5, 3], rtol=2e-3)
    assert np.allclose(frz["p_hat_final"], [15, 3.5, 3], rtol=2e-3)


def test_4_7_to_4_10_under_the_variable_step_integrator(tmp_path_factory):
    v = outcome("4.7-4.10-variable", tmp_path_factory)
    tols, f, a = v["rtol"], v["fixed"], v["adaptive"]
    ex = [max(e) for e in f["exact"]["steady"]]
    # the exact non-adaptive error follows the tolerance: within 10 rtol, falling with it
    assert all(e < 10 * t for e, t in zip(ex, tols)) and ex[-1] < 1e-3 * ex[0]
    # adaptive: the estimates still converging at T set a floor (measured 2.5e-6)
    assert 1e-6 < min(max(e) for e in a["exact"]["steady"]) < 5e-6
    # per stage, measured at rtol = 1e-3: approximated / exact = 8.8 (q_s), 22 (q_e); not 5
    r = f["ratio_stage"][0]
    assert 5 < r[0] < 15 and 12 < r[1] < 40
    # tighter, the per-stage run's step collapses: it stops, and says so
    assert all(x is None for x in f["approximated_stage"]["steady"][1:])
    assert all(x is None for x in a["approximated_stage"]["steady"][2:])
    assert set(f["approximated_stage"]["stop_reason"][1:]) == {"step size collapsed"}
    assert f["approximated_stage"]["median_step"][0] < f["exact"]["median_step"][0]
    # held, every tolerance from 1e-5 on is met (the right-hand side is smooth inside a step)
    assert all(x is not None for x in f["approximated"]["steady"][2:] + a["approximated"]["steady"][2:])
    # ... but its loop over the accepted steps diverges where they are long (adaptive, loose)
    assert a["approximated"]["stop_reason"][:2] == ["diverged", "diverged"]
    # held at rtol 1e-9, adaptive: measured 3.4e-6 (q_s), 1.5e-5 (q_e); ratios 1.3 and 26
    assert 1 < a["ratio"][-1][0] < 3 and 10 < a["ratio"][-1][1] < 60


def test_extra_sensors_exact_against_approximated(tmp_path_factory):
    v = outcome("extra-sensors", tmp_path_factory)
    for key in ("fixed", "adaptive"):
        res, best = v[key]["results"], v[key]["best"]
        # ideal sensors at 1 ms: the two algorithms track alike (4.7-4.10's ratio ~1)
        assert res["exact"]["ideal"]["rms_error"] == pytest.approx(
            res["approximated"]["ideal"]["rms_error"], rel=0.02)
        # measured: the exact algorithm wins at velocity noise >= 1e-3, the approximated one
        # at 12-bit encoders; otherwise within 10 %
        assert best["qd noise 0.001"] == best["qd noise 0.01"] == "exact"
        assert best["12 bits"] == "approximated"
        assert best["20 bits"] == "within 10 %"
        # differencing noise twice: the approximated motor torque moves far more
        ratios = [r[1] for c, r in v[key]["activity_ratio"].items() if c != "ideal"]
        assert min(ratios) > 10 and max(ratios) > 1000
        lp, ap = res["approximated, low-pass"], res["approximated"]
        assert lp["qd noise 0.01"]["activity"][1] < ap["qd noise 0.01"]["activity"][1] / 10
        assert lp["ideal"]["rms_error"] > 1.5 * ap["ideal"]["rms_error"]      # its phase lag
        acc = [res["exact"][c]["rms_error"] for c in v["accel_conditions"]]
        assert all(b > 5 * a for a, b in zip(acc[1:], acc[2:]))     # error ~ accelerometer noise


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
        # the Adams-Bashforth update of the own states: the adaptive gap second order in h,
        # and smaller than Euler's at every h
        ab2 = v["adaptive"][f"order_deployed_gap_{alg} ab2"]
        assert all(1.8 < o < 2.2 for o in ab2), (alg, ab2)
        assert np.all(np.array(v["adaptive"][f"deployed_gap_{alg} ab2"])
                      < np.array(v["adaptive"][f"deployed_gap_{alg}"]))
        assert np.max(f[f"deployed_gap_{alg} ab2"]) < 1e-12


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


def test_extra_panda_both_actcrc_algorithms_track_and_estimate_the_payload(tmp_path_factory):
    """The elastic Panda from its URDF (issue 19): measured, 20 s at 1 ms."""
    v = outcome("extra-panda", tmp_path_factory)
    for alg in ("exact", "approximated"):
        assert v[f"steady_{alg}"] < 1e-3                     # measured 3.0e-4 rad
        assert abs(v[f"m_hat_{alg}"] - v["true_mass"]) < 0.01 * v["true_mass"]     # measured 0.9977 kg
    assert v["rigid_diverged_at"] is not None and v["rigid_diverged_at"] < 2.0     # measured 0.424 s


def test_extra_grasp_both_algorithms_relearn_a_payload_picked_up_during_the_motion(tmp_path_factory):
    """The Panda grasps its 1 kg at t = 3 s (issue 30.9): measured 0.66 s to within 5 % for both
    algorithms, 0.998 kg at 12 s, a peak error of 1.0e-2 rad after the grasp, 2.4e-4 rad at the end."""
    v = outcome("extra-grasp", tmp_path_factory)
    for alg in ("exact", "approximated"):
        assert v[f"settle_{alg}"] < 2.0 and abs(v[f"m_hat_{alg}"] - 1.0) < 0.01
        assert v[f"peak_after_{alg}"] < 2e-2 and v[f"steady_{alg}"] < 1e-3


def test_extra_references_a_snap_continuous_path_keeps_the_torque_rate_where_jerk_jumps_do_not(tmp_path_factory):
    """Issue 25's study: the same waypoints and Franka's limits; the exact ACTCRC's torque rate
    on the snap-continuous path is below Franka's 1000 Nm/s (measured 388 Nm/s over its 2.30 s),
    Ruckig's jerk-limited profile exceeds it even slowed to the same duration (5.4e4, slowed
    1.3e4 Nm/s), the quintics unslowed (2.1e3; slowed to 2.30 s they need 822). TOPP-RA's
    time-optimal timing of the same geometric path under the velocity and acceleration limits
    takes 1.40 s and 47 times Franka's jerk limit."""
    import dataclasses          # the exact algorithm's runs (the claims are on them; make figures runs both)
    e = get("extra-references")
    v = run_experiment(dataclasses.replace(e, options={**e.options, "algorithms": ["exact"]}),
                       tmp_path_factory.mktemp("fig")).values
    ours = v["snap-continuous_exact"]
    assert ours["peak_du"] < 1000.0                              # measured 388 Nm/s
    for other in ("ruckig", "ruckig_slowed", "quintic"):
        assert v[f"{other}_exact"]["peak_du"] > 5 * ours["peak_du"], other
    tp = v.pop("toppra")       # time-optimal along the same geometry, velocity and acceleration limits only
    assert tp["duration_s"] < ours["duration_s"] and tp["velocity"] <= 1 + 1e-6 and tp["acceleration"] <= 1.01
    assert tp["jerk"] > 10                                       # measured 47x Franka's jerk limit
    for key, m in v.items():                                     # every run tracks
        assert m["max_e"] < 0.05, key


def test_extra_mujoco_the_loop_on_mujoco_is_the_models_and_friction_it_is_not_told_of_costs_tracking(tmp_path_factory):
    """Issue 26's study: with nothing left out the MuJoCo loop is the deployed run on the model
    (measured 3.4e-7 rad Panda, 7e-8 rad UR5, 8 s); each ACTCRC stops tracking (0.01 rad) at
    some level of motor friction and damping, the error grows with the level, the Panda's
    payload estimate drifts from 1 kg; the rigid law stops on the elastic arm even without."""
    v = outcome("extra-mujoco", tmp_path_factory)
    for arm in ("panda_elastic", "ur5_elastic"):
        assert max(v[f"{arm}_agreement"].values()) < 1e-6
        for alg in ("exact ACTCRC", "approximated ACTCRC"):
            for kind in ("motor_friction", "motor_damping"):
                r = v[f"{arm}|{alg}|{kind}"]
                assert r["nominal"] < v["track_tol"] and r["stops_at"] is not None, (arm, alg, kind)
                e = np.array(r["errors"])
                assert np.all(np.diff(e[np.isfinite(e)]) > 0), (arm, alg, kind, e)     # grows with the level
    m = v["panda_elastic|exact ACTCRC|motor_friction"]["m_hat"]
    assert abs(m[0] - 1.0) < 0.05 and abs(m[-1] - 1.0) > 0.2
    assert v["panda_elastic|rigid Slotine-Li law|motor_friction"]["tracks_to"] is None


def test_extra_friction_the_truths_numbers_cancel_it_and_the_estimates_recover_part_of_it(tmp_path):
    """Issue 42's study, its plumbing and its claims on the two-link URDF arm (the catalog runs
    the Panda and the UR5): 1 Nm / 0.3 Nm s/rad on both rotors along a rest-to-rest path through
    four waypoints. Without friction the model plant's run is MuJoCo's; told the truth's numbers
    the law gives the frictionless run's tracking on the model plant (measured 5.32e-4 against
    5.31e-4 rad) and most of it on MuJoCo's dry friction (6.1e-4); told nothing it lags 6 times
    further (3.3e-3); estimating the rotors' friction it recovers part (2.3e-3, both engines)."""
    import dataclasses
    e = get("extra-friction")
    o = {**e.options, "cases": [c for c in e.options["cases"] if c["name"] == "1 / 0.3"], "law": "gradient",
         "arms": [{"plant": str(ROOT / "tests" / "data" / "rr_elastic_urdf.toml"),
                   "waypoints": [[0.0, 1.0], [0.8, 0.5], [-0.3, 1.4], [0.0, 1.0]]}]}
    out = run_experiment(dataclasses.replace(e, options=o), tmp_path)
    assert out.figure.stat().st_size > 10_000
    v, P = out.values, o["arms"][0]["plant"]
    for alg in ("exact", "approximated"):
        free = {eng: v[f"{P}|frictionless|{eng}|{alg}"] for eng in ("model", "mujoco")}
        assert abs(free["model"]["path_error"] - free["mujoco"]["path_error"]) < 1e-6 * free["model"]["path_error"]
        run = {(eng, c): v[f"{P}|1 / 0.3|{eng}|{c}|{alg}"] for eng in ("model", "mujoco")
               for c in ("none", "model", "adaptive")}
        assert all(r["status"] == "ok" for r in run.values()), run
        base = free["model"]["path_error"]
        assert abs(run["model", "model"]["path_error"] - base) < 0.01 * base
        assert abs(run["model", "model"]["payload_m"] - free["model"]["payload_m"]) < 1e-3
        for eng in ("model", "mujoco"):
            assert run[eng, "none"]["path_error"] > 4 * base, (alg, eng)
            assert run[eng, "adaptive"]["path_error"] < 0.8 * run[eng, "none"]["path_error"], (alg, eng)
        assert run["mujoco", "model"]["path_error"] < 0.25 * run["mujoco", "none"]["path_error"]


def test_extra_observer_each_sensor_set_tracks_or_is_refused(tmp_path_factory):
    """Issue 32's study: with the link side only, the motor side only (the Panda; the TR-robot's
    base joint is not seen from its motor, refused) and the link side with torques, every
    signal noisy, the deployed ACTCRC tracks within 2x the full state's error (measured at most
    1.3x) and the observer's position error stays at the sensors' noise (1e-4 rad; at most 3e-4)."""
    v = outcome("extra-observer", tmp_path_factory)
    for plant in ("flexible_tr", "panda_elastic"):
        for alg in ("exact", "approximated"):
            full = v[f"{plant}|{alg}|full"]
            assert full["status"] == "ok"
            for name in ("link", "motor", "link_torque"):
                r = v[f"{plant}|{alg}|{name}"]
                if plant == "flexible_tr" and name == "motor":
                    assert r["status"] == "refused" and "unseen: q_s, q_s_dot" in r["why"]
                    continue
                assert r["status"] == "ok", (plant, alg, name, r)
                assert r["final_error"] < 2 * full["final_error"], (plant, alg, name)
                assert r["obs_final"] < 3e-4, (plant, alg, name)
            assert v[f"{plant}|{alg}|link_motor_tomei"]["status"] == "ok"


def test_extra_adaptation_compares_every_law_on_the_energy_cases(tmp_path):
    """Issue 27's study on case 3.5 and 2.2's set point (the Panda's case runs in make figures;
    here it would build five more Panda libraries): on 3.5 least squares settles first, then
    composite adaptation, and the gradient law not within the run, for the approximated algorithm
    as for the exact one; desired compensation's regressor at a set point is zero, so noise moves
    nothing."""
    import dataclasses
    exp = get("extra-adaptation")
    exp = dataclasses.replace(exp, options={**exp.options, "cases": exp.options["cases"][:2]})
    o = run_experiment(exp, tmp_path)
    assert o.figure.stat().st_size > 10_000
    v = o.values
    t = {law: v[f"3.5 flexible TR-robot|{law}|exact|ideal"]["settle_norm"]
         for law in ("gradient", "composite", "least_squares")}
    assert t["least_squares"] < t["composite"] < 30.0 and math.isinf(t["gradient"]), t
    # the approximated algorithm's prediction laws (its two-point link accelerations) settle as
    # the exact one's (measured on 3.5: 13.58 against 13.37 s composite, 7.64 against 7.61 s least squares)
    for law in ("composite", "least_squares"):
        r = v[f"3.5 flexible TR-robot|{law}|approximated|ideal"]
        assert r["status"] == "ok" and r["settle_norm"] < 1.1 * t[law], (law, r)
    for case in ("3.5 flexible TR-robot", "2.2 set point (two masses)"):
        for law in ("gradient", "sigma", "e_modification", "desired_compensation"):
            for alg in ("exact", "approximated"):
                assert v[f"{case}|{law}|{alg}|noisy"]["status"] == "ok", (case, law, alg)
    assert v["2.2 set point (two masses)|desired_compensation|exact|noisy"]["noise_shift"] == 0.0
