"""The layout contract: every vector is named blocks, read by name, the same in meta.json,
the generated C header and the runtime; meta.json is covered by a checksum; the runtime
stays thin."""
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import runtime
from codegen.plant import config
from codegen.emit.fingerprint import fingerprint, is_valid, library_dir
from conftest import BUILT_PLANTS
from runtime.compiled.library import get_library

ROOT = Path(__file__).resolve().parent.parent


def _variants(plant):
    lib, _ = get_library(plant)
    return lib, sorted(lib.variants)


@pytest.mark.parametrize("plant", BUILT_PLANTS)
def test_every_output_block_of_evaluate_has_the_length_its_names_say(plant):
    lib, names = _variants(plant)
    for vname in names:
        algorithm, kind = vname.split("_")[:2]
        c = runtime.load_controller(plant, algorithm, kind == "adaptive")
        sig = c.signature
        out = c.evaluate(0.1, runtime.initial_state(c.setup))
        assert out["y"].size == sig.y.size == len(sig.y.names)
        assert out["u"].size == sig.u.size and out["z_next"].size == sig.z.size
        for b in sig.y:
            assert out[b.name].shape == (b.size,) == (len(b.names),), (vname, b)
        if kind == "adaptive":    # exactly the estimate rates, one per estimate
            assert list(sig.y["p_hat_dot"].names) == [f"{p}_hat_dot" for p in lib.meta["p"]]
            assert out["p_hat_dot"].size == len(lib.meta["p"])
        else:
            assert "p_hat_dot" not in out
        offsets = [b.offset for b in sig.x]
        assert offsets == sorted(offsets) and sum(b.size for b in sig.x) == sig.x.size


def test_p_hat_dot_is_the_adaptation_law_and_not_the_desired_path():
    c = runtime.load_controller("flexible_tr", "exact", True)
    x = runtime.initial_state(c.setup)
    out = c.evaluate(0.0, x)
    assert out["p_hat_dot"].size == 3
    # the record of the desired path is a block of its own
    np.testing.assert_allclose(out["q_ld"], [0.75089, 0.48552], atol=1e-5)
    # p_hat' = Gamma W_r^T ed_r is what the dynamics integrate: compare with xdot's p_hat block
    dyn = c.setup.lib.function(f"dyn_{c.setup.name}")
    xd = np.array(dyn(0.0, x, out["u"], c.setup.theta)).ravel()
    np.testing.assert_allclose(c.signature.xdot.get(xd, "p_hat_dot"), out["p_hat_dot"], rtol=1e-12)


def test_theta_is_packed_by_block_and_a_wrong_block_is_refused():
    s = runtime.prepare("flexible_tr", "exact", True)
    th = s.signature.theta
    np.testing.assert_array_equal(th.get(s.theta, "Gamma"), s.gains["Gamma"])
    np.testing.assert_array_equal(th.get(s.theta, "Lambda"), s.gains["Lambda"])
    assert list(th["plant"].names) == s.lib.meta["parameters"]
    with pytest.raises(runtime.ConfigError, match="block 'kappa'"):
        th.pack({**th.unpack(s.theta), "kappa": [1.0, 2.0]})
    with pytest.raises(runtime.ConfigError, match="no block"):
        th.pack({**th.unpack(s.theta), "Gama": [1.0]})


def test_the_generated_header_states_the_same_layout_and_compiles(tmp_path):
    lib, names = _variants("flexible_tr")
    header = lib.dir / lib.meta["header"]
    text = header.read_text()
    macros = dict(re.findall(r"#define (\w+) (\d+)", text))
    for vname in names:
        sig = lib.variants[vname].signature
        for vec in ("x", "theta", "z", "u", "y"):
            layout = getattr(sig, vec)
            pre = f"FLEXIBLE_TR_{vname.upper()}_{vec.upper()}"
            assert int(macros[f"{pre}_LEN"]) == layout.size
            for b in layout:
                assert int(macros[f"{pre}_{b.name.upper()}"]) == b.offset
                assert int(macros[f"{pre}_{b.name.upper()}_LEN"]) == b.size
    for name, code in lib.meta["status"].items():
        assert f"FLEXIBLE_TR_{name.upper()} = {code}" in text
    src = tmp_path / "use.c"
    src.write_text(f'#include "{header}"\nint main(void) {{ return FLEXIBLE_TR_EXACT_ADAPTIVE_X_P_HAT '
                   "== 6 && FLEXIBLE_TR_OK == 0 ? 0 : 1; }\n")
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "-pedantic", "-o", str(tmp_path / "use"),
                    str(src)], check=True)
    assert subprocess.run([str(tmp_path / "use")]).returncode == 0


