"""Desired paths as data (issue 25): snap-continuous piecewise polynomials from waypoints,
samples or derivatives, their limits verified, their files, and bad input refused."""
from math import factorial

import numpy as np
import pytest

from codegen.plant.config import ConfigError
from runtime.paths.trajectory import STEP9, STEP9_PEAKS, Trajectory
from runtime.paths.limits import parse_limits

# Franka's published limits of joints 1, 2 and 4 (velocity, acceleration, jerk)
LIM = {"velocity": [2.175, 2.175, 2.175], "acceleration": [15.0, 7.5, 12.5],
       "jerk": [7500.0, 3750.0, 6250.0]}
WAY = np.array([[0.0, 0.0, -1.5], [0.8, -0.4, -2.0], [0.2, 0.6, -1.0], [-0.5, 0.1, -1.6]])


def _sides(tr: Trajectory, s: int) -> tuple:
    """Derivatives 0..4 at knot s + 1 from the left (segment s) and from the right (segment s + 1),
    each from its own polynomial (numpy's Polynomial, not the object's evaluator)."""
    T = tr.knots[s + 1] - tr.knots[s]
    left, right = np.zeros((5, tr.coeffs.shape[2])), np.zeros((5, tr.coeffs.shape[2]))
    for j in range(tr.coeffs.shape[2]):
        pl = np.polynomial.Polynomial(tr.coeffs[s, :, j])
        pr = np.polynomial.Polynomial(tr.coeffs[s + 1, :, j])
        for k in range(5):
            left[k, j] = (pl.deriv(k) if k else pl)(T)
            right[k, j] = (pr.deriv(k) if k else pr)(0.0)
    return left, right


def _dense(tr: Trajectory, per_segment: int = 1000):
    t = np.concatenate([np.linspace(a, b, per_segment, endpoint=False)
                        for a, b in zip(tr.knots[:-1], tr.knots[1:])] + [tr.knots[-1:]])
    return t, tr.evaluate(t)


@pytest.mark.parametrize("make", [Trajectory.rest_to_rest, Trajectory.through])
def test_derivatives_0_to_4_are_continuous_at_every_knot_and_the_path_meets_its_waypoints(make):
    tr = make(WAY, LIM)
    scale = np.abs(_dense(tr)[1]).max(axis=0)             # (5, J): each derivative's size
    for s in range(tr.knots.size - 2):
        left, right = _sides(tr, s)
        assert np.all(np.abs(left - right) <= 1e-9 * np.maximum(scale, 1e-12)), (s, left - right)
    waypoint_times = tr.knots if make is Trajectory.rest_to_rest else tr.knots
    np.testing.assert_allclose(tr.evaluate(waypoint_times)[:, 0], WAY, rtol=0, atol=1e-12)
    for end in (tr.knots[0], tr.knots[-1]):             # at rest at both ends
        assert np.all(np.abs(tr.evaluate(end)[1:]) <= 1e-9 * scale[1:])


@pytest.mark.parametrize("make", [Trajectory.rest_to_rest, Trajectory.through])
def test_every_limit_holds_on_a_fine_grid_and_the_binding_one_is_reached(make):
    tr = make(WAY, LIM)
    _, d = _dense(tr)
    peaks = np.abs(d).max(axis=0)
    ratio = np.array([peaks[k] / np.array(LIM[n]) for k, n in ((1, "velocity"), (2, "acceleration"),
                                                                  (3, "jerk"))])
    assert ratio.max() <= 1 + 1e-9
    assert ratio.max() >= 0.99                        # the time scaling is tight
    # the exact extrema agree with the grid's, and bound them
    exact = tr.peaks()
    # (to round-off relative to each peak: the grid's evaluator and numpy's Polynomial take
    # different steps, measured 1e-14 apart)
    assert np.all(exact * (1 + 1e-12) + 1e-12 >= peaks) and np.allclose(exact, peaks, rtol=1e-4)


def test_each_rest_to_rest_segment_is_as_short_as_its_binding_limit_allows():
    tr = Trajectory.rest_to_rest(WAY, LIM)
    lim = parse_limits(LIM, ["a", "b", "c"])
    for s in range(WAY.shape[0] - 1):
        seg = Trajectory(tr.knots[s:s + 2], tr.coeffs[s:s + 1])
        r = [seg.peaks()[k] / lim[n] for k, n in ((1, "velocity"), (2, "acceleration"), (3, "jerk"))]
        assert abs(max(np.max(x) for x in r) - 1) <= 1e-9


