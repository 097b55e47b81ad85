"""Friction as plant data (issue 42): the [friction] table, the plant's forces against the hand
formula, the law's model compensation, the export, and the refusals."""
import subprocess

import numpy as np
import pytest

import runtime
from codegen.errors import ConfigError
from codegen.plant import config

from conftest import ROOT

FRICTION = """
[friction]
motor_coulomb = 1.0
motor_viscous = 0.3
link_viscous = { q_e = 0.1 }
link_coulomb = { q_s = 2.0 }
velocity_scale = { q_m = 0.05, q_e = 0.02, q_s = 0.01 }
"""


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    """The flexible TR-robot with friction on its rotor and both links."""
    d = tmp_path_factory.mktemp("friction")
    f = d / "ftr_friction.toml"
    f.write_text((ROOT / "configs" / "plants" / "flexible_tr.toml").read_text() + FRICTION)
    (d / "flexible_tr.xml").write_text((ROOT / "configs" / "plants" / "flexible_tr.xml").read_text())
    return str(f)


def _hand(qd):
    """F(qd) over [q_s, q_e, q_m] by hand: f_c tanh(qd / v_s) + f_v qd."""
    fc, fv, vs = np.array([2.0, 0.0, 1.0]), np.array([0.0, 0.1, 0.3]), np.array([0.01, 0.02, 0.05])
    return fc * np.tanh(qd / vs) + fv * qd


@pytest.mark.slow                   # builds the friction plant's library
def test_the_plants_friction_forces_are_the_hand_formula(plant):
    """qdd with the friction against qdd with its truth set to zero (one library, theta alone):
    H (qdd_0 - qdd_F) = F(qd) to round-off, at random states and inputs."""
    s = runtime.prepare(plant, "exact", False)
    f = s.lib.function("dyn_exact_fixed")
    lay = s.signature.theta
    theta0 = np.array(s.theta, float)
    theta0[lay.blocks["friction"].slice] = [0.0 if n.endswith(("coulomb", "viscous")) else v
                                            for n, v in zip(lay.blocks["friction"].names,
                                                            theta0[lay.blocks["friction"].slice])]
    links = runtime.dynamics("flexible_tr")               # H of the links; the rotor's is J
    J = config.load("flexible_tr").parameters["J"]
    rng = np.random.default_rng(1)
    for _ in range(20):
        q, qd = rng.uniform(-1, 1, 3), rng.uniform(-0.1, 0.1, 3)     # around the tanh's knee too
        x = np.concatenate([q, qd, rng.uniform(-1, 1, 2)])
        u = rng.uniform(-50, 50, 2)
        qdd_f = np.array(f(0.0, x, u, s.theta)).ravel()[3:6]
        qdd_0 = np.array(f(0.0, x, u, theta0)).ravel()[3:6]
        H = np.zeros((3, 3))
        H[:2, :2], H[2, 2] = links.H(q[:2]), J
        np.testing.assert_allclose(H @ (qdd_0 - qdd_f), _hand(qd), rtol=1e-12, atol=1e-12)


@pytest.mark.slow                   # builds the friction plant's library
def test_model_compensation_with_the_truth_gives_the_frictionless_runs_tracking(plant):
    """Continuous mode (the law in every RK4 stage): the law cancels the plant's friction, so the
    link motion is the frictionless plant's to round-off; without compensation it is not."""
    kw = dict(T=3.0, mode="continuous")
    r0 = runtime.simulate("flexible_tr", "exact", False, **kw)
    rm = runtime.simulate(plant, "exact", False, friction="model", **kw)
    rn = runtime.simulate(plant, "exact", False, friction="none", **kw)
    assert np.abs(rm.link_error - r0.link_error).max() < 1e-10
    assert np.abs(rn.link_error - r0.link_error).max() > 1e-4
    # the input carries the friction it cancels: on the rotor, F(qd_m) added to u_e
    assert np.abs(rm["u_e"] - r0["u_e"]).max() > 0.5