def test_an_edited_meta_json_is_not_loaded(tmp_path):
    out = tmp_path / "gen"
    cfg = config.load("two_mass")
    from codegen.emit.build import build
    d = build("two_mass", out_dir=out)
    dest, fp = library_dir(cfg, out)
    assert d == dest and is_valid(dest, fp)
    meta = json.loads((d / "meta.json").read_text())
    v = meta["variants"]["exact_adaptive"]["signature"]["x"]
    v[0]["names"] = list(reversed(v[0]["names"]))          # valid JSON, wrong layout
    (d / "meta.json").write_text(json.dumps(meta, indent=1, sort_keys=True))
    assert not is_valid(dest, fp)


def test_every_file_of_codegen_enters_the_fingerprint(tmp_path):
    # on a copy of codegen/: a probe in the tree itself would change the fingerprint that the
    # suite's other workers compute at the same moment
    model = config.load("two_mass").model
    tree = tmp_path / "codegen"
    shutil.copytree(ROOT / "codegen", tree, ignore=shutil.ignore_patterns("__pycache__"))
    before = fingerprint(model, {})
    assert fingerprint(model, {}, root=tree) == before      # names and bytes, not where it lies
    probe = tree / "emit" / "templates" / "deploy" / "_fingerprint_probe.h"
    probe.write_text("/* probe */\n")
    assert fingerprint(model, {}, root=tree) != before
    probe.unlink()
    assert fingerprint(model, {}, root=tree) == before
    (tree / "emit" / "fingerprint.py").write_text((tree / "emit" / "fingerprint.py").read_text() + "#\n")
    assert fingerprint(model, {}, root=tree) != before


