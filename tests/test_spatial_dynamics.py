"""Spatial arms from URDF (issue 19): the recursive dynamics (codegen/spatial/rnea.py) against
Pinocchio, an independent library that parses the URDF itself; the Christoffel-consistent C;
the base parameters; the URDF path against the Lagrange path on the same arm; bad input."""
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import runtime
from codegen.spatial import rnea
from codegen.plant import urdf
from codegen.spatial.base_parameters import base_parameters
from codegen.errors import ConfigError
from codegen.spatial.model import load as load_spatial

pin = pytest.importorskip("pinocchio")
DATA = Path(__file__).parent / "data"
ROBOTS = {   # the shipped arms, and one more (continuous joints, fingers fixed)
    "panda_elastic": None, "ur5_elastic": None,
    "kinova": ("example-robot-data:robots/kinova_description/robots/kinova.urdf",
               [f"j2s6s200_joint_{i}" for i in range(1, 7)]),
}


def _arm(name):
    """(our Arm, gravity, Pinocchio model with the same joints, the URDF's path)."""
    if ROBOTS[name] is None:
        sp, _ = load_spatial(name)
        arm, g = sp.arm, sp.gravity
    else:
        file, joints = ROBOTS[name]
        arm, g = urdf.load(urdf.resolve(file, DATA), joints), np.array([0.0, 0.0, -9.81])
    model = pin.buildModelFromUrdf(arm.path)
    others = [model.getJointId(n) for n in model.names[1:] if n not in arm.joints]
    if others:
        model = pin.buildReducedModel(model, others, pin.neutral(model))
    assert [model.names[i] for i in range(1, model.njoints)] == arm.joints
    model.gravity.linear = g
    return arm, g, model


def _pin_q(model, q):
    """Pinocchio's configuration: a continuous joint is (cos, sin)."""
    out = []
    for j, qi in zip(model.joints[1:], q):
        out += [np.cos(qi), np.sin(qi)] if j.nq == 2 else [qi]
    return np.array(out)


def _rel(a, b):
    return np.abs(np.asarray(a) - np.asarray(b)).max() / max(1.0, np.abs(b).max())


@pytest.mark.parametrize("name", list(ROBOTS))
def test_recursive_terms_equal_pinocchio(name):
    arm, g, model = _arm(name)
    data = model.createData()
    F = rnea.functions(arm, g)
    phi = rnea.phi_values(arm)
    n = len(arm.bodies)
    rng = np.random.default_rng(19)
    worst = dict.fromkeys(("H", "C", "Cv", "g", "tau", "Y"), 0.0)
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, n)
        qd, qd_r, qdd_r = (rng.uniform(-2, 2, n) for _ in range(3))
        qp = _pin_q(model, q)
        Hp = pin.crba(model, data, qp)
        Hp = np.triu(Hp) + np.triu(Hp, 1).T
        Cp = pin.computeCoriolisMatrix(model, data, qp, qd).copy()
        gp = pin.computeGeneralizedGravity(model, data, qp).copy()
        ref = Hp @ qdd_r + Cp @ qd_r + gp
        C = np.array(F["C"](q, qd, phi))
        for k, mine, theirs in [("H", F["H"](q, phi), Hp), ("C", C, Cp), ("Cv", C @ qd, Cp @ qd),
                                ("g", np.array(F["g"](q, phi)).ravel(), gp),
                                ("tau", np.array(F["tau_r"](q, qd, qd_r, qdd_r, phi)).ravel(), ref),
                                ("Y", np.array(F["Y"](q, qd, qd_r, qdd_r)) @ phi, ref)]:
            worst[k] = max(worst[k], _rel(np.array(mine), theirs))
    assert max(worst.values()) < 1e-10, worst