def test_the_step_polynomial_and_its_peak_constants():
    p = np.polynomial.Polynomial(STEP9)
    s = np.linspace(0, 1, 200001)
    assert p(0.0) == 0 and abs(p(1.0) - 1) < 1e-14
    for k in range(1, 5):
        assert abs(p.deriv(k)(0.0)) < 1e-12 and abs(p.deriv(k)(1.0)) < 1e-9
        assert np.abs(p.deriv(k)(s)).max() == pytest.approx(STEP9_PEAKS[k], rel=1e-9)


def test_scaling_time_divides_the_kth_derivative_by_s_to_the_k():
    tr = Trajectory.rest_to_rest(WAY, LIM)
    s = 1.7
    sl = tr.scaled(s)
    t = np.linspace(0, tr.duration, 57)
    a, b = tr.evaluate(t), sl.evaluate(s * t)
    for k in range(5):              # to round-off of the derivative's size
        size = np.abs(a[:, k]).max() / s ** k
        np.testing.assert_allclose(b[:, k], a[:, k] / s ** k, rtol=0, atol=1e-12 * size)


def test_a_fit_of_samples_stays_within_its_tolerance_and_a_tighter_one_is_refused():
    rng = np.random.default_rng(1)
    t = np.linspace(0, 4, 400)
    q = np.column_stack([np.sin(1.3 * t), 0.5 * np.cos(0.7 * t)])
    tr = Trajectory.from_samples(t, q, tolerance=1e-4)
    assert tr.deviation <= 1e-4
    assert np.abs(tr.evaluate(t)[:, 0] - q).max() == pytest.approx(tr.deviation)
    for s in range(tr.knots.size - 2):                   # degree 5: continuous up to snap
        left, right = _sides(tr, s)
        assert np.all(np.abs(left - right) <= 1e-9 * (1 + np.abs(left)))
    noisy = q + rng.normal(0, 1e-3, q.shape)
    with pytest.raises(ConfigError, match="fits within the tolerance 1e-05"):
        Trajectory.from_samples(t, noisy, tolerance=1e-5)


def test_derivatives_given_at_knots_are_joined_exactly():
    # a degree-9 polynomial is reproduced to round-off from its derivatives 0 to 4 at the knots
    c = np.array([0.1, -0.2, 0.3, 0.05, -0.01, 0.002, -3e-4, 2e-5, -1e-6, 3e-8])
    p = np.polynomial.Polynomial(c)
    t = np.array([0.0, 0.7, 1.9, 3.0, 4.2])
    D = np.stack([[[(p.deriv(k) if k else p)(x)] for k in range(5)] for x in t])
    tr = Trajectory.hermite(t, D)
    g = np.linspace(0, 4.2, 333)
    for k in range(5):
        np.testing.assert_allclose(tr.evaluate(g)[:, k, 0], (p.deriv(k) if k else p)(g), rtol=1e-9, atol=1e-12)


def test_a_table_file_round_trips_and_a_foreign_file_is_refused(tmp_path):
    tr = Trajectory.through(WAY, LIM, joints=["j1", "j2", "j4"])
    path = tr.save(tmp_path / "pick.npz")
    back = Trajectory.load(path)
    assert back.joints == ["j1", "j2", "j4"] and back.units == ["rad"] * 3
    np.testing.assert_array_equal(back.knots, tr.knots)
    np.testing.assert_array_equal(back.coeffs, tr.coeffs)
    np.savez(tmp_path / "other.npz", knots=tr.knots)
    with pytest.raises(ConfigError, match="not a trajectory file"):
        Trajectory.load(tmp_path / "other.npz")
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(ConfigError, match="cannot read a trajectory"):
        Trajectory.load(tmp_path / "junk.npz")


def test_after_the_end_the_path_holds_its_last_pose_at_rest():
    tr = Trajectory.rest_to_rest(WAY, LIM)
    d = tr.evaluate(tr.duration + 5.0)
    np.testing.assert_array_equal(d[0], tr.evaluate(tr.knots[-1])[0])
    assert np.all(d[1:] == 0)


