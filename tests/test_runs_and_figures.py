"""Any plant from the command line; self-describing run files; a figure per run; rebuilds
that say so; identifiability of the estimates."""
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import runtime
from runtime.compiled.library import clean, prune
from runtime.results.reader import load_run

ROOT = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "actcrc"]


def cli(*args):
    return subprocess.run([*CLI, *args], cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_simulate_any_plant_from_the_cli_with_the_tomls_T_and_h(tmp_path):
    out = tmp_path / "r"
    p = cli("simulate", "two_mass", "--fixed", "--T", "1", "--out", str(out), "--csv")
    assert p.returncode == 0, p.stderr
    names = sorted(f.name for f in out.iterdir())
    assert names == ["two_mass_approximated_fixed_sampled.csv", "two_mass_approximated_fixed_sampled.npz",
                     "two_mass_approximated_fixed_sampled.png", "two_mass_exact_fixed_sampled.csv",
                     "two_mass_exact_fixed_sampled.npz", "two_mass_exact_fixed_sampled.png"]
    d = load_run(out / "two_mass_exact_fixed_sampled.npz")
    m = d.metadata
    assert m["plant"] == "two_mass" and m["algorithm"] == "exact" and m["adaptive"] is False
    assert m["mode"] == "sampled" and m["h"] == 1e-3 and m["T"] == 1.0 and m["fingerprint"]
    assert set(m["params"]) == {"m_1", "m_2", "k"} and set(m["gains"]) == {"Lambda", "kappa"}
    assert d.x.shape == (1001, 5) and d.state_names == ["q_e", "q_m", "q_e_dot", "q_m_dot", "q_e_r"]
    assert (out / "two_mass_exact_fixed_sampled.npz").stat().st_mode & 0o777 == 0o644
    csv = np.loadtxt(out / "two_mass_exact_fixed_sampled.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(csv[:, 1:6], d.x)
    # without --T the TOML's [simulation] decides (mass.toml: T = 30 s would be long; a file of ours)
    cfg = tmp_path / "cfg"
    shutil.copytree(ROOT / "configs" / "plants", cfg)
    path = cfg / "mass.toml"
    path.write_text(re.sub(r"\[simulation\][^\[]*", "[simulation]\nh = 2e-3\nT = 0.5\n\n", path.read_text()))
    p = cli("simulate", str(path), "--algorithm", "exact", "--out", str(tmp_path / "m"))
    assert p.returncode == 0, p.stderr
    d = load_run(tmp_path / "m" / "mass_exact_adaptive_sampled.npz")
    assert d.metadata["h"] == 2e-3 and d.metadata["T"] == 0.5 and d.x.shape[0] == 251
    p = cli("simulate", "mass", "--config-dir", str(cfg), "--algorithm", "exact", "--out", str(tmp_path / "m2"))
    assert p.returncode == 0 and load_run(tmp_path / "m2" / "mass_exact_adaptive_sampled.npz").metadata["T"] == 0.5


def test_simulate_cli_refusals_are_one_line():
    for args in (["simulate", "spong"], ["simulate", "--fixed"], ["simulate", "flexible_tr", "--mode", "warp"],
                 ["simulate", "flexible_tr", "--T", "0.001", "--h", "0.01"]):
        p = cli(*args)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, (args, p.stderr)


def test_a_run_plots_itself_with_title_labels_and_legends(tmp_path):
    r = runtime.simulate("flexible_tr", "exact", True, T=2.0, saturation={"u_s": 50.0})
    fig = r.plot()
    axes = fig.axes
    assert fig._suptitle.get_text() == "flexible_tr: exact adaptive, sampled, h = 0.001 s, T = 2 s"
    assert len(axes) == 5
    labels = [a.get_ylabel() for a in axes]
    assert all("[" in lab or "units" in lab for lab in labels), labels
    assert axes[-1].get_xlabel() == "t [s]"
    legend = [t.get_text() for t in axes[3].get_legend().get_texts()]
    assert "m1_hat" in legend and "m1 true = 15 kg" in legend
    # units by the coordinates' kinds and the plant file's labels
    assert labels[:4] == ["link position\n[m, rad]", "tracking error\n[m, rad]", "input (held)\n[N, Nm]",
                          "estimates\n[kg]"], labels
    # the estimates' axis shows the whole convergence from the start values
    lo, hi = axes[3].get_ylim()
    assert lo <= r.p_hat.min() and hi >= r.p_hat.max()
    # the error's log axis is not stretched to 1e-16 by the exact zero at t = 0
    assert axes[1].get_ylim()[0] > 1e-12
    # a clipped input axis says so
    assert any("axis clipped" in t.get_text() for t in axes[2].texts)
    assert "limit of u_s" in [t.get_text() for t in axes[2].get_legend().get_texts()]
    r.plot(tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 20_000
    import matplotlib.pyplot as plt
    plt.close(fig)


def test_a_grasps_figure_shows_the_true_values_change_when_the_plant_does():
    """Issue 45.11: a run whose plant changes at t = 1 s (m_e1 + 2 kg, a grasp) plots the true
    estimates stepping there (each of m1, m2, m3 gains 2 kg), not the values of the start; a
    periodic variation follows P (1 + a cos(w t)); a constant plant keeps its one line."""
    r = runtime.simulate("flexible_tr", "exact", True, T=2.0, plant_variation={"m_e1": {"change": 2.0, "at": 1.0}})
    te = r.true_estimates()
    assert np.array_equal(te[r.t < 1.0], np.tile(r.p_true, ((r.t < 1.0).sum(), 1)))
    assert np.allclose(te[r.t >= 1.0], r.p_true + 2.0, rtol=0, atol=1e-12)
    fig = r.plot()
    legend = [t.get_text() for t in fig.axes[3].get_legend().get_texts()]
    assert "m1 true: 15 to 17 kg" in legend and "m3 true: 3 to 5 kg" in legend
    w = runtime.simulate("flexible_tr", "exact", True, T=0.5, plant_variation={"m_e1": [0.1, 3.0]})
    dm = 0.1 * w.plant_params["m_e1"] * np.cos(3.0 * w.t)       # m1, m2, m3 each hold m_e1 once
    assert np.allclose(w.true_estimates(), w.p_true + dm[:, None], rtol=0, atol=1e-12)
    const = runtime.simulate("flexible_tr", "exact", True, T=0.2)
    assert np.array_equal(const.true_estimates(), np.tile(const.p_true, (const.t.size, 1)))
    import matplotlib.pyplot as plt
    plt.close(fig)


@pytest.mark.slow                   # several cold builds
def test_a_rebuild_says_so_and_superseded_libraries_are_removed(tmp_path):
    cfg = tmp_path / "cfg"
    shutil.copytree(ROOT / "configs" / "plants", cfg)
    gen = tmp_path / "gen"
    env_code = ("import os, runtime; os.environ['ACTCRC_GENERATED_DIR'] = {g!r}; "
                "runtime.simulate('two_mass', 'exact', False, T=0.01, config_dir={c!r})").format(g=str(gen), c=str(cfg))
    p = subprocess.run([sys.executable, "-c", env_code], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0 and "building two_mass (no library yet) ..." in p.stderr, p.stderr
    path = cfg / "two_mass.toml"
    base = path.read_text()
    for i in range(1, 5):                        # four model changes: only the newest three stay
        path.write_text(base.replace('name = "link mass"', f'name = "link mass {i}"'))
        p = subprocess.run([sys.executable, "-c", env_code], cwd=ROOT, capture_output=True, text=True)
        assert p.returncode == 0 and "building two_mass (model, options or generator changed)" in p.stderr, p.stderr
    libs = [d for d in gen.iterdir() if d.name.startswith("two_mass-")]
    assert len(libs) == 3
    assert len(clean(gen, keep=1)) == 2 and len([d for d in gen.iterdir() if d.name.startswith("two_mass-")]) == 1
    assert prune(gen, "two_mass", keep=1) == []


def test_identifiability_of_the_estimates_is_reported(tmp_path):
    r = runtime.simulate("flexible_tr", "exact", True, T=10.0)
    ex = r.excitation()
    assert ex["eigenvalues"].shape == (3,) and ex["eigenvalues"].min() > 0 and ex["unexcited"] == []
    # two unknown masses at the same point: the run cannot tell them apart
    cfg = tmp_path / "cfg"
    shutil.copytree(ROOT / "configs" / "plants", cfg)
    path = cfg / "flexible_tr.toml"
    text = path.read_text().replace('"k", "g0"]', '"k", "g0", "m_x"]', 1)
    text = text.replace('[[model.bodies]]\nname = "arm"', '[[model.bodies]]\nname = "payload 2"\nmass = "m_x"\n'
                        'position = ["l*sin(q_e)", "q_s + l*cos(q_e)"]\n\n[[model.bodies]]\nname = "arm"')
    text = text.replace("g0 = 0.0", "g0 = 0.0\nm_x = 1.0")
    path.write_text(text)
    r = runtime.simulate("flexible_tr", "exact", True, T=10.0, config_dir=cfg, estimate=["m_e1", "m_x"],
                         gains={"Gamma": [100.0, 100.0]}, p_hat0=[1.0, 0.5])
    ex = r.excitation()
    assert len(ex["unexcited"]) == 1
    d = ex["unexcited"][0]
    assert set(d) == {"m_e1", "m_x"} and abs(abs(d["m_e1"]) - abs(d["m_x"])) < 1e-3 and d["m_e1"] * d["m_x"] < 0
    with pytest.raises(runtime.ConfigError, match="adaptive runs"):
        runtime.simulate("flexible_tr", "exact", False, T=0.1).excitation()


@pytest.mark.parametrize("cut, message", [
    ("[model.trajectory]", "declares no trajectory parameters (is the desired trajectory missing?)"),
    ("[[model.transmissions]]", "['q_e'] neither driven nor elastically driven"),
])
def test_errors_point_at_the_cause(tmp_path, cut, message):
    from codegen.derive.dynamics import derive_plant
    from codegen.plant import config
    cfg = tmp_path / "cfg"
    shutil.copytree(ROOT / "configs" / "plants", cfg)
    path = cfg / "flexible_tr.toml"
    text = path.read_text()
    start = text.index(cut)
    end = text.index("\n\n", start)
    path.write_text(text[:start] + text[end:])
    with pytest.raises(runtime.ToolchainError, match=re.escape(message)):
        derive_plant(config.load("flexible_tr", cfg))
    with pytest.raises(runtime.SimulationError, match="the step is likely too large"):
        runtime.simulate("flexible_tr", "exact", True, T=10.0, h=2e-2)


def test_the_figure_says_held_only_where_the_input_is_held_and_names_the_plant_not_its_path(tmp_path):
    import matplotlib.pyplot as plt
    f = tmp_path / "my_mass.toml"
    f.write_text((ROOT / "configs" / "plants" / "mass.toml").read_text())
    r = runtime.simulate(str(f), "exact", True, T=1.0, mode="continuous")
    fig = r.plot()
    assert fig._suptitle.get_text().startswith("my_mass: exact adaptive, continuous")
    assert fig.axes[2].get_ylabel() == "input\n[N]" and fig.axes[0].get_ylabel() == "link position\n[m]"
    plt.close(fig)


def test_a_loaded_run_is_a_run(tmp_path):
    r = runtime.simulate("flexible_tr", "approximated", True, T=1.0)
    r.save(tmp_path / "r.npz")
    d = load_run(tmp_path / "r.npz")
    assert isinstance(d, runtime.Run)
    for name in ("t", "x", "u", "y", "p_true", "p_model", "theta", "p_hat", "link_error", "q_d"):
        np.testing.assert_array_equal(getattr(d, name), getattr(r, name), err_msg=name)
    assert (d.plant, d.algorithm, d.adaptive, d.mode, d.h, d.T, d.variant) == \
        (r.plant, r.algorithm, r.adaptive, r.mode, r.h, r.T, r.variant)
    assert d.metadata == r.metadata and d.metadata["p_hat0"] == [13.0, 1.5, 1.0]
    np.testing.assert_array_equal(d["m1_hat"], r["m1_hat"])
    np.testing.assert_array_equal(d.excitation()["M"], r.excitation()["M"])
    d.plot(tmp_path / "d.png")
    assert (tmp_path / "d.png").stat().st_size > 20_000


def test_simulate_no_plot_writes_no_figure(tmp_path):
    p = cli("simulate", "mass", "--T", "1", "--out", str(tmp_path), "--no-plot")
    assert p.returncode == 0, p.stderr
    assert sorted(f.name for f in tmp_path.iterdir()) == ["mass_exact_adaptive_sampled.npz"]


def test_a_run_reports_its_error_on_the_path_and_at_rest_apart():
    """Issue 45.11: the last 10 % of a run whose path ended long before shows the arm at rest;
    the error on the path is reported beside it. The rest starts at the path's end (knots)."""
    import numpy as np
    import runtime
    from runtime.compiled.metrics import final_error, path_and_rest_errors
    tr = runtime.Trajectory.through(np.array([[0.0, 0.0], [0.4, 0.3], [0.1, -0.2]]),
                                    {"velocity": [1.0, 1.0], "acceleration": [4.0, 4.0], "jerk": [40.0, 40.0]},
                                    joints=["q_s", "q_e"])
    T = round(tr.knots[-1] + 2.0, 3)
    r = runtime.simulate("flexible_tr", "exact", False, T=T, reference=tr)
    path, rest = path_and_rest_errors(r)
    e = np.abs(r.link_error).max(axis=1)
    after = r.t >= tr.knots[-1] - 1e-12                  # the path holds its end pose from its end
    first_rest = int(np.argmax(after))
    assert path == e[:first_rest].max() and rest == e[first_rest:].max()
    assert rest < path and final_error(r) <= rest
    circle = runtime.simulate("flexible_tr", "exact", False, T=1.0)     # the thesis's circle never rests
    path, rest = path_and_rest_errors(circle)
    assert np.isnan(rest) and path == np.abs(circle.link_error).max()
