"""Generated code: deterministic, named by what determines it, never stale, never half-built."""
import filecmp
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import runtime
from codegen.plant import config
from codegen.emit.build import build
from codegen.emit.fingerprint import is_valid, library_dir

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow                   # two cold builds
def test_generation_is_byte_identical_across_processes(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out, seed in ((a, "1"), (b, "2")):
        env = dict(os.environ, PYTHONHASHSEED=seed)
        subprocess.run([sys.executable, "-c", f"from codegen.emit.build import build; build('flexible_tr', out_dir='{out}')"],
                       cwd=ROOT, env=env, check=True)
    # the library folders (beside them, .objects: the compiled objects reused by content)
    (da,), (db,) = ([p for p in d.iterdir() if not p.name.startswith(".")] for d in (a, b))
    assert da.name == db.name
    names = sorted(str(p.relative_to(da)) for p in da.rglob("*") if p.is_file())
    assert names == sorted(str(p.relative_to(db)) for p in db.rglob("*") if p.is_file())
    assert {"flexible_tr_plant.c", "flexible_tr_exact_adaptive.c", "flexible_tr.h", "loops.c", "meta.json",
            "libflexible_tr.so", "deploy/exact_adaptive/single/controller.c",
            "deploy/exact_adaptive/controller.c"} <= set(names)
    for n in names:
        assert filecmp.cmp(da / n, db / n, shallow=False), n


def test_a_parameter_change_in_the_config_changes_the_result(tmp_path, monkeypatch):
    cfg_dir = tmp_path / "configs"
    shutil.copytree(ROOT / "configs" / "plants", cfg_dir)
    base = runtime.simulate("flexible_tr", "exact", False, T=2.0, config_dir=cfg_dir)
    path = cfg_dir / "flexible_tr.toml"
    path.write_text(path.read_text().replace("k = 4980.0", "k = 199.2"))
    soft = runtime.simulate("flexible_tr", "exact", False, T=2.0, config_dir=cfg_dir)
    assert np.abs(soft.u - base.u).max() > 1.0
    # the same run with k passed explicitly gives the same numbers: the config value was used
    same = runtime.simulate("flexible_tr", "exact", False, T=2.0, params={"k": 199.2})
    assert np.array_equal(same.u, soft.u)


def test_a_model_change_builds_a_new_library(tmp_path, monkeypatch):
    cfg_dir, out = tmp_path / "configs", tmp_path / "gen"
    shutil.copytree(ROOT / "configs" / "plants", cfg_dir)
    monkeypatch.setenv("ACTCRC_GENERATED_DIR", str(out))
    r1 = runtime.simulate("rigid_tr", "exact", False, T=1.0, config_dir=cfg_dir)
    path = cfg_dir / "rigid_tr.toml"
    path.write_text(path.read_text().replace('inertia = "m_e2*l**2/12"', 'inertia = "m_e2*l**2/3"'))
    r2 = runtime.simulate("rigid_tr", "exact", False, T=1.0, config_dir=cfg_dir)
    assert len(list(out.glob("rigid_tr-*"))) == 2
    assert np.abs(r2.u - r1.u).max() > 1e-3


def test_a_library_whose_checksum_does_not_match_is_rebuilt(tmp_path):
    cfg = config.load("mass")
    d = build("mass", out_dir=tmp_path)
    dest, fp = library_dir(cfg, tmp_path)
    assert d == dest and is_valid(dest, fp)
    lib = dest / "libmass.so"
    lib.write_bytes(lib.read_bytes()[:-16] + b"\0" * 16)          # corrupt it
    assert not is_valid(dest, fp)
    build("mass", out_dir=tmp_path)
    assert is_valid(dest, fp)


def test_unchanged_rebuild_is_a_no_op(tmp_path):
    d = build("mass", out_dir=tmp_path)
    mtime = (d / "meta.json").stat().st_mtime_ns
    assert build("mass", out_dir=tmp_path) == d
    assert (d / "meta.json").stat().st_mtime_ns == mtime


def test_the_same_model_under_another_file_name_reuses_its_library(tmp_path):
    """Libraries are keyed by the model's content: a copy of a plant file under another name
    builds nothing."""
    first = runtime.prepare("two_mass", "exact", False).lib.dir
    f = tmp_path / "my_two_mass.toml"
    f.write_text((ROOT / "configs" / "plants" / "two_mass.toml").read_text().replace("m_1 = ", "m_1 =  "))
    r = subprocess.run([sys.executable, "-c", f"import runtime; print(runtime.prepare({str(f)!r}).lib.dir)"],
                       cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0 and "building" not in r.stderr, r.stderr
    assert r.stdout.strip() == str(first)


def test_the_suite_builds_into_a_temporary_folder_not_the_users():
    from codegen.plant.config import ROOT as root, generated_dir
    assert generated_dir().resolve() != (root / "generated").resolve()
    assert runtime.prepare("mass", "exact", False).lib.dir.parent == generated_dir()


def test_c_lives_in_template_files_only():
    """Every C file is rendered from codegen/emit/templates by Jinja2 with StrictUndefined: the
    Python sources hold no C statements, and a template missing a value is an error."""
    import re
    import jinja2
    from codegen.emit.csource import render
    c_like = re.compile(r'#include|#pragma|for \(i = 0|casadi_real\*|double [a-z_]+\[|->\{|\);\\n|'
                        r'static (int|double|void) ')
    for pkg in ("codegen", "runtime", "studies", "bench", "actcrc"):
        for f in (ROOT / pkg).glob("*.py"):
            hits = [ln for ln in f.read_text().splitlines() if c_like.search(ln)]
            assert not hits, (f.name, hits[:3])
    with pytest.raises(jinja2.UndefinedError):
        render("export/defaults.c", P="x", source="y", params=[])      # plant_params missing


@pytest.mark.slow                   # cold builds
def test_a_rebuild_whose_c_is_unchanged_reuses_every_object_and_gives_the_same_library(tmp_path, monkeypatch):
    """The object cache (generated/.objects) keys objects by the preprocessed source and flags:
    a library rebuilt after a generator change that leaves its C alone compiles nothing, and its
    shared object is byte-identical to the cold one; large files compile at -O1."""
    from codegen.emit import build as b
    d = b.build("flexible_tr", out_dir=tmp_path)
    cold = (d / "libflexible_tr.so").read_bytes()
    objects = sorted((tmp_path / ".objects").glob("*.o"))
    assert objects
    shutil.rmtree(d)
    calls = []
    real = b.subprocess.run

    def spy(args, *a, **k):
        if args[:1] == ["gcc"] and "-c" in args:
            calls.append(args)
        return real(args, *a, **k)
    monkeypatch.setattr(b.subprocess, "run", spy)
    d2 = b.build("flexible_tr", out_dir=tmp_path)
    assert not calls and (d2 / "libflexible_tr.so").read_bytes() == cold
    assert b.opt_flags(b.LARGE_SOURCE)[0] == "-O1" and b.opt_flags(b.LARGE_SOURCE - 1)[0] == "-O2"


@pytest.mark.slow                   # one cold build, two processes
def test_two_processes_asking_for_one_library_at_once_both_get_it_and_one_builds_it(tmp_path):
    """A file lock around each build (codegen.processes.build_lock): the second process waits
    for the first's build and loads it; no second build, no second folder, both the same one."""
    code = ("import sys; from runtime.compiled.library import get_library; "
            f"lib, _ = get_library('flexible_tr', out_dir={str(tmp_path)!r}); print(lib.dir)")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    procs = [subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [e for _, e in outs]
    dirs = {o.strip() for o, _ in outs}
    assert len(dirs) == 1, dirs
    errs = "".join(e for _, e in outs)
    assert errs.count("building flexible_tr (") == 1, errs
    assert errs.count("waiting for another process building flexible_tr") == 1, errs
    libs = [d for d in tmp_path.iterdir() if d.is_dir() and d.name.startswith("flexible_tr-")]
    assert [str(d) for d in libs] == list(dirs) and not list(tmp_path.glob(".tmp-*"))
