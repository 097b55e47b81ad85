"""The desired path as data read at run time (issue 25, point 3): a library built with
``reference="table"`` runs any path given as a table without rebuilding, in every mode, the
same run as the path compiled in; its C evaluator equals numpy's; a run with a reference
starts at the path's first pose at rest and holds its last pose after the end."""
import ctypes
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import runtime
from codegen.derive.reference import CAP
from codegen.plant.config import ConfigError
from runtime.compiled.library import get_library
from runtime.results.reader import load_run
from runtime.paths.trajectory import Trajectory

ROOT = Path(__file__).resolve().parent.parent
POLY = str(ROOT / "tests" / "data" / "poly_tr.toml")     # flexible_tr with a polynomial path
RR = "rr_elastic"


def _poly_table() -> Trajectory:
    """poly_tr's desired path (a = 1) as a one-segment table on [0, 3] s."""
    c = np.zeros((1, 10, 2))
    c[0, 0, 0], c[0, 3, 0], c[0, 5, 0] = 0.3, 0.05, -0.01
    c[0, 2, 1], c[0, 4, 1], c[0, 9, 1] = 0.2, -0.03, 0.0004
    return Trajectory([0.0, 3.0], c, ["q_s", "q_e"])


def _rel(a, b):
    return np.abs(a - b).max() / np.abs(a).max()


CASES = [("sampled", "exact"), ("sampled", "approximated"), ("continuous", "exact"),
         ("variable", "exact"), ("deployed", "exact"), ("deployed", "approximated")]


@pytest.mark.slow                   # builds the table library, every mode
@pytest.mark.parametrize("mode, algorithm", CASES)
def test_the_same_polynomial_as_an_expression_and_as_a_table_gives_the_same_run(mode, algorithm):
    kw = dict(T=2.0, h=1e-3, mode=mode)
    a = runtime.simulate(POLY, algorithm, True, **kw)
    b = runtime.simulate(POLY, algorithm, True, reference=_poly_table(), q0=a.x[0][:3], **kw)
    assert a.x.shape == b.x.shape
    assert _rel(a.x, b.x) <= 1e-12 and _rel(a.u, b.u) <= 1e-12
    np.testing.assert_allclose(b.q_d, a.q_d, rtol=0, atol=1e-13)


def test_the_variable_step_approximated_run_differs_less_than_its_own_round_off_response():
    """The two-point differences divide round-off by the stage's time step: the same run
    from a motor position 1e-15 rad off moves more (measured 1.3e-10) than the table run
    does (measured 2.9e-11, 2.3e-12 relative)."""
    kw = dict(T=2.0, h=1e-3, mode="variable")
    a = runtime.simulate(POLY, "approximated", True, **kw)
    b = runtime.simulate(POLY, "approximated", True, reference=_poly_table(), q0=a.x[0][:3], **kw)
    q0 = a.x[0][:3].copy()
    q0[2] += 1e-15
    c = runtime.simulate(POLY, "approximated", True, q0=q0, **kw)
    assert np.abs(a.x - b.x).max() < np.abs(a.x - c.x).max()
    assert _rel(a.x, b.x) <= 1e-11


def _waypoint_path(seed=0, points=5):
    rng = np.random.default_rng(seed)
    W = np.cumsum(rng.uniform(-0.3, 0.3, (points, 2)), axis=0)
    return Trajectory.through(W, {"velocity": [1.0, 1.0], "acceleration": [4.0, 4.0], "jerk": [40.0, 40.0]},
                              joints=["q_s", "q_e"])


