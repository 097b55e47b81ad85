"""Plant files and API values are data: parsed by the project's own grammar, never run;
every bad input ends in one clear error (issue: plant files are data, never code)."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import runtime
from conftest import edit
from codegen.plant import config
from codegen.derive.dynamics import derive_plant
from codegen.errors import ConfigError, ModelError
from codegen.energy.expr import parse_expression
from runtime.results.outputs import staged

ROOT = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "actcrc"]


def derive(cfg_dir, plant="flexible_tr"):
    return derive_plant(config.load(plant, cfg_dir))


def cli(*args, cwd=ROOT):
    return subprocess.run([*CLI, *args], cwd=cwd, capture_output=True, text=True, timeout=300)


# 1. the exploit of the issue, through the API and every command that reads a plant
def test_the_reported_exploit_runs_nothing(cfg_dir, tmp_path):
    marker = tmp_path / "pwned"
    payload = f"touch {marker}"
    n = int.from_bytes(payload.encode(), "big")
    edit(cfg_dir, "flexible_tr", '"g0"]', '"g0", "p", "to_bytes", "decode", "equals"]')
    edit(cfg_dir, "flexible_tr", "g0 = 0.0", "g0 = 0.0\np = 1.0\nto_bytes = 1.0\ndecode = 1.0\nequals = 1.0")
    edit(cfg_dir, "flexible_tr", 'mass = "m_e1"',
         f'mass = "m_e1 + 0*m_e1.equals(({n}).p.to_bytes({len(payload)}).decode())"')
    with pytest.raises(ModelError, match="attribute access may not appear"):
        derive(cfg_dir)
    for cmd in (["show", "flexible_tr"], ["generate", "flexible_tr"]):
        r = cli("--config-dir", str(cfg_dir), *cmd)
        assert r.returncode == 2 and "attribute access" in r.stderr and len(r.stderr.splitlines()) == 1
    assert not marker.exists()


# 2. declared names that collide with what the code derives or with the language
@pytest.mark.parametrize("name, message", [
    ("q_e_dot", "collides with the 1. time derivative of coordinate 'q_e'"),
    ("q_e_dddot", "collides with the 3. time derivative of coordinate 'q_e'"),
    ("q_s_r", "collides with a reference the generator derives"),
    ("m_hat", "has the form of a generated name ('_hat')"),
    ("Lambda_x", "has the form of a generated name ('Lambda_')"),
    ("lambda", "is a Python keyword"),
    ("double", "is a C keyword"),
    ("h", "a name the generator uses"),
    ("sin", "function or constant of the expression language"),
    ("pi", "function or constant of the expression language"),
    ("q_s", "declared both as coordinate and as parameter"),
    ("m1", "declared both as parameter and as lumped parameter"),
    ("u_s", "declared both as parameter and as input"),
])
def test_name_clashes_are_refused_with_what_they_collide_with(cfg_dir, name, message):
    edit(cfg_dir, "flexible_tr", '"g0"]', f'"g0", "{name}"]')
    edit(cfg_dir, "flexible_tr", "g0 = 0.0", f"g0 = 0.0\n{name} = 1.0")
    with pytest.raises(ModelError, match=message.replace("(", r"\(").replace(")", r"\)")):
        derive(cfg_dir)


def test_a_trajectory_parameter_named_t_no_longer_freezes_the_path(cfg_dir):
    edit(cfg_dir, "flexible_tr", 'parameters = ["x_M", "y_M", "r", "omega"]',
         'parameters = ["x_M", "y_M", "r", "omega", "t"]')
    edit(cfg_dir, "flexible_tr", "omega = 1.0", "omega = 1.0\nt = 0.5")
    with pytest.raises(ModelError, match="trajectory parameter name 't' is the time"):
        derive(cfg_dir)
    r = cli("--config-dir", str(cfg_dir), "generate", "flexible_tr")
    assert r.returncode == 2 and "is the time" in r.stderr


# 3. unknown keys in every table, with a did-you-mean
@pytest.mark.parametrize("old, new, message", [
    ('inertia = "m_e2*l**2/12"', 'inertai = "m_e2*l**2/12"', "unknown key 'inertai' (did you mean 'inertia'?)"),
    ('stiffness = "k"', 'stiffness = "k"\ndamping = "k"', "unknown key 'damping'"),
    ('signed = ["x_M", "y_M"]', 'signd = ["x_M", "y_M"]', "unknown key 'signd' (did you mean 'signed'?)"),
])
def test_unknown_keys_inside_tables_are_refused(cfg_dir, old, new, message):
    edit(cfg_dir, "flexible_tr", old, new)
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)").replace("?", r"\?")):
        config.load("flexible_tr", cfg_dir)


# 4. TOML nan and inf numbers
@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_toml_nan_and_inf_numbers_in_the_model_are_refused(cfg_dir, value):
    edit(cfg_dir, "flexible_tr", 'gravity = ["-g0", "0"]', f'gravity = [{value}, 0]')
    with pytest.raises(ModelError, match="gravity = .* is not finite"):
        derive(cfg_dir)


# 5. short texts that would never finish
@pytest.mark.parametrize("text, message", [
    ("2**10**10*m", "exponent must be a rational number of size at most 64"),
    ("1e99999999999*m", "not finite"),
    ("m*Rational(10**10**10)", "calls 'Rational'"),
    ("(10**60)**60*m", "more than 60 digits"),
    ("(10**50)**7*m", "outside 1e-300"),
    ("sin(" * 100 + "m" + ")" * 100, "nested more than 60 levels"),
    ("123456789012345678901234567890123*m", "more than 30 digits"),
    ("(" * 500 + "m" + ")" * 500, "cannot parse|nested"),
    ("m" + "+m" * 5000, "longer than"),
])
def test_expressions_that_would_hang_are_refused_at_once(text, message):
    t0 = time.perf_counter()
    with pytest.raises(ModelError, match=message):
        parse_expression(text, {"m": sp.Symbol("m")}, "mass")
    assert time.perf_counter() - t0 < 2.0


# 6. names that become paths
def test_names_that_become_paths_are_checked_before_the_disk(tmp_path, monkeypatch):
    gen = tmp_path / "gen"
    monkeypatch.setenv("ACTCRC_GENERATED_DIR", str(gen))
    for bad in (["../../escape"], ["a/b"], ["k; rm"]):
        with pytest.raises(ConfigError, match="is not a name"):
            runtime.simulate("flexible_tr", "exact", True, estimate=bad, T=0.1)
    for plant in ('flex"tr', "flexible tr", "-flexible_tr", "../configs/plants/flexible_tr"):
        with pytest.raises(ConfigError, match="is not a name"):
            runtime.simulate(plant, "exact", False, T=0.1)
        r = cli("show", "--", plant)
        assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert not gen.exists() and not (tmp_path / "escape").exists()


# 7. the ctypes boundary
def test_the_compiled_loop_is_never_called_with_arrays_that_do_not_fit():
    s = runtime.prepare("flexible_tr", "exact", True)
    sig, v = s.signature, s.variant
    N = 10
    ok = dict(x0=runtime.initial_state(s), z0=np.zeros(0), theta=s.theta,
              X=np.empty((N + 1, sig.x.size)), U=np.empty((N + 1, sig.u.size)),
              Y=np.empty((N + 1, sig.y.size)))
    info = s.lib.run(v, "sampled", N, 1e-3, bound_x=1e6, bound_u=1e9, **ok)
    assert info[0] == N + 1
    bad = [("x0", ok["x0"][:-1]), ("theta", ok["theta"][:5]), ("x0", ok["x0"].astype(complex)),
           ("X", np.empty((N, sig.x.size))), ("U", np.empty((N + 1, 1))),
           ("Y", np.empty((N + 1, sig.y.size), dtype=np.float32)),
           ("X", np.empty((sig.x.size, N + 1)).T)]
    for key, arr in bad:
        with pytest.raises(ConfigError, match=key):
            s.lib.run(v, "sampled", N, 1e-3, bound_x=1e6, bound_u=1e9, **{**ok, key: arr})


# 8. API values
def test_api_values_integers_flags_complex_and_sizes():
    r = runtime.simulate("flexible_tr", "exact", True, T=0.05, p_hat0=[13, 1, 1])
    r2 = runtime.simulate("flexible_tr", "exact", True, T=0.05, p_hat0=np.array([13, 1, 1]))
    r3 = runtime.simulate("flexible_tr", "exact", True, T=0.05, p_hat0=[13.0, 1.0, 1.0])
    np.testing.assert_array_equal(r.x, r3.x)
    np.testing.assert_array_equal(r2.x, r3.x)
    runtime.simulate("flexible_tr", "exact", False, T=np.int64(1), h=np.float64(1e-3))
    for flag in ("False", 0, 1, None):
        with pytest.raises(ConfigError, match="adaptive must be True or False"):
            runtime.simulate("flexible_tr", "exact", flag, T=0.1)
    c = runtime.load_controller("flexible_tr", "exact", True)
    x = runtime.initial_state(c.setup)
    with pytest.raises(ConfigError, match="complex"):
        c.evaluate(0.0, x.astype(complex))
    with pytest.raises(ConfigError, match="complex"):
        c.evaluate(1j, x)
    ca = runtime.load_controller("flexible_tr", "approximated", True)
    with pytest.raises(ConfigError, match="memory z"):
        ca.evaluate(0.0, x, z=np.zeros(2))
    with pytest.raises(ConfigError, match=r"needs .* GiB"):
        runtime.simulate("flexible_tr", "exact", True, T=1e9)
    for T, h in ((1.0, 5e-324), (1e308, 1e-3)):
        with pytest.raises(ConfigError, match="too many steps"):
            runtime.simulate("flexible_tr", "exact", True, T=T, h=h)
    with pytest.raises(ConfigError, match="longer than the run"):
        runtime.simulate("flexible_tr", "exact", True, T=1e-3, h=1e-2)


# 9. one line, exit 2
def test_cli_errors_a_user_can_cause_are_one_line_and_exit_2(tmp_path, cfg_dir):
    afile = tmp_path / "a_file"
    afile.write_text("")
    r = cli("simulate", "--T", "0.01", "--out", str(afile))
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1 and "is a file" in r.stderr
    edit(cfg_dir, "flexible_tr", 'mass = "m_e1"', 'mass = "' + "(" * 300 + "m_e1" + ")" * 300 + '"')
    r = cli("--config-dir", str(cfg_dir), "show", "flexible_tr")
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    r = cli("simulate", "--T", "1e9")
    assert r.returncode == 2 and "GiB" in r.stderr and len(r.stderr.splitlines()) == 1


# 10. interrupted outputs and ordinary permissions
def test_staged_outputs_leave_nothing_half_written(tmp_path):
    out = tmp_path / "results"
    with staged(out) as tmp:
        (tmp / "a.txt").write_text("old a")
        (tmp / "b.txt").write_text("old b")
    with pytest.raises(KeyboardInterrupt):
        with staged(out) as tmp:
            (tmp / "a.txt").write_text("new a")
            raise KeyboardInterrupt
    assert (out / "a.txt").read_text() == "old a" and (out / "b.txt").read_text() == "old b"
    assert sorted(p.name for p in out.iterdir()) == ["a.txt", "b.txt"]
    assert oct((out / "a.txt").stat().st_mode & 0o777) == "0o644"


def _interruptible():
    """In the child before exec: Ctrl-C as a shell gives it (the default disposition, not
    blocked), whatever the test process inherited or set up (in the full suite a child once
    ran its whole job through the interrupt: rc 0, nothing on stderr)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def test_a_killed_main_job_leaves_the_previous_results_whole(tmp_path):
    out = tmp_path / "results"
    assert cli("simulate", "--T", "0.5", "--out", str(out)).returncode == 0
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert set(before) == {"headline_exact.npz", "headline_approximated.npz", "headline.png",
                           "headline.txt"}
    for p in out.iterdir():
        assert p.stat().st_mode & 0o777 == 0o644
    # 600 s simulated: the job writes into its staging folder for seconds, so the interrupt lands
    # inside it even on a loaded machine (with 60 s the window was about a second, and missed once)
    proc = subprocess.Popen([*CLI, "simulate", "--T", "600", "--out", str(out)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_interruptible)
    deadline = time.time() + 60
    while time.time() < deadline and not list(out.glob(".staging-*/*")):
        time.sleep(0.01)
    assert proc.poll() is None, "the job ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err, (proc.returncode, err[-3000:])
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before   # nothing mixed, no temporaries


def test_an_error_raised_while_cleaning_up_an_interrupt_still_ends_as_interrupted(monkeypatch, capsys,
                                                                                 tmp_path):
    """Ctrl-C in the middle of a library's write (zipfile closing a half-written archive
    raises ValueError while handling it) ends like any interrupt: exit 130, one line."""
    from actcrc import cli as climod

    def interrupted_half_way(*a, **k):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise ValueError("Can't close the ZIP file while there is an open writing handle")
    monkeypatch.setattr(np, "savez_compressed", interrupted_half_way)
    assert climod.main(["simulate", "mass", "--T", "0.01", "--out", str(tmp_path / "o")]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not list((tmp_path / "o").glob(".staging-*"))


def test_an_interrupted_build_is_cleaned_by_the_next_and_libraries_are_0755(tmp_path):
    from codegen.emit.build import build
    out = tmp_path / "gen"
    out.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = out / f".tmp-{dead.pid}-two_mass-x-abc"
    stale.mkdir()
    (stale / "two_mass.c").write_text("/* half */")
    d = build("two_mass", out_dir=out)
    assert not stale.exists()
    assert d.stat().st_mode & 0o777 == 0o755
    assert (d / "meta.json").stat().st_mode & 0o777 == 0o644
    assert (d / d.name.split("-")[0]).with_name(f"lib{d.name.split('-')[0]}.so").stat().st_mode & 0o777 == 0o755


# the property: no expression text is ever run
_MARKER = Path(os.environ.get("TMPDIR", "/tmp")) / f"actcrc-exploit-marker-{os.getpid()}"
_PAYLOADS = [f"__import__('os').system('touch {_MARKER}')", f"open('{_MARKER}', 'w')",
             f"exec(\"open('{_MARKER}','w')\")", "m.__class__.__mro__", "(lambda: 1)()",
             "m.subs", "[x for x in ()]", "m[0]", "sin(x=1)", "'abc'", "eval", "m if m else l",
             "m and l", "m < l", "{1: 2}", "f'{m}'", "m.equals(l)", "(1).to_bytes(2)", "*m",
             "sympify('m')", "S('m')", "N(m)", "Rational(1, 2)", "globals()", "m @ l", "m % l",
             "m // l", "~m", "not m", "m ** (l ** 99)", "1e400", "0x10", "1j", "m;l", "m\nl"]

atom = st.sampled_from(["m", "l", "2", "0.5", "1e-3", "pi", "t"] + _PAYLOADS)


@st.composite
def expression(draw, depth=0):
    if depth > 3 or draw(st.booleans()):
        return draw(atom)
    kind = draw(st.sampled_from(["bin", "call", "neg", "paren", "attr", "sub"]))
    a = draw(expression(depth + 1))
    if kind == "bin":
        return f"{a} {draw(st.sampled_from(['+', '-', '*', '/', '**']))} {draw(expression(depth + 1))}"
    if kind == "call":
        f = draw(st.sampled_from(["sin", "sqrt", "atan2", "Max", "open", "eval", "getattr", "Rational"]))
        return f"{f}({a})" if f != "atan2" else f"{f}({a}, {draw(expression(depth + 1))})"
    if kind == "neg":
        return f"-{a}"
    if kind == "paren":
        return f"({a})"
    if kind == "attr":
        return f"({a}).{draw(st.sampled_from(['real', 'func', 'args', '__class__', 'subs']))}"
    return f"({a})[{draw(st.integers(0, 3))}]"


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(text=expression())
def test_random_python_like_expressions_are_a_model_or_a_model_error_and_never_run(text):
    syms = {"m": sp.Symbol("m", real=True), "l": sp.Symbol("l", real=True), "t": sp.Symbol("t", real=True)}
    try:
        e = parse_expression(text, syms, "mass")
    except ModelError:
        pass
    else:
        assert isinstance(e, sp.Expr) and e.free_symbols <= set(syms.values())
    assert not _MARKER.exists()


# 2b. SymPy's own names are ordinary names: the grammar never looks a name up in SymPy
def _sympy_identifiers():
    from codegen.energy.expr import CONSTANTS, FUNCTIONS, NAME
    import keyword
    return sorted(n for n in dir(sp) if NAME.match(n) and n not in FUNCTIONS and n not in CONSTANTS
                  and not keyword.iskeyword(n) and not keyword.issoftkeyword(n))


def test_every_sympy_name_is_a_valid_parameter_name():
    from codegen.energy.model import parse_model
    from codegen.energy.lagrange import derive
    names = _sympy_identifiers()
    assert len(names) > 800 and {"I", "E", "N", "S", "Q", "beta", "gamma", "Lambda"} <= set(names)
    chunks = [names[i:i + 50] for i in range(0, len(names), 50)]     # within the nesting bound
    table = {"coordinates": ["x"], "parameters": ["m"] + names, "inputs": {"u": "x"},
             # every name enters the model, as a mass of one of the bodies
             "bodies": [{"name": f"b{i}", "mass": " + ".join(c), "position": ["x", "0"]}
                        for i, c in enumerate(chunks)],
             "trajectory": {"desired": {"x": "sin(t)"}}}
    m = parse_model("many", table)
    dyn = derive(m)
    assert sp.expand(dyn.H[0, 0] - sum(m.syms[n] for n in names)) == 0
    assert all(isinstance(m.syms[n], sp.Symbol) and m.syms[n].name == n for n in names)


def test_a_plant_with_parameters_I_E_N_builds_and_runs(tmp_path):
    text = (ROOT / "configs" / "plants" / "mass.toml").read_text()
    text = text.replace('parameters = ["m"]', 'parameters = ["I", "E", "N"]') \
        .replace('unknown = ["m"]', 'unknown = ["I"]').replace('mass = "m"', 'mass = "I + E*N"') \
        .replace("m = 15.0", "I = 10.0\nE = 2.5\nN = 2.0").replace("start = { m = 0.0 }", "start = { I = 0.0 }")
    f = tmp_path / "mass_I.toml"
    f.write_text(text)
    run = runtime.simulate(str(f), "exact", True, T=2.0)       # I_hat(0) = 0: mass estimate 5
    # the same plant as `mass` (m = I + E N = 15) with m_hat(0) = 5
    ref = runtime.simulate("mass", "exact", True, T=2.0, p_hat0=[5.0])
    q = run.signature.x.get(run.x, "q")
    np.testing.assert_allclose(q, ref.signature.x.get(ref.x, "q"), rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.p_hat + 5.0, ref.p_hat, rtol=0, atol=1e-9)


# 2c. a typo in the model's structure is named, before anything derived from it
@pytest.mark.parametrize("old, new, message", [
    ('motor = "q_m"', 'motor = "q_mm"', "transmission 1: motor = 'q_mm' is not a coordinate (did you mean 'q_m'?)"),
    ('link = "q_e"', 'link = "q_x"', "transmission 1: link = 'q_x' is not a coordinate"),
    ('inputs = { u_s = "q_s", u_e = "q_m" }', 'inputs = { u_s = "q_s", u_e = "q_x" }',
     "inputs: input 'u_e' = 'q_x' is not a coordinate"),
    ('unknown = ["m_e1"]', 'unknown = ["m_e3"]', "'unknown' names 'm_e3', which is not a parameter"),
    ('desired = { q_s =', 'desired = { q_ss =', "desired: 'q_ss' is not a coordinate"),
])
def test_a_structure_typo_is_named_before_the_gains_are_checked(cfg_dir, old, new, message):
    edit(cfg_dir, "flexible_tr", old, new)
    with pytest.raises(ConfigError) as exc:
        config.load("flexible_tr", cfg_dir)
    assert message in str(exc.value) and "gains" not in str(exc.value)


def test_unit_labels_are_declared_or_inferred(cfg_dir):
    from codegen.energy.model import parse_model
    cfg = config.load("flexible_tr")
    m = parse_model("flexible_tr", cfg.model)
    assert (m.units["q_s"], m.units["q_e"], m.units["q_m"]) == ("m", "rad", "rad")
    assert (m.units["u_s"], m.units["u_e"], m.units["m1"], m.units["k"]) == ("N", "Nm", "kg", "Nm/rad")
    edit(cfg_dir, "flexible_tr", 'units = { m1 = "kg"', 'units = { q_x = "m", m1 = "kg"')
    with pytest.raises(ConfigError, match="units: 'q_x' is not a coordinate, parameter"):
        config.load("flexible_tr", cfg_dir)


def test_the_loader_gives_one_frozen_typed_config_for_both_kinds_of_plant():
    """A plant file is read once into a PlantConfig (energy or URDF), read by attribute."""
    import dataclasses
    e, u = config.load("flexible_tr"), config.load("panda_elastic")
    assert isinstance(e, config.PlantConfig) and isinstance(u, config.PlantConfig)
    assert (e.kind, u.kind) == ("energy", "urdf") and not e.is_urdf and u.is_urdf
    assert e.elastic and u.elastic and not config.load("rigid_tr").elastic
    assert e.where.endswith("flexible_tr.toml") and e.parameterization == "lumped"
    assert e.estimate_start == {"m_e1": 0.0} and e.simulation == {"h": 0.001, "T": 60.0}
    assert set(u.model["coordinates"]) >= {"panda_joint1", "panda_joint1_m"}    # what the URDF implies
    with pytest.raises(dataclasses.FrozenInstanceError):
        e.name = "other"
    e.parameters["k"] = -1.0                       # each load is its own copy: nothing leaks
    assert config.load("flexible_tr").parameters["k"] > 0
    f = config.load("flexible_tr")
    tables = {"model": dict(e.model), "parameters": f.parameters, "trajectory": f.trajectory}
    made = config.PlantConfig.from_tables(tables, "flexible_tr_copy")
    assert made.path is None and made.where == "flexible_tr_copy" and made.model == e.model
    with pytest.raises(ConfigError, match=r"bad \[parameters\]: missing value for parameter"):
        config.PlantConfig.from_tables({**tables, "parameters": {}}, "bad")
