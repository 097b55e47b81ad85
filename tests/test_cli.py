"""The command line: show, and one readable error with exit code 2."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def cli(*args):
    return subprocess.run([sys.executable, "-m", "runtime.cli", *args], cwd=ROOT,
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


def test_gains_command_prints_lqr_gains_and_refuses_a_bad_point():
    p = cli("gains", "flexible_tr")
    assert p.returncode == 0 and "Lambda = [" in p.stdout and "kappa = [" in p.stdout and "LQR" in p.stdout
    p = cli("gains", "flexible_tr", "--q0", "1", "2")
    assert p.returncode == 2 and "q0: expected 3 values, got 2" in p.stderr
