"""Adding an acceleration source is one class plus its registration (docs/adding-a-variant.md):
a toy source, registered here, is generated, compiled and run like the shipped ones with no
other change. It takes the link accelerations as zero and the motor reference's acceleration
as zero (q_mr and qd_mr as the exact algorithm has them)."""
import numpy as np
import pytest

import runtime
from codegen.derive import names
from codegen.derive import sources


class ZeroAcceleration(sources.AccelerationSource):
    """Toy: qdd_l = 0, qdd_mr = 0; no memory, no measured inputs."""

    def link_accelerations(self, d, prog, c, measured, hold):
        prog.assign(c["qdd_l"], [0] * len(c["qdd_l"]))

    def motor_reference(self, d, prog, c, q_mr, clip_s, measured, hold):
        prog.assign(d.mr[0], q_mr)
        prog.derivative(d.mr[1], q_mr)
        prog.assign(d.mr[2], [0] * len(d.mr[2]))


@pytest.fixture
def toy(monkeypatch, tmp_path):
    monkeypatch.setitem(names.REGISTRY, "toy", names.Algorithm(
        "toy", differences=False, measured=False, modes=("sampled", "deployed"), needs_elastic=True))
    monkeypatch.setitem(sources.SOURCES, ("toy", "plant"), ZeroAcceleration())
    monkeypatch.setenv("ACTCRC_GENERATED_DIR", str(tmp_path / "gen"))   # a library with the toy


@pytest.mark.slow                   # a cold build of a library with the toy source
def test_a_registered_source_is_generated_compiled_and_run(toy):
    s = runtime.prepare("two_mass", "toy", False)
    cap = s.variant.capabilities
    assert s.name == "toy_fixed" and cap["modes"] == ["sampled", "deployed"]
    assert cap["takes_measurements"] is False and s.signature.z.size == 0
    r = runtime.simulate("two_mass", "toy", False, T=2.0)
    ref = runtime.simulate("two_mass", "exact", False, T=2.0)
    assert np.all(np.isfinite(r.x)) and r.x.shape == ref.x.shape
    assert not np.array_equal(r.u, ref.u)                      # another law, not a copy
    dep = runtime.simulate("two_mass", "toy", False, T=2.0, mode="deployed")
    np.testing.assert_allclose(dep.signature.x.get(dep.x, "q"), r.signature.x.get(r.x, "q"),
                               rtol=0, atol=1e-9)
    with pytest.raises(runtime.ConfigError, match="runs in the modes"):
        runtime.simulate("two_mass", "toy", False, T=1.0, mode="variable")
