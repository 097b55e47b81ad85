"""Bad input gets the project's own error naming the problem; faults stop runs cleanly."""
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import runtime
from conftest import edit
from codegen.plant import config
from codegen.errors import ConfigError, ModelError, SimulationError
from codegen.emit.fingerprint import is_valid, library_dir

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("old, new, message", [
    ("m_e1 = 2.0", "m_e = 2.0", "unknown key 'm_e'"),
    ("m_e1 = 2.0", "m_e1 = -2.0", "m_e1: must be positive"),
    ("m_e1 = 2.0", "m_e1 = nan", "m_e1: must be finite"),
    ("m_e1 = 2.0", 'm_e1 = "two"', "m_e1: expected a number"),
    ("h = 1e-3", "h = 0.0", "h: must be positive"),
    ("[simulation]", "[simulaton]", "did you mean 'simulation'"),
    ("x_M = 0.0", "", "[trajectory]: missing value for 'x_M'"),
])
def test_config_errors_name_file_key_and_reason(cfg_dir, old, new, message):
    edit(cfg_dir, "flexible_tr", old, new)
    with pytest.raises(ConfigError) as exc:
        config.load("flexible_tr", cfg_dir)
    assert message in str(exc.value) and "flexible_tr.toml" in str(exc.value)


def test_api_argument_errors():
    with pytest.raises(ConfigError, match="Lambda: expected 2 values, got 3"):
        runtime.simulate("flexible_tr", "exact", False, gains={"Lambda": [8, 8, 8]}, T=1.0)
    with pytest.raises(ConfigError, match="must be positive"):
        runtime.simulate("flexible_tr", "exact", False, gains={"kappa": [250, -1, 250]}, T=1.0)
    with pytest.raises(ConfigError, match="unknown key 'mass'"):
        runtime.simulate("flexible_tr", "exact", False, params={"mass": 1.0}, T=1.0)
    with pytest.raises(ConfigError, match="not a whole number of steps"):
        runtime.simulate("flexible_tr", "exact", False, T=1.00005, h=1e-3)
    with pytest.raises(ConfigError, match="approximated algorithm is defined on samples"):
        runtime.simulate("flexible_tr", "approximated", False, T=1.0, mode="continuous")
    with pytest.raises(ConfigError, match="unknown input"):
        runtime.simulate("flexible_tr", "exact", False, T=1.0, saturation={"u_x": 1.0})
    with pytest.raises(ConfigError, match="rigid_tr is rigid .no elastic transmission.: it has only the exact"):
        runtime.simulate("rigid_tr", "approximated", False, T=1.0)


@pytest.mark.parametrize("old, new, message", [
    ('inputs = { u_s = "q_s", u_e = "q_m" }', 'inputs = { u_s = "q_s", u_e = "q_m", u_x = "q_e" }',
     "elastic link 'q_e' is also driven directly"),
    ('mass = "m_e1"', 'mass = "m_e1*w"', "undeclared symbol(s) ['w']"),
    ('inputs = { u_s = "q_s", u_e = "q_m" }', 'inputs = { u_s = "q_s", u_e = "q_m", u_x = "q_s" }',
     "two inputs drive the same coordinate"),
    ('inertia = "J"', 'inertia = "-J"', "not positive definite"),
])
def test_plant_description_errors(cfg_dir, old, new, message):
    edit(cfg_dir, "flexible_tr", old, new)
    with pytest.raises(ModelError) as exc:
        from codegen.derive.dynamics import derive_plant
        from codegen.energy.lagrange import check_positive_definite
        cfg = config.load("flexible_tr", cfg_dir)
        _, dyn, _ = derive_plant(cfg)
        check_positive_definite(dyn, cfg.parameters)
    assert message in str(exc.value)


