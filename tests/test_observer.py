"""What real arms measure (issue 32): declared sensor sets, the observer's convergence and
covariance, the algebraic path, and the observer's closed loop against today's deployed run."""
import shutil
import warnings

import numpy as np
import pytest

from codegen.plant.config import CONFIG_DIR, ConfigError
from runtime import simulate

FULL = ["q", "qd", "q_m", "qd_m"]


def _deployed(plant, algorithm="exact", T=2.0, **sensors):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate(plant, algorithm, True, T=T, mode="deployed", sensors=sensors or None)


def _wrong_start(run, offset=0.1):
    """The run's start state with every position off by ``offset`` and the velocities zero."""
    nq = len(run.meta["coordinates"])
    x0 = run.x[0, :2 * nq].copy()
    x0[:nq] += offset
    x0[nq:] = 0.0
    return x0.tolist()


@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_noise_free_full_state_sensing_is_todays_deployed_run(algorithm):
    """The algebraic path (every position and velocity measured) is the plant's state itself;
    the filter on the same sensors follows it to its own error, here none: its model is the
    plant's (nominal = true parameters) and its prediction the plant's own RK4 step."""
    today = _deployed("flexible_tr", algorithm)
    alg = _deployed("flexible_tr", algorithm, measured=FULL)
    ekf = _deployed("flexible_tr", algorithm, measured=FULL, observer={"filter": "ekf"})
    assert alg.observer["algebraic"] == 1 and ekf.observer["algebraic"] == 0
    assert np.abs(alg.x - today.x).max() <= 1e-12
    obs_err = np.abs(ekf.observer_error).max()
    assert obs_err <= 1e-10
    assert np.abs(ekf.x - today.x).max() <= 1e-8


@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_link_side_with_torques_gives_the_motor_side_algebraically(algorithm):
    """q, qd, tau, taud and no noise: q_m = q + tau / k, qd_m = qd + taud / k, to round-off."""
    today = _deployed("flexible_tr", algorithm)
    r = _deployed("flexible_tr", algorithm, measured=["q", "qd", "tau", "taud"])
    assert r.observer["algebraic"] == 1
    assert np.abs(r.observer_error).max() <= 1e-12
    assert np.abs(r.x - today.x).max() <= 1e-9
    # the torque without its rate: the positions algebraic, the velocities filtered
    r2 = _deployed("flexible_tr", algorithm, measured=["q", "tau"])
    assert r2.observer["algebraic"] == 2
    nq = len(r2.meta["coordinates"])
    assert np.abs(r2.observer_error[:, :nq]).max() <= 1e-12


# the UR5's (6 axes) observer library is left out for test time: the Panda's covers a many-axis arm
ELASTIC = ["flexible_tr", "two_mass", "rr_elastic", "panda_elastic"]


@pytest.mark.slow
@pytest.mark.parametrize("plant", ELASTIC)
@pytest.mark.parametrize("feed", [False, True], ids=["open_loop", "closed_loop"])
def test_the_observer_converges_from_a_wrong_state(plant, feed):
    """Positions off by 0.1 rad, velocities zero: with the link side or the motor side measured
    (where that observes the state; flexible_tr's base joint q_s is seen by the links only) the
    estimate's error falls below 1e-6 within the run; the controller keeps tracking."""
    today = _deployed(plant, T=2.0)
    x0 = _wrong_start(today)
    for measured in (["q"], ["q_m"]):
        try:
            r = _deployed(plant, T=2.0, measured=measured, observer={"x0": x0, "feed": feed})
        except ConfigError as e:
            assert plant == "flexible_tr" and measured == ["q_m"] and "unseen: q_s, q_s_dot" in str(e)
            continue
        e = np.abs(r.observer_error)
        assert e[0].max() >= 0.1 - 1e-12
        assert e[-200:].max() <= 1e-6, (plant, measured, e[-200:].max(axis=0))
        assert np.all(np.isfinite(r.x)) and np.abs(r.link_error[-200:]).max() <= 10 * np.abs(
            today.link_error[-200:]).max() + 1e-4


