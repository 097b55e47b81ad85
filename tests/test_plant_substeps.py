"""A plant that resolves its springs: the model plant's RK4 in substeps chosen from
its fastest linearized mode, the rule h_sub |lambda|_max <= 0.2, recorded in the run."""
import math

import numpy as np
import pytest

import runtime
from codegen.limits import MAX_SUBSTEPS
from codegen.plant.config import ConfigError
from runtime.results.reader import load_run
from runtime.simulation.controller import initial_state
from runtime.simulation.substeps import RULE, fastest_mode, substeps

THESIS = ["flexible_tr", "rigid_tr", "mass", "two_mass"]


@pytest.mark.parametrize("plant", THESIS + ["rr_elastic"])
def test_the_thesis_plants_keep_one_substep_at_their_step(plant):
    """Their fastest modes (measured: flexible_tr 62.5 1/s, two_mass 14.1, rigid_tr 3.5, rr_elastic
    157) times 1 ms are far inside the rule: one substep, so every report number stays."""
    r = runtime.simulate(plant, "exact", True, T=0.01)
    assert r.substeps == 1 and r.h * r.fastest_mode <= RULE
    assert r.metadata["substeps"] == 1


@pytest.mark.slow
def test_the_rule_counts_the_substeps_from_the_linearized_spring():
    """The elastic Panda (springs 2000-5000 Nm/rad, rotors 0.1-0.6 kg m^2): |lambda|_max from
    the library's linearization is the undamped spring-mass system's highest frequency,
    sqrt(max eig(M^-1 K)) with M = diag(H(q0), J_m), K = [[K, -K], [-K, K]], to 1 % (gravity's
    stiffness is what is left); at 1 ms the rule asks m = ceil(h omega / 0.2) = 3 substeps."""
    s = runtime.prepare("panda_elastic", "exact", True)
    x0 = initial_state(s)
    omega = fastest_mode(s, x0, 1e-3)
    m, om = substeps(s, x0, 1e-3)
    assert om == omega and m == math.ceil(1e-3 * omega / RULE) == 3
    d = runtime.dynamics("panda_elastic")
    links = s.lib.meta["links"]
    coords = s.lib.meta["coordinates"]
    H = d.H(x0[[coords.index(c) for c in links]])
    k = np.array([s.plant_params[f"k_{j}"] for j in links])
    Jm = np.array([s.plant_params[f"J_m_{j}"] for j in links])
    M = np.block([[H, np.zeros_like(H)], [np.zeros_like(H), np.diag(Jm)]])
    K = np.block([[np.diag(k), -np.diag(k)], [-np.diag(k), np.diag(k)]])
    hand = math.sqrt(max(np.linalg.eigvals(np.linalg.solve(M, K)).real))
    assert omega == pytest.approx(hand, rel=0.01)
    r = runtime.simulate("panda_elastic", "exact", True, T=0.01, mode="deployed")
    assert r.substeps == 3 and r.fastest_mode == pytest.approx(omega)


@pytest.mark.parametrize("algorithm,mode", [("exact", "sampled"), ("exact", "continuous"),
                                            ("approximated", "sampled")])
def test_the_compiled_substeps_are_the_composed_step(algorithm, mode):
    """The C loop with m = 4 against the library's functions composed in CasADi (the sampled
    step: the controller once, its input clipped and held, four RK4 substeps of the closed loop's
    right-hand side; the continuous: the step itself four times): equal to round-off."""
    s = runtime.prepare("rr_elastic", algorithm, True)
    r = runtime.simulate("rr_elastic", algorithm, True, T=0.05, mode=mode, plant_substeps=4)
    assert r.substeps == 4
    f = s.lib.substepped(f"{'stepc' if mode == 'continuous' else 'step'}_{s.name}", 4)
    x, z = r.x[0], np.zeros(s.signature.z.size)
    for n in range(50):
        xn, u, _, zn = f(n * r.h, x, z, s.theta, r.h)
        assert np.allclose(np.array(u).ravel(), r.u[n], rtol=1e-13, atol=1e-13)
        x, z = np.array(xn).ravel(), np.array(zn).ravel()
    assert np.allclose(x, r.x[50], rtol=1e-12, atol=1e-13)


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_substeps_converge_at_fourth_order_and_one_step_hides_the_spring(algorithm):
    """The elastic Panda's deployed loop over 0.5 s against 48 substeps: the plant's error falls
    by 2^4 = 16 per halving of the substep (measured 15.8-16.1 from 1 to 12), the rule's 3
    substeps are within 5e-6 rad of the resolved plant (measured 2.4e-6 exact, 3.7e-6
    approximated over 1 s), one RK4 step per sample is 50 times further off (1.9e-4, 2.9e-4)."""
    kw = dict(T=0.5, mode="deployed")
    ref = runtime.simulate("panda_elastic", algorithm, True, plant_substeps=48, **kw)
    nq = 2 * len(ref.meta["coordinates"])

    def err(m):
        r = runtime.simulate("panda_elastic", algorithm, True, plant_substeps=m, **kw)
        return float(np.abs(r.x[:, :nq] - ref.x[:, :nq]).max())
    e = {m: err(m) for m in (1, 3, 6, 12)}
    for a, b in ((3, 6), (6, 12)):
        assert 13 < e[a] / e[b] < 19, e
    assert runtime.simulate("panda_elastic", algorithm, True, **kw).substeps == 3
    assert e[3] < 5e-6 and e[1] > 30 * e[3], e


