"""The four plants of the thesis come out term by term as in docs/conventions.md."""
import sympy as sp

from conftest import derived

S = lambda n: sp.Symbol(n, real=True)  # noqa: E731
m_e1, m_e2, m_s, J, l, k, g0 = map(S, ["m_e1", "m_e2", "m_s", "J", "l", "k", "g0"])
q_s, q_e, q_m = map(S, ["q_s", "q_e", "q_m"])
qd_s, qd_e, qd_m = map(S, ["q_s_dot", "q_e_dot", "q_m_dot"])
m1, m2, m3 = m_e1 + m_e2 + m_s, m_e1 + m_e2 / 2, m_e1 + m_e2 / 3


def same(A, B):
    A, B = sp.Matrix(A), sp.Matrix(B)
    return A.shape == B.shape and (A - B).applyfunc(sp.simplify) == sp.zeros(*A.shape)


def test_flexible_tr_robot():
    _, model, dyn, par = derived("flexible_tr")
    assert model.coordinates == ["q_s", "q_e", "q_m"]
    assert same(dyn.H, [[m1, -m2 * l * sp.sin(q_e), 0],
                        [-m2 * l * sp.sin(q_e), m3 * l**2, 0],
                        [0, 0, J]])
    assert same(dyn.C, [[0, -m2 * l * sp.cos(q_e) * qd_e, 0], [0, 0, 0], [0, 0, 0]])
    assert same(dyn.C * model.deriv(1), [-m2 * l * sp.cos(q_e) * qd_e**2, 0, 0])
    assert same(dyn.g, [0, m2 * l * g0 * sp.cos(q_e), 0])
    assert same(dyn.K * model.q, [0, k * (q_e - q_m), k * (q_m - q_e)])
    assert same(dyn.D, [[1, 0], [0, 0], [0, 1]])
    assert (model.stiff_links, model.elastic_links, model.motors) == (["q_s"], ["q_e"], ["q_m"])
    assert par.names == ["m1", "m2", "m3"]
    P1, P2, P3 = map(S, ["m1", "m2", "m3"])
    assert same(par.H, [[P1, -P2 * l * sp.sin(q_e), 0], [-P2 * l * sp.sin(q_e), P3 * l**2, 0],
                        [0, 0, J]])


def test_rigid_tr_robot():
    _, model, dyn, par = derived("rigid_tr")
    assert same(dyn.H, [[m1, -m2 * l * sp.sin(q_e)],
                        [-m2 * l * sp.sin(q_e), m_e1 * l**2 + m_e2 * l**2 / 3 + J]])
    assert same(dyn.C, [[0, -m2 * l * sp.cos(q_e) * qd_e], [0, 0]])
    assert same(dyn.g, [0, m2 * l * g0 * sp.cos(q_e)])
    assert same(dyn.K, sp.zeros(2, 2))
    assert same(dyn.D, sp.eye(2))
    assert not model.elastic


def test_mass_on_a_frictionless_surface():
    _, model, dyn, par = derived("mass")
    m = S("m")
    assert same(dyn.H, [[m]]) and same(dyn.C, [[0]]) and same(dyn.g, [0]) and same(dyn.D, [[1]])
    assert par.names == ["m"]


def test_two_masses_and_a_spring():
    _, model, dyn, par = derived("two_mass")
    m_1, m_2 = S("m_1"), S("m_2")
    assert model.coordinates == ["q_e", "q_m"] and model.motors == ["q_m"]
    assert same(dyn.H, [[m_2, 0], [0, m_1]])
    assert same(dyn.K * model.q, [k * (q_e - q_m), k * (q_m - q_e)])
    assert same(dyn.D, [[0], [1]])
    assert model.stiff_links == []


def test_rr_arm_is_generic_elastic_plant_under_gravity():
    _, model, dyn, par = derived("rr_elastic")
    assert model.motors == ["q_m1", "q_m2"] and model.elastic_links == ["q_e1", "q_e2"]
    assert dyn.g[0] != 0 and dyn.g[2] == 0          # gravity on the links, not the rotors
    assert par.names == ["m_p"] and par.kind == "physical"