# measured fractions within 3 sigma (50 seeds, samples past 1 s of 2 s, every state), link side
# (motor side): flexible_tr 0.9998 (refused: unobservable), two_mass 0.9999 (0.9998), rr_elastic
# 0.9999 (0.9998), ur5_elastic 0.9999 (0.9995), panda_elastic 0.9999 (0.9917). Before 1 s, from the wrong start, the elastic Panda's
# filter of its motors alone is overconfident (0.78 to 0.84 within 3 sigma in 0.2 s windows
# over 0.2 to 0.8 s): the extended Kalman filter's linearization error while it converges.
@pytest.mark.slow
@pytest.mark.parametrize("plant", ELASTIC)
def test_the_error_stays_in_the_three_sigma_band_under_noise(plant):
    """Monte Carlo, 50 seeds: the link side (and, where it observes the state, the motor side)
    measured with noise 1e-4 rad, the observer from a wrong state; once it has converged (past
    1 s of 2 s) the fraction of (sample, state) pairs whose error is within 3 sqrt(P_ii) is at
    least 0.99 (Gaussian: 0.997)."""
    T = 2.0
    today = _deployed(plant, T=T)
    x0 = _wrong_start(today)
    for measured in (["q"], ["q_m"]):
        if plant == "flexible_tr" and measured == ["q_m"]:
            continue                       # its base joint is not observable from the motor
        inside = []
        for seed in range(50):
            r = _deployed(plant, T=T, measured=measured, noise={measured[0]: 1e-4}, seed=seed,
                          observer={"x0": x0})
            e, sd = np.abs(r.observer_error[1000:]), np.sqrt(r.observer["P_diag"][1000:])
            inside.append(np.mean(e <= 3 * sd))
        frac = float(np.mean(inside))
        print(f"{plant} {measured}: {frac:.4f} within 3 sigma")
        assert frac >= 0.99, (plant, measured, frac)


def test_the_plant_file_declares_what_is_measured(tmp_path):
    """[sensors] measured in the plant file: the deployed runs read the observer; the sampled
    ones the state, as before; a bad name is refused at load."""
    text = (CONFIG_DIR / "flexible_tr.toml").read_text()
    for f in ("flexible_tr.xml",):
        shutil.copy(CONFIG_DIR / f, tmp_path / f)
    (tmp_path / "flexible_tr.toml").write_text(text + '\n[sensors]\nmeasured = ["q", "tau"]\n')
    r = simulate(str(tmp_path / "flexible_tr.toml"), "exact", True, T=0.5, mode="deployed")
    assert r.observer is not None and r.observer["measured"] == ["q", "tau"]
    s = simulate(str(tmp_path / "flexible_tr.toml"), "exact", True, T=0.5)
    assert s.observer is None
    (tmp_path / "flexible_tr.toml").write_text(text + '\n[sensors]\nmeasured = ["q", "torque"]\n')
    with pytest.raises(ConfigError, match=r"\[sensors\] measured: 'torque' is not a sensor"):
        simulate(str(tmp_path / "flexible_tr.toml"), "exact", True, T=0.5, mode="deployed")


@pytest.mark.parametrize("sensors,message", [
    ({"measured": ["q", "x"]}, r"'x' is not a sensor; sensors: \['q', 'qd', 'q_m', 'qd_m', 'tau', 'taud'\]"),
    ({"measured": []}, "a non-empty list of sensor names"),
    ({"measured": ["q", "q"]}, "names a sensor twice"),
    ({"measured": ["qd"]}, "no position sensor"),
    ({"measured": ["q_m"]}, r"does not observe the state: .* rank 4 of 6; unseen: q_s, q_s_dot"),
    ({"measured": ["q"], "observer": {"R": -1.0}}, "observer R .* must be finite and positive"),
    ({"measured": ["q"], "observer": {"R": [1e-6, float("nan")]}}, "observer R .* must be finite and positive"),
    ({"measured": ["q"], "observer": {"P0": -1.0}}, "observer P0 .* not negative"),
    ({"measured": ["q"], "observer": {"Q": [1.0, 2.0]}}, r"observer Q .* must be a number or 6 numbers"),
    ({"measured": ["q"], "observer": {"gain": 1}}, r"observer has unknown key\(s\) \['gain'\]"),
    ({"measured": ["q"], "observer": {"filter": "ukf"}}, "observer filter must be one of"),
    ({"measured": ["q"], "noise": {"qdd": 1.0}}, r"noise has unknown group\(s\) \['qdd'\]"),
    ({"observer": {"filter": "ekf"}}, r"observer options need a sensor set"),
])
def test_bad_sensor_sets_are_refused_in_one_line(sensors, message):
    with pytest.raises(ConfigError, match=message) as e:
        simulate("flexible_tr", "exact", True, T=0.1, mode="deployed", sensors=sensors)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("plant", ["flexible_tr", "two_mass", pytest.param("rr_elastic", marks=pytest.mark.slow)])
