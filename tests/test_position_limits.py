"""A desired path outside a joint's position range is refused before the run, naming joint,
time and value; the ranges come from the URDF, or the plant file's [limits] (issue 30.7)."""
import shutil
from pathlib import Path

import numpy as np
import pytest

import runtime
from codegen.errors import ConfigError
from codegen.plant import config

DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture
def urdf_plant(tmp_path):
    for f in ("rr_elastic.urdf", "rr_elastic_urdf.toml"):
        shutil.copy(DATA / f, tmp_path / f)
    return tmp_path / "rr_elastic_urdf.toml"


@pytest.mark.slow                   # builds the elastic Panda's library
def test_the_shipped_panda_path_is_inside_franka_limits_and_starts_at_its_first_pose():
    c = config.load("panda_elastic")
    assert c.limits["panda_joint4"] == (-3.0718, -0.0698) and c.limits["panda_joint6"] == (-0.0175, 3.7525)
    s = runtime.prepare("panda_elastic", "exact", True)
    from runtime.simulation.prepare import check_trajectory
    check_trajectory(s, 10.0)                                     # raises if outside
    x0 = runtime.initial_state(s)
    q = dict(zip(s.lib.meta["coordinates"], x0[:len(s.lib.meta["coordinates"])]))
    assert q["panda_joint4"] == q["panda_joint4_m"] == -1.5 and q["panda_joint6"] == 1.5


@pytest.mark.slow                   # builds the URDF plant's library (about 35 s cold)
def test_a_path_leaving_the_urdf_range_is_refused_naming_joint_time_and_value(urdf_plant):
    text = urdf_plant.read_text()
    urdf = urdf_plant.parent / "rr_elastic.urdf"
    urdf.write_text(urdf.read_text().replace('lower="-3.14" upper="3.14"', 'lower="-0.5" upper="0.5"', 1))
    # q_e1 starts at -0.401 and swings between -0.885 and -0.167 rad
    with pytest.raises(ConfigError) as exc:
        runtime.simulate(str(urdf_plant), "exact", False, T=6.3)
    msg = str(exc.value)
    assert "desired path of 'q_e1' leaves its position range [-0.5, 0.5] at t = " in msg and "(q_d = -0.5" in msg
    assert "\n" not in msg
    # the plant file's [limits] takes precedence over the URDF's
    urdf_plant.write_text(text + "\n[limits]\nposition = { q_e1 = [-3.0, 3.0] }\n")
    assert config.load(str(urdf_plant)).limits["q_e1"] == (-3.0, 3.0)
    r = runtime.simulate(str(urdf_plant), "exact", False, T=0.1)
    assert np.all(np.isfinite(r.x))


@pytest.mark.parametrize("text, message", [
    ("[limits]\nposition = { q_x = [0, 1] }\n", "[limits] position: unknown key 'q_x'"),
    ("[limits]\nposition = { q_s = [1, 0] }\n", "lower 1 must be below upper 0"),
    ("[limits]\nspeed = { q_s = 1 }\n", "[limits]: unknown key 'speed'"),
    ("[limits]\njerk = { q_x = 1 }\n", "[limits] jerk: unknown key 'q_x'"),
    ("[limits]\nsnap = { q_s = -1 }\n", "[limits] snap q_s"),
    ("[limits]\nsource = 3\n", "[limits] source: expected text"),
    ("[simulation]\nq0 = { q_y = 1.0 }\n", "[simulation] q0: unknown key 'q_y'"),
])
def test_bad_limits_and_start_poses_are_refused_in_one_line(cfg_dir, text, message):
    p = cfg_dir / "flexible_tr.toml"
    s = p.read_text()
    if text.startswith("[simulation]"):
        s = s.replace("[simulation]\n", text, 1)
    else:
        s = s + "\n" + text
    p.write_text(s)
    with pytest.raises(ConfigError) as exc:
        config.load("flexible_tr", cfg_dir)
    assert message in str(exc.value) and "\n" not in str(exc.value), str(exc.value)


def test_a_plant_files_limits_refuse_an_energy_plants_path(cfg_dir):
    p = cfg_dir / "flexible_tr.toml"
    p.write_text(p.read_text() + "\n[limits]\nposition = { q_e = [-0.2, 0.2] }\n")
    with pytest.raises(ConfigError, match=r"desired path of 'q_e' leaves its position range \[-0.2, 0.2\]"):
        runtime.simulate("flexible_tr", "exact", True, T=1.0, config_dir=cfg_dir)
