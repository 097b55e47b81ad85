"""Real arms' files (issue 45.9): a transmission's rotor inertia and gear ratio (Drake's and
ROS's tags) as the reflected rotor inertia's default, package:// URIs through the plant file's
[model] packages or ROS_PACKAGE_PATH, and .xacro files expanded by the project's own grammar."""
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


XACRO = DATA / "xacro"


def _bodies(arm):
    return [(b.joint, b.kind, np.round(np.asarray(b.phi, float), 12).tolist()) for b in arm.bodies]


def test_a_xacro_arm_expands_to_its_urdf_and_its_plant_is_the_same(tmp_path):
    """Issue 45.9: the two-link arm as a .xacro (properties, an arg, a macro file included
    through $(find ...), macros with defaults, ^-defaults and a block, insert_block, if and
    unless): its plant file loads, its arm is the URDF's body for body, and the fingerprint
    covers the expansion (a changed included file is another arm)."""
    from codegen.plant.urdf_plant import of_config
    from codegen.plant.xacro import expand
    shutil.copytree(XACRO, tmp_path / "x")
    pk = '\npackages = { rr_description = "x/rr_description" }'
    f = _plant(tmp_path, "", urdf_key='"x/rr_elastic.urdf.xacro"', extra_model=pk)
    urdf = _plant(tmp_path / "x", (DATA / "rr_elastic.urdf").read_text())
    a, b = of_config(config.load(str(f))).arm, of_config(config.load(str(urdf))).arm
    assert _bodies(a) == _bodies(b) and len(a.bodies) == 2
    assert a.path.endswith(".xacro") and a.sha256 != b.sha256
    text = expand(tmp_path / "x" / "rr_elastic.urdf.xacro", {"rr_description": tmp_path / "x" / "rr_description"})
    assert "xacro" not in text and 'izz="0.03125"' in text and 'xyz="0.5 0 0"' in text
    inc = tmp_path / "x" / "rr_description" / "urdf" / "link.xacro"
    inc.write_text(inc.read_text().replace('<mass value="${m}"/>', '<mass value="${m * 2}"/>'))
    c = of_config(config.load(str(f))).arm
    assert c.sha256 != a.sha256 and c.bodies[0].phi[0] == 2 * a.bodies[0].phi[0]


@pytest.mark.parametrize("body, match", [
    ("${__import__('os').system('true')}", "cannot read"),
    ("${__import__('os')}", "no function '__import__'"),
    ("${props['m']}", "property dictionaries are not read"),
    ("${xacro.load_yaml('x.yaml')}", "attributes .* are not read"),
    ("$(env HOME)", r"\$\(env \.\.\.\) is not read"),
    ("${undefined_thing * 2}", "no property 'undefined_thing'"),
    ("${1 / 0}", "division by zero"),
    ("${10 ** 1000}", "a power out of range|out of range"),
    ("${(1 + 2}", "expected"),
])
def test_a_xacro_expression_is_read_by_a_grammar_never_evaluated(tmp_path, body, match):
    """Issue 45.9 (and 44: user text is data): what ${...} may hold is the module's grammar;
    anything else (Python, dictionaries, YAML, the environment) is refused in one line."""
    from codegen.plant.xacro import expand
    f = tmp_path / "a.urdf.xacro"
    f.write_text(f'<robot name="a" xmlns:xacro="http://www.ros.org/wiki/xacro"><link name="{body}"/></robot>')
    with pytest.raises(ConfigError, match=match):
        expand(f)


@pytest.mark.parametrize("xml, match", [
    ('<xacro:element xacro:name="link" name="a"/>', "xacro:element is not read"),
    ('<xacro:nothing_defined/>', "xacro:nothing_defined is not read here"),
    ('<xacro:macro name="m" params="a"><link name="${a}"/></xacro:macro><xacro:m/>', "without its parameter 'a'"),
    ('<xacro:macro name="m" params="a"><link name="${a}"/></xacro:macro><xacro:m a="1" b="2"/>', "no parameter 'b'"),
    ('<xacro:macro name="m" params=""><xacro:m/></xacro:macro><xacro:m/>', "nested deeper than"),
    ('<xacro:include filename="a.urdf.xacro"/>', "nested deeper than"),
    ('<xacro:include filename="missing.xacro"/>', "no file"),
    ('<xacro:if value="maybe"><link name="x"/></xacro:if>', "is not true or false"),
    ('<link name="$(arg nope)"/>', "no xacro:arg 'nope'"),
])
def test_a_xacro_construct_outside_the_grammar_is_refused_in_one_line(tmp_path, xml, match):
    from codegen.plant.xacro import expand
    f = tmp_path / "a.urdf.xacro"
    f.write_text(f'<robot name="a" xmlns:xacro="http://www.ros.org/wiki/xacro">{xml}</robot>')
    with pytest.raises(ConfigError, match=match):
        expand(f)


def test_a_xacro_without_its_namespace_is_refused_naming_it(tmp_path):
    from codegen.plant.xacro import expand
    f = tmp_path / "a.urdf.xacro"
    f.write_text('<robot name="a"><xacro:property name="x" value="1"/></robot>')
    with pytest.raises(ConfigError, match=r'not well-formed XML .*xmlns:xacro="http://www.ros.org/wiki/xacro"'):
        expand(f)


def test_a_seven_axis_xacro_that_includes_the_panda_urdf_is_the_panda(tmp_path):
    """Issue 45.9 on a 7-axis arm: a .xacro that includes the Panda's URDF from its package
    (example-robot-data's panda_description, through $(find ...)) loads as the Panda's plant."""
    from codegen.plant.urdf_plant import of_config
    shipped = config.load("panda_elastic")
    src = Path(of_config(shipped).arm.path)
    pkg = next(p for p in src.parents if p.name == "panda_description")
    (tmp_path / "panda.urdf.xacro").write_text(
        '<robot name="panda" xmlns:xacro="http://www.ros.org/wiki/xacro">\n'
        f'  <xacro:include filename="$(find panda_description)/{src.relative_to(pkg)}"/>\n</robot>\n')
    text = Path(shipped.path).read_text()
    cut = text.index("urdf =")
    line = text[cut:text.index("\n", cut)]
    (tmp_path / "panda_elastic.toml").write_text(text.replace(line, 'urdf = "panda.urdf.xacro"\npackages = '
                                                              f'{{ panda_description = "{pkg}" }}'))
    a, b = of_config(config.load(str(tmp_path / "panda_elastic.toml"))).arm, of_config(shipped).arm
    assert len(a.bodies) == 7 and _bodies(a) == _bodies(b)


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