def test_a_run_imports_neither_sympy_nor_scipy_nor_matplotlib():
    get_library("flexible_tr")          # built beforehand
    code = ("import sys, runtime\n"
            "r = runtime.simulate('flexible_tr', 'approximated', True, T=0.1)\n"
            "c = runtime.load_controller('flexible_tr', 'exact', True)\n"
            "c.evaluate(0.0, r.x[0])\n"
            "print(sorted(m for m in ('sympy', 'scipy', 'matplotlib') if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


LAYERS = ["codegen", "runtime", "studies", "bench", "actcrc"]     # each may import only those before it
RANK = {n: i for i, n in enumerate(LAYERS)}      # bench times the studies' sweep engine
# codegen's stages in the pipeline's order (codegen/__init__.py): each imports only those before
# it; the shared modules at codegen's top (errors, limits, processes) come first
STAGES = ["codegen", "codegen.plant", "codegen.energy", "codegen.spatial", "codegen.derive", "codegen.emit"]
STAGE_RANK = {n: i for i, n in enumerate(STAGES)}
# runtime's subpackages in the order a run flows (runtime/__init__.py): each imports only those
# before it; runtime/__init__.py (the public API) may import them all
RUNTIME = ["runtime.compiled", "runtime.paths", "runtime.results", "runtime.identification",
           "runtime.simulation", "runtime.media",
           "runtime.standalone"]
RUNTIME_RANK = {n: i for i, n in enumerate(RUNTIME)}
MAX_MODULE_LINES = 400


def _modules(pkg):
    """(dotted module name, file) of every module of a top-level package, subpackages included."""
    for f in sorted((ROOT / pkg).rglob("*.py")):
        rel = f.relative_to(ROOT).with_suffix("")
        yield ".".join(rel.parts), f


def _imports(mod, path):
    """The project modules a source file imports (at any depth of its code), as dotted names."""
    import ast
    tree = ast.parse(path.read_text())
    pkg = mod.rsplit(".", 1)[0]        # the package a relative import starts from
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                base = ".".join(up) + ("." + base if base else "")
            out.add(base)
            out |= {f"{base}.{a.name}" for a in node.names}
    return {m for m in out if m.split(".")[0] in RANK}


def _stage(mod):
    """The codegen stage a dotted name belongs to (codegen.derive.law -> codegen.derive)."""
    head = ".".join(mod.split(".")[:2])
    return head if head in STAGE_RANK else "codegen"


def _room(mod):
    """The runtime subpackage a dotted name belongs to (runtime.paths.limits -> runtime.paths),
    None for runtime's own __init__ (and the names it exports)."""
    head = ".".join(mod.split(".")[:2])
    return head if head in RUNTIME_RANK else None


def test_layers_run_one_way_and_modules_import_no_circle():
    """codegen <- runtime <- studies, bench <- actcrc, and within codegen plant <- energy <-
    spatial <- derive <- emit: no import (not even a lazy one) runs back up, with no
    exemption; within a package no two modules import each other."""
    graph = {}
    for pkg in LAYERS:
        for mod, f in _modules(pkg):
            graph[mod] = _imports(mod, f)
            for m in graph[mod]:
                top = m.split(".")[0]
                assert RANK[top] <= RANK[pkg], (mod, m)
                if pkg == top == "codegen":
                    assert STAGE_RANK[_stage(m)] <= STAGE_RANK[_stage(mod)], (mod, m)
                if pkg == top == "runtime" and _room(mod) is not None:
                    # a subpackage imports its own modules and those of earlier ones, never
                    # runtime's public names (runtime/__init__.py imports every subpackage)
                    assert _room(m) is not None, (mod, m)
                    assert RUNTIME_RANK[_room(m)] <= RUNTIME_RANK[_room(mod)], (mod, m)
    mods = set(graph)
    for a, deps in graph.items():
        for b in deps & mods:
            if b != a and not b.endswith("__init__"):
                assert a not in graph.get(b, set()), f"{a} and {b} import each other"
    assert {_stage(m) for m in mods if m.startswith("codegen.")} == set(STAGES)
    # every runtime module lives in one of the subpackages (none left at runtime's top)
    assert {_room(m) for m in mods if m.startswith("runtime.") and m != "runtime.__init__"} == set(RUNTIME), \
        sorted(m for m in mods if m.startswith("runtime.") and _room(m) is None and m != "runtime.__init__")
    # every import names a module that exists (a moved module leaves no stale import behind)
    known = {m.removesuffix(".__init__") for m in mods} | set(LAYERS)
    stale = sorted((a, m) for a, deps in graph.items() for m in deps
                   if m not in known and m.rsplit(".", 1)[0] not in known)
    assert not stale, stale


def test_no_module_of_runtime_is_longer_than_400_lines():
    sizes = {str(f.relative_to(ROOT)): len(f.read_text().splitlines()) for _, f in _modules("runtime")}
    assert len(sizes) > 20 and not {f: n for f, n in sizes.items() if n > MAX_MODULE_LINES}, sizes


def test_every_stage_says_what_it_takes_and_gives():
    for stage in STAGES + ["runtime"] + RUNTIME:
        doc = (ROOT / Path(*stage.split(".")) / "__init__.py").read_text()
        assert doc.startswith('"""') and len(doc.splitlines()) >= 3, stage


def test_every_variant_declares_its_capabilities_from_the_one_registry():
    """meta.json carries each variant's capabilities, as codegen.derive.names.REGISTRY declares them;
    the consumers (sensors, export, modes) read these, not the algorithm's name."""
    from codegen.derive.names import REGISTRY
    for plant in ("flexible_tr", "rigid_tr"):
        s = runtime.prepare(plant, "exact", True)
        elastic = bool(s.lib.meta["transmissions"])
        for name, v in s.lib.meta["variants"].items():
            cap = v["capabilities"]
            a = REGISTRY[cap["algorithm"]]
            assert cap == a.capabilities(cap["adaptive"], elastic, cap["measurement"]), name
            assert set(v["loops"]) == set(cap["modes"]), (name, v["loops"], cap["modes"])
            assert cap["takes_measurements"] == (cap["algorithm"] == "exact" and elastic
                                                 and cap["measurement"] == "plant")


def test_no_function_longer_than_80_lines_and_no_class_longer_than_250():
    import ast
    long = []
    for pkg in LAYERS:
        for _, f in _modules(pkg):
            for node in ast.walk(ast.parse(f.read_text())):
                n = getattr(node, "end_lineno", 0) - getattr(node, "lineno", 0) + 1
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and n > 80:
                    long.append(f"{pkg}/{f.name}: def {node.name} ({n} lines)")
                if isinstance(node, ast.ClassDef) and n > 250:
                    long.append(f"{pkg}/{f.name}: class {node.name} ({n} lines)")
    assert not long, long


@pytest.mark.slow                   # builds the URDF rr_elastic's library
@pytest.mark.parametrize("mode", ["sampled", "deployed"])
def test_every_entry_of_a_loops_rows_is_written_even_a_structurally_zero_one(mode):
    """The URDF rr_elastic's planar motion leaves some payload estimates unexcited: their
    rates are structural zeros of the generated law. The compiled loops must still write
    every entry of y (and the deployed controller every own-state rate): each row equals the
    controller evaluated afresh at that row's state (a regression: the rows used to hold the
    rates packed and the last entries unwritten)."""
    plant = str(Path(__file__).resolve().parent / "data" / "rr_elastic_urdf.toml")
    r = runtime.simulate(plant, "exact", True, T=0.05, h=1e-3, mode=mode)
    c = runtime.load_controller(plant, "exact", True)
    for n in (0, 10, 50):
        want = c.evaluate(r.t[n], r.x[n])
        np.testing.assert_allclose(r.y[n], want["y"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(r.q_d, [c.evaluate(t, x)["q_ld"] for t, x in zip(r.t, r.x)], rtol=0, atol=1e-12)