def _x(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def test_the_body_force_in_3_vectors_is_the_spatial_passivity_force():
    """rnea.passive_force (3-vectors, expanded) against f = I a_r + 1/2 [v x* I v_r + v_r x* I v
    - I (v x v_r)] with 6 x 6 spatial matrices, at random (not necessarily physical) parameters."""
    rng = np.random.default_rng(31)
    phi_s, v_s, vr_s, ar_s = (ca.SX.sym(k, m) for k, m in (("phi", 10), ("v", 6), ("vr", 6), ("ar", 6)))
    split = lambda u: (u[:3], u[3:])
    f = ca.Function("f", [phi_s, v_s, vr_s, ar_s], [ca.vertcat(*rnea.passive_force(
        phi_s, split(v_s), split(vr_s), split(ar_s)))])
    for _ in range(50):
        phi, v, vr, ar = rng.normal(size=10), rng.normal(size=6), rng.normal(size=6), rng.normal(size=6)
        m, h = phi[0], phi[1:4]
        I_o = np.array([[phi[4], phi[5], phi[7]], [phi[5], phi[6], phi[8]], [phi[7], phi[8], phi[9]]])
        I6 = np.block([[I_o, _x(h)], [_x(h).T, m * np.eye(3)]])
        crm = lambda u: np.block([[_x(u[:3]), np.zeros((3, 3))], [_x(u[3:]), _x(u[:3])]])
        crf = lambda u: -crm(u).T
        ref = I6 @ ar + 0.5 * (crf(v) @ I6 @ vr + crf(vr) @ I6 @ v - I6 @ crm(v) @ vr)
        assert _rel(np.array(f(phi, v, vr, ar)).ravel(), ref) < 1e-14


@pytest.mark.parametrize("name", ["panda_elastic", "ur5_elastic"])
def test_the_public_dynamics_close_the_regressor_identity(name):
    """runtime.dynamics: regressor @ values == H qdd_r + C qd_r + g, with Pinocchio's terms."""
    d = runtime.dynamics(name)
    arm, _, model = _arm(name)
    if "payload_m" in d.parameters:      # the plant's payload, added on Pinocchio's side by its own API
        v = dict(zip(d.parameters, d.values))
        sp, cfg = load_spatial(name)
        mass = v["payload_m"]
        com = np.array([v["payload_mcx"], v["payload_mcy"], v["payload_mcz"]]) / mass
        I_o = np.array([[v["payload_Ixx"], v["payload_Ixy"], v["payload_Ixz"]],
                        [v["payload_Ixy"], v["payload_Iyy"], v["payload_Iyz"]],
                        [v["payload_Ixz"], v["payload_Iyz"], v["payload_Izz"]]])
        I_c = I_o - mass * (com @ com * np.eye(3) - np.outer(com, com))
        frame = model.frames[model.getFrameId(sp.payload)]
        model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + \
            frame.placement.act(pin.Inertia(mass, com, I_c))
        assert mass > 0
    data = model.createData()
    rng = np.random.default_rng(7)
    n = len(d.coordinates)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, n)
        qd, qd_r, qdd_r = (rng.uniform(-2, 2, n) for _ in range(3))
        Hp = pin.crba(model, data, q)
        Hp = np.triu(Hp) + np.triu(Hp, 1).T
        ref = Hp @ qdd_r + pin.computeCoriolisMatrix(model, data, q, qd) @ qd_r + \
            pin.computeGeneralizedGravity(model, data, q)
        assert _rel(d.regressor(q, qd, qd_r, qdd_r) @ d.values, ref) < 1e-10


def test_dH_dt_minus_2C_is_skew_and_C_is_the_christoffel_matrix_along_a_trajectory():
    arm, g, _ = _arm("panda_elastic")
    n = len(arm.bodies)
    phi = ca.DM(rnea.phi_values(arm))
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    F = rnea.functions(arm, g)
    H = F["H"](q, phi)
    dH = ca.Function("dH", [q, qd], [ca.jtimes(H, q, qd)])
    dHdq = ca.Function("dHdq", [q], [ca.jacobian(ca.vec(H), q)])
    t = np.linspace(0.0, 2.0, 41)
    for tk in t:
        qk = np.sin(np.arange(1, n + 1) * tk) * 1.2
        qdk = np.cos(np.arange(1, n + 1) * tk) * 1.2 * np.arange(1, n + 1)
        C = np.array(F["C"](qk, qdk, phi))
        N = np.array(dH(qk, qdk)) - 2 * C
        assert np.abs(N + N.T).max() < 1e-12 * max(1.0, np.abs(N).max())
        # Christoffel: C_ij = sum_k 1/2 (dH_ij/dq_k + dH_ik/dq_j - dH_jk/dq_i) qd_k
        D = np.array(dHdq(qk)).reshape(n, n, n, order="F")      # D[i, j, k] = dH_ij / dq_k
        Cc = 0.5 * (np.einsum("ijk,k->ij", D, qdk) + np.einsum("ikj,k->ij", D, qdk)
                    - np.einsum("jki,k->ij", D, qdk))
        assert _rel(C, Cc) < 1e-12


