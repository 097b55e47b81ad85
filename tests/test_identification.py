"""From a robot's logs to its plant file (issue 43): the exciting Fourier path within the plant's
limits, and the weighted least-squares identification of the link, spring and rotor sides from
logs of a simulated elastic Panda with sensor noise."""
import math
import re
import subprocess
import sys
import tomllib

import numpy as np
import pytest

import runtime
from codegen.errors import ConfigError
from runtime.identification.logs import write_log
from runtime.paths.excitation import excitation

from conftest import ROOT

NOISE = {"q": 1e-5, "q_m": 1e-5, "tau": 0.05, "u": 0.05}       # encoders [rad], torques [Nm]


@pytest.fixture(scope="module")
def paths():
    """Two exciting paths of the elastic Panda (seeds 0 and 1), 10 s, 5 harmonics, designed for
    its payload's parameters alone (``columns="inertial"``: this plant has no friction; with the
    friction and rotor columns in the design, the default, the payload's inertias come out with
    standard errors about twice as large, 1.1-1.5e-4 against 4-8e-5 kg m^2, measured)."""
    return [excitation("panda_elastic", duration=10.0, harmonics=5, samples=100, maxiter=60, seed=s,
                       columns="inertial") for s in (0, 1)]


@pytest.mark.slow
def test_the_exciting_path_is_at_rest_periodic_within_the_limits_and_well_conditioned(paths):
    """At rest at t = 0 and T (q = q0, qd..q4 = 0), periodic, within Franka's limits by its exact
    extrema (the roots of the next derivative: no grid point between misses one), and the
    payload regressor's condition number below half a random feasible path's (measured 2.08
    against 11.1)."""
    ex = paths[0]
    v = ex.evaluate([0.0, ex.T])
    assert np.allclose(v[0, 0], ex.q0) and np.allclose(v[0, 1], ex.q0)
    assert np.abs(v[1:]).max() < 1e-9
    lim = runtime.limits("panda_elastic")
    assert max(max(ex.peaks[k]) for k in ("velocity", "acceleration", "jerk")) <= 1.0 + 1e-12
    assert ex.peaks["position_inside"]
    dense = ex.evaluate(np.linspace(0, ex.T, 200_001))
    for k, name in ((1, "velocity"), (2, "acceleration"), (3, "jerk")):
        assert np.all(np.abs(dense[k]).max(axis=0) <= np.array(lim[name]) * (1 + 1e-9)), name
        assert np.allclose(np.abs(dense[k]).max(axis=0) / np.array(lim[name]), ex.peaks[name], rtol=1e-6)
    pos = np.array(lim["position"])
    assert np.all(dense[0].min(axis=0) >= pos[:, 0]) and np.all(dense[0].max(axis=0) <= pos[:, 1])
    assert ex.condition < 0.5 * ex.random_condition
    assert ex.parameters[0] == "payload_m" and len(ex.parameters) == 10


@pytest.mark.parametrize("kw, message", [
    ({"harmonics": 4}, "harmonics: a whole number from 5 to 50"),
    ({"duration": 0.0}, "duration: a number from 0.01"),
    ({"samples": 2.5}, "samples: a whole number"),
    ({"plant": "flexible_tr"}, r"needs the links' \[limits\]"),
])
def test_bad_excitation_requests_are_refused_in_one_line(kw, message):
    kw = {"plant": "panda_elastic", **kw}
    with pytest.raises(ConfigError, match=message) as e:
        excitation(**kw)
    assert "\n" not in str(e.value)


@pytest.fixture(scope="module")
def logs(paths, tmp_path_factory):
    """The elastic Panda (1 kg payload, springs 2000-5000 Nm/rad, rotors 0.1-0.6 kg m^2) driven
    along each path by the fixed CTCRC (deployed, model plant), logged with sensor noise."""
    d = tmp_path_factory.mktemp("logs")
    out = []
    for i, ex in enumerate(paths):
        r = runtime.simulate("panda_elastic", "exact", False, T=ex.T, mode="deployed", reference=ex.trajectory())
        out.append((write_log(r, d / f"log{i}.csv", noise=NOISE, seed=i), r))
    return out


