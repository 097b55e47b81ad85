"""Adaptive laws beyond the gradient law (issue 27: sigma-modification, e-modification, desired
compensation, composite adaptation and least squares, the last two also in
tests/test_prediction_laws.py): each is declared once, selected by name from a run, a
plant file, the CLI or a sweep; its modification is the formula at any state; with its
modification off it is the gradient law; the exact algorithm's derivatives of q_mr stay the
time derivatives along the loop (p_hat' and p_hat'' of every law are smooth and right); every
shipped energy plant's gains for it track."""
import numpy as np
import pytest

import runtime
from codegen.derive.adaptation import LAWS
from codegen.derive.names import algorithm
from codegen.plant.config import LAW_GAINS, ConfigError, law_refusal
from runtime import Controller, initial_state, prepare

MODIFIED = [law for law in LAWS if law != "gradient"]
pytestmark = pytest.mark.slow      # every test builds a law's library (make test-fast skips them)


def test_every_law_is_declared_once_with_the_gains_it_reads():
    assert set(LAWS) == set(LAW_GAINS)
    s = prepare("flexible_tr", "exact", True, adaptation="e_modification")
    blocks = [b.name for b in s.signature.theta]
    assert {"nu", "eps_e", "p_prior"} <= set(blocks) and "sigma" not in blocks
    assert s.variant.capabilities["adaptation"] == "e_modification"
    assert prepare("flexible_tr", "exact", True).variant.capabilities["adaptation"] == "gradient"


@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
@pytest.mark.parametrize("law, off", [("sigma", {"sigma": 0.0}), ("e_modification", {"nu": 0.0})])
def test_with_its_modification_off_a_law_is_the_gradient_law(algorithm, law, off):
    kw = dict(T=5.0, h=1e-3)
    a = runtime.simulate("flexible_tr", algorithm, True, **kw)
    b = runtime.simulate("flexible_tr", algorithm, True, adaptation=law, gains=off, **kw)
    assert b.adaptation == law and a.adaptation == "gradient"
    np.testing.assert_allclose(b.x, a.x, rtol=1e-9, atol=1e-9)


def _states(s, n=5, seed=4):
    """Random states near the start of a prepared run (links, motors, estimates moved)."""
    rng = np.random.default_rng(seed)
    x0 = initial_state(s)
    return [x0 + rng.normal(0.0, 0.3, x0.size) for _ in range(n)]


def _ed_r(s, t, x):
    """ed_r = qd_d + Lambda (q_d - q_l) - qd_l of a prepared run at (t, x), in numpy."""
    meta, sig = s.lib.meta, s.signature
    li = [meta["coordinates"].index(c) for c in meta["links"]]
    path = s.lib.function("desired")(t, [s.params[n] for n in meta["parameters"]],
                                     [s.trajectory[n] for n in meta["trajectory"]])
    q_d, qd_d = (np.array(path[i]).ravel() for i in range(2))
    q, qd = x[sig.x["q"].slice][li], x[sig.x["qd"].slice][li]
    return qd_d + np.asarray(s.gains["Lambda"], float) * (q_d - q) - qd


@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_the_sigma_and_e_modifications_are_their_formulas_at_any_state(algorithm):
    """p_hat' of the law minus the gradient law's at the same (t, x): -Gamma sigma (p_hat -
    p_prior), and -Gamma nu |ed_r|_eps (p_hat - p_prior), |ed_r|_eps = sqrt(ed_r^T ed_r + eps_e^2)
    with ed_r from numpy, to 1e-12."""
    g = prepare("flexible_tr", algorithm, True)
    sg = prepare("flexible_tr", algorithm, True, adaptation="sigma")
    se = prepare("flexible_tr", algorithm, True, adaptation="e_modification")
    Gam = np.array(g.gains["Gamma"])
    sigma, nu, eps = (np.array(sg.gains["sigma"]), np.array(se.gains["nu"]), se.gains["eps_e"][0])
    prior = np.array(sg.theta[sg.signature.theta["p_prior"].slice])
    np.testing.assert_allclose(prior, se.theta[se.signature.theta["p_prior"].slice], rtol=0, atol=0)
    assert np.all(sigma > 0) and np.all(nu > 0)
    for k, x in enumerate(_states(g)):
        t = 0.3 * k
        p = g.signature.x.get(x[None, :], "p_hat")[0]
        rate = {law: Controller(s).evaluate(t, x)["p_hat_dot"] for law, s in (("g", g), ("s", sg), ("e", se))}
        np.testing.assert_allclose(rate["s"] - rate["g"], -Gam * sigma * (p - prior), rtol=1e-12,
                                   atol=1e-12 * np.abs(rate["g"]).max())
        factor = (rate["e"] - rate["g"]) / (-Gam * nu * (p - prior))
        np.testing.assert_allclose(factor, np.sqrt(np.sum(_ed_r(se, t, x) ** 2) + eps ** 2), rtol=1e-12)


