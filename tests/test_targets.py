"""The exported controller on the processors it is made for (issue 21): Cortex-M4F and -M7
builds of every shipped plant's adaptive controllers, the example on aarch64 under QEMU
against x86-64, the single-precision build's closed loop, static checks, missing toolchains."""
import re
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

import runtime
from codegen.plant.config import data_dir
from bench.deployed import example_errors
from runtime.standalone.export import export

pytestmark = pytest.mark.slow          # cross compiles every shipped plant's controllers
TOOLS = {"arm-none-eabi-gcc": "gcc-arm-none-eabi", "aarch64-linux-gnu-gcc": "gcc-aarch64-linux-gnu",
         "qemu-aarch64": "qemu-user", "cppcheck": "cppcheck"}
SHIPPED = sorted(p.stem for p in (data_dir() / "plants").glob("*.toml"))


def _need(*tools):
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:       # CI installs them (.ci/run); a developer's machine may not have them
        pytest.skip(f"missing {missing}: apt-get install {' '.join(TOOLS[t] for t in missing)}")


def _algorithms(plant):
    cfg = runtime.prepare(plant, "exact", True).cfg
    return ["exact", "approximated"] if cfg.model.get("transmissions") else ["exact"]


def test_every_shipped_plants_adaptive_controllers_build_for_cortex_m4_and_m7(tmp_path):
    """Every shipped plant's exports build for the Cortex-M4; the Cortex-M7 target (the same C
    under -mcpu=cortex-m7 -mfpu=fpv5-d16) for the TR-robot's (every plant's on M7 doubled the
    suite's longest compile for the same code)."""
    _need("arm-none-eabi-gcc")
    folders = [export(p, a, True, out=tmp_path / f"{p}_{a}", remedies=False)
               for p in SHIPPED for a in _algorithms(p)]

    def build(job):
        d, target = job
        return d, target, subprocess.run(["make", "-s", target], cwd=d, capture_output=True, text=True)
    jobs = [(d, "cortex-m4") for d in folders] + [(d, "cortex-m7") for d in folders if d.name.startswith("flexible_tr_")]
    assert len(jobs) > len(folders)
    with ThreadPoolExecutor(2) as pool:
        done = list(pool.map(build, jobs))
    for d, target, r in done:
        assert r.returncode == 0, (d.name, target, r.stderr[-1500:])
        total = re.search(r"^\s*(\d+)\s+(\d+)\s+(\d+)\s+\d+\s+\w+\s+\(TOTALS\)", r.stdout, re.M)
        assert total and int(total.group(1)) > 1000, r.stdout           # code [bytes]
        stacks = dict(re.findall(r"stack of \w+_(init|step): (\d+) bytes", r.stdout))
        assert set(stacks) == {"init", "step"} and 0 < int(stacks["init"]) and 0 < int(stacks["step"]), r.stdout
        assert (d / f"build-{target}" / f"lib{_prefix(d)}.a").is_file()


def _prefix(d: Path) -> str:
    return (d / ".actcrc-export").read_text().split()[0]


@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_the_aarch64_example_under_qemu_prints_the_x86_closed_loop(tmp_path, algorithm):
    _need("aarch64-linux-gnu-gcc", "qemu-aarch64")
    d = export("flexible_tr", algorithm, True, out=tmp_path / "c")
    subprocess.run(["make", "-s", "example", "aarch64"], cwd=d, check=True, capture_output=True)
    x86 = subprocess.run(["./example", "10", "1e-3"], cwd=d, check=True, capture_output=True, text=True).stdout
    arm = subprocess.run(["qemu-aarch64", "-L", "/usr/aarch64-linux-gnu", "./example-aarch64", "10", "1e-3"],
                         cwd=d, check=True, capture_output=True, text=True).stdout
    if shutil.which("file"):
        assert "aarch64" in subprocess.run(["file", "example-aarch64"], cwd=d, capture_output=True, text=True).stdout
    assert len(x86.splitlines()) == 10002
    assert arm == x86          # -std=c99: no FMA contraction; measured identical, bit for bit