@pytest.mark.slow                   # builds the friction plant's library
@pytest.mark.parametrize("mode", ["sampled", "deployed", "variable"])
def test_every_mode_runs_the_plant_with_its_friction(plant, mode):
    """The truth is in every mode's plant: the uncompensated fixed run tracks worse than the
    frictionless one, the compensated one better than uncompensated."""
    kw = dict(T=3.0, mode=mode)
    e = {name: np.abs(runtime.simulate(p, "exact", False, **kw, **f).link_error[-500:]).max()
         for name, p, f in (("free", "flexible_tr", {}), ("none", plant, {"friction": "none"}),
                            ("model", plant, {"friction": "model"}))}
    assert e["none"] > 10 * e["free"] and e["model"] < 0.1 * e["none"], e


@pytest.mark.slow                   # compiles an export
def test_the_export_carries_the_friction_and_equals_the_deployed_run(plant, tmp_path):
    from runtime.standalone.export import export
    d = export(plant, "exact", True, out=tmp_path / "c", friction="model")
    defaults = (d / "defaults.c").read_text()
    assert "friction_model_q_m_coulomb = 1.0" in defaults and "friction_q_s_coulomb = 2.0" in defaults
    subprocess.run(["make", "-s", "CFLAGS=-std=c99 -O1 -Wall -Wextra -Werror -pedantic"], cwd=d, check=True,
                   capture_output=True)
    out = subprocess.run(["./example", "1.0", "1e-3"], cwd=d, check=True, capture_output=True, text=True)
    (tmp_path / "out.csv").write_text(out.stdout)
    a = np.loadtxt(tmp_path / "out.csv", delimiter=",", skiprows=1)
    r = runtime.simulate(plant, "exact", True, T=1.0, mode="deployed", friction="model", remedies=True)
    ref = np.column_stack([r.t, r.x, r.u])
    scale = np.maximum(np.abs(ref).max(axis=0), 1e-12)
    assert (np.abs(a - ref) / scale).max() <= 1e-12


def test_no_friction_table_changes_nothing_of_a_thesis_plant():
    """A plant without [friction] has no friction blocks (its library and numbers as before),
    and a run asking to compensate its friction is refused."""
    s = runtime.prepare("flexible_tr", "exact", True)
    assert "friction" not in s.signature.theta.blocks and "friction_model" not in s.signature.theta.blocks
    with pytest.raises(ConfigError, match="has no \\[friction\\] table"):
        runtime.simulate("flexible_tr", "exact", True, T=0.01, friction="model")