@pytest.mark.parametrize("name,expected", [("panda_elastic", 43), ("ur5_elastic", 36)])
def test_base_parameters_are_the_regressors_rank_and_reproduce_it(name, expected):
    arm, g, model = _arm(name)
    data = model.createData()
    F = rnea.functions(arm, g)
    n = len(arm.bodies)
    names = [f"{p}_{b.joint}" for b in arm.bodies for p in urdf.PHI]
    bp = base_parameters(lambda *a: np.array(F["Y"](*a)), n, names)
    rng = np.random.default_rng(3)
    # the rank, independently: Pinocchio's own joint-torque regressor stacked at other states
    Wp = np.vstack([pin.computeJointTorqueRegressor(model, data, rng.uniform(-3, 3, n),
                                                    rng.uniform(-2, 2, n), rng.uniform(-2, 2, n))
                    for _ in range(80)])
    assert len(bp.index) == np.linalg.matrix_rank(Wp) == expected
    phi = rnea.phi_values(arm)
    K = bp.map()
    for _ in range(20):
        args = [rng.uniform(-3, 3, n)] + [rng.uniform(-2, 2, n) for _ in range(3)]
        Y = np.array(F["Y"](*args))
        assert _rel(Y[:, bp.index] @ (K @ phi), Y @ phi) < 1e-10
    report = bp.report()
    assert f"{expected} of {10 * n}" in report and "_base = " in report


def test_the_urdf_path_and_the_lagrange_path_give_the_same_dynamics():
    """rr_elastic written as a URDF (tests/data) against the plant file's energy path."""
    a = runtime.dynamics(str(DATA / "rr_elastic_urdf.toml"))
    b = runtime.dynamics("rr_elastic")
    assert a.coordinates == b.coordinates == ["q_e1", "q_e2"]
    rng = np.random.default_rng(5)
    for _ in range(50):
        q, qd, qd_r, qdd_r = (rng.uniform(-2, 2, 2) for _ in range(4))
        assert _rel(a.H(q), b.H(q)) < 1e-12
        assert _rel(a.C(q, qd), b.C(q, qd)) < 1e-12
        assert _rel(a.g(q), b.g(q)) < 1e-12
        assert _rel(a.regressor(q, qd, qd_r, qdd_r) @ a.values, b.regressor(q, qd, qd_r, qdd_r) @ b.values) < 1e-12
    # the payload's regressor column of its mass is the energy path's column of m_p
    pa, pb = a.parameters.index("payload_m"), b.parameters.index("m_p")
    q, qd, qd_r, qdd_r = (rng.uniform(-2, 2, 2) for _ in range(4))
    assert _rel(a.regressor(q, qd, qd_r, qdd_r)[:, pa], b.regressor(q, qd, qd_r, qdd_r)[:, pb]) < 1e-12


def _plant(tmp_path, model_extra, params=None, urdf_text=None):
    u = tmp_path / "arm.urdf"
    u.write_text(urdf_text or (DATA / "rr_elastic.urdf").read_text())
    body = ['[model]', 'urdf = "arm.urdf"', 'joints = ["q_e1", "q_e2"]'] + model_extra
    body += ["", "[parameters]"] + [f"{k} = {v}" for k, v in (params if params is not None else {
        "k_q_e1": 1.0, "k_q_e2": 1.0, "J_m_q_e1": 1.0, "J_m_q_e2": 1.0}).items()]
    p = tmp_path / "arm.toml"
    p.write_text("\n".join(body) + "\n")
    return str(p)


