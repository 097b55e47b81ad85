"""Real arms' files (issue 45.9): a transmission's rotor inertia and gear ratio (Drake's and
ROS's tags) as the reflected rotor inertia's default, package:// URIs through the plant file's
[model] packages or ROS_PACKAGE_PATH, and a .xacro refused with the command that expands it."""
import shutil
from pathlib import Path

import numpy as np
import pytest

from codegen.errors import ConfigError
from codegen.plant import config

DATA = Path(__file__).resolve().parent / "data"

DRAKE = """
  <transmission type="SimpleTransmission" name="t1">
    <actuator name="m1"><drake:rotor_inertia value="2e-4"/><drake:gear_ratio value="50"/></actuator>
    <joint name="q_e1"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
  <transmission name="t2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="q_e2"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="m2"><drake:rotor_inertia value="1e-4"/><mechanicalReduction>40</mechanicalReduction></actuator>
  </transmission>
</robot>"""


def _plant(d: Path, urdf_text: str, drop=(), urdf_key='"rr_elastic.urdf"', extra_model=""):
    (d / "rr_elastic.urdf").write_text(urdf_text)
    text = (DATA / "rr_elastic_urdf.toml").read_text().replace('urdf = "rr_elastic.urdf"', f"urdf = {urdf_key}"
                                                                + extra_model)
    for line in drop:
        text = text.replace(line + "\n", "")
    f = d / "rr_import.toml"
    f.write_text(text)
    return f


def test_a_transmissions_rotor_inertia_and_ratio_give_j_m_by_default(tmp_path):
    """J_m = rotor inertia x ratio^2: Drake's gear_ratio, else ROS's mechanicalReduction; the
    plant file's own J_m wins; without a rotor inertia J_m stays required (one line)."""
    urdf = (DATA / "rr_elastic.urdf").read_text().replace("</robot>", DRAKE).replace(
        "<robot ", '<robot xmlns:drake="http://drake.mit.edu" ', 1)
    f = _plant(tmp_path, urdf, drop=("J_m_q_e1 = 0.5", "J_m_q_e2 = 0.3"))
    cfg = config.load(str(f))
    assert cfg.parameters["J_m_q_e1"] == pytest.approx(2e-4 * 50 ** 2) == 0.5
    assert cfg.parameters["J_m_q_e2"] == pytest.approx(1e-4 * 40 ** 2)
    given = _plant(tmp_path, urdf, drop=("J_m_q_e1 = 0.5",))
    assert config.load(str(given)).parameters["J_m_q_e2"] == 0.3          # the file's
    plain = _plant(tmp_path, (DATA / "rr_elastic.urdf").read_text(), drop=("J_m_q_e1 = 0.5",))
    with pytest.raises(ConfigError, match="missing J_m_q_e1 .*its URDF's transmission gives no rotor inertia"):
        config.load(str(plain))
    bad = _plant(tmp_path, urdf.replace('value="50"', 'value="-5"'))
    with pytest.raises(ConfigError, match="transmission 't1': gear_ratio = -5 must be finite and > 0"):
        config.load(str(bad))


def test_package_uris_resolve_through_the_plant_files_packages_or_ros_package_path(tmp_path, monkeypatch):
    pkg = tmp_path / "ws" / "src" / "my_arm_description"
    (pkg / "urdf").mkdir(parents=True)
    (pkg / "package.xml").write_text("<package><name>my_arm</name></package>")
    shutil.copy(DATA / "rr_elastic.urdf", pkg / "urdf" / "arm.urdf")
    d = tmp_path / "plants"
    d.mkdir()
    uri = '"package://my_arm/urdf/arm.urdf"'
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    f = _plant(d, "", urdf_key=uri)
    with pytest.raises(ConfigError, match=r"package 'my_arm' not found \(give \[model\] packages = "
                                          r"\{ my_arm = \"folder\" \}, or set ROS_PACKAGE_PATH\)"):
        config.load(str(f))
    f = _plant(d, "", urdf_key=uri, extra_model='\npackages = { my_arm = "../ws/src/my_arm_description" }')
    assert config.load(str(f)).model["joints"] == ["q_e1", "q_e2"]
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ws" / "src"))      # found by its package.xml
    f = _plant(d, "", urdf_key=uri)
    assert config.load(str(f)).model["joints"] == ["q_e1", "q_e2"]
    f = _plant(d, "", urdf_key=uri, extra_model='\npackages = { my_arm = "nowhere" }')
    with pytest.raises(ConfigError, match="packages my_arm = 'nowhere': no folder"):
        config.load(str(f))


def test_a_xacro_file_is_refused_with_the_command_that_expands_it(tmp_path):
    (tmp_path / "arm.urdf.xacro").write_text("<robot/>")
    f = _plant(tmp_path, "", urdf_key='"arm.urdf.xacro"')
    with pytest.raises(ConfigError, match=r"a \.xacro file is a macro program .* xacro arm\.urdf\.xacro > arm\.urdf"):
        config.load(str(f))


def test_a_seven_axis_arms_transmissions_give_every_rotor_inertia(tmp_path):
    """Issue 45.9 on a 7-axis arm: the Panda's URDF with a Drake transmission per joint (rotor
    inertias and gear ratios of harmonic-drive size) and its plant file without J_m lines:
    every J_m is rotor inertia x ratio^2, and the plant derives its dynamics from them."""
    import re
    import runtime
    from codegen.plant.urdf import resolve
    cfg0 = config.load("panda_elastic")
    src = resolve(cfg0.model["urdf"], Path(cfg0.path).parent, None)
    joints = cfg0.model["joints"]
    rotor, ratio = [1.2e-4, 1.2e-4, 1.0e-4, 1.0e-4, 4e-5, 4e-5, 2e-5], [100, 100, 100, 100, 80, 80, 80]
    tr = "".join(f'<transmission type="SimpleTransmission" name="t{k}"><joint name="{j}"/><actuator name="a{k}">'
                 f'<drake:rotor_inertia value="{r!r}"/><drake:gear_ratio value="{g}"/></actuator><mechanicalReduction>1</mechanicalReduction></transmission>'
                 for k, (j, r, g) in enumerate(zip(joints, rotor, ratio)))
    text = src.read_text().replace("</robot>", tr + "</robot>").replace(
        "<robot ", '<robot xmlns:drake="http://drake.mit.edu" ', 1)
    (tmp_path / "panda_drake.urdf").write_text(text)
    plant = re.sub(r"^J_m_\w+ = .*\n", "", Path(cfg0.path).read_text(), flags=re.M)
    plant = re.sub(r'^urdf = ".*"$', 'urdf = "panda_drake.urdf"', plant, flags=re.M)
    (tmp_path / "panda_drake.toml").write_text(plant)
    cfg = config.load(str(tmp_path / "panda_drake.toml"))
    for j, r, g in zip(joints, rotor, ratio):
        assert cfg.parameters[f"J_m_{j}"] == pytest.approx(r * g ** 2, rel=1e-12), j
    d = runtime.dynamics(str(tmp_path / "panda_drake.toml"))
    assert np.all(np.linalg.eigvalsh(d.H([cfg0.q0.get(c, 0.0) for c in joints])) > 0)
