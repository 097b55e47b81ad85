"""The controller against MuJoCo (issue 26): the engine's model of a URDF plant built by
MuJoCo's own URDF compiler equals the project's dynamics, the closed loop with nothing left
out equals the deployed run, each left-out effect acts as it should, and bad input is refused."""
from pathlib import Path

import numpy as np
import pytest

import runtime
from codegen.plant.config import ConfigError
from runtime.simulation.mujoco_plant import MujocoPlant
from runtime.simulation.engine_options import parse_options
from runtime.simulation.prepare import prepare

ROOT = Path(__file__).resolve().parent.parent
RR = str(ROOT / "tests" / "data" / "rr_elastic_urdf.toml")
SLOW = pytest.mark.slow           # builds a URDF plant's library (make test-fast skips it)
ARMS = [pytest.param(RR, marks=SLOW), "flexible_tr", pytest.param("panda_elastic", marks=SLOW),
        pytest.param("ur5_elastic", marks=SLOW)]


def _plant(name, options=None, params=None):
    s = prepare(name, "exact", True)
    pp = {**s.plant_params, **(params or {})}
    opts = {"substeps": 10, **(options or {})}          # MuJoCo stepped by itself: 0.1 ms steps
    return s, pp, MujocoPlant(s.cfg, s.lib.meta, pp, parse_options(opts, s.lib.meta["links"]), 1e-3)


@pytest.mark.parametrize("plant", ARMS)
def test_mujocos_mass_matrix_bias_and_springs_equal_the_projects_dynamics(plant):
    s, pp, mj = _plant(plant)
    meta = s.lib.meta
    model = s.lib.function("model")
    n = len(meta["coordinates"])
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd = rng.uniform(-1.5, 1.5, n), rng.uniform(-2, 2, n)
        H, C, g, K = (np.array(a) for a in model(q, qd, [pp[p] for p in meta["parameters"]]))
        M, bias, spring = mj.terms(q, qd)
        assert np.abs(M - H).max() <= 1e-9 * np.abs(H).max()
        assert np.abs(bias - (C @ qd + g.ravel())).max() <= 1e-9 * max(np.abs(g).max(), 1.0)
        # the tendon's force is k (q_m - q) on the link, -k (q_m - q) on the rotor: -K q
        assert np.abs(spring + K @ q).max() <= 1e-12 * np.abs(K @ q).max()


@pytest.mark.slow                   # 10 s runs on MuJoCo
@pytest.mark.parametrize("plant, T, tol", [(RR, 3.0, 1e-6), ("flexible_tr", 10.0, 1e-6),
                                           pytest.param("panda_elastic", 10.0, 1e-6, marks=pytest.mark.slow),
                                           pytest.param("ur5_elastic", 10.0, 1e-6, marks=pytest.mark.slow)])
def test_with_nothing_left_out_the_mujoco_loop_is_the_deployed_run(plant, T, tol):
    a = runtime.simulate(plant, "exact", True, T=T, h=1e-3, mode="deployed")
    b = runtime.simulate(plant, "exact", True, T=T, h=1e-3, mode="deployed", engine="mujoco")
    links = [a.state_names.index(c) for c in a.meta["links"]]
    assert b.engine["name"] == "mujoco" and a.engine["name"] == "model"
    assert np.abs(a.x[:, links] - b.x[:, links]).max() <= tol
    assert np.abs(b.link_error[-1]).max() < 1e-2          # and it tracks


def _free_energy(s, pp, mj, q0, T=1.0):
    """Spring-plus-gravity-plus-kinetic energy along an unforced response from q0 at rest."""
    nq = len(q0)
    mj.set_state(q0, np.zeros(nq))
    E = []
    for _ in range(int(T / 1e-3)):
        mj.step(np.zeros(len(s.lib.meta["inputs"])))
        E.append(_energy(mj))
    return np.array(E)


def _energy(mj):
    mj.mj.mj_energyPos(mj.model, mj.data)
    mj.mj.mj_energyVel(mj.model, mj.data)
    return float(mj.data.energy[0] + mj.data.energy[1])


