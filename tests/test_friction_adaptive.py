"""Adaptive friction compensation (issue 42.2): the rotors' Coulomb and viscous coefficients
estimated online, f_hat' = Gamma Y(qd_m)^T (qd_mr - qd_m), Y = [tanh(qd_m / v_s), qd_m].

The Lyapunov function of the ideal continuous loop gains the term 1/2 f~^T Gamma_f^-1 f~ and its
derivative stays -ed_r^T kappa ed_r (docs/concepts/friction.md)."""
import subprocess

import numpy as np
import pytest

import runtime
from runtime import prepare

from conftest import ROOT
from test_lyapunov import lyapunov

FRICTION = """
[friction]
motor_coulomb = 1.0
motor_viscous = 0.3
velocity_scale = 0.05
compensate = "adaptive"

[gains.friction]
Gamma = [40.0, 20.0]
"""
TRUTH = np.array([1.0, 0.3])          # the rotor's f_c [Nm], f_v [Nm s/rad]


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    """The flexible TR-robot with Coulomb and viscous friction on its rotor, estimated."""
    d = tmp_path_factory.mktemp("friction_adaptive")
    f = d / "ftr_adaptive_friction.toml"
    f.write_text((ROOT / "configs" / "plants" / "flexible_tr.toml").read_text() + FRICTION)
    return str(f)


def _fr(run):
    return run.signature.x.get(run.x, "fr_hat")


@pytest.mark.slow                   # builds the plant's library with the estimates
def test_the_lyapunov_function_with_the_friction_estimates_never_increases(plant):
    """V = 1/2 (ed_r^T H ed_r + e_r^T K e_r + p~^T Gamma^-1 p~ + f~^T Gamma_f^-1 f~) along the
    continuous loop (h = 0.1 ms, the controller in every stage): it never rises beyond round-off
    and V(t) - V(0) is the integral of -ed_r^T kappa ed_r; the friction term is a real part of
    it (the estimates start at zero, 1 and 0.3 off)."""
    h = 1e-4
    run = runtime.simulate(plant, "exact", True, T=4.0, h=h, mode="continuous")
    s = prepare(plant, "exact", True)
    V, Vdot = lyapunov(run, s)
    ft = _fr(run) - TRUTH
    gam = np.array(s.signature.theta.get(s.theta, "Gamma_friction"))
    Vf = 0.5 * np.einsum("ni,i,ni->n", ft, 1 / gam, ft)
    V = V + Vf
    assert Vf[0] > 1e-3 and V[0] > 1.0
    assert np.diff(V).max() < 1e-9 * V[0], np.diff(V).max()
    integral = np.concatenate([[0], np.cumsum(0.5 * h * (Vdot[1:] + Vdot[:-1]))])
    assert np.abs(V - V[0] - integral).max() < 1e-5 * V[0]
    # without the friction term the same V is not a Lyapunov function of this loop
    Vn = V - Vf
    assert np.abs(Vn - Vn[0] - integral).max() > 1e-3 * Vf[0]


LINK_TEXT = (ROOT / "configs" / "plants" / "flexible_tr.toml").read_text() + FRICTION.replace(
    "compensate", "link_coulomb = { q_s = 0.5 }\nlink_viscous = { q_s = 0.2, q_e = 0.1 }\ncompensate").replace(
    "Gamma = [40.0, 20.0]", "Gamma = [40.0, 20.0, 40.0, 20.0, 40.0, 20.0]")