def test_tomeis_observer_converges_where_every_position_is_measured(plant):
    """Tomei (1990): link and motor positions measured, the model's prediction corrected by
    constant gains (a double pole at omega = 200 rad/s): from velocities off by 0.5 rad/s, the
    error falls to round-off within 2 s; it needs every position."""
    today = _deployed(plant, T=2.0)
    x0 = np.array(_wrong_start(today))
    nq = x0.size // 2
    x0[nq:] = 0.5                    # (its first sample takes the measured positions)
    r = _deployed(plant, T=2.0, measured=["q", "q_m"], observer={"filter": "tomei", "x0": x0.tolist()})
    assert r.observer["algebraic"] == 3
    assert np.abs(r.observer_error[0]).max() >= 0.5 - 1e-9 and np.abs(r.observer_error[-200:]).max() <= 1e-9
    with pytest.raises(ConfigError, match="Tomei's observer needs every position measured"):
        _deployed(plant, T=0.1, measured=["q"], observer={"filter": "tomei"})
    with pytest.raises(ConfigError, match="omega must be a bandwidth between 0 and 1/h"):
        _deployed(plant, T=0.1, measured=["q", "q_m"], observer={"filter": "tomei", "omega": 2000.0})


def test_a_bad_sensor_name_is_refused_before_anything_is_built(tmp_path, monkeypatch):
    from runtime.standalone.export import export
    monkeypatch.setenv("ACTCRC_GENERATED_DIR", str(tmp_path / "gen"))
    with pytest.raises(ConfigError, match="'torque' is not a sensor"):
        simulate("two_mass", "exact", True, T=0.1, mode="deployed", sensors={"measured": ["torque"]})
    with pytest.raises(ConfigError, match=r"observer has unknown key\(s\) \['gain'\]"):
        export("two_mass", "exact", True, out=tmp_path / "c", sensors={"measured": ["q"], "observer": {"gain": 1}})
    assert not (tmp_path / "gen").exists() or not any((tmp_path / "gen").iterdir())
    assert not (tmp_path / "c").exists()


def test_motor_side_only_with_the_stiffness_estimated_is_refused():
    with pytest.raises(ConfigError, match="sees the links only through the stiffness, and the run "
                                          "estimates the stiffness"):
        simulate("flexible_tr", "exact", True, T=0.1, mode="deployed", estimate=["k"],
                 gains={"Gamma": [1.0]}, sensors={"measured": ["q_m", "tau"]})


def test_a_rigid_plant_measures_its_links_only():
    with pytest.raises(ConfigError, match="'tau' is a transmission's, and the plant is rigid"):
        simulate("rigid_tr", "exact", True, T=0.1, mode="deployed", sensors={"measured": ["q", "tau"]})
    r = simulate("rigid_tr", "exact", True, T=1.0, mode="deployed", sensors={"measured": ["q"]})
    assert np.abs(r.observer_error).max() <= 1e-10


STRICT = "-std=c99 -O1 -Wall -Wextra -Werror -pedantic"


def _example(d, T, h):
    import subprocess
    subprocess.run(["make", "-s", f"CFLAGS={STRICT}"], cwd=d, check=True, capture_output=True)
    out = subprocess.run(["./example", str(T), str(h)], cwd=d, check=True, capture_output=True, text=True)
    rows = [line.split(",") for line in out.stdout.strip().split("\n")]
    return rows[0], np.array(rows[1:], float)


@pytest.mark.slow
@pytest.mark.parametrize("plant,algorithm,measured", [
    ("flexible_tr", "exact", ["q"]), ("flexible_tr", "approximated", ["q", "tau"]),
    ("flexible_tr", "exact", ["q", "qd", "tau", "taud"]), ("two_mass", "approximated", ["q_m"]),
    ("rr_elastic", "exact", ["q", "tau"]), ("rigid_tr", "exact", ["q"]),
    ("two_mass", "exact", {"measured": ["q", "q_m"], "observer": {"filter": "tomei"}})])
def test_the_exported_example_runs_each_sensor_set(tmp_path, plant, algorithm, measured):
    """The export with an observer (observer.c, sensors.c and their CasADi files) compiles
    strictly and its example equals simulate(mode="deployed", sensors=...) to 1e-12."""
    from runtime.standalone.export import export
    sensors = measured if isinstance(measured, dict) else {"measured": measured}
    d = export(plant, algorithm, True, out=tmp_path / "c", sensors=sensors)
    assert (d / "observer.c").is_file() and (d / "sensors.c").is_file()
    assert "malloc" not in (d / "observer.c").read_text()
    T, h = 1.0, 1e-3
    header, a = _example(d, T, h)
    r = simulate(plant, algorithm, True, T=T, h=h, mode="deployed", sensors=sensors)
    ref = np.column_stack([r.t, r.x, r.u])
    assert header == ["t"] + r.state_names + r.input_names and a.shape == ref.shape
    scale = np.maximum(np.abs(ref).max(axis=0), 1e-12)
    assert (np.abs(a - ref) / scale).max() <= 1e-12


