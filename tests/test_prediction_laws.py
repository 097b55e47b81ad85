"""Composite adaptation and least squares with bounded-gain forgetting (issue 27): their right-hand
sides are the published equations at any state (against numpy here), the prediction's regressor
and torque satisfy W(q, qd, qdd_l) p = tau at the true parameters, the deployed filters are the
exact discretization under a held input. Bad requests get one line each. (What the laws are known
for: tests/test_law_properties.py.)"""
import numpy as np
import pytest

import runtime
from codegen.plant.config import ConfigError
from runtime import Controller, initial_state, prepare

pytestmark = pytest.mark.slow      # every test builds a law's library (make test-fast skips them)

URDF = "tests/data/rr_elastic_urdf.toml"
PLANTS = ["flexible_tr", URDF]


def _at(s, x_other, s_other):
    """The state ``x_other`` of ``s_other``'s layout moved into ``s``'s (blocks by name)."""
    x = initial_state(s)
    for b in s.signature.x:
        if b.name in s_other.signature.x:
            x[b.slice] = x_other[s_other.signature.x[b.name].slice]
    return x


def _random_states(s, rng, n=4):
    """States near the start, the links and motors moved, the filters and P random (P
    symmetric positive definite around diag(Gamma))."""
    sig = s.signature
    out = []
    for _ in range(n):
        x = initial_state(s)
        nq = sig.x["q"].size
        x[sig.x["q"].slice] += rng.normal(0, 0.2, nq)
        x[sig.x["qd"].slice] += rng.normal(0, 0.5, nq)
        x[sig.x["p_hat"].slice] *= 1 + rng.normal(0, 0.2, sig.x["p_hat"].size)
        for b in ("W_f", "tau_f"):
            x[sig.x[b].slice] = rng.normal(0, 1.0, sig.x[b].size)
        if "P" in sig.x:
            G = np.asarray(s.gains["Gamma"], float)
            A = rng.normal(0, 0.3, (G.size, G.size)) * np.sqrt(np.outer(G, G))
            P = np.diag(G) + A @ A.T / G.size
            x[sig.x["P"].slice] = P[np.triu_indices(G.size)]
        out.append(x)
    return out


