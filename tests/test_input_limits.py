"""Input limits as data: [saturation] in plant files (a URDF's effort limits with "urdf"), and
--saturation on the command line, the same clipping as the Python argument (issue 30.7)."""
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import runtime
from conftest import edit
from codegen.errors import ConfigError
from codegen.plant import config

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data"


def test_a_plant_files_saturation_clips_as_the_python_argument_does(cfg_dir):
    edit(cfg_dir, "flexible_tr", "[simulation]", "[saturation]\nu_s = 15.0\nu_e = 10.0\n\n[simulation]")
    assert config.load("flexible_tr", cfg_dir).saturation == {"u_s": 15.0, "u_e": 10.0}
    a = runtime.simulate("flexible_tr", "exact", True, T=2.0, config_dir=cfg_dir)
    b = runtime.simulate("flexible_tr", "exact", True, T=2.0, saturation={"u_s": 15, "u_e": 10})
    free = runtime.simulate("flexible_tr", "exact", True, T=2.0)
    assert np.abs(free.u[:, 0]).max() > 15.0                       # the limit binds in this case
    np.testing.assert_array_equal(a.x, b.x)
    assert np.abs(a.u).max(axis=0).tolist() <= [15.0, 10.0]
    # the run's argument overrides the file's, input by input
    c = runtime.simulate("flexible_tr", "exact", True, T=2.0, config_dir=cfg_dir, saturation={"u_s": 1e6})
    d = runtime.simulate("flexible_tr", "exact", True, T=2.0, saturation={"u_s": 1e6, "u_e": 10})
    np.testing.assert_array_equal(c.x, d.x)


@pytest.mark.parametrize("text, message", [
    ("[saturation]\nu_x = 1.0\n", "[saturation]: unknown key 'u_x'"),
    ("[saturation]\nu_s = -1.0\n", "[saturation] u_s"),
    ('saturation = "urdf"\n', 'saturation = "urdf" takes the effort limits of a URDF'),
])
def test_bad_saturation_tables_are_refused_in_one_line(cfg_dir, text, message):
    p = cfg_dir / "flexible_tr.toml"
    p.write_text(text + p.read_text() if not text.startswith("[") else p.read_text() + "\n" + text)
    with pytest.raises(ConfigError) as exc:
        config.load("flexible_tr", cfg_dir)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_urdf_saturation_takes_the_effort_limits(tmp_path):
    for f in ("rr_elastic.urdf", "rr_elastic_urdf.toml"):
        shutil.copy(DATA / f, tmp_path / f)
    toml = tmp_path / "rr_elastic_urdf.toml"
    toml.write_text('saturation = "urdf"\n' + toml.read_text())
    assert config.load(str(toml)).saturation == {"u_q_e1": 100.0, "u_q_e2": 100.0}
    assert config.load("panda_elastic").saturation == {}        # none unless asked


def test_the_cli_takes_saturation_and_refuses_a_malformed_one(tmp_path):
    out = subprocess.run([sys.executable, "-m", "actcrc", "simulate", "flexible_tr", "--algorithm", "exact",
                          "--T", "1", "--saturation", "u_s=15", "--saturation", "u_e=10", "--no-plot",
                          "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    from runtime.results.reader import load_run
    r = load_run(next(tmp_path.glob("flexible_tr_exact_*.npz")))
    assert np.abs(r.u).max(axis=0).tolist() <= [15.0, 10.0] and r.saturation == {"u_s": 15.0, "u_e": 10.0}
    bad = subprocess.run([sys.executable, "-m", "actcrc", "simulate", "flexible_tr", "--saturation", "u_s"],
                         cwd=ROOT, capture_output=True, text=True)
    assert bad.returncode == 2 and "is not INPUT=LIMIT" in bad.stderr
