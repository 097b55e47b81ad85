"""The exported C controller: self-contained C99, what runs there is what was simulated."""
import ctypes
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import runtime
from runtime.standalone.export import export

pytestmark = pytest.mark.slow     # compiles every export (make test-fast skips it)

ROOT = Path(__file__).resolve().parent.parent
STRICT = "-std=c99 -O1 -Wall -Wextra -Werror -pedantic"
CASES = [(p, a, ad) for p in ("flexible_tr", "rigid_tr", "mass", "two_mass", "rr_elastic")
         for a in ("exact", "approximated") for ad in (False, True)
         if not (p in ("rigid_tr", "mass") and a == "approximated")]


def _csv(path):
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


@pytest.mark.parametrize("plant, algorithm, adaptive", CASES)
def test_export_compiles_strictly_alone_and_its_example_equals_the_deployed_simulation(
        tmp_path, plant, algorithm, adaptive):
    d = export(plant, algorithm, adaptive, out=tmp_path / "c")
    assert not any(f.suffix in (".so", ".py") for f in d.iterdir())
    text = "".join(f.read_text() for f in d.glob("*.[ch]"))
    assert "casadi/" not in text and "malloc" not in text and "Python.h" not in text
    subprocess.run(["make", "-s", f"CFLAGS={STRICT}"], cwd=d, check=True, capture_output=True)
    assert (d / "example").exists() and list(d.glob("lib*.a"))
    # every .c file compiled together gives the example too
    subprocess.run("cc -std=c99 -o example2 *.c -lm", shell=True, cwd=d, check=True, capture_output=True)
    T, h = 1.0, 1e-3
    out = subprocess.run(["./example", str(T), str(h)], cwd=d, check=True, capture_output=True, text=True)
    (tmp_path / "out.csv").write_text(out.stdout)
    header, a = _csv(tmp_path / "out.csv")
    r = runtime.simulate(plant, algorithm, adaptive, T=T, h=h, mode="deployed")
    assert header == ["t"] + r.state_names + r.input_names
    ref = np.column_stack([r.t, r.x, r.u])
    assert a.shape == ref.shape
    scale = np.maximum(np.abs(ref).max(axis=0), 1e-12)
    assert (np.abs(a - ref) / scale).max() <= 1e-12


@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_an_export_with_the_second_order_update_runs_what_the_deployed_mode_runs_with_it(tmp_path, algorithm):
    d = export("flexible_tr", algorithm, True, out=tmp_path / "c", update="ab2")
    assert "p->update = 1.0;" in (d / "defaults.c").read_text()
    subprocess.run(["make", "-s", f"CFLAGS={STRICT}"], cwd=d, check=True, capture_output=True)
    out = subprocess.run(["./example", "1.0", "1e-3"], cwd=d, check=True, capture_output=True, text=True)
    (tmp_path / "out.csv").write_text(out.stdout)
    _, a = _csv(tmp_path / "out.csv")
    r = runtime.simulate("flexible_tr", algorithm, True, T=1.0, h=1e-3, mode="deployed", update="ab2")
    e = runtime.simulate("flexible_tr", algorithm, True, T=1.0, h=1e-3, mode="deployed")
    ref = np.column_stack([r.t, r.x, r.u])
    scale = np.maximum(np.abs(ref).max(axis=0), 1e-12)
    assert (np.abs(a - ref) / scale).max() <= 1e-12
    assert (np.abs(a - np.column_stack([e.t, e.x, e.u])) / scale).max() > 1e-9    # not Euler's run


def _shared(d: Path, tmp: Path):
    """The export folder as a shared object (for calling init and step from the test)."""
    so = tmp / "ctrl.so"
    srcs = [str(f) for f in d.glob("*.c") if f.name != "example.c"]
    subprocess.run(["cc", "-std=c99", "-O1", "-fPIC", "-shared", "-o", str(so), *srcs, "-lm"],
                   check=True, capture_output=True)
    return ctypes.CDLL(str(so))