@pytest.mark.slow
def test_the_single_precision_export_with_an_observer_tracks(tmp_path):
    """In float, controller and observer together: the link error within twice the double
    export's (plus 1e-4 rad)."""
    from runtime.standalone.export import export
    errs = {}
    for prec in ("double", "single"):
        d = export("flexible_tr", "exact", True, out=tmp_path / prec, sensors={"measured": ["q"]}, precision=prec)
        _, a = _example(d, 5.0, 1e-3)
        r = simulate("flexible_tr", "exact", True, T=5.0, mode="deployed", sensors={"measured": ["q"]})
        errs[prec] = np.abs(a[-500:, 1:3] - r.q_d[-500:]).max()
    assert errs["single"] < 2 * errs["double"] + 1e-4, errs


def _textbook_ekf(lib, nominal, x0, P0, Q, R, rows, u, y, h, m):
    """The discrete EKF the observer claims to be, dense and plain (NumPy): RK4 over h / m per
    substep; the first substep's Jacobian by the textbook chain J_s = A_s (I + c_s h J_(s-1)),
    A = [[0, I], [-H^-1 dr/dx]], F_1 = I + h/6 sum w_s J_s, F = F_1^m; P = F P F^T + diag(Q);
    then each measured row's Joseph update. The model's H, n and dr/dx are the library's."""
    meta = lib.meta
    plant, nq = meta["plant"], len(meta["coordinates"])
    terms, jac = lib.function(f"{plant}_obs_terms"), lib.function(f"{plant}_obs_jac")
    C = np.array(lib.function(f"{plant}_obs_rows")(nominal)).T[rows]

    def f(t, x, u, lin):
        H, n = (np.array(v) for v in terms(t, x[:nq], x[nq:], u, nominal))
        a = np.linalg.solve(H, -n).ravel()
        if not lin:
            return np.r_[x[nq:], a], None
        X = np.linalg.solve(H, np.array(jac(t, x[:nq], x[nq:], u, nominal, a)).T)
        return np.r_[x[nq:], a], np.block([[np.zeros((nq, nq)), np.eye(nq)], [-X]])

    def rk4(t, x, u, hs, lin):
        c, w = (0.0, 0.5, 0.5, 1.0), (1.0, 2.0, 2.0, 1.0)
        k, J, F = [], None, np.eye(2 * nq)
        for s in range(4):
            ks, A = f(t + c[s] * hs, x + c[s] * hs * k[-1] if s else x, u, lin)
            k.append(ks)
            if lin:
                J = A if s == 0 else A @ (np.eye(2 * nq) + c[s] * hs * J)
                F = F + hs / 6 * w[s] * J
        return x + hs / 6 * (k[0] + 2 * k[1] + 2 * k[2] + k[3]), F

    x, P, out = np.array(x0, float), np.diag(P0), []
    for i in range(len(y)):
        if i:
            for j in range(m):
                x, Fj = rk4((i - 1) * h + j * h / m, x, u[i - 1], h / m, j == 0)
                if j == 0:
                    F1 = Fj
            F = np.linalg.matrix_power(F1, m)
            P = F @ P @ F.T + np.diag(Q)
        for c, yi, Ri in zip(C, y[i], R):
            v = P @ c
            S = c @ v + Ri
            k = v / S
            x = x + k * (yi - c @ x)
            IK = np.eye(2 * nq) - np.outer(k, c)
            P = IK @ P @ IK.T + Ri * np.outer(k, k)
        out.append(x)
    return np.array(out)


@pytest.mark.parametrize("plant, measured, T", [
    ("flexible_tr", ["q"], 0.5), ("two_mass", ["q_m"], 0.5),
    pytest.param("panda_elastic", ["q"], 0.2, marks=pytest.mark.slow)])
