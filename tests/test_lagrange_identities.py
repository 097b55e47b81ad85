"""Symbolic identities of the derived dynamics, for every plant."""
import numpy as np
import sympy as sp

from codegen.energy.lagrange import check_positive_definite
from conftest import derived


def test_H_symmetric_positive_definite(any_plant):
    cfg, model, dyn, par = any_plant
    assert (dyn.H - dyn.H.T).applyfunc(sp.simplify) == sp.zeros(*dyn.H.shape)
    check_positive_definite(dyn, cfg.parameters, samples=30)   # raises if not


def test_dH_minus_2C_is_skew(any_plant):
    _, model, dyn, _ = any_plant
    q, qd = model.q, model.deriv(1)
    Hdot = sum((dyn.H.diff(q[k]) * qd[k] for k in range(len(q))), sp.zeros(*dyn.H.shape))
    N = Hdot - 2 * dyn.C
    assert (N + N.T).applyfunc(sp.simplify) == sp.zeros(*N.shape)


def test_C_qd_is_the_lagrangian_coriolis_vector(any_plant):
    """C qd equals d/dt(dT/dqd) - dT/dq minus H qdd, straight from the energy."""
    _, model, dyn, _ = any_plant
    q, qd, qdd = model.q, model.deriv(1), model.deriv(2)
    T = model.kinetic
    rates = dict(zip(list(q) + list(qd), list(qd) + list(qdd)))
    lhs = []
    for i in range(len(q)):
        p_i = sp.diff(T, qd[i])
        dp = sum(sp.diff(p_i, s) * r for s, r in rates.items())
        lhs.append(dp - sp.diff(T, q[i]))
    residual = sp.Matrix(lhs) - dyn.H * qdd - dyn.C * qd
    assert residual.applyfunc(sp.simplify) == sp.zeros(len(q), 1)


def test_regressor_identity(any_plant):
    """W_r p + Y_0 = H qdd_r + C qd_r + g, with H, C, g in the physical parameters."""
    cfg, model, dyn, par = any_plant
    qd_r, qdd_r, _ = par.reference_symbols()
    W, Y0 = par.regressor(qd_r, qdd_r)
    p_of_phys = dict(zip(par.p, par.to_p))
    lhs = (W * sp.Matrix(par.p) + Y0).subs(p_of_phys)
    rhs = dyn.H * qdd_r + dyn.C * qd_r + dyn.g
    assert (lhs - rhs).applyfunc(sp.simplify) == sp.zeros(len(model.q), 1)
    # and W_r does not depend on the estimates
    assert not (W.free_symbols & set(par.p))


def test_regressor_identity_physical_parameterization():
    """The affine variant (estimating m_e1 only) of the flexible TR-robot."""
    from codegen.energy.regressor import parameterize
    _, model, dyn, _ = derived("flexible_tr")
    par = parameterize(dyn, "physical", ["m_e1"])
    W, Y0 = par.regressor()
    qd_r, qdd_r, _ = par.reference_symbols()
    assert Y0 != sp.zeros(3, 1)                       # known part: m_e2, m_s, J terms
    residual = W * sp.Matrix(par.p) + Y0 - (dyn.H * qdd_r + dyn.C * qd_r + dyn.g)
    assert residual.applyfunc(sp.simplify) == sp.zeros(3, 1)


def test_numeric_spot_check_of_positive_definiteness_catches_bad_inertia():
    import pytest
    from codegen.errors import ModelError
    cfg, model, dyn, _ = derived("flexible_tr")
    bad = dict(cfg.parameters, J=-1.0)
    with pytest.raises(ModelError, match="not positive definite"):
        check_positive_definite(dyn, bad)
    assert np.isfinite(1.0)