@pytest.mark.slow
def test_with_link_friction_too_every_coordinates_friction_is_estimated_and_v_never_increases(tmp_path):
    """Link-side friction beside the rotor's (the TR-robot's two links, Coulomb and viscous):
    "adaptive" estimates every coordinate's, a link's from the link's own error qd_lr - qd_l
    (W_r's friction columns: its Y(qd_l) on the link rows), so V with every estimate's term
    never rises along the continuous loop and V(t) - V(0) is the integral of -ed_r^T kappa ed_r;
    the same V without the links' terms is off balance by more than 1e-3 of V(0). A link's
    estimates start where [estimate] start names them."""
    text = LINK_TEXT
    f = tmp_path / "ftr_link_friction.toml"
    f.write_text(text)
    h = 1e-4
    s = prepare(str(f), "exact", True)
    names = s.signature.x["fr_hat"].names
    assert names == ("q_s_coulomb_hat", "q_s_viscous_hat", "q_e_coulomb_hat", "q_e_viscous_hat",
                     "q_m_coulomb_hat", "q_m_viscous_hat")
    truth = np.array([0.5, 0.2, 0.0, 0.1, 1.0, 0.3])
    gam = np.array(s.signature.theta.get(s.theta, "Gamma_friction"))
    run = runtime.simulate(str(f), "exact", True, T=2.0, h=h, mode="continuous")
    V, Vdot = lyapunov(run, s)
    ft = _fr(run) - truth
    terms = 0.5 * ft ** 2 / gam
    V = V + terms.sum(axis=1)
    integral = np.concatenate([[0], np.cumsum(0.5 * h * (Vdot[1:] + Vdot[:-1]))])
    assert np.diff(V).max() < 1e-9 * V[0], np.diff(V).max()
    assert np.abs(V - V[0] - integral).max() < 1e-5 * V[0]
    Vn = V - terms[:, :4].sum(axis=1)                      # without the links' terms
    assert np.abs(Vn - Vn[0] - integral).max() > 1e-3 * V[0]
    assert np.abs(_fr(run)[-1, :4]).max() > 0.01          # the links' estimates moved
    started = tmp_path / "ftr_link_friction_started.toml"
    started.write_text(text.replace("start = { m_e1 = 0.0 }", "start = { m_e1 = 0.0, q_s_coulomb = 0.4, q_m_viscous = 0.25 }"))
    r = runtime.simulate(str(started), "exact", True, T=0.01)
    assert _fr(r)[0].tolist() == [0.4, 0.0, 0.0, 0.0, 0.0, 0.25]


@pytest.mark.slow
def test_with_link_estimates_in_q_mr_its_derivatives_and_their_rates_are_the_time_derivatives(tmp_path):
    """The links' friction estimates enter q_mr (the elastic link's rows) and the stiff link's
    input: the exact algorithm's qd_mr and qdd_mr take their first and second rates. Along the
    continuous loop of the TR-robot with link and rotor friction, estimated, qd_mr and qdd_mr
    and every estimate's rate against central differences (from t = 0.5 s, O(h^2): halving the
    difference's step divides the mismatch by 3 to 5)."""
    f = tmp_path / "ftr_link_friction.toml"
    f.write_text(LINK_TEXT)
    h = 2e-4
    r = runtime.simulate(str(f), "exact", True, T=2.0, h=h, mode="continuous")
    sl = slice(2500, -2)

    def check(x, dx, what):
        cd, cd2 = (x[2:] - x[:-2]) / (2 * h), (x[4:] - x[:-4]) / (4 * h)
        err, err2 = np.abs(cd - dx[1:-1])[sl], np.abs(cd2 - dx[2:-2])[sl]
        scale = np.abs(dx).max()
        assert scale > 0 and err.max() < 1e-5 * scale, (what, err.max(), scale)
        assert 3.0 < err2.max() / err.max() < 5.0, (what, err2.max() / err.max())
    check(r["q_m_r"], r["q_m_r_dot"], "qd_mr")
    check(r["q_m_r_dot"], r["q_m_r_ddot"], "qdd_mr")
    rate = r.signature.y.get(r.y, "fr_hat_dot")
    for k, name in enumerate(r.signature.x["fr_hat"].names):
        if np.abs(rate[:, k]).max() > 1e-6:
            check(_fr(r)[:, k], rate[:, k], name)


@pytest.mark.slow
def test_the_friction_estimates_rates_are_their_derivatives_along_a_run(plant):
    """Continuous mode: the controller's f_hat' against central differences of f_hat along the
    run (O(h^2); past the first 20 ms, where the rotor starts through the tanh's knee and the
    rate's third derivative is 1e8 times larger); sampled mode: f_hat advances by its rate at t_n over the step (Euler), to the
    bit. Along 30 s of the thesis's path the estimated friction force F_hat(qd_m) approaches the
    rotor's (rms error 1.80 Nm over the first 5 s, 0.26 over the last, measured; the coefficients
    themselves need not converge: the path does not excite f_v apart from f_c), and the links
    track 3.7 times closer than with the friction left uncompensated (3.2e-4 against 1.2e-3 rad)."""
    h = 1e-4
    run = runtime.simulate(plant, "exact", True, T=1.0, h=h, mode="continuous")
    rate = run.signature.y.get(run.y, "fr_hat_dot")
    f = _fr(run)
    cd = (f[2:] - f[:-2]) / (2 * h)
    scale = np.abs(rate).max()
    later = run.t[1:-1] >= 0.02
    assert scale > 1e-2 and np.abs(cd - rate[1:-1])[later].max() < 1e-4 * scale
    s = runtime.simulate(plant, "approximated", True, T=0.5)
    fs, rs = _fr(s), s.signature.y.get(s.y, "fr_hat_dot")
    assert np.array_equal(fs[1:], fs[:-1] + s.h * rs[:-1])
    long = runtime.simulate(plant, "exact", True, T=30.0)
    qd = long.signature.x.get(long.x, "qd")[:, 2]
    Y = np.column_stack([np.tanh(qd / 0.05), qd])
    err = Y @ TRUTH - np.einsum("ni,ni->n", Y, _fr(long))

    def rms(a, b):
        m = (long.t >= a) & (long.t < b)
        return np.sqrt(np.mean(err[m] ** 2))
    assert rms(25, 30) < 0.25 * rms(0, 5)
    none = runtime.simulate(plant, "exact", True, T=30.0, friction="none")
    assert np.abs(long.link_error[-5000:]).max() < 0.5 * np.abs(none.link_error[-5000:]).max()


