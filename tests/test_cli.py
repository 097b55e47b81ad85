"""The command line: show, and one readable error with exit code 2."""
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def cli(*args):
    return subprocess.run([sys.executable, "-m", "actcrc", *args], cwd=ROOT,
                          capture_output=True, text=True)


def test_show_prints_matrices_plain_and_latex():
    p = cli("show", "flexible_tr")
    assert p.returncode == 0
    for name in ("H =", "C =", "g =", "K_k =", "D =", "W_r (p = [m1, m2, m3], lumped)"):
        assert name in p.stdout
    p = cli("show", "rigid_tr", "--latex", "--parameterization", "physical")
    assert p.returncode == 0 and "\\sin" in p.stdout and "W_r (p = [m_e1], physical)" in p.stdout


def test_unknown_plant_is_one_line_exit_2():
    p = cli("show", "flexibel_tr")
    assert p.returncode == 2
    assert "did you mean 'flexible_tr'" in p.stderr
    assert "Traceback" not in p.stderr


def test_help():
    p = cli("--help")
    assert p.returncode == 0 and "generate" in p.stdout and "simulate" in p.stdout


def test_main_job_writes_table_runs_and_plots(tmp_path):
    p = cli("simulate", "--T", "2", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    assert "exact" in p.stdout and "approximated" in p.stdout and "true p = [15.0000 3.5000 3.0000]" in p.stdout
    for name in ("headline_exact.npz", "headline_approximated.npz", "headline.png", "headline.txt"):
        assert (tmp_path / name).stat().st_size > 0
    import numpy as np
    with np.load(tmp_path / "headline_exact.npz") as z:
        assert z["x"].shape == (2001, 11) and list(z["state_names"])[6:9] == ["m1_hat", "m2_hat", "m3_hat"]


@pytest.mark.slow                   # derives the plant in a new process
def test_gains_command_prints_lqr_gains_and_refuses_a_bad_point():
    p = cli("gains", "flexible_tr")
    assert p.returncode == 0 and "Lambda = [" in p.stdout and "kappa = [" in p.stdout and "LQR" in p.stdout
    assert "discrete LQR at h = 0.001 s" in p.stdout and "verified" in p.stdout     # the file's h
    p = cli("gains", "flexible_tr", "--continuous")
    assert p.returncode == 0 and "the thesis's continuous LQR" in p.stdout
    p = cli("gains", "flexible_tr", "--q0", "1")          # neither one per link (2) nor per coordinate (3)
    assert p.returncode == 2 and "q0: one value per link (2: ['q_s', 'q_e']) or per coordinate (3:" in p.stderr


def test_negative_numbers_parse_and_are_refused_by_the_check_that_owns_them(tmp_path):
    p = cli("simulate", "mass", "--h", "-1e-3", "--T", "1", "--out", str(tmp_path))
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1
    assert "h: must be positive, got -0.001" in p.stderr and "expected one argument" not in p.stderr


@pytest.mark.slow                   # rr_elastic
def test_the_gains_note_names_the_operating_point_it_used():
    p = cli("gains", "rr_elastic")     # links at 0 under gravity: the motors deflected to hold them
    assert p.returncode == 0 and "note:" not in p.stderr, p.stderr
    assert "linearized at rest at q0 = [0, 0, " in p.stdout and "motors where the springs hold" in p.stdout


def test_one_failing_algorithm_does_not_stop_the_other(tmp_path, monkeypatch, capsys):
    import importlib
    rs = importlib.import_module("runtime.simulation.simulate")      # the module of runtime.simulate
    from actcrc import cli as cmd
    real = rs.simulate

    def flaky(plant, algorithm, *a, **k):
        if algorithm == "approximated":
            raise rs.SimulationError("flexible_tr approximated_adaptive (sampled): u_e exceeded the "
                                     "bound 1e+09 at t = 0.5 s", None)
        return real(plant, algorithm, *a, **k)
    monkeypatch.setattr(rs, "simulate", flaky)
    code = cmd.main(["simulate", "flexible_tr", "--T", "1", "--out", str(tmp_path), "--no-plot"])
    err = capsys.readouterr().err
    assert code == 2 and "u_e exceeded the bound" in err and "1 of 2 run(s) failed" in err
    assert ".result" not in err
    assert sorted(f.name for f in tmp_path.iterdir()) == ["flexible_tr_exact_adaptive_sampled.npz"]


@pytest.mark.slow                   # CLI runs and an export
def test_simulate_and_export_default_to_the_adaptive_controller(tmp_path):
    p = cli("simulate", "--help")
    assert "the adaptive controller (default)" in p.stdout and "default: both" in p.stdout
    p = cli("export", "--help")
    assert "the adaptive controller (default)" in p.stdout and "--fixed" in p.stdout
    p = cli("export", "two_mass", "--out", str(tmp_path / "c"))
    assert p.returncode == 0, p.stderr
    assert "two_mass_exact_adaptive" in (tmp_path / "c" / "controller.h").read_text()


def test_the_result_table_keeps_its_columns_apart_and_names_every_value(tmp_path):
    p = cli("simulate", "flexible_tr", "--T", "0.5", "--no-plot", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    import re
    rows = [re.split(r"\s{2,}", ln.strip()) for ln in p.stdout.splitlines()[:3]]
    assert rows[0] == ["run", "max |e| on the path", "at rest", "last 10 %", "peak |u|", "p_hat(T)"]
    for run, err, rest, last, peak, p_hat in rows[1:]:
        float(err), float(last)     # numbers of their own, not run into the next column
        assert rest == "-"          # the circle never rests
        assert peak.startswith("u_s=") and ", u_e=" in peak
        assert all(f"{n}=" in p_hat for n in ("m1", "m2", "m3")), p_hat


def test_the_excitation_report_is_printed_only_when_asked(tmp_path):
    """An adaptive run's excitation (one regressor evaluation per sample) costs more than the run
    on a 7-axis arm: ``simulate`` computes it with ``--excitation`` only."""
    args = ("simulate", "rigid_tr", "--T", "0.5", "--no-plot", "--out", str(tmp_path))
    p = cli(*args)
    assert p.returncode == 0, p.stderr
    assert "excitation of the estimates" not in p.stdout and "rigid_tr exact adaptive" in p.stdout
    p = cli(*args, "--excitation")
    assert p.returncode == 0, p.stderr
    assert "excitation of the estimates (exact): eigenvalues of sum W_r^T W_r h = [" in p.stdout