@SLOW
def test_a_free_response_keeps_its_energy_and_damping_dissipates_it():
    s, pp, plain = _plant(RR)
    q0 = np.array([0.4, -0.3, 0.5, -0.2])
    E = _free_energy(s, pp, plain, q0)
    assert np.abs(E - E[0]).max() <= 1e-6 * abs(E[0])
    for key in ("damping", "motor_damping", "spring_damping"):
        _, _, damped = _plant(RR, {key: 0.5})
        Ed = _free_energy(s, pp, damped, q0)
        assert Ed[-1] < E[0] - 1e-3 * abs(E[0]), key
        assert np.all(np.diff(Ed) <= 1e-9 * abs(E[0])), key          # never gains energy


def _pushed(options, u, steps=500, q0=None):
    """The rr_elastic URDF's coordinates after ``steps`` ms of the constant input ``u``
    from rest (at ``q0``), without gravity."""
    s, _, mj = _plant(RR, options)
    nq = len(s.lib.meta["coordinates"])
    mj.model.opt.gravity[:] = 0.0
    mj.set_state(np.zeros(nq) if q0 is None else np.asarray(q0, float), np.zeros(nq))
    for _ in range(steps):
        mj.step(np.asarray(u, float))
    return mj.state()[0]


@SLOW
def test_friction_holds_a_rotor_below_its_breakaway_torque():
    """1 Nm on the first rotor: with 2 Nm of Coulomb friction it stays (MuJoCo's friction is
    a soft constraint: measured 1.0e-3 rad of creep in 0.5 s), without it turns (0.067 rad;
    0.021 rad with 0.5 Nm of friction)."""
    held, free = _pushed({"motor_friction": 2.0}, [1.0, 0.0]), _pushed({}, [1.0, 0.0])
    assert abs(held[2]) < 0.02 * abs(free[2]), (held[2], free[2])
    above = _pushed({"motor_friction": 0.5}, [1.0, 0.0])        # above breakaway it moves
    assert abs(above[2]) > 0.2 * abs(free[2])


@SLOW
def test_a_joint_stops_at_its_urdf_limit_only_with_limits_on():
    """The URDF's range of q_e2 is [-3.14, 3.14]: pushed towards it from 3.0 rad (the rotor
    ahead, the spring loaded), the link stays inside it with ``limits = true`` (measured: it
    rebounds to 1.21 rad in 0.3 s) and passes it without (3.60 rad)."""
    q0 = [0.0, 3.0, 0.0, 3.6]
    stopped = _pushed({"limits": True}, [0.0, 0.0], steps=300, q0=q0)
    passed = _pushed({}, [0.0, 0.0], steps=300, q0=q0)
    assert stopped[1] <= 3.14 + 0.02 and passed[1] > 3.2, (stopped[1], passed[1])


@pytest.mark.parametrize("kw, match", [
    ({"engine": "bullet", "mode": "deployed"}, "engine must be one of"),
    ({"engine": "mujoco"}, "pass mode='deployed'"),
    ({"engine_options": {"friction": 1.0}, "mode": "deployed"}, "engine_options belong to engine='mujoco'"),
    ({"engine": "mujoco", "mode": "deployed", "engine_options": {"frictoin": 1.0}}, "unknown option"),
    ({"engine": "mujoco", "mode": "deployed", "engine_options": {"friction": -1.0}}, "finite number >= 0"),
    ({"engine": "mujoco", "mode": "deployed", "engine_options": {"friction": float("nan")}}, "finite number >= 0"),
    ({"engine": "mujoco", "mode": "deployed", "engine_options": {"substeps": 0}}, "a whole number from 1 to 10000"),
    ({"engine": "mujoco", "mode": "deployed", "engine_options": {"damping": [1.0]}}, "one per link"),
    ({"engine": "mujoco", "mode": "deployed", "engine_options": {"integrator": "leapfrog"}}, "integrator: one of"),
])
def test_bad_engine_requests_get_one_clear_line(kw, match):
    with pytest.raises(ConfigError, match=match):
        runtime.simulate("flexible_tr", "exact", True, T=0.1, **kw)