@pytest.mark.parametrize("text, message", [
    ("motor_coulomb = -1.0", r"motor_coulomb: must be a finite number >= 0, got -1.0"),
    ("motor_viscous = nan", r"motor_viscous: must be a finite number >= 0, got nan"),
    ("link_viscous = inf", r"link_viscous: must be a finite number >= 0"),
    ("motor_coulomb = 1.0\nvelocity_scale = 0.0", r"velocity_scale: must be a finite number > 0"),
    ("motor_coulomb = { q_x = 1.0 }", r"'q_x' is not one of its coordinates \['q_m'\]"),
    ("link_coulomb = { q_m = 1.0 }", r"'q_m' is not one of its coordinates \['q_s', 'q_e'\]"),
    ("link_coulomb = 1.0\n[gains.friction]\nGamma = [1.0, 2.0]", r"\[gains.friction\] Gamma: one number or 4 \(one per estimate: \['q_s_coulomb'"),
    ("link_coulomb = 1.0\nestimate = [\"motors\"]\ncompensate = \"adaptive\"", r"compensate = 'adaptive': its estimate sides have no friction"),
    ("motor_coulomb = 1.0\nestimate = \"rotors\"", r"estimate is a list of the sides \"motors\" and \"links\""),
    ("motor_coulomb = 1.0\n[gains.friction]\nGamma = [1.0, 2.0, 3.0]", r"\[gains.friction\] Gamma: one number or 2"),
    ("motor_coulomb = 1.0\n[gains.friction]\nGamma = -1.0", r"\[gains.friction\] Gamma\[0\]: must be a finite number > 0"),
    ("motor_coulomb = 1.0\n[gains.friction]\nkappa = 1.0", r"\[gains.friction\]: a table with Gamma only"),
    ("motor_coulomb = 1.0\ncompensate = \"mdoel\"", r"compensate must be one of"),
    ("stribeck = 1.0", r"unknown key\(s\) \['stribeck'\]"),
    ("compensate = \"model\"", r"names no friction"),
    ("motor_coulomb = \"1\"", r"must be a finite number >= 0, got '1'"),
    ("motor_coulomb = 1.0\n[friction.model]\nmotor_coulomb = -2.0", r"\[friction\].model motor_coulomb"),
])
def test_bad_friction_is_refused_in_one_line_before_anything_is_built(tmp_path, text, message):
    f = tmp_path / "bad.toml"
    f.write_text((ROOT / "configs" / "plants" / "flexible_tr.toml").read_text() + "\n[friction]\n" + text + "\n")
    with pytest.raises(ConfigError, match=message) as e:
        config.load(str(f))
        runtime.prepare(str(f), "exact", True)         # what needs the run (adaptive: its side)
    assert "\n" not in str(e.value)
    assert not list(tmp_path.glob("*/meta.json"))


def test_a_motor_is_named_by_its_own_coordinate_or_by_the_link_it_drives(tmp_path):
    base = (ROOT / "configs" / "plants" / "flexible_tr.toml").read_text()
    for key in ("q_m", "q_e"):
        f = tmp_path / f"by_{key}.toml"
        f.write_text(base + f"\n[friction]\nmotor_coulomb = {{ {key} = 0.7 }}\n")
        fr = config.load(str(f)).friction
        assert fr.coordinates == ("q_m",) and fr.truth["q_m"]["coulomb"] == 0.7
    with pytest.raises(ConfigError, match="compensate must be one of"):
        runtime.simulate(str(f), "exact", False, T=0.01, friction="adaptiv")
    with pytest.raises(ConfigError, match="estimates the friction online: it needs an adaptive run"):
        runtime.simulate(str(f), "exact", False, T=0.01, friction="adaptive")


@pytest.mark.slow                   # builds the friction plant's library
def test_mujoco_takes_the_plants_friction_by_default_and_engine_options_override_it(plant):
    """The same numbers on the same joints: frictionloss and damping on the links, on the rotor
    of each elastic joint (MuJoCo's dry friction: the controller's smooth model of it is close,
    not equal); an engine option given by the run wins."""
    from runtime.simulation.engine_options import friction_options
    assert friction_options(config.load(plant)) == {"friction": [2.0, 0.0], "damping": [0.0, 0.1],
                                                    "motor_friction": [0.0, 1.0], "motor_damping": [0.0, 0.3]}
    kw = dict(T=2.0, mode="deployed", engine="mujoco")
    r = runtime.simulate(plant, "exact", False, friction="model", **kw)
    assert r.engine["options"]["motor_friction"] == [0.0, 1.0] and r.engine["options"]["friction"] == [2.0, 0.0]
    off = runtime.simulate(plant, "exact", False, friction="model",
                           engine_options={"motor_friction": 0.0, "friction": 0.0, "damping": 0.0,
                                           "motor_damping": 0.0}, **kw)
    assert off.engine["options"]["motor_friction"] == 0.0
    model = runtime.simulate(plant, "exact", False, friction="model", T=2.0, mode="deployed")
    none = runtime.simulate(plant, "exact", False, friction="none", **kw)
    e = {k: np.abs(v.link_error[-500:]).max() for k, v in (("mujoco", r), ("model", model), ("none", none))}
    # compensation works on the engine's dry friction too (measured: 1.5e-4 against 1.0e-3 rad
    # uncompensated; 9e-6 on the model plant, whose friction is the law's smooth one)
    assert e["mujoco"] < 0.3 * e["none"] and e["model"] < e["mujoco"], e