def test_cli_bad_config_is_one_line_exit_2(cfg_dir):
    edit(cfg_dir, "flexible_tr", "m_e1 = 2.0", "m_e1 = 0.0")
    p = subprocess.run([sys.executable, "-m", "actcrc", "--config-dir", str(cfg_dir),
                        "simulate", "--T", "1"], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr and "m_e1: must be positive" in p.stderr


def test_bound_violation_stops_with_time_signal_and_partial_run():
    with pytest.raises(SimulationError) as exc:
        runtime.simulate("flexible_tr", "exact", False, T=10.0, bound=1.0)
    err = exc.value
    import re
    m = re.search(r": (\w+) exceeded the bound 1 at t = ([0-9.e-]+) s", str(err))
    assert m, str(err)
    r = err.result
    assert m.group(1) in r.state_names
    assert 0 < len(r.t) < 10001 and np.all(np.abs(r.x) <= 1.0)
    assert float(m.group(2)) == pytest.approx(len(r.t) * 1e-3)
    # the same run without the bound does exceed it right there
    free = runtime.simulate("flexible_tr", "exact", False, T=10.0)
    assert abs(free[m.group(1)][len(r.t)]) > 1.0


def test_diverging_run_is_reported_not_returned():
    """Lambda = 8 with the adaptive Gamma overflows at 1 ms (docs/conventions.md)."""
    with pytest.raises(SimulationError, match="at t = ") as exc:
        runtime.simulate("flexible_tr", "exact", True, T=20.0,
                         gains={"Lambda": [8.0, 8.0], "Gamma": [1e5, 1e5, 1e5]})
    assert np.all(np.isfinite(exc.value.result.x))


@pytest.mark.slow                   # an interrupted and a full cold build
def test_interrupted_generation_leaves_nothing_that_loads(tmp_path):
    out = tmp_path / "gen"
    code = f"from codegen.emit.build import build; build('flexible_tr', out_dir='{out}')"
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT)
    deadline = time.time() + 60
    while time.time() < deadline and not list(out.glob(".tmp-*/*.c")):
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    cfg = config.load("flexible_tr")
    dest, fp = library_dir(cfg, out)
    assert not is_valid(dest, fp) and not dest.exists()
    # the next use rebuilds it
    from codegen.emit.build import build
    assert is_valid(build("flexible_tr", out_dir=out), fp)