def test_a_given_substep_count_overrides_the_rule_and_is_recorded(tmp_path):
    r = runtime.simulate("rr_elastic", "exact", True, T=0.02, mode="deployed", plant_substeps=3)
    assert r.substeps == 3
    r.save(tmp_path / "run.npz")
    back = load_run(tmp_path / "run.npz")
    assert back.substeps == 3 and back.fastest_mode == pytest.approx(r.fastest_mode)
    f = tmp_path / "p.toml"
    from codegen.plant.config import data_dir
    text = (data_dir() / "plants" / "rr_elastic.toml").read_text()
    f.write_text(text.replace("[simulation]", "[simulation]\nplant_substeps = 5"))
    assert runtime.simulate(str(f), "exact", True, T=0.02).substeps == 5
    assert runtime.simulate(str(f), "exact", True, T=0.02, plant_substeps=2).substeps == 2
    v = runtime.simulate("rr_elastic", "exact", True, T=0.02, mode="variable")
    assert v.substeps is None


@pytest.mark.parametrize("bad", [0, -1, MAX_SUBSTEPS + 1, 10 ** 12, 2.5, True, "4"])
def test_a_bad_substep_count_is_refused_in_one_line(bad):
    with pytest.raises(ConfigError, match=f"plant_substeps: a whole number from 1 to {MAX_SUBSTEPS}") as e:
        runtime.simulate("rr_elastic", "exact", True, T=0.01, plant_substeps=bad)
    assert "\n" not in str(e.value)


def test_a_bad_substep_count_in_the_plant_file_is_refused(tmp_path):
    from codegen.plant.config import data_dir
    text = (data_dir() / "plants" / "rr_elastic.toml").read_text()
    for bad in ("0", "1e9", "2.5", "true"):
        f = tmp_path / "p.toml"
        f.write_text(text.replace("[simulation]", f"[simulation]\nplant_substeps = {bad}"))
        with pytest.raises(ConfigError, match=r"\[simulation\] plant_substeps: a whole number"):
            runtime.prepare(str(f), "exact", True)
    with pytest.raises(ConfigError, match="variable-step mode controls its own step"):
        runtime.simulate("rr_elastic", "exact", True, T=0.01, mode="variable", plant_substeps=2)


@pytest.mark.slow
def test_a_stiff_seven_axis_arm_runs_alike_on_the_model_plant_and_on_mujoco():
    """Issue 42's stiff arm (the Panda with 15,000 Nm/rad springs, rotors of 1.5 kg m^2 on the
    large joints, |lambda| 1401 1/s: 8 substeps at 1 ms): with nothing left out the model
    plant's deployed run equals MuJoCo's to 1e-5 rad over 5 s (measured 9.5e-14: the same RK4
    substeps); the approximated algorithm stops on both (measured at t = 0.907 s), where one RK4
    step per sample (today's plant before the rule) had it 'track' (2.5e-3 rad after 2 s)."""
    p = "tests/data/panda_stiff.toml"
    kw = dict(T=5.0, mode="deployed")
    model = runtime.simulate(p, "exact", True, **kw)
    mj = runtime.simulate(p, "exact", True, engine="mujoco", **kw)
    assert model.substeps == mj.substeps == 8
    nq = 2 * len(model.meta["coordinates"])
    assert np.abs(model.x[:, :nq] - mj.x[:, :nq]).max() < 1e-5
    stops = []
    for engine in ("model", "mujoco"):
        with pytest.raises(runtime.SimulationError) as e:
            runtime.simulate(p, "approximated", True, engine=engine, **kw)
        stops.append(len(e.value.result.t))
    assert stops[0] == stops[1] and stops[0] < 5000
    hidden = runtime.simulate(p, "approximated", True, plant_substeps=1, **kw)
    assert np.abs(hidden.link_error[2000:]).max() < 1e-2