@pytest.mark.slow
def test_the_panda_is_identified_from_its_logs(logs):
    """From one noisy log (validated on the other): the payload's mass to 0.05 %, its first
    moment to 1e-4 kg m, its inertia to 1e-4 kg m^2 (measured 0.99987 kg, 0.10002 kg m,
    within 5e-5); the springs of joints 1-6 to 0.05 % (the wrist's, barely loaded, to 3 %); the
    rotors' inertias to 0.5 %; friction where there is none within 0.02; the other log's link
    torques predicted within 1 % of their rms on joints 1-6."""
    (log, run), (val, _) = logs
    r = runtime.identify("panda_elastic", [log], validate=val)
    truth = run.plant_params
    v = r.values
    assert abs(v["payload_m"] - 1.0) < 5e-4
    for n in ("payload_mcx", "payload_mcy", "payload_mcz"):
        assert abs(v[n] - truth[n]) < 1e-4, n
    for n in ("payload_Ixx", "payload_Iyy", "payload_Izz", "payload_Ixy", "payload_Ixz", "payload_Iyz"):
        assert abs(v[n] - truth[n]) < 1e-4, n
    joints = run.meta["links"]
    for j in joints:
        tol = 0.03 if j == "panda_joint7" else 5e-4
        assert abs(v[f"k_{j}"] / truth[f"k_{j}"] - 1) < tol, j
        assert abs(v[f"J_m_{j}"] / truth[f"J_m_{j}"] - 1) < 5e-3, j
        for side in ("link_coulomb", "link_viscous", "motor_coulomb", "motor_viscous"):
            assert abs(v[f"{side}__{j}"]) < 0.02, (side, j)
    assert max(r.validation["relative"][:6]) < 0.01
    assert all(r.se[n] > 0 for n in v) and r.stderr is r.se
    assert r.condition == r.sides["links"]["condition"] < 1e3
    assert r.validation_rms == r.validation["rms"] and len(r.validation_rms) == 7


@pytest.mark.slow
def test_noise_free_logs_give_the_parameters_to_round_off_and_a_run_file_is_a_log(logs, tmp_path):
    """The model plant's run logged noise-free with its true accelerations (ideal
    accelerometers) and fitted unfiltered (cutoff=None): the payload's ten parameters, every
    spring and rotor inertia to 1e-8 relative, the friction (none) to 1e-8. The run file itself
    (Run.save's .npz) is read as a log: its velocities are the state's."""
    (_, run), _ = logs
    clean = write_log(run, tmp_path / "clean.csv", accelerations=True)
    r = runtime.identify("panda_elastic", [clean], cutoff=None, decimate=5)
    truth = run.plant_params
    payload = [n for n in r.values if n.startswith("payload_")]
    assert len(payload) == 10
    err = np.linalg.norm([r.values[n] - truth[n] for n in payload]) / np.linalg.norm([truth[n] for n in payload])
    assert err < 1e-8, err
    for j in run.meta["links"]:
        assert abs(r.values[f"k_{j}"] / truth[f"k_{j}"] - 1) < 1e-8, j
        assert abs(r.values[f"J_m_{j}"] / truth[f"J_m_{j}"] - 1) < 1e-8, j
        for side in ("link_coulomb", "link_viscous", "motor_coulomb", "motor_viscous"):
            assert abs(r.values[f"{side}__{j}"]) < 1e-8, (side, j)
    with pytest.raises(ConfigError, match=r"without filtering \(cutoff None\) the log must give qd_<joint>"):
        runtime.identify("panda_elastic", [logs[0][0]], cutoff=None)
    npz = run.save(tmp_path / "run.npz")[0]
    r = runtime.identify("panda_elastic", [npz])
    assert abs(r.values["payload_m"] - 1.0) < 1e-3 and abs(r.values["k_panda_joint1"] / truth["k_panda_joint1"] - 1) < 1e-3
    with pytest.raises(ConfigError, match="a run of panda_elastic whose links are"):
        runtime.identify(str(ROOT / "tests" / "data" / "rr_elastic_urdf.toml"), [npz])