def test_the_compiled_filter_is_the_textbook_ekf(plant, measured, T):
    """Issue 45.2: the compiled observer (its Jacobian chain on the model's structural nonzeros,
    the Cholesky solves on H's envelope, the Joseph update on P's upper triangle) gives the
    estimates of the plain dense EKF (`_textbook_ekf`) to 1e-9, from a start 0.05 off with the
    default start covariance and R = 1e-6 (the filter's arithmetic matters all along its
    transient), beside the controller (feed off: the run itself is today's); on the Panda with
    its three substeps per sample and 28 states."""
    from codegen.plant.config import SENSORS
    from runtime import prepare
    from runtime.simulation.loop_options import nominal_plant
    from runtime.simulation.sensors import ACCEL, P0_DEFAULT
    s = prepare(plant, "exact", True, observer=True)
    grp = s.lib.meta["variants"]["exact_adaptive"]["deployed"]["observer"]["sensors"]
    nq = len(s.lib.meta["coordinates"])
    today = _deployed(plant, T=T, measured=measured, observer={"filter": "ekf"})
    x0 = _wrong_start(today, 0.05)
    r = _deployed(plant, T=T, measured=measured, observer={"filter": "ekf", "x0": x0, "R": 1e-6, "feed": False})
    h = float(r.t[1] - r.t[0])
    start = {g: sum(len(grp[k]) for k in SENSORS[:SENSORS.index(g)]) for g in SENSORS}
    rows = [start[g] + i for g in measured for i in range(len(grp[g]))]
    nominal = nominal_plant(s)
    C = np.array(s.lib.function(f"{s.lib.meta['plant']}_obs_rows")(nominal)).T[rows]
    xs = r.x[:, :2 * nq]
    Q = np.r_[np.full(nq, (ACCEL * h * h / 2) ** 2), np.full(nq, (ACCEL * h) ** 2)]
    ref = _textbook_ekf(s.lib, nominal, x0, np.full(2 * nq, P0_DEFAULT), Q, np.full(len(rows), 1e-6),
                        rows, r.u, xs @ C.T, h, r.substeps or 1)
    got = r.observer["x_hat"]
    assert got.shape == ref.shape
    assert np.abs(ref[0] - xs[0]).max() >= 1e-3 and np.abs(ref[-1] - xs[-1]).max() < 1e-2   # it converges
    assert np.abs(got - ref).max() <= 1e-9, np.abs(got - ref).max()


def _observability(plant, stiffness=None):
    """measured set -> observable?, for every set with a position sensor, at the start of the
    plant's deployed run (the nominal model; ``stiffness``: every spring's k set to it)."""
    import itertools
    from codegen.plant.config import POSITION_SENSORS, SENSORS
    from runtime import prepare
    from runtime.simulation.controller import initial_state
    from runtime.simulation.loop_options import nominal_plant
    from runtime.simulation.sensors import check_observable
    s = prepare(plant, "exact", True, observer=True)
    meta = s.lib.meta
    grp = meta["variants"]["exact_adaptive"]["deployed"]["observer"]["sensors"]
    nominal = nominal_plant(s)
    if stiffness is not None:
        names = s.signature.theta.blocks["plant"].names
        for i, n in enumerate(names):
            if n.startswith("k"):
                nominal[i] = stiffness
    groups = [g for g in SENSORS if grp.get(g)]
    out = {}
    for r in range(1, len(groups) + 1):
        for S in itertools.combinations(groups, r):
            if not set(S) & set(POSITION_SENSORS):
                continue
            mask = np.concatenate([np.ones(len(grp[g])) if g in S else np.zeros(len(grp[g])) for g in SENSORS])
            try:
                check_observable(s.lib, mask, initial_state(s), nominal, S, "test")
                out[S] = True
            except ConfigError:
                out[S] = False
    return out


@pytest.mark.parametrize("plant, stiffness", [
    ("flexible_tr", None), ("two_mass", None), pytest.param("rr_elastic", None, marks=pytest.mark.slow),
    pytest.param("panda_elastic", None, marks=pytest.mark.slow),
    pytest.param("panda_elastic", 15000.0, marks=pytest.mark.slow)])      # an iiwa-stiff arm
def test_a_superset_of_an_observable_sensor_set_is_observable(plant, stiffness):
    """Issue 45.1: adding a sensor never makes the state less observable (the test is blind to
    the sensors' units: a torque-rate row is k times a position row). On the arms, the link
    side with the spring torques and their rates, what a Panda or an iiwa measures, is observable."""
    obs = _observability(plant, stiffness)
    for S, ok in obs.items():
        if ok:
            for T in obs:
                if set(S) < set(T):
                    assert obs[T], (plant, stiffness, S, T)
    assert obs[("q", "q_m")]                             # every position: always observable
    if plant == "panda_elastic":
        assert obs[("q",)] and obs[("q", "tau", "taud")] and obs[("q", "taud")] and obs[("q_m",)]
    if plant == "flexible_tr":
        assert not obs[("q_m",)] and obs[("q",)]        # the carriage is not seen from the motor