@pytest.mark.parametrize("waypoints, limits, match", [
    (WAY[:1], LIM, "at least two waypoints"),
    (WAY, {**LIM, "velocity": [2.0, 0.0, 2.0]}, "velocity of joint q2 must be positive"),
    (WAY, {**LIM, "jerk": [1.0, -1.0, 1.0]}, "jerk of joint q2 must be positive"),
    (WAY, {**LIM, "acceleration": [1.0, np.nan, 1.0]}, "acceleration of joint q2 must be positive"),
    (WAY, {k: v for k, v in LIM.items() if k != "acceleration"}, "acceleration missing"),
    (WAY, {**LIM, "velocity": [1.0, 2.0]}, "velocity needs 3 values"),
    (WAY, {**LIM, "position": [(-1, 1), (-1, 1), (-1.8, -1.2)]}, "waypoint 2 puts joint q3 at -2"),
    (np.r_[WAY[:2], WAY[1:2]], LIM, "two consecutive waypoints are equal"),
    (np.where(WAY == 0.8, np.nan, WAY), LIM, "waypoint 2, joint 1 is not finite"),
    (WAY, {**LIM, "speed": 1.0}, "unknown key"),
])
def test_bad_waypoints_and_limits_get_one_clear_line(waypoints, limits, match):
    with pytest.raises(ConfigError, match=match):
        Trajectory.rest_to_rest(waypoints, limits)


def test_bad_samples_get_one_clear_line():
    t = np.linspace(0, 1, 50)
    q = np.sin(t)
    for tt, qq, match in ((t[::-1], q, "strictly increasing"), (np.r_[t[:10], t[9:]], np.r_[q[:10], q[9:]],
                                                                  "strictly increasing"),
                          (t, np.where(t > 0.5, np.nan, q), "NaN"), (t[:5], q[:5], "at least 12 samples")):
        with pytest.raises(ConfigError, match=match):
            Trajectory.from_samples(tt, qq, tolerance=1e-3)
    with pytest.raises(ConfigError, match="tolerance must be positive"):
        Trajectory.from_samples(t, q, tolerance=0.0)
    with pytest.raises(ConfigError, match="3 joints in the waypoints, 2 joint names"):
        Trajectory.rest_to_rest(WAY, LIM, joints=["a", "b"])


def test_a_path_beyond_a_limit_is_refused_naming_joint_derivative_time_and_value():
    tr = Trajectory.rest_to_rest(WAY, LIM)
    slower = {**LIM, "velocity": [2.175, 1.0, 2.175]}
    with pytest.raises(ConfigError, match=r"joint q2 velocity -?[\d.]+ rad/s at t = [\d.]+ s exceeds its limit 1"):
        tr.check(slower)
    with pytest.raises(ConfigError, match=r"joint q3 position -2 rad at t = [\d.]+ s is outside its range"):
        tr.check({"position": [(-1, 1), (-1, 1), (-1.9, 0)]})