@pytest.mark.slow
def test_adaptive_friction_runs_in_every_mode_and_law_and_the_export_is_the_deployed_run(tmp_path):
    """With friction estimated on both links and the rotor: both algorithms in every mode each
    declares, the sigma law beside the gradient one (the friction estimates keep the gradient
    law), and the export: its params carry every estimate's gain, its example (double; and single
    precision compiled) equals the deployed run to 1e-12."""
    plant = str(tmp_path / "ftr_link_friction.toml")
    (tmp_path / "ftr_link_friction.toml").write_text(LINK_TEXT)
    for alg in ("exact", "approximated"):
        for mode in runtime.prepare(plant, alg, True).variant.loops:
            r = runtime.simulate(plant, alg, True, T=0.2, mode=mode)
            assert np.abs(_fr(r)[-1]).max() > 0, (alg, mode)
    sig = runtime.simulate(plant, "exact", True, T=0.2, adaptation="sigma")
    assert np.abs(_fr(sig)[-1]).max() > 0
    d = runtime.export(plant, "exact", True, out=tmp_path / "c")
    head = (d / "controller.h").read_text()
    assert "Gamma_friction_q_m_coulomb" in head and "Gamma_friction_q_s_viscous" in head
    subprocess.run(["make", "-s", "example"], cwd=d, check=True, capture_output=True)
    out = subprocess.run(["./example", "1", "1e-3"], cwd=d, check=True, capture_output=True, text=True)
    (tmp_path / "out.csv").write_text(out.stdout)
    a = np.loadtxt(tmp_path / "out.csv", delimiter=",", skiprows=1)
    r = runtime.simulate(plant, "exact", True, T=1.0, mode="deployed")
    ref = np.column_stack([r.t, r.x, r.u])
    scale = np.maximum(np.abs(ref).max(axis=0), 1e-12)
    assert (np.abs(a - ref) / scale).max() <= 1e-12
    f = runtime.export(plant, "approximated", True, out=tmp_path / "f", precision="single")
    subprocess.run(["make", "-s", "example"], cwd=f, check=True, capture_output=True)


@pytest.mark.slow
def test_on_mujoco_the_panda_with_rotor_friction_tracks_to_1e_3_when_the_law_estimates_it(tmp_path):
    """Issue 42's aim: the elastic Panda on MuJoCo (its friction dry, as it is), 1 Nm Coulomb and
    0.3 Nm s/rad viscous friction on every rotor, every payload parameter unknown from zero, 10 s
    of its path: with adaptive compensation max |e| after the first 2 s under 1e-3 rad and the
    payload mass within 5 %, both algorithms (measured 3.8e-4 rad and 1.0000 kg exact, 3.8e-4
    and 1.0000 approximated; the same run told nothing, friction "none", 3.6e-3: a library of its
    own, left to the report's extra-friction study, which has that column on MuJoCo). The gains:
    the composite law (its prediction error is the torque sensors' link-side equation, which the
    motors' friction does not enter: the gradient law with the same gains ends at 0.82 kg), the
    rotors' damping gains 30 times the shipped ones, the friction estimates' gain 1000."""
    p = tmp_path / "panda_friction_tuned.toml"
    p.write_text((ROOT / "tests" / "data" / "panda_friction.toml").read_text() + "\n[gains.friction]\nGamma = 1000.0\n")
    from codegen.plant import config
    k = list(config.load(str(p)).gains["adaptive"]["kappa"])
    gains = {"kappa": k[:7] + [30 * v for v in k[7:]]}
    kw = dict(T=10.0, mode="deployed", engine="mujoco", gains=gains, adaptation="composite")
    for alg in ("exact", "approximated"):
        r = runtime.simulate(str(p), alg, True, **kw)
        assert r.adaptation == "composite" and np.abs(r.signature.x.get(r.x, "fr_hat")[-1]).max() > 0.1
        e = np.abs(r.link_error[r.t >= 2.0]).max()
        m = r.p_hat[-1][r.meta["p"].index("payload_m")]
        assert e <= 1e-3 and abs(m - 1.0) <= 0.05, (alg, e, m)