def test_the_compiled_and_the_c_evaluators_equal_numpy():
    tr = _waypoint_path()
    lib, _ = get_library(POLY, reference="table")
    tab = tr.table()
    t = np.concatenate([np.linspace(-0.5, tr.knots[-1] + 0.5, 3001), tr.knots])
    want = tr.evaluate(t)                                        # (n, 5, J)
    scale = np.abs(want).max(axis=(0, 2))                         # per derivative
    des = lib.mapped("desired", t.size)(t.reshape(1, -1), [0.0] * 7, tab)
    for k in range(3):
        assert np.abs(np.array(des[k]).T - want[:, k]).max() <= 1e-15 * scale[k]
    so = ctypes.CDLL(str(lib.dir / lib.meta["library"]))
    ev = so.poly_tr_exact_adaptive_reference
    ev.restype, ev.argtypes = ctypes.c_int, [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
    tab_c = np.ascontiguousarray(tab)
    out = np.zeros(10)
    for n, tt in enumerate(t):
        assert ev(tab_c.ctypes.data, tt, out.ctypes.data) == 0
        got = out.reshape(5, 2)
        assert np.all(np.abs(got - want[n]) <= 1e-15 * scale[:, None]), (tt, got - want[n])


def _listing(folder: Path) -> dict:
    return {str(p): p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()}


def test_a_new_path_on_a_built_library_builds_nothing_and_is_followed():
    runtime.simulate(POLY, "exact", True, T=0.5, h=1e-3, reference=_waypoint_path(0))
    gen = ROOT / "generated"
    before = _listing(gen)
    tr = _waypoint_path(1)
    r = runtime.simulate(POLY, "exact", True, T=round(tr.duration, 3), h=1e-3, reference=tr)
    assert _listing(gen) == before                      # no library written, none touched
    np.testing.assert_allclose(r.q_d, tr.evaluate(r.t)[:, 0], rtol=0, atol=1e-13)
    assert np.abs(r.x[-1, :2] - r.q_d[-1]).max() < 2e-3    # and tracked


@pytest.mark.slow                   # builds the rr_elastic plants' table libraries
def test_a_run_with_a_reference_starts_at_the_paths_first_pose_at_rest_with_the_springs_holding_the_links():
    W = np.array([[0.3, -0.4], [0.9, 0.2], [0.1, 0.5]])
    tr = Trajectory.rest_to_rest(W, {"velocity": [1.5, 1.5], "acceleration": [6.0, 6.0], "jerk": [60.0, 60.0]})
    r = runtime.simulate(RR, "exact", False, T=0.2, h=1e-3, reference=tr)
    meta = r.meta
    coords = meta["coordinates"]
    q0 = r.x[0, :len(coords)]
    np.testing.assert_allclose([q0[coords.index(c)] for c in meta["links"]], W[0], rtol=0, atol=1e-15)
    assert np.all(r.x[0, len(coords):2 * len(coords)] == 0.0)
    lib, _ = get_library(RR)
    _, _, g, K = (np.array(a) for a in lib.function("model")(q0, np.zeros(len(coords)), [r.params[p] for p in meta["parameters"]]))
    rows = [coords.index(c) for c in meta["links"]]
    assert np.abs((K @ q0 + g.ravel())[rows]).max() <= 1e-10 * np.abs(g).max()     # springs hold gravity
    assert np.abs(q0[[coords.index(m) for _, m in meta["transmissions"]]] - W[0]).max() > 1e-4   # not at the links
    # at rest on the path with the springs pre-loaded the (exact-parameter) controller follows it:
    # measured 3.2e-5 rad over 0.2 s, against 6.6e-3 from the motors at the links
    e = np.abs(r.x[:, rows] - tr.evaluate(r.t)[:, 0]).max()
    unloaded = runtime.simulate(RR, "exact", False, T=0.2, h=1e-3, reference=tr, q0=list(W[0]) * 2)
    e_unloaded = np.abs(unloaded.x[:, rows] - tr.evaluate(r.t)[:, 0]).max()
    assert e < 1e-4 and e_unloaded > 50 * e, (e, e_unloaded)


def test_after_the_path_ends_the_run_holds_its_last_pose_at_rest():
    tr = _waypoint_path(2, points=3)
    T = round(tr.duration + 1.0, 3)
    r = runtime.simulate(POLY, "exact", True, T=T, h=1e-3, reference=tr)
    after = r.t > tr.knots[-1]
    np.testing.assert_allclose(r.q_d[after], np.tile(tr.evaluate(tr.knots[-1])[0], (after.sum(), 1)),
                               rtol=0, atol=0)
    assert np.all(r.qd_d[after] == 0.0)


@pytest.mark.parametrize("reference, kw, match", [
    (Trajectory([0.0, 1.0], np.zeros((1, 10, 3))), {}, "3 joints"),
    (Trajectory([0.0, 1.0], np.zeros((1, 10, 2)), ["a", "b"]), {}, "not the plant's links"),
    (Trajectory(np.arange(CAP + 2.0), np.zeros((CAP + 1, 10, 2))), {}, f"more than the {CAP}"),
    (Trajectory([0.0, 1.0], np.zeros((1, 12, 2)) + 1e-3), {}, "degree 11"),
    (_poly_table(), {"trajectory": {"a": 2.0}}, "expression path"),
    (42, {}, "runtime.Trajectory, its to_dict"),
    ("no/such/file.npz", {}, "no trajectory file"),
])
def test_a_reference_the_plant_cannot_take_gets_one_clear_line(reference, kw, match):
    with pytest.raises(ConfigError, match=match):
        runtime.simulate(POLY, "exact", True, T=0.1, reference=reference, **kw)


def test_a_reference_beyond_the_plant_files_limits_is_refused_before_the_run(tmp_path):
    text = Path(POLY).read_text() + "\n[limits]\nvelocity = { q_s = 0.2, q_e = 5.0 }\n"
    (tmp_path / "poly_lim.toml").write_text(text)
    with pytest.raises(ConfigError, match=r"joint q_s velocity .* exceeds its limit 0.2"):
        runtime.simulate(str(tmp_path / "poly_lim.toml"), "exact", True, T=0.1, reference=_waypoint_path())


@pytest.mark.slow                   # builds the rr_elastic plants' table libraries
def test_simulate_takes_waypoints_on_the_command_line(tmp_path):
    rr = tmp_path / "rr_lim.toml"
    rr.write_text((ROOT / "configs" / "plants" / "rr_elastic.toml").read_text() + """
[limits]
velocity = { q_e1 = 1.5, q_e2 = 1.5 }
acceleration = { q_e1 = 6.0, q_e2 = 6.0 }
jerk = { q_e1 = 60.0, q_e2 = 60.0 }
""")
    (tmp_path / "w.csv").write_text("q_e1,q_e2\n0.3,-0.4\n0.9,0.2\n0.1,0.5\n")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    p = subprocess.run([str(ROOT / ".venv" / "bin" / "python"), "-m", "actcrc", "simulate", str(rr),
                        "--algorithm", "exact", "--waypoints", str(tmp_path / "w.csv"), "--method", "rest",
                        "--no-plot", "--out", str(tmp_path / "out")], cwd=ROOT, env=env,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    files = sorted(f.name for f in (tmp_path / "out").iterdir())
    assert "rr_lim_exact_adaptive_sampled.npz" in files, files
    r = load_run(tmp_path / "out" / "rr_lim_exact_adaptive_sampled.npz")
    tr = Trajectory.rest_to_rest(np.array([[0.3, -0.4], [0.9, 0.2], [0.1, 0.5]]), runtime.limits(str(rr)))
    assert abs(r.T - (tr.duration + 1.0)) < 1e-3 + 1e-9       # the path and a second at rest
    np.testing.assert_allclose(r.q_d, tr.evaluate(r.t)[:, 0], rtol=0, atol=1e-12)


RR_LIMITS = """
[limits]
velocity = { q_e1 = 1.5, q_e2 = 1.5 }
acceleration = { q_e1 = 6.0, q_e2 = 6.0 }
jerk = { q_e1 = 60.0, q_e2 = 60.0 }
"""


def _rr_with(tmp_path, trajectory: str) -> Path:
    text = (ROOT / "configs" / "plants" / "rr_elastic.toml").read_text()
    text = text.replace("[trajectory]\n", "[trajectory]\n" + trajectory + "\n", 1)
    f = tmp_path / "rr_wp.toml"
    f.write_text(text + RR_LIMITS)
    return f


@pytest.mark.slow                   # builds the rr_elastic plants' table libraries
@pytest.mark.parametrize("form", ["inline", "file"])
def test_waypoints_in_the_plant_file_make_its_runs_follow_them(tmp_path, form):
    W = [[0.3, -0.4], [0.9, 0.2], [0.1, 0.5]]
    if form == "file":
        (tmp_path / "pick.csv").write_text("q_e1,q_e2\n" + "".join(f"{a},{b}\n" for a, b in W))
        f = _rr_with(tmp_path, 'waypoints = "pick.csv"\nmethod = "rest"')
    else:
        f = _rr_with(tmp_path, f'waypoints = {W}\nmethod = "rest"')
    r = runtime.simulate(str(f), "exact", True, T=1.0, h=1e-3)
    tr = Trajectory.rest_to_rest(np.array(W), runtime.limits(str(f)))
    np.testing.assert_allclose(r.q_d, tr.evaluate(r.t)[:, 0], rtol=0, atol=1e-12)
    assert "-table-" in Path(r.lib_dir).name and r.meta["reference"]["kind"] == "table"


@pytest.mark.slow                   # the two-link URDF arm's libraries of a plant without an expression path
@pytest.mark.parametrize("form", ["inline", "file"])
def test_waypoints_alone_make_a_plant_and_a_missing_jerk_limit_is_a_printed_rule(tmp_path, form, capsys):
    """Issue 45.6: a URDF plant file with [trajectory] waypoints and no [model.trajectory], its
    [limits] velocity and acceleration only (KUKA publishes no jerk limit): its runs follow the
    waypoints, its compiled expression path holds the first waypoint, and the path generator
    says in one printed line that velocity and acceleration alone limit it, with its peak jerk."""
    W = [[0.3, 1.0], [0.9, 0.4], [0.1, 1.3]]
    text = (ROOT / "tests" / "data" / "rr_elastic_urdf.toml").read_text()
    cut = text.index("[model.trajectory]")
    text = text[:cut] + text[text.index("[gains.fixed]"):]
    if form == "file":
        (tmp_path / "pick.csv").write_text("q_e1,q_e2\n" + "".join(f"{a},{b}\n" for a, b in W))
        way = 'waypoints = "pick.csv"'
    else:
        way = f"waypoints = {W}"
    (tmp_path / "rr_elastic.urdf").write_text((ROOT / "tests" / "data" / "rr_elastic.urdf").read_text())
    f = tmp_path / "rr_waypoints_only.toml"
    f.write_text(text + f"\n[trajectory]\n{way}\nmethod = \"rest\"\n\n[limits]\n"
                 "velocity = { q_e1 = 1.5, q_e2 = 1.5 }\nacceleration = { q_e1 = 6.0, q_e2 = 6.0 }\n")
    from codegen.plant import config
    assert config.load(str(f)).model["trajectory"]["desired"] == {"q_e1": "0.3", "q_e2": "1.0"}
    r = runtime.simulate(str(f), "exact", True, T=1.0)
    tr = Trajectory.rest_to_rest(np.array(W), runtime.limits(str(f)))
    np.testing.assert_allclose(r.q_d, tr.evaluate(r.t)[:, 0], rtol=0, atol=1e-12)
    err = capsys.readouterr().err
    assert "[limits] gives no jerk limit: the path is limited by its velocity and acceleration alone" in err
    assert "its peak jerk per link: q_e1 " in err
    ratio = tr.check(runtime.limits(str(f)))
    assert abs(np.nanmax(ratio[:2]) - 1.0) < 1e-9 and np.isnan(ratio[2]).all()     # acceleration binds


@pytest.mark.slow                   # a library of its own for the Panda (its compiled path holds the first waypoint)
def test_waypoints_alone_drive_a_seven_axis_arm_without_a_jerk_limit(tmp_path, capsys):
    """Issue 45.6 on a 7-axis arm: the elastic Panda's plant file without [model.trajectory],
    its [trajectory] four waypoints (a pick-and-place inside Franka's limits) and its [limits]
    Franka's velocity and acceleration without the jerk limit: its run follows the waypoints'
    rest-to-rest path, and the rule for the missing jerk limit is printed."""
    text = (ROOT / "configs" / "plants" / "panda_elastic.toml").read_text()
    text = text[:text.index("[model.trajectory]")] + text[text.index("# kappa: 10 s^-1"):]
    text = "\n".join(line for line in text.split("\n") if not line.startswith("jerk = "))
    W = [[0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0], [0.4, 0.3, -0.2, -1.9, 0.2, 1.9, 0.5],
         [-0.3, 0.1, 0.2, -1.2, -0.2, 1.3, -0.4], [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0]]
    f = tmp_path / "panda_waypoints.toml"
    f.write_text(text + f"\n[trajectory]\nwaypoints = {W}\nmethod = \"rest\"\n")
    r = runtime.simulate(str(f), "exact", True, T=2.0)
    tr = Trajectory.rest_to_rest(np.array(W), runtime.limits(str(f)))
    np.testing.assert_allclose(r.q_d, tr.evaluate(r.t)[:, 0], rtol=0, atol=1e-12)
    assert r.q_d.shape[1] == 7 and np.abs(r.q_d - r.q_d[0]).max() > 0.3       # it moves through them
    err = capsys.readouterr().err
    assert "[limits] gives no jerk limit: the path is limited by its velocity and acceleration alone" in err
    assert "its peak jerk per link: panda_joint1 " in err


@pytest.mark.parametrize("trajectory, match", [
    ('waypoints = [[0.3, -0.4]]', "at least 2 rows of 2 numbers"),
    ('waypoints = [[0.3, -0.4], [0.1]]', "at least 2 rows of 2 numbers"),
    ('waypoints = "missing.csv"', "no file"),
    ('waypoints = [[0.3, -0.4], [0.9, 0.2]]\nmethod = "spline"', "method: one of"),
    ('waypoints = [[0.3, -0.4], [0.9, "x"]]', "expected a number"),
])
def test_bad_waypoints_in_a_plant_file_get_one_clear_line(tmp_path, trajectory, match):
    f = _rr_with(tmp_path, trajectory)
    with pytest.raises(ConfigError, match=match):
        runtime.simulate(str(f), "exact", True, T=0.1)


def test_a_reference_the_plant_cannot_take_is_refused_before_any_library_is_built(tmp_path, monkeypatch):
    import codegen.emit.build as build

    def no_build(*a, **k):
        raise AssertionError("a library was built for a refused reference")
    monkeypatch.setattr(build, "build_config", no_build)
    text = Path(POLY).read_text().replace("m_e2*l**2/12", "m_e2*l**2/12.5")     # a model never built
    (tmp_path / "fresh.toml").write_text(text)
    with pytest.raises(ConfigError, match="3 joints"):
        runtime.simulate(str(tmp_path / "fresh.toml"), "exact", True, T=0.1,
                         reference=Trajectory([0.0, 1.0], np.zeros((1, 10, 3))))


def test_an_expression_path_sampled_into_a_table_is_the_same_path_and_the_same_run():
    """flexible_tr's circle (sin, cos through its inverse kinematics) as 40 Hermite segments
    over 4 s: the path on the run's grid to 1e-12 (measured 4.4e-16), and the adaptive run
    the expression's to 1e-10 relative (measured 7.8e-14)."""
    from runtime.simulation.expression import sample_expression
    tr = sample_expression("flexible_tr", 4.0, 40)
    assert tr.joints == ["q_s", "q_e"] and tr.units == ["m", "rad"]
    a = runtime.simulate("flexible_tr", "exact", True, T=4.0, h=1e-3)
    b = runtime.simulate("flexible_tr", "exact", True, T=4.0, h=1e-3, reference=tr, q0=a.x[0][:3])
    assert np.abs(a.q_d - b.q_d).max() < 1e-12
    assert np.abs(a.x - b.x).max() / np.abs(a.x).max() < 1e-10
    with pytest.raises(ConfigError, match="segments must be a whole number from 1 to 64"):
        sample_expression("flexible_tr", 4.0, 65)
