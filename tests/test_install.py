"""An install that works anywhere: the wheel (not editable) in a fresh virtual environment,
run from an empty folder; libraries in ./generated or $ACTCRC_GENERATED_DIR, results in
./results, the shipped plant files from the package data."""
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.slow


def _outputs(folder, names):
    """What the copy leaves out: tools' folders anywhere, the checkout's outputs at its top only
    (runtime/results is a package)."""
    top = Path(folder) == ROOT
    return [n for n in names if n in (".venv", ".git", "build", "__pycache__") or n.endswith(".egg-info")
            or (top and n in ("generated", "results", "exports", "site"))]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(the venv's bin folder, an environment for it) with the project's wheel installed."""
    tmp = tmp_path_factory.mktemp("install")
    src = tmp / "src"                 # built from a copy: the build writes build/ and egg-info
    shutil.copytree(ROOT, src, ignore=_outputs)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp / "dist"), str(src)],
                   check=True, capture_output=True, timeout=600)
    wheel = next((tmp / "dist").glob("actcrc-*.whl"))
    subprocess.run([sys.executable, "-m", "venv", str(tmp / "venv")], check=True, capture_output=True)
    py = tmp / "venv" / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          check=True, capture_output=True, text=True).stdout.strip()
    # the dependencies come from this environment (a .pth line adds its folder, without running
    # the .pth files there: the editable install of the checkout stays out)
    Path(site, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--ignore-installed", str(wheel)],
                   check=True, capture_output=True, timeout=600)
    env = {k: v for k, v in os.environ.items() if k not in ("ACTCRC_GENERATED_DIR", "PYTHONPATH")}
    return tmp / "venv" / "bin", env


def test_the_wheel_runs_from_an_empty_folder(installed, tmp_path):
    bin_, env = installed
    work = tmp_path / "empty"
    work.mkdir()

    def actcrc(*args):
        r = subprocess.run([str(bin_ / "actcrc"), *args], cwd=work, env=env, capture_output=True,
                           text=True, timeout=900)
        assert r.returncode == 0, (args, r.stdout, r.stderr)
        return r
    where = subprocess.run([str(bin_ / "python"), "-c", "import codegen, runtime; print(codegen.__file__)"],
                           cwd=work, env=env, capture_output=True, text=True, check=True).stdout
    assert str(ROOT) not in where and "site-packages" in where        # the installed copy
    actcrc("simulate", "mass", "--T", "1")
    assert list((work / "generated").glob("mass-*/meta.json"))
    assert (work / "results" / "mass_exact_adaptive_sampled.npz").exists()
    actcrc("export", "flexible_tr", "--out", "x")
    assert (work / "x" / "controller.h").exists()
    actcrc("figures", "2.1")
    assert (work / "results" / "report.md").exists()


def test_the_generated_dir_variable_is_honoured_by_generate_and_simulate(installed, tmp_path):
    bin_, env = installed
    lib = tmp_path / "libs"
    env = {**env, "ACTCRC_GENERATED_DIR": str(lib)}
    r = subprocess.run([str(bin_ / "actcrc"), "generate", "mass"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and list(lib.glob("mass-*/meta.json")), r.stderr
    r = subprocess.run([str(bin_ / "actcrc"), "simulate", "mass", "--T", "1", "--no-plot"], cwd=tmp_path,
                       env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and "building" not in r.stderr, r.stderr
    assert not (tmp_path / "generated").exists()


def test_the_wheel_installs_the_top_level_names_the_install_page_lists(installed):
    """What the wheel claims in site-packages is what docs/installation.md says it claims."""
    import re
    import zipfile
    bin_, _ = installed
    wheel = next((bin_.parent.parent / "dist").glob("actcrc-*.whl"))
    tops = {n.split("/")[0] for n in zipfile.ZipFile(wheel).namelist() if "/" in n}
    tops = {t for t in tops if not t.endswith((".dist-info", ".data"))}
    page = (ROOT / "docs" / "installation.md").read_text()
    table = page.split("The wheel installs these top-level packages:")[1].split("\n\n")[1]
    listed = set(re.findall(r"^\| `(\w+)`(?:, `(\w+)`)?", table, re.M))
    assert tops == {n for pair in listed for n in pair if n}
