"""Property tests (hypothesis): random valid parameters, random invalid configs."""
import shutil
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import runtime
from codegen.plant import config
from codegen.emit.build import variants
from codegen.derive.controller import Derivation
from codegen.errors import ToolchainError
from conftest import derived
from runtime import prepare

ROOT = Path(__file__).resolve().parent.parent
pos = lambda lo, hi: st.floats(lo, hi, allow_nan=False, allow_infinity=False)  # noqa: E731


@settings(max_examples=8, deadline=None)
@given(m_e1=pos(0.1, 20), m_e2=pos(0.1, 20), m_s=pos(0.5, 50), J=pos(0.1, 20), l=pos(0.5, 1.5),
       k=pos(50, 2e4), seed=st.integers(0, 2**16))
def test_random_valid_parameters_compiled_equals_sympy(m_e1, m_e2, m_s, J, l, k, seed):
    cfg, model, dyn, par = derived("flexible_tr")
    v = next(v for v in variants(model) if v.name == "exact_adaptive")
    prog = Derivation(par, v).controller()
    params = {"m_e1": m_e1, "m_e2": m_e2, "m_s": m_s, "J": J, "l": l, "k": k}
    s = prepare("flexible_tr", "exact", True, params=params)
    f = s.lib.function("ctrl_exact_adaptive")
    rng = np.random.default_rng(seed)
    x = rng.normal(0, 0.3, s.signature.x.size)
    x[6:9] = s.p_true * rng.uniform(0.5, 1.5, 3)
    t = float(rng.uniform(0, 20))
    theta = s.theta.copy()
    theta[~np.isfinite(theta)] = 1e9
    ref = prog.evaluate({"t": [t], "x": x, "z": [], "theta": theta, "h": [1e-3]})
    u, y, _ = (np.array(a).ravel() for a in f(t, x, np.zeros(0), theta, 1e-3))
    for got, want in ((u, ref["u"]), (y, ref["y"])):
        assert np.all(np.abs(got - want) <= 1e-10 * np.maximum(np.abs(want), 1.0))


BAD_VALUES = st.sampled_from(["-1.0", "0.0", "nan", "inf", "-inf", '"abc"', "[1.0, 2.0]",
                              "true", "{ a = 1 }", "1e400", "", "= 3"])
LINES = ["m_e1 = 2.0", "k = 4980.0", "l = 0.75", "J = 5.0", "h = 1e-3", "T = 60.0",
         "kappa = [250.0, 250.0, 250.0]", "r = 0.35"]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(line=st.sampled_from(LINES), value=BAD_VALUES,
       extra=st.one_of(st.none(), st.sampled_from(["[parameters]\nzeta = 1.0", "[bogus]\na = 1",
                                                   "[gains.fixed]\nLambd = [1.0, 1.0]"])))
def test_random_invalid_configs_end_in_the_projects_error(tmp_path_factory, line, value, extra):
    d = tmp_path_factory.mktemp("cfg")
    shutil.copy(ROOT / "configs" / "plants" / "flexible_tr.toml", d / "flexible_tr.toml")
    p = d / "flexible_tr.toml"
    text = p.read_text()
    key = line.split(" = ")[0]
    text = text.replace(line, f"{key} = {value}", 1)
    if extra:
        text += "\n" + extra + "\n"
    p.write_text(text)
    try:
        runtime.simulate("flexible_tr", "exact", False, T=0.01, config_dir=d)
    except ToolchainError:
        return
    # only the kappa list of another length could still be a valid config
    raise AssertionError(f"no error for {key} = {value!r} with {extra!r}")


@settings(max_examples=30, deadline=None)
@given(name=st.sampled_from(["m_e1", "J", "k", "l", "m_s", "mass", ""]),
       value=st.one_of(st.floats(allow_nan=True, allow_infinity=True).filter(lambda v: not v > 0),
                       st.text(max_size=3), st.none(), st.lists(st.floats(), max_size=2)))
def test_random_invalid_api_parameters_end_in_the_projects_error(name, value):
    try:
        runtime.simulate("flexible_tr", "exact", False, T=0.01, params={name: value})
    except ToolchainError:
        return
    raise AssertionError(f"no error for params {{{name!r}: {value!r}}}")


EXPRS = st.one_of(st.text(alphabet="ablq_es0123456789+-*/() .,^%$#@!'\"", max_size=12),
                  st.sampled_from(["sin(", "q_e +* 2", "foo(q_e)", "l**", "1/0", "q_s,q_e",
                                   "lambda: 1", "m_e1 if 1 else 2", "[1, 2]", "q_e.real"]))


@settings(max_examples=60, deadline=None)
@given(text=EXPRS, slot=st.sampled_from(['mass = "m_e1"', 'inertia = "J"', 'stiffness = "k"',
                                         'position = ["l*sin(q_e)", "q_s + l*cos(q_e)"]']))
def test_random_bad_plant_expressions_end_in_the_projects_error(tmp_path_factory, text, slot):
    from codegen.derive.dynamics import derive_plant
    from codegen.errors import ModelError
    d = tmp_path_factory.mktemp("plant")
    src = (ROOT / "configs" / "plants" / "flexible_tr.toml").read_text()
    key = slot.split(" = ")[0]
    value = f'["{text}", "q_s"]' if key == "position" else f'"{text}"'
    bad = src.replace(slot, f"{key} = {value}", 1)
    (d / "flexible_tr.toml").write_text(bad)
    try:
        cfg = config.load("flexible_tr", d)
        _, dyn, _ = derive_plant(cfg)
    except (ModelError, ToolchainError):
        return
    # a random string may be a valid expression (say "0.5"): then the derivation is sound
    import sympy as sp
    assert (dyn.H - dyn.H.T).applyfunc(sp.simplify) == sp.zeros(*dyn.H.shape)
