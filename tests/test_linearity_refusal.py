"""An unknown that does not enter linearly is refused with a message naming it."""
import pytest

from codegen.errors import ModelError
from codegen.energy.regressor import parameterize
from conftest import derived


def test_arm_length_is_refused_naming_parameter_and_entry():
    _, _, dyn, _ = derived("flexible_tr")
    with pytest.raises(ModelError) as exc:
        parameterize(dyn, "physical", ["l"])
    msg = str(exc.value)
    assert "'l' does not enter linearly" in msg
    assert "H[" in msg and "flexible_tr" in msg


def test_product_of_two_unknowns_is_refused():
    _, _, dyn, _ = derived("rr_elastic")
    with pytest.raises(ModelError, match="does not enter linearly"):
        parameterize(dyn, "physical", ["m_p", "l_2"])


def test_stiffness_with_masses_is_refused_clearly():
    _, _, dyn, _ = derived("flexible_tr")
    with pytest.raises(ModelError, match="stiffnesses \\['k'\\] together with other parameters"):
        parameterize(dyn, "physical", ["k", "m_e1"])


def test_stiffness_estimate_has_the_spring_column():
    import sympy as sp
    _, model, dyn, _ = derived("flexible_tr")
    par = parameterize(dyn, "physical", ["k"])
    W, _ = par.regressor()
    q_er, q_mr = sp.Symbol("q_e_r", real=True), sp.Symbol("q_m_r", real=True)
    assert W == sp.Matrix([0, q_er - q_mr, q_mr - q_er])


def test_physical_masses_are_accepted():
    _, _, dyn, _ = derived("flexible_tr")
    par = parameterize(dyn, "physical", ["m_e1", "m_e2"])
    assert par.names == ["m_e1", "m_e2"]