@pytest.mark.slow                   # cold builds in two processes
def test_two_generations_at_once_do_not_corrupt_each_other(tmp_path):
    out = tmp_path / "gen"
    code = f"from codegen.emit.build import build; print(build('two_mass', out_dir='{out}'))"
    procs = [subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE,
                              text=True) for _ in range(2)]
    outs = [p.communicate()[0].strip() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert outs[0] == outs[1]
    cfg = config.load("two_mass")
    dest, fp = library_dir(cfg, out)
    assert is_valid(dest, fp) and not list(out.glob(".tmp-*"))
    assert math.isfinite(runtime.simulate("two_mass", "exact", False, T=1.0).x[-1, 0])


def test_unreachable_circle_is_refused_saying_when():
    with pytest.raises(ConfigError) as exc:
        runtime.simulate("flexible_tr", "exact", False, T=5.0, trajectory={"x_M": 0.5})
    msg = str(exc.value)
    assert "not defined at t = 0 s" in msg and "inverse kinematics" in msg
    with pytest.raises(ConfigError, match=r"not defined at t = 2\.\d+ s"):
        # x_d = 0.45 + 0.35 cos(t) exceeds l = 0.75 once cos(t) < 6/7 ... and back: first at t > 0
        runtime.simulate("flexible_tr", "exact", False, T=5.0,
                         trajectory={"x_M": -0.45, "omega": 1.0})


def test_parameters_making_H_indefinite_are_refused(cfg_dir, tmp_path, monkeypatch):
    """Positivity of each value is not enough where a parameter is declared signed."""
    monkeypatch.setenv("ACTCRC_GENERATED_DIR", str(tmp_path / "gen"))
    edit(cfg_dir, "flexible_tr", 'signed = ["g0"]', 'signed = ["g0", "J"]')
    with pytest.raises(ConfigError, match="plant_params: the inertia matrix H .* not positive definite"):
        runtime.simulate("flexible_tr", "exact", False, T=1.0, params={"J": -5.0},
                         plant_params={"J": -5.0}, config_dir=cfg_dir)


def test_expressions_are_never_evaluated_as_python(cfg_dir, tmp_path):
    marker = tmp_path / "pwned"
    edit(cfg_dir, "flexible_tr", 'mass = "m_e1"', f'mass = "__import__(\\"os\\").system(\\"touch {marker}\\")"')
    from codegen.derive.dynamics import derive_plant
    with pytest.raises(ModelError, match="only numbers"):
        derive_plant(config.load("flexible_tr", cfg_dir))
    assert not marker.exists()


# -- cheap checks run before a build ----------------------------------------------------------
@pytest.mark.parametrize("kw, message", [
    (dict(estimate=["m_e3"]), "estimate: 'm_e3' is not a parameter"),
    (dict(saturation={"u_x": 1.0}), "saturation: unknown input"),
    (dict(params={"m_e9": 1.0}), "unknown key 'm_e9'"),
    (dict(gains={"Lambda": [1.0, 2.0, 3.0]}), "Lambda: expected 2 values, got 3"),
    (dict(mode="continuous", algorithm="approximated"), "continuous mode evaluates the exact"),
    (dict(p_hat0=[1.0, 2.0, 3.0], adaptive=False), "p_hat0 is given, but the run is not adaptive"),
    (dict(projection={"m9": (0, 1)}), "projection: unknown estimate"),
])
def test_mistakes_that_need_no_library_are_refused_before_a_build(tmp_path, monkeypatch, kw, message):
    gen = tmp_path / "gen"
    monkeypatch.setenv("ACTCRC_GENERATED_DIR", str(gen))          # nothing built there yet
    kw = {"algorithm": "exact", "adaptive": True, **kw}
    t0 = time.perf_counter()
    with pytest.raises(runtime.ConfigError, match=message):
        runtime.simulate("flexible_tr", kw.pop("algorithm"), kw.pop("adaptive"), T=1.0, **kw)
    assert not gen.exists() or not any(gen.iterdir())                # no build was started
    assert time.perf_counter() - t0 < 5.0


def test_a_rigid_plant_refuses_the_approximated_algorithm_before_a_build(tmp_path, monkeypatch):
    monkeypatch.setenv("ACTCRC_GENERATED_DIR", str(tmp_path / "gen"))
    with pytest.raises(runtime.ConfigError, match="rigid"):
        runtime.simulate("rigid_tr", "approximated", False, T=1.0)
    assert not (tmp_path / "gen").exists()


# -- a step beyond the loop's stability is said before the run --------------------------------
@pytest.mark.slow                   # builds rr_elastic
def test_a_step_that_makes_the_loop_diverge_is_warned_with_the_largest_safe_step():
    import warnings
    with pytest.warns(runtime.StepSizeWarning, match=r"largest safe step is about (0\.001[0-9]|0\.0009)"):
        with pytest.raises(runtime.SimulationError, match="exceeded the bound"):
            runtime.simulate("rr_elastic", "exact", True, T=1.0, h=2e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("error", runtime.StepSizeWarning)     # the default step: no warning
        runtime.simulate("rr_elastic", "exact", True, T=1.0, h=1e-3)
        runtime.simulate("flexible_tr", "approximated", True, T=1.0)


def test_the_stability_estimate_of_a_known_loop():
    """The criterion on a loop whose answer is known: x' = -a x (a = 1000/s) in RK4 is stable
    for h a <= 2.785; the compiled step's map is 1 + z + z^2/2 + z^3/6 + z^4/24, z = -h a."""
    from runtime.simulation.stability import largest_safe_step, step_too_large

    class Lib:                       # a stand-in library with one step function
        def __init__(self, a):
            import casadi as ca
            t, x, z, th, h = (ca.SX.sym(n) for n in ("t", "x", "z", "th", "h"))
            k1 = -a * x
            k2 = -a * (x + h / 2 * k1)
            k3 = -a * (x + h / 2 * k2)
            k4 = -a * (x + h * k3)
            self.f = ca.Function("s", [t, x, ca.SX.sym("z", 0), th, h],
                                 [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), ca.SX(0), ca.SX(0), ca.SX.zeros(0)])

        def function(self, name):
            return self.f

        def mapped(self, name, n):
            return self.f.map(n)
    lib = Lib(1000.0)
    assert not step_too_large(lib, "s", [0.0], [1.0], 2.7e-3)
    assert step_too_large(lib, "s", [0.0], [1.0], 2.9e-3)
    assert abs(largest_safe_step(lib, "s", [0.0], [1.0], 1e-2) - 2.785e-3) < 0.15e-3
