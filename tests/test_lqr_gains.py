"""LQR starting gains (thesis 4.1) for any plant: the energy path and a URDF arm alike (issue 30.3)."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import runtime
from studies.gains import lqr_gains

ROOT = Path(__file__).resolve().parent.parent
URDF_PLANT = str(ROOT / "tests" / "data" / "rr_elastic_urdf.toml")


def test_the_same_arm_from_its_urdf_and_as_an_energy_plant_gets_the_same_gains():
    a, b = lqr_gains("rr_elastic"), lqr_gains(URDF_PLANT)
    np.testing.assert_allclose(b["Lambda"], a["Lambda"], rtol=1e-9)
    np.testing.assert_allclose(b["kappa"], a["kappa"], rtol=1e-9)
    np.testing.assert_allclose(b["A"], a["A"], rtol=1e-9, atol=1e-9 * np.abs(a["A"]).max())
    assert a["equilibrium"] and b["equilibrium"]


@pytest.mark.slow                   # derives the elastic Panda in a new process
def test_gains_command_works_on_the_shipped_urdf_arm():
    out = subprocess.run([sys.executable, "-m", "actcrc", "gains", "panda_elastic"], cwd=ROOT,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    lines = {ln.split(" = ")[0]: ln.split(" = ")[1] for ln in out.stdout.splitlines() if " = " in ln
             and not ln.startswith("#")}
    lam, kap = (np.array(json.loads(lines[k])) for k in ("Lambda", "kappa"))
    assert lam.shape == (7,) and kap.shape == (14,) and np.all(lam > 0) and np.all(kap > 0)


def test_the_operating_point_is_given_by_the_links_alone():
    """--q0 with one value per link (what a user of a 7-axis arm types): each motor starts at its
    link and the springs' deflection is solved, the same design as the whole q0 given; a wrong
    count is refused in one line naming both lengths."""
    links = lqr_gains("rr_elastic", q0=[0.2, 0.4])
    whole = lqr_gains("rr_elastic", q0=[0.2, 0.4, 0.2, 0.4])
    assert links["q0"] == whole["q0"] and links["equilibrium"]
    np.testing.assert_allclose(links["L"], whole["L"], rtol=1e-12)
    assert links["q0"]["q_e1"] == 0.2 and links["q0"]["q_e2"] == 0.4
    from codegen.errors import ConfigError
    with pytest.raises(ConfigError, match=r"q0: one value per link \(2: .*\) or per coordinate \(4: .*\), got 3"):
        lqr_gains("rr_elastic", q0=[0.1, 0.2, 0.3])
    out = subprocess.run([sys.executable, "-m", "actcrc", "gains", "rr_elastic", "--q0", "0.2", "0.4"],
                         cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0 and "Lambda = " in out.stdout, out.stderr


@pytest.mark.slow                   # the Panda's fixed libraries, a dozen runs of its path
def test_gains_designed_for_h_track_at_h_on_the_panda_where_the_continuous_design_stops():
    """Issue 45.8: the thesis's continuous LQR gives the elastic Panda gains that stop the
    approximated algorithm at its own h = 1 ms (measured: at t = 0.049 s); designed for the
    sampled plant (discrete LQR at h) and verified by running the plant file's path with both
    algorithms, the gains are scaled (measured 0.685) until both track (max |e| over the last
    second of 10 s: 1.2e-5 and 3.7e-5 rad)."""
    from codegen.errors import SimulationError
    cont = lqr_gains("panda_elastic")
    with pytest.warns(runtime.StepSizeWarning), pytest.raises(SimulationError, match="exceeded the bound"):
        runtime.simulate("panda_elastic", "approximated", False, T=1.0,
                         gains={"Lambda": cont["Lambda"], "kappa": cont["kappa"]})
    g = lqr_gains("panda_elastic", h=1e-3)
    assert 0.3 < g["scaled"] < 1.0 and "discrete LQR at h = 0.001 s" in g["how"]
    for alg in ("exact", "approximated"):
        r = runtime.simulate("panda_elastic", alg, False, gains={"Lambda": g["Lambda"], "kappa": g["kappa"]})
        assert np.abs(r.link_error[r.t >= r.t[-1] - 1.0]).max() < 1e-4, alg
