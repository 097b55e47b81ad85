"""The libraries' flags (codegen.emit.fingerprint.cflags: the host's instruction set, no fused
multiply-adds) keep the portable build's arithmetic to the bit; with contraction allowed the
same code would round differently, so the comparison can tell."""
import subprocess

import casadi as ca
import numpy as np
import pytest

from codegen.emit.fingerprint import HOST_CFLAGS, PORTABLE_CFLAGS, cflags, host_target
from codegen.plant import config
from codegen.plant.urdf_plant import of_config
from codegen.spatial import rnea


def _compiled(tmp_path, f, tag, flags):
    """``f`` generated to C and compiled with ``flags`` into a shared object, loaded back."""
    d = tmp_path / tag
    d.mkdir()
    g = ca.Function(f"f_{tag}", f.sx_in(), f.call(f.sx_in()), {"cse": True})
    g.generate(f"f_{tag}.c", {"with_header": False})
    (tmp_path / f"f_{tag}.c").rename(d / f"f_{tag}.c")
    subprocess.run(["gcc", *flags, "-o", f"f_{tag}.so", f"f_{tag}.c", "-lm"], cwd=d, check=True)
    return ca.external(f"f_{tag}", str(d / f"f_{tag}.so"))


def test_the_library_flags_give_the_portable_arithmetic_to_the_bit(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    if not host_target():
        pytest.skip("gcc does not take -march=native here")
    spatial = of_config(config.load("panda_elastic"))
    arm, n = spatial.arm, len(spatial.arm.bodies)
    q, qd, qd_r, qdd_r, dq = (ca.SX.sym(k, n) for k in ("q", "qd", "qd_r", "qdd_r", "dq"))
    tau = rnea.passive_rnea(arm, q, qd, qd_r, qdd_r, ca.DM(rnea.phi_values(arm)), spatial.gravity)
    x = ca.vertcat(q, qd, qd_r, qdd_r)
    f = ca.Function("f", [x, dq], [tau, ca.jtimes(tau, q, dq)])      # multiply-add chains
    lib = _compiled(tmp_path, f, "lib", cflags())
    portable = _compiled(tmp_path, f, "portable", PORTABLE_CFLAGS)
    fused = _compiled(tmp_path, f, "fused", [fl for fl in cflags() if fl != "-ffp-contract=off"] + ["-ffp-contract=fast"])
    rng = np.random.default_rng(5)
    differs = 0
    for _ in range(50):
        a, b = rng.uniform(-2, 2, 4 * n), rng.uniform(-2, 2, n)
        ref = [np.array(o) for o in portable(a, b)]
        assert all(np.array_equal(np.array(o), r) for o, r in zip(lib(a, b), ref))
        differs += any(not np.array_equal(np.array(o), r) for o, r in zip(fused(a, b), ref))
    assert "-march=native" in HOST_CFLAGS
    if "fma" in open("/proc/cpuinfo").read():      # the check can fail: contraction changes bits
        assert differs > 0


def test_the_host_target_is_the_same_whatever_the_terminal(monkeypatch):
    """gcc lays out its help for the terminal's width: a child process with another COLUMNS (or
    language) must name the same target, or it would rebuild every library its parent built."""
    names = []
    for columns, lang in (("80", "C.UTF-8"), ("151", "C.UTF-8"), ("80", "de_DE.UTF-8")):
        monkeypatch.setenv("COLUMNS", columns)
        monkeypatch.setenv("LANG", lang)
        host_target.cache_clear()
        names.append(host_target())
    monkeypatch.undo()
    host_target.cache_clear()
    assert names[0] == names[1] == names[2] == host_target()
