"""A URDF is data a physical robot must be able to have: every number is checked when the file
is read, and what no body or joint has is refused in one line naming it (issue 30)."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from codegen.errors import ConfigError
from codegen.plant import config

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data"
LINK1 = '<inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.06"/>'


@pytest.fixture
def urdf_plant(tmp_path):
    for f in ("rr_elastic.urdf", "rr_elastic_urdf.toml"):
        shutil.copy(DATA / f, tmp_path / f)
    return tmp_path


def _edit(d, old, new):
    p = d / "rr_elastic.urdf"
    text = p.read_text()
    assert old in text, old
    p.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize("old, new, message", [
    ('<mass value="2.0"/>', '<mass value="-2.0"/>', "link 'link1' has mass -2 kg; a mass cannot be negative"),
    ('<mass value="2.0"/>', '<mass value="nan"/>', "link 'link1' mass = [nan] is not finite"),
    (LINK1, LINK1.replace('ixy="0"', 'ixy="0.5"'), "link 'link1' inertia has a negative principal moment"),
    (LINK1, LINK1.replace('izz="0.06"', 'izz="0.2"'), "link 'link1' inertia breaks the triangle inequality"),
    ('<origin xyz="0.6 0 0" rpy="0 0 0"/>', '<origin xyz="0.6 inf 0" rpy="0 0 0"/>',
     "joint 'q_e2' origin xyz = [0.6, inf, 0.0] is not finite"),
    ('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>', "joint 'q_e1' axis [0.0, 0.0, 0.0] has no direction"),
    ('lower="-3.14" upper="3.14"', 'lower="3.14" upper="-3.14"', "joint 'q_e1' limit lower = 3.14 is above upper"),
    ('effort="100"', 'effort="-100"', "joint 'q_e1' limit effort = -100 N or Nm is negative"),
])
def test_impossible_numbers_are_refused_naming_the_link_or_joint(urdf_plant, old, new, message):
    _edit(urdf_plant, old, new)
    with pytest.raises(ConfigError) as exc:
        config.load(str(urdf_plant / "rr_elastic_urdf.toml"))
    msg = str(exc.value)
    assert message in msg and "\n" not in msg, msg
    # named by the plant file's key and the robot's name, not the URDF's installed path alone
    assert "[model] urdf = 'rr_elastic.urdf' (robot 'rr_elastic')" in msg


def test_show_refuses_a_negative_mass_with_one_line_and_exit_2(urdf_plant):
    _edit(urdf_plant, '<mass value="2.0"/>', '<mass value="-2.0"/>')
    out = subprocess.run([sys.executable, "-W", "error", "-m", "actcrc", "show",
                          str(urdf_plant / "rr_elastic_urdf.toml")], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert "mass cannot be negative" in out.stderr


def test_every_shipped_urdf_is_physical():
    for plant in ("panda_elastic", "panda", "ur5_elastic"):
        assert config.load(plant).is_urdf


def test_a_payload_named_by_its_joint_or_misspelt_gets_a_did_you_mean(urdf_plant):
    toml = urdf_plant / "rr_elastic_urdf.toml"
    for wrong, hint in (("tip", "'tip' is a joint (did you mean its link 'payload'?)"),
                        ("paylod", "did you mean 'payload'?")):
        toml.write_text(toml.read_text().replace('payload = "payload"', f'payload = "{wrong}"')
                        .replace('payload = "tip"', f'payload = "{wrong}"'))
        with pytest.raises(ConfigError, match=hint.replace("(", r"\(").replace(")", r"\)").replace("?", r"\?")):
            config.load(str(toml))