def test_desired_compensation_reads_no_measured_state_in_its_regressor():
    """Two states with the same ed_r = qd_r - qd (the links moved by d, their velocities by
    -Lambda d) give the same desired-compensation rate, and different gradient rates."""
    dc = prepare("flexible_tr", "exact", True, adaptation="desired_compensation")
    g = prepare("flexible_tr", "exact", True)
    meta = g.lib.meta
    nq = len(meta["coordinates"])
    links = [meta["coordinates"].index(c) for c in meta["links"]]
    Lam = np.array(g.gains["Lambda"])
    for k, x in enumerate(_states(g)):
        d = np.array([0.05, -0.08])
        y = x.copy()
        y[links] += d
        y[[nq + i for i in links]] -= Lam * d
        a, b = (Controller(dc).evaluate(0.2 * k, v)["p_hat_dot"] for v in (x, y))
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(a).max())
        ga, gb = (Controller(g).evaluate(0.2 * k, v)["p_hat_dot"] for v in (x, y))
        assert np.abs(ga - gb).max() > 1e-3 * np.abs(ga).max()


@pytest.mark.parametrize("law", MODIFIED)
def test_the_exact_motor_references_stay_the_time_derivatives_along_the_loop(law):
    """qd_mr, qdd_mr (through p_hat' and p_hat'' of the law) against central differences of
    q_mr, qd_mr along a continuous-mode run, as for the gradient law."""
    h = 2e-4
    r = runtime.simulate("flexible_tr", "exact", True, T=3.0, h=h, mode="continuous", adaptation=law)
    sl = slice(2500, -2)
    for f, df, what in ((r["q_m_r"], r["q_m_r_dot"], "qd_mr"), (r["q_m_r_dot"], r["q_m_r_ddot"], "qdd_mr")):
        cd = (f[2:] - f[:-2]) / (2 * h)
        cd2 = (f[4:] - f[:-4]) / (4 * h)
        err, err2 = np.abs(cd - df[1:-1])[sl], np.abs(cd2 - df[2:-2])[sl]
        assert err.max() < 1e-5 * np.abs(df).max(), (law, what, err.max())
        assert 3.0 < err2.max() / err.max() < 5.0, (law, what, err2.max() / err.max())


ENERGY = ["flexible_tr", "rigid_tr", "two_mass", "mass"]     # rr_elastic: checked by hand (its builds take minutes)


@pytest.mark.slow                 # builds three libraries per plant
@pytest.mark.parametrize("plant", ENERGY)
@pytest.mark.parametrize("law", MODIFIED)
def test_every_shipped_energy_plants_gains_for_each_law_track(plant, law):
    """The plant file's [gains.<law>] track (final error within 10x of the gradient law's, or
    below 1e-4; the sigma- and e-modifications trade a bias of the estimates, and with it
    some tracking, for bounded estimates), for every algorithm the plant has."""
    from codegen.plant import config as cfgmod
    from codegen.derive.names import algorithms_for
    cfg = cfgmod.load(plant)
    T = float(cfg.simulation.get("T", 10.0))
    for alg in algorithms_for(cfg.elastic):
        if law_refusal(law, alg, algorithm(alg).accelerations, "plant", cfg.elastic):   # refused before a build
            with pytest.raises(ConfigError, match=f"adaptation '{law}'"):
                prepare(plant, alg, True, adaptation=law)
            continue
        base = runtime.metrics.final_error(runtime.simulate(plant, alg, True, T=T))
        r = runtime.simulate(plant, alg, True, T=T, adaptation=law)
        assert runtime.metrics.final_error(r) <= max(10 * base, 1e-4), (plant, alg, base)


