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