@pytest.mark.slow
def test_a_point_mass_payload_is_fitted_physically_consistent(paths, tmp_path):
    """Wensing et al.'s LMI: a point mass (1 kg, 0.1 m out along the hand's z axis) has a rank-one
    pseudo-inertia J, so noise makes the unconstrained fit's J indefinite; consistent=True refits
    the link side with J >= 0 and the friction >= 0 (CVXPY, Clarabel). Measured: min eig(J)
    -1.1e-4 unconstrained, -1.7e-12 constrained; the mass 0.99994 kg, mcz 0.09995 kg m, Ixx and
    Iyy 0.00999 (0.00994, 0.00988 unconstrained) and Izz 0 kg m^2; the weighted cost 1.0 % higher."""
    from runtime.identification.consistent import pseudo_inertia
    point = {"payload_m": 1.0, "payload_mcz": 0.1, "payload_Ixx": 0.01, "payload_Iyy": 0.01, "payload_Izz": 0.0}
    ex = paths[0]
    r = runtime.simulate("panda_elastic", "exact", False, T=ex.T, mode="deployed", reference=ex.trajectory(),
                         plant_params=point)
    log = write_log(r, tmp_path / "point.csv", noise=NOISE, seed=3)
    free = runtime.identify("panda_elastic", [log])
    fit = runtime.identify("panda_elastic", [log], consistent=True)
    rep = fit.sides["links"]["consistent"]
    names = [f"payload_{p}" for p in ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")]
    eig = lambda v: np.linalg.eigvalsh(pseudo_inertia([v[n] for n in names]))[0]   # noqa: E731
    assert eig(free.values) < -1e-5 and rep["payload"]["min_eig_unconstrained"] == pytest.approx(eig(free.values))
    assert eig(fit.values) >= -1e-9 and rep["payload"]["min_eig"] >= -1e-9
    for n in ("payload_m", "payload_mcz"):
        truth = point[n]
        assert abs(fit.values[n] - truth) < 1e-3, (n, fit.values[n])
    assert all(fit.values[n] >= -1e-8 for n in fit.values if n.startswith("link_"))      # the link side's
    assert 0 <= rep["cost_increase"] < 0.05


RR_FRICTION = """
[friction]
motor_coulomb = 0.5
motor_viscous = 0.2
compensate = "model"

[limits]
position = { q_e1 = [-1.0, 2.0], q_e2 = [0.2, 2.6] }
velocity = { q_e1 = 2.0, q_e2 = 2.0 }
acceleration = { q_e1 = 10.0, q_e2 = 10.0 }
jerk = { q_e1 = 200.0, q_e2 = 200.0 }
"""


@pytest.mark.slow
def test_rotor_friction_is_identified_and_the_fragment_is_a_plant_file(tmp_path):
    """The two-link elastic arm (URDF) with 0.5 Nm Coulomb and 0.2 Nm s/rad viscous friction on
    each rotor, the law cancelling it, along its own exciting path: the rotors' friction and
    inertia identified within 5 %; the written fragment is TOML whose [parameters] are the
    plant's keys and whose [friction] loads as a plant file's table."""
    import shutil
    shutil.copy(ROOT / "tests" / "data" / "rr_elastic.urdf", tmp_path / "rr_elastic.urdf")
    text = (ROOT / "tests" / "data" / "rr_elastic_urdf.toml").read_text()
    p = tmp_path / "rr_friction.toml"
    p.write_text(text.replace("[simulation]", "[simulation]\nq0 = { q_e1 = 0.3, q_e2 = 1.2 }") + RR_FRICTION)
    ex = excitation(str(p), duration=10.0, harmonics=5, samples=100, maxiter=60)
    # designed for the links' estimates and friction and for the rotors (the default; measured:
    # links 27.2 against 150, rotors 4.16 against 10.4; the planar arm's out-of-plane payload
    # columns, which no motion excites, left out)
    assert ex.conditions["links"] < 0.5 * ex.random_conditions["links"]
    assert ex.conditions["rotors"] < 0.5 * ex.random_conditions["rotors"]
    run = runtime.simulate(str(p), "exact", False, T=ex.T, mode="deployed", reference=ex.trajectory())
    log = write_log(run, tmp_path / "log.csv", noise=NOISE)
    r = runtime.identify(str(p), [log])
    for j in run.meta["links"]:
        assert abs(r.values[f"motor_coulomb__{j}"] / 0.5 - 1) < 0.05, (j, r.values[f"motor_coulomb__{j}"])
        assert abs(r.values[f"motor_viscous__{j}"] / 0.2 - 1) < 0.05, (j, r.values[f"motor_viscous__{j}"])
        assert abs(r.values[f"J_m_{j}"] / run.plant_params[f"J_m_{j}"] - 1) < 0.05, j
    frag = tomllib.loads(r.to_toml(tmp_path / "identified.toml").read_text())
    assert set(frag["parameters"]) <= set(run.plant_params)
    # the plant file write() makes runs as it is (elsewhere too): its numbers the identified ones,
    # its friction compensated by them, the payload estimates starting at the identified values
    (tmp_path / "elsewhere").mkdir()
    ident = r.write(tmp_path / "elsewhere" / "ident_rr.toml")
    from codegen.plant import config
    cfg = config.load(str(ident))
    assert abs(cfg.friction.truth["q_e1_m"]["coulomb"] / 0.5 - 1) < 0.05 and cfg.friction.compensate == "model"
    assert cfg.parameters["J_m_q_e1"] == r.values["J_m_q_e1"]
    assert cfg.estimate_start["payload_m"] == pytest.approx(r.values["payload_m"])
    again = runtime.simulate(str(ident), "exact", True, T=0.2)
    assert again.p_hat[0][again.meta["p"].index("payload_m")] == pytest.approx(r.values["payload_m"])


def _log(tmp_path, header, rows):
    f = tmp_path / "log.csv"
    f.write_text(",".join(header) + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    return f


@pytest.mark.parametrize("header, rows, message", [
    (["t", "q_q_e1", "q_q_e2"], [[0, 0, 0], [0.001, 0, 0], [0.002, 0, 0]], "needs tau_<joint>"),
    (["t", "q_q_e1"], [[0, 0], [0.001, 0], [0.002, 0]], "q_ is given for some joints only"),
    (["t", "q_q_e1", "q_q_e2", "speed_q_e1"], [[0, 0, 0, 0]] * 3, r"unknown: \[.speed_q_e1.\]"),
    (["t", "q_q_e1", "q_q_e2"], [[0, 0, 0], [0.001, 0, 0], [0.003, 0, 0]], "uniform step"),
    (["t", "q_q_e1", "q_q_e2"], [[0, 0, 0], [0.001, "nan", 0], [0.002, 0, 0]], "finite numbers"),
    (["t", "q_q_e1", "q_q_e2"], [[0, 0, 0], [0.001, "1+1", 0], [0.002, 0, 0]], "not a number"),
])
def test_a_bad_log_is_refused_in_one_line(tmp_path, header, rows, message):
    f = _log(tmp_path, header, rows)
    with pytest.raises(ConfigError, match=message) as e:
        runtime.identify(str(ROOT / "tests" / "data" / "rr_elastic_urdf.toml"), [f])
    assert "\n" not in str(e.value).strip()


def test_a_log_with_fewer_rows_than_parameters_is_refused_in_one_line(tmp_path):
    """Noise-free (no filter window to refuse it first): 5 rows, 10 payload parameters and 4
    link friction coefficients."""
    cols = ["t"] + [f"{s}_{j}" for s in ("q", "qd", "qdd", "tau") for j in ("q_e1", "q_e2")]
    f = _log(tmp_path, cols, [[k * 0.001] + [0.1 * k] * 8 for k in range(5)])
    with pytest.raises(ConfigError, match=r"the logs give 10 rows \(after decimation\) for 14 parameters: too few") as e:
        runtime.identify(str(ROOT / "tests" / "data" / "rr_elastic_urdf.toml"), [f], cutoff=None, decimate=1)
    assert "\n" not in str(e.value).strip()


@pytest.mark.parametrize("period, message", [
    (10.0, r"lasts 0.002 s, shorter than one period of the exciting path \(10 s\)"),
    (-1.0, "period: the exciting path's period in seconds, above 0, got -1.0"),
    (math.nan, "period: the exciting path's period in seconds, above 0, got nan"),
])
def test_a_validation_log_shorter_than_one_period_is_refused_before_the_fit(tmp_path, period, message):
    cols = ["t"] + [f"{s}_{j}" for s in ("q", "q_m", "tau", "u") for j in ("q_e1", "q_e2")]
    f = _log(tmp_path, cols, [[k * 0.001] + [0.0] * 8 for k in range(3)])
    with pytest.raises(ConfigError, match=message) as e:
        runtime.identify(str(ROOT / "tests" / "data" / "rr_elastic_urdf.toml"), [f], validate=f, period=period)
    assert "\n" not in str(e.value).strip()


@pytest.mark.slow
def test_the_cli_excites_and_identifies(logs, tmp_path):
    (log, _), (val, _) = logs
    base = [sys.executable, "-m", "actcrc"]
    p = subprocess.run(base + ["identify", "panda_elastic", str(log), "--validate", str(val), "--out",
                               str(tmp_path / "id.toml"), "--report", str(tmp_path / "id.md"), "--noise", "0.05"],
                       cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "payload_m" in p.stdout and "validation" in p.stdout and (tmp_path / "id.toml").is_file()
    # the report: each fit's condition number, every parameter with its standard error, the
    # validation log's torque error per joint against the fit's residual; its figure beside it
    md = (tmp_path / "id.md").read_text()
    assert "| links | " in md and "| `payload_m` | " in md and "![identification](id.png)" in md
    assert len(re.findall(r"^\| [1-7] \| [0-9.e-]+ \| ", md, re.M)) == 7 and "0.05 Nm" in md
    assert (tmp_path / "id.png").stat().st_size > 10_000
    from codegen.plant import config       # --out is the plant file that runs as it is (Identified.write)
    assert config.load(str(tmp_path / "id.toml")).friction.compensate == "model"
    rr = _rr_base(tmp_path, str(ROOT / "tests" / "data" / "rr_elastic.urdf"), "rr.toml")
    p = subprocess.run(base + ["excite", str(rr), "--samples", "50", "--out", str(tmp_path / "x.csv")], cwd=ROOT,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "condition number of the links' fit" in p.stdout and "condition number of the rotors' fit" in p.stdout
    assert (tmp_path / "x.csv").read_text().startswith("t,q_q_e1,q_q_e2,qd_q_e1")
    p = subprocess.run(base + ["identify", "panda_elastic", str(log), "--validate", str(val), "--period", "1e6"],
                       cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 2 and "shorter than one period" in p.stderr and "Traceback" not in p.stderr
    p = subprocess.run(base + ["identify", "panda_elastic", str(tmp_path / "missing.csv")], cwd=ROOT,
                       capture_output=True, text=True)
    assert p.returncode == 2 and "cannot be read" in p.stderr and "Traceback" not in p.stderr
    p = subprocess.run(base + ["identify", "panda_elastic", str(log), "--cutoff", "none"], cwd=ROOT,
                       capture_output=True, text=True)
    assert p.returncode == 2 and "must give qd_<joint>" in p.stderr and "Traceback" not in p.stderr


def test_the_hidden_truths_urdf_is_perturbed_within_its_bounds_and_carries_the_payload(tmp_path):
    """extra-identification's truth: each link's mass within +-20 % of the URDF's, its centre of
    mass within 2 cm, the hand one body with the 1 kg payload (parallel axes: its inertia about
    the merged centre of mass is the two bodies' about it)."""
    import re as re_
    from codegen.plant.urdf import resolve
    from studies.catalog.identification import PAYLOAD, _merge, perturbed_urdf
    src = resolve("example-robot-data:robots/panda_description/urdf/panda.urdf", ROOT, None)
    links = [f"panda_link{i}" for i in range(1, 8)] + ["panda_hand"]
    truth = perturbed_urdf(src, tmp_path / "t.urdf", np.random.default_rng(0), links, 0.2, 0.02)
    text, orig = (tmp_path / "t.urdf").read_text(), src.read_text()
    assert "<visual" not in text and "<collision" not in text
    for name in links[:-1]:
        m0 = float(re_.search(rf'<link name="{name}">.*?<mass value="([^"]+)"', orig, re_.S).group(1))
        c0 = np.array(re_.search(rf'<link name="{name}">.*?xyz="([^"]+)"', orig, re_.S).group(1).split(), float)
        m, c = truth[name]
        assert 0.8 * m0 <= m <= 1.2 * m0 and np.abs(np.array(c) - c0).max() <= 0.02 + 1e-12, name
    m, c = truth["panda_hand"]
    assert 1.0 + 0.8 * 0.73 <= m <= 1.0 + 1.2 * 0.73
    # parallel axes: a point mass and a body merged keep mass, first moment and the inertia sum
    m_, c_, I_ = _merge(2.0, np.zeros(3), np.eye(3), PAYLOAD[0], np.array([0.0, 0.0, 0.3]), np.zeros((3, 3)))
    assert m_ == 3.0 and np.allclose(m_ * c_, [0.0, 0.0, 0.3])
    d1, d2 = -c_, np.array([0.0, 0.0, 0.3]) - c_
    assert np.allclose(I_, np.eye(3) + 2.0 * (d1 @ d1 * np.eye(3) - np.outer(d1, d1)) + (d2 @ d2 * np.eye(3) - np.outer(d2, d2)))


@pytest.mark.slow
def test_a_base_parameter_is_started_by_its_name_and_an_unknown_name_refused(tmp_path):
    """A URDF arm estimating its base parameters names them in [estimate] start (signed: a
    first moment may be negative), as Identified.write does; a name that is neither a parameter
    nor an estimate is refused in one line when the run starts; a Gamma list is checked against
    the number of base parameters (it was "expected 0 values" before they are derived)."""
    import shutil
    shutil.copy(ROOT / "tests" / "data" / "rr_elastic.urdf", tmp_path / "rr_elastic.urdf")
    text = (ROOT / "tests" / "data" / "rr_elastic_urdf.toml").read_text()
    text = text.replace('estimate = "payload"\npayload = "payload"', 'estimate = "base"')
    text = re.sub(r"^Gamma = \[.*\]$", "Gamma = 1.0", text, flags=re.M)
    text = re.sub(r"^(sigma|nu) = \[.*\]$", r"\1 = 0.001", text, flags=re.M)
    text = text.replace("payload_m = 1.0", "")
    base = runtime.dynamics(str(_write(tmp_path / "b.toml", text))).parameters
    name = next(n for n in base if n != "known")
    f = _write(tmp_path / "b.toml", text + f"\n[estimate]\nstart = {{ {name} = -0.123 }}\n")
    r = runtime.simulate(str(f), "exact", True, T=0.01)
    assert r.p_hat[0][r.meta["p"].index(name)] == -0.123
    # a per-estimate gain list is checked against the estimates once they are derived (not against 0)
    wrong = _write(tmp_path / "wrong.toml", text.replace("Gamma = 1.0", "Gamma = [1.0, 2.0]"))
    with pytest.raises(ConfigError, match=f"Gamma: expected {len(base) - ('known' in base)} values, got 2"):
        runtime.simulate(str(wrong), "exact", True, T=0.01)
    bad = _write(tmp_path / "bad.toml", text + "\n[estimate]\nstart = { no_such_estimate = 1.0 }\n")
    with pytest.raises(ConfigError, match="neither parameters nor estimates of this plant") as e:
        runtime.simulate(str(bad), "exact", True, T=0.01)
    assert "\n" not in str(e.value)


RR_LIMITS = RR_FRICTION[RR_FRICTION.index("[limits]"):]


def _rr_base(tmp_path, urdf: str, name: str):
    """The two-link elastic URDF arm estimating its base parameters, on ``urdf``."""
    text = (ROOT / "tests" / "data" / "rr_elastic_urdf.toml").read_text()
    text = text.replace('estimate = "payload"\npayload = "payload"', 'estimate = "base"')
    text = re.sub(r"^Gamma = \[.*\]$", "Gamma = 1.0", text, flags=re.M)
    text = re.sub(r"^(sigma|nu) = \[.*\]$", r"\1 = 0.001", text, flags=re.M)
    text = text.replace("payload_m = 1.0", "").replace('"rr_elastic.urdf"', f'"{urdf}"')
    text = text.replace("[simulation]", "[simulation]\nq0 = { q_e1 = 0.3, q_e2 = 1.2 }")
    return _write(tmp_path / name, text + RR_LIMITS)


@pytest.mark.slow
def test_every_links_parameters_are_recovered_from_the_base_ones_physically_consistent(tmp_path):
    """A hidden truth (the two-link arm's masses 1.2 and 0.8 times the URDF's, its centres of mass
    moved) logged noise-free along the nominal model's exciting path; identified on the nominal
    plant file (estimate = "base") with consistent=True: the base parameters are the truth's to
    1e-8 relative, every link's ten recovered parameters satisfy its pseudo-inertia LMI and map
    back onto the base ones (p_base = K phi), and the plant file written beside its own URDF of
    them loads with those base parameters (that a written file runs, and starts its estimates
    where it says: the rotor-friction test and the base-parameter start test)."""
    import shutil
    from runtime.identification.consistent import pseudo_inertia
    src = (ROOT / "tests" / "data" / "rr_elastic.urdf").read_text()
    shutil.copy(ROOT / "tests" / "data" / "rr_elastic.urdf", tmp_path / "rr_elastic.urdf")
    truth = src.replace('<origin xyz="0.3 0 0" rpy="0 0 0"/>\n      <mass value="2.0"/>',
                        '<origin xyz="0.33 0.02 0" rpy="0 0 0"/>\n      <mass value="2.4"/>')
    truth = truth.replace('<origin xyz="0.25 0 0" rpy="0 0 0"/>\n      <mass value="1.5"/>',
                          '<origin xyz="0.22 -0.01 0" rpy="0 0 0"/>\n      <mass value="1.2"/>')
    assert truth.count("2.4") == 1 and truth.count("1.2") == 1
    _write(tmp_path / "rr_truth.urdf", truth)
    nominal, true = _rr_base(tmp_path, "rr_elastic.urdf", "nominal.toml"), _rr_base(tmp_path, "rr_truth.urdf", "truth.toml")
    d, dt = runtime.dynamics(str(nominal)), runtime.dynamics(str(true))
    assert d.parameters == dt.parameters and np.abs(d.values - dt.values).max() > 0.05
    ex = excitation(str(nominal), duration=10.0, harmonics=5, samples=100, maxiter=60)
    run = runtime.simulate(str(true), "exact", False, T=ex.T, mode="deployed", reference=ex.trajectory())
    log = write_log(run, tmp_path / "log.csv", accelerations=True)
    r = runtime.identify(str(nominal), [log], cutoff=None, consistent=True)
    est = np.array([r.values[n] for n in d.parameters])
    assert np.linalg.norm(est - dt.values) <= 1e-8 * np.linalg.norm(dt.values), (est, dt.values)
    phi = np.array([r.full[n] for n in d.inertial["full"]])
    for b in range(len(phi) // 10):
        assert np.linalg.eigvalsh(pseudo_inertia(phi[10 * b:10 * b + 10]))[0] > 0, b
    assert np.allclose(d.inertial["map"] @ phi, dt.values, rtol=0, atol=1e-8)
    (tmp_path / "out").mkdir()
    f = r.write(tmp_path / "out" / "identified.toml")
    assert 'urdf = "identified.urdf"' in f.read_text() and (tmp_path / "out" / "identified.urdf").is_file()
    again = runtime.dynamics(str(f))
    assert np.allclose(again.values, dt.values, rtol=0, atol=1e-8)
    md, png = r.report(tmp_path / "out" / "identified.md")
    assert "pseudo-inertia positive definite" in md.read_text() and png.is_file()


def _write(path, text):
    path.write_text(text)
    return path