def test_the_panda_files_carry_frankas_published_limits_and_a_path_is_made_within_them():
    import runtime
    lim = runtime.limits("panda_elastic")
    assert lim["joints"] == [f"panda_joint{i}" for i in range(1, 8)]
    assert lim["velocity"] == [2.175] * 4 + [2.61] * 3
    assert lim["acceleration"] == [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
    assert lim["jerk"] == [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]
    assert lim["position"][3] == (-3.0718, -0.0698) and lim["position"][5] == (-0.0175, 3.7525)
    assert runtime.limits("panda")["jerk"] == lim["jerk"]
    assert runtime.limits("ur5_elastic")["velocity"] == [3.141593] * 6
    pose = np.array([0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0])
    W = np.array([pose, pose + [0.5, 0.3, 0, -0.4, 0, 0.3, 0.8], pose + [-0.4, 0.1, 0.2, 0.2, 0.5, -0.2, 0]])
    tr = runtime.Trajectory.through(W, lim)
    assert tr.joints == lim["joints"]
    assert np.nanmax(tr.check(lim)) == pytest.approx(1.0, abs=1e-9)
    with pytest.raises(ConfigError, match="panda_joint4 at 0.5, outside its range"):
        runtime.Trajectory.rest_to_rest(np.r_[W, [pose + [0, 0, 0, 2.0, 0, 0, 0]]], lim)


def test_an_expression_path_beyond_a_plant_files_velocity_limit_is_refused_before_the_run(cfg_dir):
    import runtime
    text = (cfg_dir / "flexible_tr.toml").read_text()
    (cfg_dir / "flexible_tr.toml").write_text(text + "\n[limits]\nvelocity = { q_s = 0.05 }\n")
    with pytest.raises(ConfigError, match=r"'q_s' exceeds its velocity limit 0.05 at t = [\d.]+ s"):
        runtime.simulate("flexible_tr", "exact", False, T=1.0, config_dir=cfg_dir)
    (cfg_dir / "flexible_tr.toml").write_text(text + "\n[limits]\nvelocity = { q_s = 0.0 }\n")
    with pytest.raises(ConfigError, match=r"\[limits\] velocity q_s"):
        runtime.simulate("flexible_tr", "exact", False, T=1.0, config_dir=cfg_dir)
    (cfg_dir / "flexible_tr.toml").write_text(text + "\n[limits]\nspeed = { q_s = 1.0 }\n")
    with pytest.raises(ConfigError, match="speed"):
        runtime.simulate("flexible_tr", "exact", False, T=1.0, config_dir=cfg_dir)


def test_the_trajectory_command_makes_checks_saves_and_plots_a_path(tmp_path):
    import subprocess
    import sys
    joints = [f"panda_joint{i}" for i in range(1, 8)]
    csv = tmp_path / "pick.csv"
    csv.write_text(",".join(joints) + "\n0,0,0,-1.5,0,1.5,0\n0.5,0.3,0,-1.9,0,1.8,0.8\n0,0,0,-1.5,0,1.5,0\n")

    def cli(*args):
        return subprocess.run([sys.executable, "-m", "actcrc", "trajectory", "panda_elastic", str(csv), *args],
                              capture_output=True, text=True)
    r = cli("--out", str(tmp_path / "pick.npz"), "--plot", str(tmp_path / "pick.png"))
    assert r.returncode == 0, r.stderr
    assert "velocity: largest 100.0 % of its limit" in r.stdout
    tr = Trajectory.load(tmp_path / "pick.npz")
    assert tr.joints == joints and (tmp_path / "pick.png").stat().st_size > 10_000
    np.testing.assert_allclose(tr.evaluate(tr.knots)[:, 0], np.loadtxt(csv, delimiter=",", skiprows=1), atol=1e-12)
    csv.write_text("a,b\n0,1\n")
    r = cli()
    assert r.returncode != 0 and "the header must name the columns" in r.stderr and "Traceback" not in r.stderr
    csv.write_text(",".join(joints) + "\n0,0,0,-1.5,0,1.5,0\n0,0,0,x,0,1.5,0\n")
    r = cli()
    assert r.returncode != 0 and "not a CSV of numbers" in r.stderr and "Traceback" not in r.stderr


PANDA_W = np.array([[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]]) + np.linspace(0, 1, 5)[:, None] * np.array(
    [[1.0, 0.5, 0.8, 0.6, 1.2, 0.9, -1.0]])
PANDA_W[2, 2] -= 0.3                   # joint 3 turns at the middle waypoint


@pytest.mark.parametrize("W", [PANDA_W, np.array([[0.0, -0.3, 0.0, -1.5, 0.0, 1.5, 0.0], [0.8, 0.3, 0, -1.5, 0, 1.5, 0],
                                                  [-0.8, -0.3, 0, -1.5, 0, 1.5, 0], [0.8, 0.3, 0, -1.5, 0, 1.5, 0],
                                                  [0.0, -0.3, 0.0, -1.5, 0.0, 1.5, 0.0]])])
def test_through_has_a_time_per_segment_stays_near_its_waypoints_and_is_never_slower_than_stopping(W):
    """Issue 45.5 on the Panda within Franka's limits: between two waypoints each joint stays
    within their range plus 5 % of their distance (exact extrema), the path is no longer than
    rest_to_rest's (a path along which the joints keep their direction is shorter: measured
    1.694 s against 1.983 s), a limit binds, and the joint swinging between +-0.8 never passes
    0.8 (the global spline it replaced swung joint 1 to -2.58 rad, and took 12.4 s against 5.9)."""
    import runtime
    from runtime.paths.through import _segment_extrema
    lim = runtime.limits("panda_elastic")
    tr, rest = Trajectory.through(W, lim), Trajectory.rest_to_rest(W, lim)
    assert tr.duration <= rest.duration + 1e-12
    np.testing.assert_allclose(tr.evaluate(tr.knots)[:, 0], W, rtol=0, atol=1e-12)
    for s in range(W.shape[0] - 1):
        lo, hi = _segment_extrema(tr.coeffs[s], tr.knots[s + 1] - tr.knots[s], 0)
        a, b = np.minimum(W[s], W[s + 1]), np.maximum(W[s], W[s + 1])
        assert np.all(lo >= a - 0.05 * (b - a) - 1e-12) and np.all(hi <= b + 0.05 * (b - a) + 1e-12), s
    assert np.nanmax(tr.check(lim)) == pytest.approx(1.0, abs=1e-3)
    if W is PANDA_W:
        assert tr.duration < 0.9 * rest.duration
    else:
        assert tr.peaks()[0][0] <= 0.8 + 1e-12