@pytest.mark.slow
def test_the_prediction_laws_take_the_links_friction_out_of_the_torque_they_predict(tmp_path):
    """Composite adaptation's prediction error e_p = W_f p - tau_f on the TR-robot with friction on
    both links (compensated by the model's numbers, the truth's): at the true parameters it is
    round-off along the continuous loop (measured 4e-13 of tau_f's 181), since tau is the spring
    torque less the links' friction as the law has it; without that it would be the filtered
    friction, 0.5 Nm and more."""
    f = tmp_path / "ftr_link_model.toml"
    f.write_text((ROOT / "configs" / "plants" / "flexible_tr.toml").read_text() + "\n[friction]\n"
                 "link_coulomb = { q_s = 0.5 }\nlink_viscous = { q_s = 0.2, q_e = 0.1 }\ncompensate = \"model\"\n")
    r = runtime.simulate(str(f), "exact", True, T=1.0, h=1e-4, mode="continuous", adaptation="composite")
    s = prepare(str(f), "exact", True, adaptation="composite")
    p = np.array(s.lib.function("to_p")([r.plant_params[n] for n in s.lib.meta["parameters"]])).ravel()
    Wf, tf = r.signature.x.get(r.x, "W_f"), r.signature.x.get(r.x, "tau_f")
    e_p = np.einsum("nlp,p->nl", Wf.reshape(len(r.t), tf.shape[1], -1), p) - tf
    assert np.abs(tf).max() > 10 and np.abs(e_p).max() < 1e-9 * np.abs(tf).max()


def test_w_r_with_the_friction_columns_times_the_parameters_is_the_friction_extended_dynamics():
    """Issue 42's regressor identity, symbolically (exact, not to 1e-12): on the TR-robot with
    friction on both links and its rotor, estimated, the law's rows are
    [W_r | Y(qd)] [p_hat; f_hat] + K q_r + kappa ed_r with Y's columns tanh(qd_i / v_s,i) and qd_i
    in row i of each coordinate; and [W_r | Y] [p; f] is H qdd_r + C qd_r + g + F(qd) with the
    plant's own H, C, g and F."""
    import sympy as sp
    from codegen.derive.controller import Derivation, Variant
    from conftest import derived
    _, model, dyn, par = derived("flexible_tr")
    coords = ("q_s", "q_e", "q_m")
    d = Derivation(par, Variant("exact", True, friction=coords, friction_estimates=coords))
    q_r, qd_r, qdd_r = d._full_refs()
    qd = sp.Matrix(d.qd)
    n = len(model.coordinates)

    def columns(vs):                             # the friction columns, built here by hand
        Y = sp.zeros(n, 2 * len(coords))
        for k, c in enumerate(coords):
            i = model.coordinates.index(c)
            Y[i, 2 * k], Y[i, 2 * k + 1] = sp.tanh(qd[i] / vs[c]), qd[i]
        return Y
    Yf = columns(dict(zip(d.fr, (row[2] for row in d.fr_model))))
    fhat = sp.Matrix(sum(d.frh, []))
    W, Y0 = par.regressor(qd_r, qdd_r, q_r)
    rows = d.law() - (W * sp.Matrix(par.p) + Y0 + par.K * q_r + sp.diag(*d.kap) * (qd_r - qd))
    assert (rows - Yf * fhat).applyfunc(sp.simplify) == sp.zeros(n, 1)
    # at the plant's own numbers: the friction-extended dynamics
    f_true = sp.Matrix([s for row in d.fr_true for s in row[:2]])
    vs_true = {c: row[2] for c, row in zip(d.fr, d.fr_true)}
    F = sp.Matrix([f_true[2 * coords.index(c)] * sp.tanh(qd[model.coordinates.index(c)] / vs_true[c])
                   + f_true[2 * coords.index(c) + 1] * qd[model.coordinates.index(c)] if c in coords else 0
                   for c in model.coordinates])
    lhs = (W * sp.Matrix(par.p) + Y0).subs(dict(zip(par.p, par.to_p))) + columns(vs_true) * f_true
    rhs = dyn.H * qdd_r + dyn.C * qd_r + dyn.g + d.friction("truth")
    assert (lhs - rhs).applyfunc(sp.simplify) == sp.zeros(n, 1)
    assert (d.friction("truth") - F).applyfunc(sp.simplify) == sp.zeros(n, 1)