@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_the_single_precision_controller_tracks_as_the_double_one(tmp_path, algorithm):
    """Float controller, double plant, the thesis's 60 s adaptive run of the flexible TR-robot.
    Measured: steady errors 7.30e-6 (exact) and 7.29e-6 (approximated) against the double
    build's 7.24e-6 and 7.26e-6; estimate errors 1.12e-4 and 9.2e-5 against 1.12e-4 and 9.1e-5."""
    s = runtime.prepare("flexible_tr", algorithm, True)
    res = {}
    for precision in ("double", "single"):
        d = export("flexible_tr", algorithm, True, out=tmp_path / precision, precision=precision)
        subprocess.run(["make", "-s", "example"], cwd=d, check=True, capture_output=True)
        res[precision] = example_errors(d, s, 60.0)
    (e_d, p_d), (e_s, p_s) = res["double"], res["single"]
    assert e_d < 1e-5 and e_s <= 1.1 * e_d          # the documented factor (measured 1.008, 1.004)
    assert p_s <= 1.1 * p_d + 1e-5


def test_the_single_precision_build_is_float_throughout_and_its_checks_read_float_bits(tmp_path):
    d = export("flexible_tr", "exact", True, out=tmp_path / "s", precision="single")
    h, c = (d / "controller.h").read_text(), (d / "controller.c").read_text()
    assert "double" not in h and "double" not in c
    assert "0x7f800000u" in c and "uint32_t" in c
    assert re.search(r"\b0\.0f\b", c) and not re.search(r"\b0\.0(?!f)\b", c)
    defaults = (d / "defaults.c").read_text()
    ctrl_lines = defaults.split("_plant_default_params")[0]
    assert all(v.endswith("f") or "HUGE_VALF" in v for v in re.findall(r"= ([^;]+);", ctrl_lines))
    casadi = (d / f"{_prefix(d)}_ctrl_casadi.c").read_text()
    assert "#define casadi_real float" in casadi and "#include <math.h>" not in casadi
    assert "#define sin sinf" in casadi
    # a NaN measurement is refused in float as in double (the C test of the checks)
    subprocess.run(["make", "-s", "example"], cwd=d, check=True, capture_output=True)
    r = subprocess.run(["./example", "--bench", "1000"], cwd=d, capture_output=True, text=True)
    assert r.returncode == 0 and re.match(r"step of \w+: median \d+ ns, max \d+ ns over 1001 samples", r.stdout)


@pytest.mark.parametrize("precision", ["double", "single"])
def test_the_hand_written_part_is_clean_under_strict_warnings_and_cppcheck(tmp_path, precision):
    _need("cppcheck")
    for algorithm in ("exact", "approximated"):
        d = export("flexible_tr", algorithm, True, out=tmp_path / algorithm, precision=precision)
        mine = ["controller.c", "defaults.c", "plant.c", "example.c"]
        for f in mine:
            r = subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic",
                                "-Wconversion", "-Wshadow", "-Wstrict-prototypes", "-Wmissing-prototypes",
                                "-c", "-o", "/dev/null", f], cwd=d, capture_output=True, text=True)
            assert r.returncode == 0, (f, r.stderr[-800:])
        r = subprocess.run(["cppcheck", "--quiet", "--enable=warning,style,performance,portability",
                            "--error-exitcode=1", *mine], cwd=d, capture_output=True, text=True)
        assert r.returncode == 0 and not r.stderr.strip(), r.stderr


@pytest.mark.parametrize("target,tool", [("cortex-m4", "ARM_CC"), ("cortex-m7", "ARM_CC"), ("aarch64", "AARCH64_CC")])
def test_a_missing_cross_toolchain_is_one_line_naming_the_package(tmp_path, target, tool):
    d = export("mass", "exact", True, out=tmp_path / "c")
    r = subprocess.run(["make", target, f"{tool}=no-such-compiler-x"], cwd=d, capture_output=True, text=True)
    assert r.returncode == 2
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "no-such-compiler-x not found: install the Debian package" in lines[0], r.stderr


def test_a_bad_precision_is_one_line_and_exit_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "actcrc", "export", "mass", "--precision", "half",
                        "--out", str(tmp_path / "x")], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        "error: precision must be 'single' or 'double', got 'half'"]
    assert not (tmp_path / "x").exists()
