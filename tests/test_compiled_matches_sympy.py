"""The compiled controllers equal the SymPy programs they come from, to 1e-10 relative."""
import numpy as np
import pytest

from codegen.emit.build import variants
from codegen.derive.controller import Derivation
from conftest import derived
from runtime import prepare

CASES = [(p, v) for p in ["flexible_tr", "rigid_tr", "mass", "two_mass"]
         for v in ["exact_fixed", "exact_adaptive", "approximated_fixed", "approximated_adaptive"]
         if not (p in ("rigid_tr", "mass") and v.startswith("approx"))]
CASES += [("flexible_tr", "exact_fixed_model"), ("flexible_tr", "exact_adaptive_model")]


@pytest.mark.parametrize("plant, vname", CASES)
def test_controller_equals_sympy_at_random_states(plant, vname):
    cfg, model, dyn, par = derived(plant)
    v = next(v for v in variants(model, par, "model") if v.name == vname)
    prog = Derivation(par, v).controller()
    algorithm, kind = vname.split("_")[:2]
    s = prepare(plant, algorithm, kind == "adaptive", measurement=v.measurement)
    f = s.lib.function(f"ctrl_{vname}")
    rng = np.random.default_rng(1)
    sig = s.signature
    nx, nz = sig.x.size, sig.z.size
    umax = sig.theta["umax"].slice
    for trial in range(4):
        theta = s.theta * rng.uniform(0.8, 1.2, s.theta.size)
        theta[~np.isfinite(theta)] = 1e9
        if trial % 2:                               # actuator limits active: clipped measurements
            theta[umax] = 5.0
        x = rng.normal(0, 0.3, nx)
        if kind == "adaptive":                      # estimates near the true ones
            x[sig.x["p_hat"].slice] = s.p_true * rng.uniform(0.5, 1.5, len(par.p))
        z = np.r_[rng.normal(0, 0.3, nz - 1), 1.0] if nz else np.zeros(0)
        t, h = rng.uniform(0, 10), 1e-3
        ref = prog.evaluate({"t": [t], "x": x, "z": z, "theta": theta, "h": [h]})
        u, y, zn = (np.array(a).ravel() for a in f(t, x, z if nz else np.zeros(0), theta, h))
        for name, got in (("u", u), ("y", y), ("z_next", zn)):
            want = ref[name]
            assert got.shape == want.shape
            scale = np.maximum(np.abs(want), 1.0)
            assert np.all(np.abs(got - want) <= 1e-10 * scale), (name, got, want)