def _P(x, sig, n):
    P = np.zeros((n, n))
    P[np.triu_indices(n)] = x[sig.x["P"].slice]
    return P + np.triu(P, 1).T


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("law", ["composite", "least_squares"])
def test_the_rates_are_the_published_equations_at_any_state(plant, law):
    """p_hat' = Gamma (W_r^T ed_r - W_f^T R e_p) (composite), P (W_r^T ed_r - W_f^T R e_p)
    (least squares), e_p = W_f p_hat - tau_f; P' = lambda(t) P - P W_f^T R W_f P with lambda(t) =
    lambda_0 (1 - |P|_F / k_0); W_f' = lambda_f (W - W_f), tau_f' = lambda_f (tau - tau_f). W_r^T
    ed_r is the gradient law's rate over its Gamma (the gradient law is checked elsewhere)."""
    s, g = prepare(plant, "exact", True, adaptation=law), prepare(plant, "exact", True)
    sig, gains = s.signature, s.gains
    Gam, R = np.asarray(g.gains["Gamma"], float), np.asarray(gains["R"], float)
    lam_f = gains["lambda_f"][0]
    n_p, n_l = Gam.size, len(s.lib.meta["links"])
    rng = np.random.default_rng(7)
    for k, x in enumerate(_random_states(s, rng)):
        t = 0.37 * k
        y = Controller(s).evaluate(t, x)
        grad = Controller(g).evaluate(t, _at(g, x, s))["p_hat_dot"] / Gam      # W_r^T ed_r
        p = x[sig.x["p_hat"].slice]
        Wf = x[sig.x["W_f"].slice].reshape(n_l, n_p)
        tf = x[sig.x["tau_f"].slice]
        e_p = Wf @ p - tf
        drive = grad - Wf.T @ (R * e_p)
        if law == "composite":
            want = Gam * drive
        else:
            P = _P(x, sig, n_p)
            want = P @ drive
            lam = gains["lambda_0"][0] * (1 - np.linalg.norm(P) / gains["k_0"][0])
            Pd = lam * P - P @ Wf.T @ np.diag(R) @ Wf @ P
            np.testing.assert_allclose(y["P_dot"], Pd[np.triu_indices(n_p)], rtol=1e-12,
                                       atol=1e-12 * np.abs(Pd).max())
        np.testing.assert_allclose(y["p_hat_dot"], want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
        # the filters' inputs: from the rates, W = W_f + W_f' / lambda_f, tau likewise
        W = Wf + y["W_f_dot"].reshape(n_l, n_p) / lam_f
        tau = tf + y["tau_f_dot"] / lam_f
        x0 = x.copy()
        x0[sig.x["W_f"].slice], x0[sig.x["tau_f"].slice] = 0.0, 0.0
        y0 = Controller(s).evaluate(t, x0)
        np.testing.assert_allclose(y0["W_f_dot"] / lam_f, W.ravel(), rtol=1e-12, atol=1e-12 * np.abs(W).max())
        # the prediction is exact at the true parameters: W(q, qd, qdd_l) p = tau
        np.testing.assert_allclose(W @ s.p_true, tau, rtol=1e-11, atol=1e-11 * np.abs(tau).max())


@pytest.mark.parametrize("law", ["composite", "least_squares"])
def test_the_deployed_filters_are_the_exact_discretization_under_a_held_input(law):
    """In the deployed mode W_f[k+1] = exp(-lambda_f h) W_f[k] + (1 - exp(-lambda_f h)) W[k],
    W[k] the sample's regressor (from y's continuous rate, W_f + W_f' / lambda_f)."""
    h = 1e-3
    r = runtime.simulate("flexible_tr", "exact", True, T=0.5, h=h, mode="deployed", adaptation=law)
    sig = r.signature
    lam = r.gains["lambda_f"][0]
    Wf, tf = sig.x.get(r.x, "W_f"), sig.x.get(r.x, "tau_f")
    W = Wf + sig.y.get(r.y, "W_f_dot") / lam
    tau = tf + sig.y.get(r.y, "tau_f_dot") / lam
    a = np.exp(-lam * h)
    for F, U in ((Wf, W), (tf, tau)):
        want = a * F[:-1] + (1 - a) * U[:-1]
        np.testing.assert_allclose(F[1:], want, rtol=1e-12, atol=1e-12 * np.abs(U).max())
    assert np.abs(W).max() > 0.1 and np.abs(tau).max() > 1.0        # the filters are driven


def test_bad_requests_get_one_line_each():
    for kw, match in [
            (dict(plant="rigid_tr"), "prediction error is on the spring torque K \\(q_m - q\\), and the plant is rigid"),
            (dict(measurement="model"), "zero by construction"),
            (dict(gains={"lambda_0": -1.0}), r"lambda_0\[0\]: must not be negative"),
            (dict(gains={"lambda_0": float("nan")}), "lambda_0"),
            (dict(gains={"k_0": 100.0}), r"k_0 = 100 is not above the initial gain's norm"),
            (dict(gains={"lambda_f": 0.0}), "lambda_f"),
            (dict(gains={"R": [1.0, -1.0]}), "R"),
    ]:
        plant = kw.pop("plant", "flexible_tr")
        with pytest.raises(ConfigError, match=match):
            prepare(plant, "exact", True, adaptation="least_squares", **kw)
    with pytest.raises(ConfigError, match="beyond half the sample rate"):
        runtime.simulate("flexible_tr", "exact", True, T=0.1, h=1e-2, adaptation="composite",
                         gains={"lambda_f": 400.0})
    with pytest.raises(ConfigError, match="the plant is rigid"):
        prepare("rigid_tr", "exact", True, adaptation="composite")


def test_the_exported_controller_checks_the_prediction_gains(tmp_path):
    """The export's init refuses (BAD_PARAMETER) a filter bandwidth beyond half the sample rate,
    a negative forgetting rate and a bound k_0 below |diag(Gamma)|_F; its defaults pass."""
    import subprocess
    from pathlib import Path
    from runtime.standalone.export import export
    d = export("flexible_tr", "exact", True, out=tmp_path / "c", adaptation="least_squares")
    P = next(f.name[:-len("_ctrl_casadi.c")] for f in d.glob("*_ctrl_casadi.c"))
    src = (Path(__file__).parent / "data" / "law_checks.c").read_text()
    (d / "law_checks.c").write_text(src.replace("@P@", P).replace("@M@", P.upper()))
    subprocess.run(["cc", "-std=c99", "-Wall", "-Werror", "-o", "law_checks", "law_checks.c", "controller.c",
                    "defaults.c", f"{P}_ctrl_casadi.c", "-lm"], cwd=d, check=True, capture_output=True)
    out = subprocess.run(["./law_checks"], cwd=d, check=True, capture_output=True, text=True).stdout.split()
    ok, bad = int(out[0]), int(out[1])
    assert ok == 0 and bad != 0
    assert [int(v) for v in out[2:]] == [bad, bad, bad]


def test_desired_compensation_is_its_formula_at_any_state():
    """p_hat' = Gamma W_d^T ed_r with W_d = W(q_d, qd_d, qd_d, qdd_d), the regressor on the desired
    path (runtime.dynamics's, the matrix form), and ed_r = qd_d + Lambda (q_d - q_l) - qd_l, at
    random states of the URDF arm (whose controller takes W^T v by a reverse pass instead)."""
    s = prepare(URDF, "exact", True, adaptation="desired_compensation")
    meta, sig = s.lib.meta, s.signature
    dyn = runtime.dynamics(URDF)
    cols = [dyn.parameters.index(n) for n in meta["p"]]
    li = [meta["coordinates"].index(c) for c in meta["links"]]
    Gam, Lam = np.asarray(s.gains["Gamma"], float), np.asarray(s.gains["Lambda"], float)
    desired = s.lib.function("desired")
    rng = np.random.default_rng(3)
    for k in range(4):
        t = 0.41 * k + 0.1
        x = initial_state(s)
        x[sig.x["q"].slice] += rng.normal(0, 0.2, sig.x["q"].size)
        x[sig.x["qd"].slice] += rng.normal(0, 0.5, sig.x["qd"].size)
        path = desired(t, [s.params[n] for n in meta["parameters"]], [s.trajectory[n] for n in meta["trajectory"]])
        q_d, qd_d, qdd_d = (np.array(path[i]).ravel() for i in range(3))
        q_l, qd_l = x[sig.x["q"].slice][li], x[sig.x["qd"].slice][li]
        ed_r = qd_d + Lam * (q_d - q_l) - qd_l
        W_d = dyn.regressor(q_d, qd_d, qd_d, qdd_d)[:, cols]
        want = Gam * (W_d.T @ ed_r)
        got = Controller(s).evaluate(t, x)["p_hat_dot"]
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
