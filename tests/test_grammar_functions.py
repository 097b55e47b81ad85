"""Every function the plant-file grammar accepts runs through every mode and the export; the
non-smooth ones are refused when the file is read (issue 30, point 4)."""
import subprocess

import numpy as np
import pytest

import runtime
from conftest import edit
from codegen.derive.names import MODES
from codegen.energy.expr import FUNCTIONS, NON_SMOOTH
from codegen.errors import ModelError, ToolchainError
from codegen.plant import config
from runtime.standalone.export import export

OLD = 'desired = { q_e = "asin((x_M + r*cos(omega*t))/l_t)" }'
# each documented function once, smooth along the whole run (arguments inside their domains)
TERMS = {"sin": "sin(t)", "cos": "cos(t)", "tan": "tan(0.2*t)", "asin": "asin(0.5*sin(t))",
         "acos": "acos(0.5*cos(t))", "atan": "atan(t)", "atan2": "atan2(sin(t), 2 + cos(t))",
         "sqrt": "sqrt(2 + sin(t))", "exp": "exp(0.1*sin(t))", "log": "log(2 + cos(t))",
         "sinh": "sinh(0.5*sin(t))", "cosh": "cosh(0.5*sin(t))", "tanh": "tanh(sin(t))"}


def test_every_documented_function_is_exercised_here():
    assert set(TERMS) == set(FUNCTIONS)


@pytest.fixture(scope="module")
def every_function(tmp_path_factory):
    import shutil
    from conftest import ROOT
    d = tmp_path_factory.mktemp("configs")
    shutil.copy(ROOT / "configs" / "plants" / "two_mass.toml", d / "two_mass.toml")
    path = " + ".join(TERMS.values())
    edit(d, "two_mass", OLD, f'desired = {{ q_e = "asin((x_M + r*cos(omega*t))/l_t) + 0.01*({path})" }}')
    return d


@pytest.mark.slow                   # a cold build and eight runs (make test-fast skips it)
@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_every_function_runs_in_every_mode(every_function, algorithm):
    runs = {}
    for mode in MODES:
        if mode == "continuous" and algorithm != "exact":
            continue
        r = runtime.simulate("two_mass", algorithm, True, T=2.0, mode=mode, config_dir=every_function)
        assert np.all(np.isfinite(r.x)), mode
        runs[mode] = r
    e = {m: np.abs(r.link_error).max(axis=1) for m, r in runs.items()}
    for m, v in e.items():              # it tracks the path (the error falls from its start) ...
        assert v[-1] < 0.2 * v[0], (m, v[0], v[-1])
        # ... and every mode runs the same closed loop (they differ by the discretization only; the
        # variable-step approximated algorithm forms its differences over steps of up to ~14 ms)
        tol = 5e-2 if (m, algorithm) == ("variable", "approximated") else 1e-2
        assert np.abs(runs[m].x - runs["sampled"].x).max() < tol * np.abs(runs["sampled"].x).max(), m


@pytest.mark.slow                       # compiles an export
def test_every_function_runs_in_the_export(every_function, tmp_path):
    d = export(str(every_function / "two_mass.toml"), "exact", True, out=tmp_path / "c")
    subprocess.run(["make", "-s"], cwd=d, check=True, capture_output=True)
    out = subprocess.run(["./example", "1.0", "1e-3"], cwd=d, check=True, capture_output=True, text=True)
    a = np.loadtxt(out.stdout.splitlines()[1:], delimiter=",", ndmin=2)
    r = runtime.simulate(str(every_function / "two_mass.toml"), "exact", True, T=1.0, mode="deployed")
    ref = np.column_stack([r.t, r.x, r.u])
    assert (np.abs(a - ref) / np.maximum(np.abs(ref).max(axis=0), 1e-12)).max() <= 1e-12


@pytest.mark.parametrize("fn", sorted(NON_SMOOTH))
def test_non_smooth_functions_are_refused_when_the_file_is_read(cfg_dir, fn):
    call = f"{fn}(t, 1)" if fn in ("Min", "Max") else f"{fn}(t)"
    edit(cfg_dir, "two_mass", OLD, f'desired = {{ q_e = "0.1*{call}" }}')
    with pytest.raises(ModelError) as exc:
        from codegen.derive.dynamics import derive_plant
        derive_plant(config.load("two_mass", cfg_dir))
    msg = str(exc.value)
    assert f"{fn} is not smooth" in msg and "\n" not in msg
    with pytest.raises(ToolchainError, match="is not smooth"):
        runtime.simulate("two_mass", "exact", True, T=0.1, config_dir=cfg_dir)