@pytest.mark.parametrize("extra,urdf_edit,match", [
    (['joints = ["q_e1", "q_e3"]'], None, "no joint 'q_e3'"),
    ([], ("type=\"fixed\"", "type=\"floating\""), "joint 'tip' is floating"),
    ([], ("<joint name=\"tip\" type=\"fixed\">", "<joint name=\"tip\" type=\"revolute\"><axis xyz=\"0 0 1\"/><limit lower=\"0\" upper=\"1\" effort=\"1\" velocity=\"1\"/>"),
     "joint 'tip' is movable but neither in joints nor locked"),
    (['estimate = "mass"'], None, "estimate must be one of"),
    (['estimate = "payload"'], None, "needs payload"),
    (['estimate = "payload"', 'payload = "base"'], None, "not moved by the actuated joints"),
    (['urdf2 = 1'], None, "urdf2"),
    ([], ("<robot", "<robbot"), "not a readable URDF"),
])
def test_bad_urdf_plants_get_one_line_naming_the_problem(tmp_path, extra, urdf_edit, match):
    text = (DATA / "rr_elastic.urdf").read_text()
    if urdf_edit:
        text = text.replace(*urdf_edit)
    lines = [x for x in extra if not x.startswith("joints")]
    p = _plant(tmp_path, lines, urdf_text=text)
    if any(x.startswith("joints") for x in extra):
        t = Path(p).read_text().replace('joints = ["q_e1", "q_e2"]', extra[0])
        Path(p).write_text(t)
    with pytest.raises(ConfigError, match=match):
        runtime.dynamics(p)


def test_a_chain_out_of_order_and_missing_numbers_are_refused(tmp_path):
    p = _plant(tmp_path, [])
    Path(p).write_text(Path(p).read_text().replace('["q_e1", "q_e2"]', '["q_e2", "q_e1"]'))
    with pytest.raises(ConfigError, match="not a serial chain in the order given"):
        runtime.dynamics(p)
    p = _plant(tmp_path, [], params={"k_q_e1": 1.0, "J_m_q_e1": 1.0, "J_m_q_e2": 1.0})
    with pytest.raises(ConfigError, match="missing k_q_e2"):
        runtime.dynamics(p)
    p = _plant(tmp_path, ['urdf_x = 1'])
    Path(p).write_text(Path(p).read_text().replace('urdf = "arm.urdf"', 'urdf = "no-such-dist:a.urdf"')
                       .replace("urdf_x = 1\n", ""))
    with pytest.raises(ConfigError, match="package 'no-such-dist' is not installed"):
        runtime.dynamics(p)


def test_a_prismatic_joint_and_a_tilted_axis_equal_pinocchio(tmp_path):
    """rr_elastic.urdf with its second joint prismatic along a tilted axis, and its first joint's
    origin rotated: H, C, g against Pinocchio at 100 random states."""
    text = (DATA / "rr_elastic.urdf").read_text()
    text = text.replace('<joint name="q_e2" type="revolute">', '<joint name="q_e2" type="prismatic">')
    text = text.replace('<origin xyz="0.6 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>',
                        '<origin xyz="0.6 0 0" rpy="0.3 -0.2 0.1"/>\n    <axis xyz="0.6 0 0.8"/>')
    text = text.replace('<origin xyz="0 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>',
                        '<origin xyz="0 0 0.1" rpy="0.5 0 0"/>\n    <axis xyz="0 0 1"/>', 1)
    assert text.count('type="prismatic"') == 1 and 'axis xyz="0.6 0 0.8"' in text
    path = tmp_path / "rp.urdf"
    path.write_text(text)
    arm = urdf.load(path, ["q_e1", "q_e2"])
    assert [b.kind for b in arm.bodies] == ["revolute", "prismatic"]
    model = pin.buildModelFromUrdf(str(path))
    model.gravity.linear = np.array([0.0, -9.81, 0.0])
    data = model.createData()
    F = rnea.functions(arm, [0.0, -9.81, 0.0])
    phi = rnea.phi_values(arm)
    rng = np.random.default_rng(2)
    for _ in range(100):
        q, qd = rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)
        Hp = pin.crba(model, data, q)
        Hp = np.triu(Hp) + np.triu(Hp, 1).T
        assert _rel(np.array(F["H"](q, phi)), Hp) < 1e-10
        assert _rel(np.array(F["C"](q, qd, phi)), pin.computeCoriolisMatrix(model, data, q, qd)) < 1e-10
        assert _rel(np.array(F["g"](q, phi)).ravel(), pin.computeGeneralizedGravity(model, data, q)) < 1e-10