def _layout(s):
    dep = s.lib.meta["variants"][s.name]["deployed"]["signature"]
    n_par = sum(b["size"] for b in dep["theta"]) + (len(s.lib.meta["p"]) if s.adaptive else 0) + 1
    own = [b for b in s.signature.x if b.name not in ("q", "qd")]
    n_own = sum(b.size for b in own)       # state: h, own, memory, the own's last rates, rates set
    n_state = 1 + 2 * n_own + s.signature.z.size + 1
    return dep, n_par, own, n_state


P = ctypes.POINTER(ctypes.c_double)


def _ptr(a):
    return a.ctypes.data_as(P)


@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_the_exported_step_equals_evaluate_at_random_states(tmp_path, algorithm):
    d = export("flexible_tr", algorithm, True, out=tmp_path / "c")
    lib = _shared(d, tmp_path)
    c = runtime.load_controller("flexible_tr", algorithm, True, remedies=True)
    s, sig = c.setup, c.signature
    dep, n_par, own, n_state = _layout(s)
    pre = s.lib.meta["variants"][s.name]["deployed"]["prefix"]
    params = np.zeros(n_par)
    getattr(lib, f"{pre}_default_params")(_ptr(params))
    th = sig.theta.unpack(s.theta)
    np.testing.assert_array_equal(params[:sum(b["size"] for b in dep["theta"])],
                                  np.concatenate([th[b["block"]] for b in dep["theta"]]))
    step = getattr(lib, f"{pre}_step_y")
    rng = np.random.default_rng(3)
    h = 1e-3
    for _ in range(5):
        x = runtime.initial_state(s) + rng.normal(0, 0.2, sig.x.size)
        x[sig.x["p_hat"].slice] = s.p_true * rng.uniform(0.5, 1.5, 3)
        t = rng.uniform(0, 10)
        z = np.r_[rng.normal(0, 0.3, sig.z.size - 1), 1.0] if sig.z.size else np.zeros(0)
        ref = c.evaluate(t, x, z if sig.z.size else None, h=h)
        own_x = np.concatenate([x[b.slice] for b in own])
        state = np.zeros(n_state)                  # h, own, memory; no last rates yet
        state[0], state[1:1 + own_x.size], state[1 + own_x.size:1 + own_x.size + z.size] = h, own_x, z
        before = state.copy()
        u, y = np.zeros(sig.u.size), np.zeros(sig.y.size)
        q, qd = x[sig.x["q"].slice].copy(), x[sig.x["qd"].slice].copy()
        args = [_ptr(params), _ptr(state), ctypes.c_double(t), _ptr(q), _ptr(qd)]
        if algorithm == "exact":   # the measurements the sampled controller computed inside
            prog_meas = _ideal_measurements(s, t, x, h)
            args += [_ptr(prog_meas[0]), _ptr(prog_meas[1])]
        rc = step(*args, _ptr(u), _ptr(y))
        assert rc == 0
        np.testing.assert_allclose(u, np.clip(ref["u"], -np.inf, np.inf), rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(y, ref["y"], rtol=1e-12, atol=1e-9)
        # the own states advanced by one Euler step of their rates at t
        p_hat = state[1:1 + 3]
        np.testing.assert_allclose(p_hat, before[1:4] + h * ref["p_hat_dot"], rtol=1e-12)
        n_own = own[0].size + own[1].size
        np.testing.assert_allclose(state[1 + n_own:1 + n_own + sig.z.size], ref["z_next"], rtol=1e-12)


def _ideal_measurements(s, t, x, h):
    """qdd_l, q3_l as the sampled exact controller computes them (its program's 'meas')."""
    from codegen.derive.dynamics import derive_plant
    from codegen.emit.build import variants
    from codegen.derive.controller import Derivation
    from codegen.plant import config
    _, _, par = derive_plant(config.load("flexible_tr"))
    v = next(v for v in variants(par.dyn.model, par, remedies=bool(s.variant.capabilities["remedies"]))
             if v.name == s.name)
    ref = Derivation(par, v).controller().evaluate({"t": [t], "x": x, "z": [], "theta": s.theta, "h": [h]})
    n = len(s.lib.meta["links"])
    return ref["meas"][:n].copy(), ref["meas"][n:].copy()


def test_two_instances_in_one_process_do_not_interfere_and_bad_input_leaves_the_state(tmp_path):
    d = export("flexible_tr", "approximated", True, out=tmp_path / "c")
    lib = _shared(d, tmp_path)
    s = runtime.prepare("flexible_tr", "approximated", True, remedies=True)
    dep, n_par, own, n_state = _layout(s)
    pre = s.lib.meta["variants"][s.name]["deployed"]["prefix"]
    init, step = getattr(lib, f"{pre}_init"), getattr(lib, f"{pre}_step")
    init.argtypes = [P, P, ctypes.c_double, ctypes.c_double, P, P]
    step.argtypes = [P, P, ctypes.c_double, P, P, P]
    pa, pb = np.zeros(n_par), np.zeros(n_par)
    getattr(lib, f"{pre}_default_params")(_ptr(pa))
    getattr(lib, f"{pre}_default_params")(_ptr(pb))
    pb[-4:-1] = [15.0, 3.5, 3.0]                     # the other instance starts at the true values

    def trajectory(params, other=None):
        st, q, qd = np.zeros(n_state), np.zeros(3), np.zeros(3)
        assert init(_ptr(params), _ptr(st), 1e-3, 0.0, _ptr(q), _ptr(qd)) == 0
        us = []
        for n in range(50):
            u = np.zeros(2)
            assert step(_ptr(params), _ptr(st), n * 1e-3, _ptr(q + 1e-3 * n), _ptr(qd), _ptr(u)) == 0
            if other is not None:
                other()
            us.append(u)
        return np.array(us), st

    alone_a, st_a = trajectory(pa)
    alone_b, st_b = trajectory(pb)
    sb, qb, qdb, k = np.zeros(n_state), np.zeros(3), np.zeros(3), [0]
    init(_ptr(pb), _ptr(sb), 1e-3, 0.0, _ptr(qb), _ptr(qdb))
    ub = []

    def tick_b():
        u = np.zeros(2)
        step(_ptr(pb), _ptr(sb), k[0] * 1e-3, _ptr(qb + 1e-3 * k[0]), _ptr(qdb), _ptr(u))
        ub.append(u)
        k[0] += 1
    both_a, _ = trajectory(pa, tick_b)
    np.testing.assert_array_equal(both_a, alone_a)
    np.testing.assert_array_equal(np.array(ub), alone_b)
    # bad input: an error code, and the state is unchanged
    saved = st_a.copy()
    u = np.zeros(2)
    bad = np.array([np.nan, 0, 0])
    assert step(_ptr(pa), _ptr(st_a), 1.0, _ptr(bad), _ptr(np.zeros(3)), _ptr(u)) == 1
    assert step(_ptr(pa), _ptr(st_a), np.inf, _ptr(np.zeros(3)), _ptr(np.zeros(3)), _ptr(u)) == 1
    np.testing.assert_array_equal(st_a, saved)
    st = np.zeros(n_state)
    for h in (0.0, -1e-3, np.nan):
        assert init(_ptr(pa), _ptr(st), h, 0.0, _ptr(np.zeros(3)), _ptr(np.zeros(3))) == 2
    for rule in (2.0, 0.5, np.nan):                  # update is 0 (Euler) or 1 (Adams-Bashforth 2)
        pc = pa.copy()
        pc[-1] = rule
        assert init(_ptr(pc), _ptr(st), 1e-3, 0.0, _ptr(np.zeros(3)), _ptr(np.zeros(3))) == 4


def test_the_example_refuses_bad_arguments_with_a_message(tmp_path):
    d = export("two_mass", "exact", False, out=tmp_path / "c")
    subprocess.run(["make", "-s", "example"], cwd=d, check=True, capture_output=True)
    for args in (["1", "0"], ["1", "-1e-3"], ["x", "1e-3"], ["1", "3e-4"], []):
        r = subprocess.run(["./example", *args], cwd=d, capture_output=True, text=True)
        assert r.returncode != 0 and r.stderr.strip() and not r.stdout


def test_export_cli_refuses_bad_requests_in_one_line_and_writes_atomically(tmp_path, monkeypatch):
    cli = [sys.executable, "-m", "actcrc", "export"]
    for args in (["no_such_plant"], ["flexible_tr", "--algorithm", "magic"],
                 ["flexible_tr", "--estimate", "../x"], ["rigid_tr", "--algorithm", "approximated"]):
        r = subprocess.run([*cli, *args, "--out", str(tmp_path / "x")], cwd=ROOT, capture_output=True,
                           text=True)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "x").exists()
    import runtime.standalone.export as ex

    def boom(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(ex, "_write_generated", boom)
    with pytest.raises(KeyboardInterrupt):
        export("two_mass", "exact", False, out=tmp_path / "y")
    assert list(tmp_path.iterdir()) == [] or not any(p.name.startswith(("y", ".tmp")) for p in tmp_path.iterdir())


# -- what a new user hit (issue: extern "C", CMake, out-of-tree plants, bad parameters,
#    fast-math, refused samples, the user's own files) ---------------------------------

C_TESTS = ROOT / "tests" / "c"


def _names(s):
    pre = s.lib.meta["variants"][s.name]["deployed"]["prefix"]
    from codegen.emit.csource import c_prefix
    return pre, c_prefix(pre)


def _built(tmp_path, algorithm, cflags="-std=c99 -O2 -Wall -Wextra -Werror -pedantic"):
    d = export("flexible_tr", algorithm, True, out=tmp_path / f"c_{algorithm}")
    subprocess.run(["make", "-s", f"CFLAGS={cflags}"], cwd=d, check=True, capture_output=True)
    s = runtime.prepare("flexible_tr", algorithm, True, remedies=True)
    P, M = _names(s)
    defs = [f"-DPFX={P}", f"-DMFX={M}"] + (["-DEXACT"] if algorithm == "exact" else [])
    return d, P, defs


@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_a_cpp_program_includes_the_headers_and_links_the_library(tmp_path, algorithm):
    d, P, defs = _built(tmp_path, algorithm)
    subprocess.run(["g++", "-std=c++11", "-Wall", "-Wextra", "-Werror", "-I", str(d), *defs, "-o", "cpp",
                    str(C_TESTS / "uses_controller.cpp"), "plant.o", f"{P}_plant_casadi.o", f"lib{P}.a",
                    "-lm"], cwd=d, check=True, capture_output=True)
    r = subprocess.run(["./cpp"], cwd=d, capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith("ok "), r.stdout + r.stderr


@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
@pytest.mark.parametrize("cflags", ["-std=c99 -O2 -Wall -Wextra -Werror -pedantic",
                                    "-std=c99 -O3 -ffast-math -Wall -Wextra -Werror -pedantic"])
def test_a_refused_sample_or_parameter_leaves_the_state_as_it_was(tmp_path, algorithm, cflags):
    """One NaN (or inf) measurement, a negative input limit, an infinite gain in the middle of
    a run: the step refuses it with its status and the state is bit for bit unchanged, so the
    run goes on as a clean one; also under -O3 -ffast-math (the checks test bits)."""
    d, P, defs = _built(tmp_path, algorithm, cflags)
    subprocess.run(["cc", *cflags.split(), "-I", str(d), *defs, "-DUMAX=umax_u_s", "-DGAIN=Lambda_q_s",
                    "-o", "refused", str(C_TESTS / "refused_sample.c"), "plant.o", f"{P}_plant_casadi.o",
                    f"lib{P}.a", "-lm"], cwd=d, check=True, capture_output=True)
    r = subprocess.run(["./refused"], cwd=d, capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stdout + r.stderr


def test_cmake_builds_as_the_makefile_does(tmp_path):
    d = export("flexible_tr", "approximated", True, out=tmp_path / "c")
    b = tmp_path / "build"
    subprocess.run(["cmake", "-S", str(d), "-B", str(b)], check=True, capture_output=True)
    cache = (b / "CMakeCache.txt").read_text()
    assert "CMAKE_BUILD_TYPE:STRING=Release" in cache
    flags = (b / "CMakeFiles" / "example.dir" / "flags.make").read_text()
    for f in ("-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"):
        assert f in flags, (f, flags)
    assert "gnu99" not in flags
    subprocess.run(["cmake", "--build", str(b)], check=True, capture_output=True)
    subprocess.run(["make", "-s"], cwd=d, check=True, capture_output=True)
    a = subprocess.run([str(b / "example"), "1", "1e-3"], check=True, capture_output=True, text=True).stdout
    m = subprocess.run(["./example", "1", "1e-3"], cwd=d, check=True, capture_output=True, text=True).stdout
    assert a == m


def test_an_out_of_tree_plant_is_named_by_its_path_and_hash(tmp_path):
    import hashlib
    f = tmp_path / "my_arm.toml"
    f.write_text((ROOT / "configs" / "plants" / "two_mass.toml").read_text())
    d = export(str(f), "exact", False, out=tmp_path / "c")
    digest = hashlib.sha256(f.read_bytes()).hexdigest()[:16]
    for name in ("README.md", "defaults.c"):
        text = (d / name).read_text()
        assert str(f) in text and digest in text, name
        assert "configs/plants/" not in text, name
    assert "configs/plants/" not in (d / "controller.h").read_text()


def test_an_export_never_deletes_what_it_did_not_write(tmp_path):
    user = tmp_path / "mine"
    user.mkdir()
    (user / "notes.txt").write_text("my notes")
    with pytest.raises(runtime.ConfigError, match="not empty and is not an export"):
        export("two_mass", "exact", False, out=user)
    assert sorted(p.name for p in user.iterdir()) == ["notes.txt"]
    d = export("two_mass", "exact", False, out=tmp_path / "c")
    subprocess.run(["make", "-s", "example"], cwd=d, check=True, capture_output=True)
    (d / "my_main.c").write_text("/* the user's own */\n")
    with pytest.raises(runtime.ConfigError, match="export of another controller"):
        export("two_mass", "exact", True, out=d)
    export("two_mass", "exact", False, out=d)            # the same controller again: in place
    assert (d / "my_main.c").read_text() == "/* the user's own */\n" and (d / "example").exists()
    r = subprocess.run([sys.executable, "-m", "actcrc", "export", "two_mass", "--out", str(user)],
                       cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "not an export" in r.stderr
    assert sorted(p.name for p in user.iterdir()) == ["notes.txt"]


def _waypoint_path():
    from runtime.paths.trajectory import Trajectory
    W = np.cumsum(np.random.default_rng(0).uniform(-0.3, 0.3, (5, 2)), axis=0)
    return Trajectory.through(W, {"velocity": [1.0, 1.0], "acceleration": [4.0, 4.0], "jerk": [40.0, 40.0]},
                              joints=["q_s", "q_e"])


@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_an_export_with_a_reference_takes_the_path_from_its_caller_and_runs_the_deployed_run(tmp_path, algorithm):
    """The step takes ref from the caller; the example reads the path's table from
    reference.txt with the exported evaluator: the deployed run with the same reference."""
    tr = _waypoint_path()
    d = export("flexible_tr", algorithm, True, out=tmp_path / "c", reference=tr)
    header = (d / "controller.h").read_text()
    assert "const double ref[FLEXIBLE_TR_" in header and "_reference(const double table[" in header
    assert len((d / "reference.txt").read_text().split()) == tr.table().size
    subprocess.run(["make", "-s", f"CFLAGS={STRICT}"], cwd=d, check=True, capture_output=True)
    out = subprocess.run(["./example", "2.0", "1e-3"], cwd=d, check=True, capture_output=True, text=True)
    (tmp_path / "out.csv").write_text(out.stdout)
    _, a = _csv(tmp_path / "out.csv")
    r = runtime.simulate("flexible_tr", algorithm, True, T=2.0, h=1e-3, mode="deployed", reference=tr,
                         remedies=True)
    ref = np.column_stack([r.t, r.x, r.u])
    scale = np.maximum(np.abs(ref).max(axis=0), 1e-12)
    assert (np.abs(a - ref) / scale).max() <= 1e-12
    # a table file that is not one is refused with a message
    (tmp_path / "bad.txt").write_text("1\n2\n3\n")
    bad = subprocess.run(["./example", "1", "1e-3", str(tmp_path / "bad.txt")], cwd=d, capture_output=True, text=True)
    assert bad.returncode == 1 and "a reference table has" in bad.stderr
    tab = tr.table()
    tab[0] = 0.5                                         # not a whole number of segments
    (tmp_path / "half.txt").write_text("".join(f"{float(v)!r}\n" for v in tab))
    bad = subprocess.run(["./example", "1", "1e-3", str(tmp_path / "half.txt")], cwd=d, capture_output=True, text=True)
    assert bad.returncode == 1 and "is not a reference table" in bad.stderr


def test_the_single_precision_export_with_a_reference_compiles_strictly_and_tracks(tmp_path):
    tr = _waypoint_path()
    d = export("flexible_tr", "exact", True, out=tmp_path / "s", reference=tr, precision="single")
    subprocess.run(["make", "-s", f"CFLAGS={STRICT}"], cwd=d, check=True, capture_output=True)
    out = subprocess.run(["./example", "2.0", "1e-3"], cwd=d, check=True, capture_output=True, text=True)
    (tmp_path / "out.csv").write_text(out.stdout)
    _, a = _csv(tmp_path / "out.csv")
    r = runtime.simulate("flexible_tr", "exact", True, T=2.0, h=1e-3, mode="deployed", reference=tr,
                         remedies=True)
    e_single = np.abs(a[:, 1:3] - r.q_d).max()
    e_double = np.abs(r.x[:, :2] - r.q_d).max()
    assert e_single < 2 * e_double + 1e-4, (e_single, e_double)


def _readme_snippet(d: Path) -> str:
    """The C block of an export's README (its 1 kHz loop)."""
    text = (d / "README.md").read_text()
    start = text.index("```c\n") + 5
    return text[start:text.index("```", start)]


@pytest.mark.parametrize("algorithm", ["exact", "approximated"])
def test_every_export_variant_and_its_readme_loop_compile_with_every_warning_an_error(tmp_path, algorithm):
    """Precision x sensor set x reference (issue 45.7: the single-precision export with a path
    set a variable it never read): each folder builds under -Wall -Wextra -Werror -pedantic with
    gcc and with clang, and the README's loop, as printed, compiles against its controller.h."""
    compilers = ["gcc", "clang"]
    missing = [c for c in compilers if shutil.which(c) is None]
    tr = _waypoint_path()
    for precision in ("double", "single"):
        for sensors in (None, {"measured": ["q"]}):
            for reference in (None, tr):
                name = f"{precision}-{'q' if sensors else 'full'}-{'path' if reference else 'expr'}"
                d = export("flexible_tr", algorithm, True, out=tmp_path / name, precision=precision,
                           sensors=sensors, reference=reference)
                (d / "loop.c").write_text(_readme_snippet(d))
                for cc in (c for c in compilers if c not in missing):
                    p = subprocess.run(["make", "-s", "-B", f"CC={cc}", f"CFLAGS={STRICT}"], cwd=d,
                                       capture_output=True, text=True)
                    assert p.returncode == 0, (name, cc, p.stderr)
                    p = subprocess.run([cc, *STRICT.split(), "-c", "-o", "loop.o", "loop.c"], cwd=d,
                                       capture_output=True, text=True)
                    assert p.returncode == 0, (name, cc, _readme_snippet(d), p.stderr)
    if missing:        # CI installs clang (.ci/run); the gcc builds above passed
        pytest.skip(f"missing {missing}: apt-get install {' '.join(missing)}")