@pytest.mark.slow                   # builds the friction plant's library
def test_the_cli_takes_friction_and_refuses_it_where_the_plant_has_none(plant, tmp_path):
    import sys
    args = [sys.executable, "-m", "actcrc", "simulate", plant, "--algorithm", "exact", "--fixed", "--T", "0.5",
            "--no-plot", "--out", str(tmp_path)]
    p = subprocess.run(args + ["--friction", "model"], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    p = subprocess.run(args[:4] + ["flexible_tr"] + args[5:] + ["--friction", "model"], cwd=ROOT,
                       capture_output=True, text=True)
    assert p.returncode == 2 and "has no [friction] table" in p.stderr and "Traceback" not in p.stderr


def _urdf_plant(d, dynamics: str, friction: str | None):
    """tests/data/rr_elastic_urdf.toml in ``d`` with ``dynamics`` on joint q_e1 of its URDF and
    ``friction`` as its [friction] table (None: no table)."""
    urdf = (ROOT / "tests" / "data" / "rr_elastic.urdf").read_text()
    (d / "rr_elastic.urdf").write_text(urdf.replace(
        '<limit lower="-3.14" upper="3.14" effort="100" velocity="10"/>\n  </joint>\n  <joint name="q_e2"',
        f'<limit lower="-3.14" upper="3.14" effort="100" velocity="10"/>\n    {dynamics}\n  </joint>\n'
        '  <joint name="q_e2"', 1))
    f = d / "rr_urdf_dyn.toml"
    f.write_text((ROOT / "tests" / "data" / "rr_elastic_urdf.toml").read_text()
                 + ("" if friction is None else "\n[friction]\n" + friction + "\n"))
    return f


def test_a_urdfs_dynamics_are_the_link_sides_defaults_and_the_table_overrides_them(tmp_path):
    """ROS's <dynamics damping friction> of a URDF joint: its link's f_v and f_c wherever the plant
    file has a [friction] table (a plant without one has no friction, as before); a table key
    for the link side overrides them; a negative value is refused in one line naming the joint."""
    dyn = '<dynamics damping="0.25" friction="0.7"/>'
    fr = config.load(str(_urdf_plant(tmp_path, dyn, "motor_coulomb = 0.4"))).friction
    assert fr.coordinates == ("q_e1", "q_e1_m", "q_e2_m")           # q_e2 has no <dynamics>
    assert fr.truth["q_e1"] == {"coulomb": 0.7, "viscous": 0.25, "velocity_scale": 0.01}
    assert fr.truth["q_e1_m"]["coulomb"] == 0.4 and fr.model == fr.truth
    fr = config.load(str(_urdf_plant(tmp_path, dyn, "link_viscous = { q_e1 = 0.1 }"))).friction
    assert fr.coordinates == ("q_e1", "q_e2")
    assert fr.truth["q_e1"]["viscous"] == 0.1 and fr.truth["q_e1"]["coulomb"] == 0.7
    assert fr.truth["q_e2"] == {"coulomb": 0.0, "viscous": 0.0, "velocity_scale": 0.01}
    assert config.load(str(_urdf_plant(tmp_path, dyn, None))).friction is None
    zero = config.load(str(_urdf_plant(tmp_path, '<dynamics damping="0" friction="0"/>', "motor_coulomb = 0.4")))
    assert zero.friction.coordinates == ("q_e1_m", "q_e2_m")
    with pytest.raises(ConfigError, match=r"joint 'q_e1' dynamics damping = -0.1 Nm s/rad or N s/m: "
                                          r"must be finite and >= 0"):
        config.load(str(_urdf_plant(tmp_path, '<dynamics damping="-0.1"/>', "motor_coulomb = 0.4")))