def test_the_plant_file_chooses_the_law_and_bad_requests_get_one_line(tmp_path):
    from pathlib import Path
    src = Path(__file__).resolve().parent.parent / "configs" / "plants" / "flexible_tr.toml"
    f = tmp_path / "ftr_sigma.toml"
    f.write_text(src.read_text() + '\n[adaptation]\nlaw = "sigma"\n')
    s = prepare(str(f), "exact", True)
    assert s.variant.capabilities["adaptation"] == "sigma"
    assert prepare(str(f), "exact", True, adaptation="gradient").variant.capabilities["adaptation"] == "gradient"
    with pytest.raises(ConfigError, match="adaptation must be one of"):
        prepare("flexible_tr", "exact", True, adaptation="least_squares_typo")
    with pytest.raises(ConfigError, match="names the adaptive law; the run is not adaptive"):
        prepare("flexible_tr", "exact", False, adaptation="sigma")
    with pytest.raises(ConfigError, match=r"sigma\[0\]: must not be negative"):
        prepare("flexible_tr", "exact", True, adaptation="sigma", gains={"sigma": [-1.0, 0.0, 0.0]})
    with pytest.raises(ConfigError, match="eps_e"):
        prepare("flexible_tr", "exact", True, adaptation="e_modification", gains={"eps_e": 0.0})
    with pytest.raises(ConfigError, match="unknown key"):
        prepare("flexible_tr", "exact", True, adaptation="sigma", gains={"nu": 1.0})
    bad = tmp_path / "ftr_bad.toml"
    bad.write_text(src.read_text() + '\n[adaptation]\nlaw = "sgima"\n')
    with pytest.raises(ConfigError, match=r"\[adaptation\] law: one of"):
        prepare(str(bad), "exact", True)


def test_a_sweep_compares_the_laws_by_name():
    from studies.sweep import make_sweep
    sw = make_sweep({"plant": "flexible_tr", "algorithm": "exact", "adaptive": True, "T": 1.0,
                     "grid": {"adaptation": list(LAWS)}}, "laws.toml")
    assert [r["kw"]["adaptation"] for r in sw.runs] == list(LAWS)


URDF = "tests/data/rr_elastic_urdf.toml"


@pytest.mark.parametrize("plant", ["flexible_tr", URDF])
@pytest.mark.parametrize("law", list(LAWS))
def test_every_law_runs_in_every_mode_it_declares(plant, law):
    """Each law, each algorithm that takes it, each mode its variant declares (capabilities),
    on a TOML and a URDF plant: a short run that tracks and moves its estimates; an algorithm
    the law cannot serve is refused before anything is built."""
    from codegen.derive.names import ALGORITHMS
    for alg in ALGORITHMS:
        if law_refusal(law, alg, algorithm(alg).accelerations, "plant", True):
            with pytest.raises(ConfigError, match=f"adaptation '{law}'"):
                prepare(plant, alg, True, adaptation=law)
            continue
        s = prepare(plant, alg, True, adaptation=law)
        assert law in s.variant.capabilities["laws"]
        for mode in s.variant.capabilities["modes"]:
            r = runtime.simulate(plant, alg, True, T=0.2, h=1e-3, mode=mode, adaptation=law)
            assert r.adaptation == law and np.all(np.isfinite(r.x)), (alg, mode)
            assert np.abs(r.p_hat[-1] - r.p_hat[0]).max() > 0 or law == "desired_compensation", (alg, mode)


@pytest.mark.slow                 # compiles exports
@pytest.mark.parametrize("plant", ["flexible_tr", URDF])
@pytest.mark.parametrize("law", MODIFIED)
def test_the_export_carries_the_laws_gains_and_runs_the_deployed_run(tmp_path, law, plant):
    """The exported params struct has the law's gains (defaults from the plant file) and the
    example's closed loop is simulate(mode="deployed") of that law to 1e-12, on a TOML and a
    URDF plant."""
    import subprocess
    from runtime.standalone.export import export
    d = export(plant, "exact", True, out=tmp_path / "c", adaptation=law)
    header = (d / "controller.h").read_text()
    for g in LAW_GAINS[law]:
        assert f"double {g}_" in header or f"double {g};" in header or f"double {g} " in header, g
    subprocess.run(["make", "-s", "CFLAGS=-std=c99 -O1 -Wall -Wextra -Werror -pedantic"], cwd=d, check=True,
                   capture_output=True)
    out = subprocess.run(["./example", "1.0", "1e-3"], cwd=d, check=True, capture_output=True, text=True)
    a = np.loadtxt(out.stdout.splitlines()[1:], delimiter=",", ndmin=2)
    r = runtime.simulate(plant, "exact", True, T=1.0, h=1e-3, mode="deployed", adaptation=law)
    ref = np.column_stack([r.t, r.x, r.u])
    scale = np.maximum(np.abs(ref).max(axis=0), 1e-12)
    assert (np.abs(a - ref) / scale).max() <= 1e-12