def test_a_planar_toml_plant_without_an_mjcf_has_no_mujoco_model():
    with pytest.raises(ConfigError, match="needs a URDF plant or an MJCF file"):
        runtime.simulate("rigid_tr", "exact", True, T=0.1, mode="deployed", engine="mujoco")


def test_an_mjcf_that_does_not_match_the_plant_or_a_run_it_cannot_take_is_refused(tmp_path):
    src = ROOT / "configs" / "plants"
    (tmp_path / "flexible_tr.xml").write_text((src / "flexible_tr.xml").read_text().replace('name="q_m"', 'name="motor"')
                                              .replace('joint="q_m"', 'joint="motor"'))
    (tmp_path / "ftr.toml").write_text((src / "flexible_tr.toml").read_text())
    with pytest.raises(ConfigError, match=r"no joint for the plant's coordinate\(s\) \['q_m'\]"):
        runtime.simulate(str(tmp_path / "ftr.toml"), "exact", True, T=0.1, mode="deployed", engine="mujoco")
    with pytest.raises(ConfigError, match=r"the run changes \['m_e1'\]"):
        runtime.simulate("flexible_tr", "exact", True, T=0.1, mode="deployed", engine="mujoco",
                         plant_params={"m_e1": 3.0})


@pytest.mark.slow                   # a CLI run
def test_the_plant_files_engine_table_and_the_cli_choose_mujoco(tmp_path):
    import os
    import subprocess
    text = Path(RR).read_text().replace('urdf = "rr_elastic.urdf"', f'urdf = "{ROOT / "tests" / "data" / "rr_elastic.urdf"}"')
    f = tmp_path / "rr_mj.toml"
    f.write_text(text + '\n[engine]\nname = "mujoco"\nmotor_damping = 0.2\nsubsteps = 4\n')
    r = runtime.simulate(str(f), "exact", True, T=0.2, h=1e-3, mode="deployed")
    assert r.engine == {"name": "mujoco", "options": {"motor_damping": 0.2, "substeps": 4}}
    with pytest.raises(ConfigError, match="run it with mode='deployed'"):
        runtime.simulate(str(f), "exact", True, T=0.2, h=1e-3)
    bad = tmp_path / "rr_bad.toml"
    bad.write_text(text + '\n[engine]\nname = "bullet"\n')
    with pytest.raises(ConfigError, match=r"\[engine\] name: one of"):
        runtime.simulate(str(bad), "exact", True, T=0.2)
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    p = subprocess.run([str(ROOT / ".venv" / "bin" / "python"), "-m", "actcrc", "simulate", RR, "--algorithm", "exact",
                        "--engine", "mujoco", "--T", "0.2", "--no-plot", "--out", str(tmp_path / "out")],
                       cwd=ROOT, env=env, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    from runtime.results.reader import load_run
    saved = load_run(tmp_path / "out" / "rr_elastic_urdf_exact_adaptive_deployed.npz")
    assert saved.engine["name"] == "mujoco"


def test_a_sweep_runs_on_mujoco_over_an_engine_option_and_checks_it_first(tmp_path):
    """Sweep files take ``engine`` and ``engine_options.<key>`` (grid, random, set); the runs
    are deployed ones on the engine; a bad option value ends the sweep before it runs."""
    from studies.sweep import make_sweep, run_sweep
    data = {"plant": "flexible_tr", "algorithm": "exact", "adaptive": True, "T": 1.0, "engine": "mujoco",
            "grid": {"engine_options.motor_friction": [0.0, 2.0]}}
    sw = make_sweep(data, "friction.toml")
    assert all(r["kw"]["mode"] == "deployed" and r["kw"]["engine"] == "mujoco" for r in sw.runs)
    rows = run_sweep(sw, tmp_path / "out", workers=1, progress=False)
    err = {r["engine_options.motor_friction"]: r["final_error"] for r in rows}
    assert all(r["status"] == "ok" for r in rows) and abs(err[2.0] - err[0.0]) > 1e-4 * err[0.0], err
    direct = runtime.simulate("flexible_tr", "exact", True, T=1.0, mode="deployed", engine="mujoco")
    assert err[0.0] == pytest.approx(runtime.metrics.final_error(direct), rel=1e-12)
    with pytest.raises(ConfigError, match="motor_friction of q_s: must be a finite number >= 0"):
        make_sweep({**data, "grid": {"engine_options.motor_friction": [-1.0]}}, "bad.toml")
    with pytest.raises(ConfigError, match="engine must be one of"):
        make_sweep({**data, "engine": "bullet"}, "bad.toml")


@SLOW
def test_with_contact_the_falling_panda_lands_on_the_floor_and_on_its_path_nothing_changes():
    """From an outstretched pose with the motors off, the elastic Panda falls: without contact
    its hand passes through the floor (measured: down to z = -0.52 m in 1.5 s), with contact
    its collision meshes stop on it (z >= 0.05 m). Along the tracked path nothing touches, so
    the closed loop with contact is the one without."""
    s = prepare("panda_elastic", "exact", True)
    q0 = np.array([0, 0.8, 0, -0.5, 0, 1.5, 0.8] * 2)
    lowest = {}
    for contact in (False, True):
        mj = MujocoPlant(s.cfg, s.lib.meta, s.plant_params, parse_options({"contact": contact}, s.lib.meta["links"]), 1e-3)
        mj.set_state(q0, np.zeros(14))
        hand = mj.model.body("panda_hand").id
        z = []
        for _ in range(1500):
            mj.step(np.zeros(7))
            z.append(mj.data.xpos[hand, 2])
        lowest[contact] = min(z)
    assert lowest[False] < -0.3 and lowest[True] > 0.0, lowest
    kw = dict(T=2.0, h=1e-3, mode="deployed", engine="mujoco")
    a = runtime.simulate("panda_elastic", "exact", True, **kw)
    b = runtime.simulate("panda_elastic", "exact", True, engine_options={"contact": True}, **kw)
    np.testing.assert_array_equal(a.x, b.x)


def test_a_tune_file_runs_its_trials_on_the_engine(tmp_path):
    from studies.tune import load_tune
    f = tmp_path / "t.toml"
    f.write_text('plant = "flexible_tr"\nT = 1.0\nengine = "mujoco"\ntrials = 2\n'
                 '[set]\n"engine_options.motor_damping" = 0.1\n[bounds]\nLambda = [0.5, 5.0]\n')
    spec = load_tune(f)
    assert spec["runs"] == [{"T": 1.0, "mode": "deployed", "engine": "mujoco", "engine_options": {"motor_damping": 0.1}}]
    assert spec["files"] == {"flexible_tr.xml": (ROOT / "configs" / "plants" / "flexible_tr.xml").read_text()}


@SLOW
def test_a_rigid_law_runs_on_the_elastic_arms_model_its_springs_holding_the_links_at_the_start():
    """Engine option plant: the rigid Panda's run on the elastic Panda's MuJoCo model starts
    with each spring holding its link against gravity (the links' accelerations zero at rest),
    reads the links, and differs from the same law on the rigid arm's model."""
    from runtime import initial_state
    from runtime.simulation.engine import engine_plant
    s = prepare("panda", "exact", True)
    plant = engine_plant(s, parse_options({"plant": "panda_elastic"}, s.lib.meta["links"]), 1e-3, initial_state(s))
    assert plant.model.nv == 14 and len(plant.q_index) == 7
    plant.mj.mj_forward(plant.model, plant.data)
    assert np.abs(plant.data.qacc[plant.v_index]).max() < 1e-8
    np.testing.assert_allclose(plant.state()[0], initial_state(s)[:7], rtol=0, atol=1e-15)
    kw = dict(T=0.3, h=1e-3, mode="deployed", engine="mujoco")
    a = runtime.simulate("panda", "exact", True, **kw)
    b = runtime.simulate("panda", "exact", True, engine_options={"plant": "panda_elastic"}, **kw)
    assert np.abs(a.x - b.x).max() > 1e-4 and b.engine["options"] == {"plant": "panda_elastic"}
    with pytest.raises(ConfigError, match="its coordinates and inputs must be this plant's .*, or its links"):
        runtime.simulate("panda", "exact", True, engine_options={"plant": "ur5_elastic"}, **kw)


@pytest.mark.parametrize("joint, value", [("panda_joint7", 0.7), ("panda_joint4", -1.9), ("panda_finger_joint1", 0.03)])
def test_a_locked_joint_is_welded_where_the_joint_would_hold_its_body(joint, value):
    """A locked joint at a nonzero value: the welded body (and everything after it) sits where
    MuJoCo's own joint at that value puts it (hinges turn about their axis, slides move)."""
    import re
    import mujoco
    from codegen.plant.urdf import resolve
    from runtime.simulation.mujoco_plant import _weld
    text = resolve("example-robot-data:robots/panda_description/urdf/panda.urdf", ROOT).read_text()
    text = re.sub(r"<(visual|collision)\b.*?</\1>", "", text, flags=re.S)

    def spec():
        sp = mujoco.MjSpec.from_string(text)
        sp.compiler.fusestatic = False
        for e in list(sp.equalities):
            sp.delete(e)
        return sp
    a = spec().compile()
    da = mujoco.MjData(a)
    da.qpos[a.jnt_qposadr[a.joint(joint).id]] = value
    mujoco.mj_kinematics(a, da)
    sb = spec()
    j = next(x for x in sb.joints if x.name == joint)
    _weld(mujoco, j, value)
    sb.delete(j)
    b = sb.compile()
    db = mujoco.MjData(b)
    mujoco.mj_kinematics(b, db)
    for k in range(a.nbody):
        name = a.body(k).name
        np.testing.assert_allclose(db.xpos[b.body(name).id], da.xpos[k], rtol=0, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(db.xmat[b.body(name).id], da.xmat[k], rtol=0, atol=1e-12, err_msg=name)


@SLOW
def test_another_plant_file_of_the_same_arm_is_the_hidden_truth(tmp_path):
    """engine_options plant = a plant file with the same coordinates and inputs: MuJoCo is that
    file's arm, its numbers and its friction (the controller keeps its own model). The arm's own
    file as the truth gives its own run bit for bit; a truth with stiffer springs and rotor
    friction gives the run of those numbers and that friction given directly (the truth starts at
    rest where its own springs hold the links). The exact algorithm, whose measured accelerations
    would be its own plant's and not the truth's, is refused."""
    import shutil
    shutil.copy(ROOT / "tests" / "data" / "rr_elastic.urdf", tmp_path / "rr_elastic.urdf")
    text = (ROOT / "tests" / "data" / "rr_elastic_urdf.toml").read_text()
    same = tmp_path / "same.toml"
    same.write_text(text)
    hold = runtime.Trajectory.rest_to_rest(np.array([[0.2, 0.8], [0.5, 1.1]]),
                                           {"velocity": [1.0, 1.0], "acceleration": [5.0, 5.0], "jerk": [100.0, 100.0]},
                                           joints=["q_e1", "q_e2"])
    kw = dict(T=0.3, mode="deployed", engine="mujoco", reference=hold)    # from rest, held by the springs
    own = runtime.simulate(RR, "approximated", True, **kw)
    assert np.array_equal(runtime.simulate(RR, "approximated", True, engine_options={"plant": str(same)}, **kw).x, own.x)
    k = {n: 1.3 * v for n, v in own.plant_params.items() if n.startswith("k_")}
    stiff = tmp_path / "stiff.toml"
    body = text
    for n, v in k.items():
        body = "\n".join(f"{n} = {v!r}" if line.startswith(f"{n} ") or line.startswith(f"{n}=") else line
                         for line in body.splitlines())
    stiff.write_text(body + "\n[friction]\nmotor_coulomb = 0.4\n")
    truth = runtime.simulate(RR, "approximated", True, engine_options={"plant": str(stiff)}, **kw)
    given = runtime.simulate(RR, "approximated", True, plant_params=k, engine_options={"motor_friction": [0.4, 0.4]}, **kw)
    assert np.abs(truth.x - given.x).max() < 1e-12 and np.abs(truth.x - own.x).max() > 1e-4
    with pytest.raises(ConfigError, match="hidden truth.*run the approximated algorithm"):
        runtime.simulate(RR, "exact", True, engine_options={"plant": str(stiff)}, **kw)
