"""What an attacker gets through: run files read back field by field and never naming code to
load, writers whose temporary files follow no link, every count a user gives bounded, absurd
numbers and wrong MJCF joints refused, and one line (exit status 2) for each refusal."""
import json
import os
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import runtime
from codegen.errors import ConfigError
from codegen.files import atomic_path
from runtime.compiled.library import run_library
from runtime.results.reader import load_run

ROOT = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "actcrc"]


def cli(*args, cwd=ROOT):
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.run([*CLI, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def one_line_refusal(p):
    """Exit status 2, one line on stderr, no traceback or library warning."""
    lines = p.stderr.strip().splitlines()
    return p.returncode == 2 and len(lines) == 1 and "Traceback" not in p.stderr and "WARNING" not in p.stderr


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """(a saved adaptive run of the TR-robot, its arrays, its metadata)."""
    d = tmp_path_factory.mktemp("runs")
    r = runtime.simulate("flexible_tr", "exact", True, T=0.05)
    path = d / "run.npz"
    r.save(path)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    return path, arrays, json.loads(str(arrays["metadata"]))


def _write(path, arrays, meta):
    np.savez_compressed(path, **{**arrays, "metadata": np.array(json.dumps(meta))})
    return path


# -- 1. a run file names no code to load ------------------------------------------------------

def test_a_run_file_naming_a_library_folder_never_loads_it(saved, tmp_path):
    path, arrays, meta = saved
    evil = tmp_path / "evil"
    evil.mkdir()
    (evil / "libflexible_tr.so").write_bytes(b"\x7fELF not a library: loading it would fail")
    (evil / "meta.json").write_text(json.dumps({"library": "libflexible_tr.so"}))
    f = _write(tmp_path / "r.npz", arrays, {**meta, "lib_dir": str(evil)})
    run = load_run(f)
    assert run.lib_dir == ""
    lib = run_library(run)                    # by fingerprint, under the generated folder
    assert lib is not None and evil not in lib.dir.parents and lib.dir != evil
    assert run.excitation()["condition"] > 0  # works, from the generated folder's library
    run.plot(tmp_path / "r.png")


def test_a_crafted_fingerprint_matches_no_library_and_a_missing_library_is_refused(saved, tmp_path, monkeypatch):
    path, arrays, meta = saved
    for fp in ("*", "../" * 8 + "x", "0" * 64):
        m = {**meta, "library": {**meta["library"], "fingerprint": fp}, "fingerprint": fp}
        if fp != "0" * 64:
            with pytest.raises(ConfigError, match="fingerprint must be 64 hexadecimal digits"):
                load_run(_write(tmp_path / "r.npz", arrays, m))
        else:
            run = load_run(_write(tmp_path / "r.npz", arrays, m))
            assert run_library(run) is None
            with pytest.raises(ConfigError, match="not in the generated folder"):
                run.excitation()


# -- 5. every field checked: one line, never a traceback ------------------------------------------

@pytest.mark.parametrize("change, match", [
    (lambda m: m.pop("library"), "library must be a mapping"),
    (lambda m: m.update(h=1e-300), r"h must be a finite number in \[1e-09, 10\]"),
    (lambda m: m.update(h="fast"), "h must be a finite number"),
    (lambda m: m.update(p_true="abc"), "p_true must be a list of numbers"),
    (lambda m: m.update(mode="warp"), "mode must be one of"),
    (lambda m: m.update(theta=[1.0, "x"]), "theta must be a list of numbers"),
    (lambda m: m["signature"]["x"][0].update(size=99), "not contiguous"),
])
def test_a_run_file_with_a_bad_field_is_refused_naming_it(saved, tmp_path, change, match):
    path, arrays, meta = saved
    m = json.loads(json.dumps(meta))
    change(m)
    with pytest.raises(ConfigError, match=match):
        load_run(_write(tmp_path / "r.npz", arrays, m))


def test_truncated_list_metadata_and_narrow_arrays_are_refused(saved, tmp_path):
    path, arrays, meta = saved
    data = path.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ConfigError, match="cannot be read as an NPZ archive"):
        load_run(tmp_path / "cut.npz")
    np.savez(tmp_path / "list.npz", **{**arrays, "metadata": np.array(json.dumps([1, 2]))})
    with pytest.raises(ConfigError, match="must be a JSON object"):
        load_run(tmp_path / "list.npz")
    with pytest.raises(ConfigError, match=r"array 'x' has shape"):
        load_run(_write(tmp_path / "n.npz", {**arrays, "x": arrays["x"][:, :3]}, meta))
    with pytest.raises(ConfigError, match="array 'u' must be finite floats"):
        load_run(_write(tmp_path / "s.npz", {**arrays, "u": np.array([["a"]])}, meta))
    (tmp_path / "text.npz").write_text("not a zip")
    p = cli("animate", str(tmp_path / "cut.npz"), "--out", str(tmp_path / "v.gif"))
    assert one_line_refusal(p) and "not a valid saved run" in p.stderr, p.stderr
    assert not list(tmp_path.glob("*.gif")) and not list(tmp_path.glob(".v.gif*"))


_JSON = st.recursive(st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=8),
                     lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=5), c, max_size=3),
                     max_leaves=6)


# derandomized: CI runs the examples the last local run passed (random runs found four tracebacks,
# each now refused: a list for a name, a number for the gains, a layout without the links)
@settings(max_examples=120, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_malformed_run_file_is_refused_or_read_never_a_traceback(saved, tmp_path, data):
    """A property over run files: drop a key, replace any value (at any depth) by any JSON,
    or cut the archive anywhere; load_run raises ConfigError or gives a Run whose errors,
    estimates and metadata are computed without an exception."""
    path, arrays, meta = saved
    m = json.loads(json.dumps(meta))
    how = data.draw(st.sampled_from(["drop", "replace", "deep", "cut"]))
    f = tmp_path / "m.npz"
    if how == "cut":
        raw = path.read_bytes()
        f.write_bytes(raw[: data.draw(st.integers(0, len(raw) - 1))])
    else:
        key = data.draw(st.sampled_from(sorted(m)))
        if how == "drop":
            m.pop(key)
        elif how == "replace" or not isinstance(m[key], dict) or not m[key]:
            m[key] = data.draw(_JSON)
        else:
            sub = data.draw(st.sampled_from(sorted(m[key])))
            m[key][sub] = data.draw(_JSON)
        _write(f, arrays, m)
    try:
        run = load_run(f)
    except ConfigError:
        return
    assert np.all(np.isfinite(run.link_error)) and run.p_hat.shape[0] == len(run.t)
    json.dumps(run.metadata)


# -- 2. temporary files follow no link ------------------------------------------------------------

def _plant_links(target: Path, victim: Path, names):
    for n in names:
        (target.parent / n).symlink_to(victim)
    target.symlink_to(victim)


def _intact(victim: Path, target: Path):
    return victim.read_text() == "precious" and target.is_file() and not target.is_symlink()


def test_atomic_path_replaces_a_link_at_the_target_and_leaves_nothing_on_failure(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    target = tmp_path / "out.txt"
    target.symlink_to(victim)
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".out.txt.") and tmp.suffix == ".txt"
        assert tmp.stat().st_mode & 0o777 == 0o600           # created exclusively, private
        tmp.write_text("new")
    assert _intact(victim, target) and target.read_text() == "new"
    with pytest.raises(RuntimeError):
        with atomic_path(tmp_path / "f.txt") as tmp:
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt", "victim.txt"]
    with pytest.raises(ConfigError, match="no folder"):
        with atomic_path(tmp_path / "missing" / "x.txt"):
            pass


def test_every_writer_leaves_a_planted_link_and_its_target_alone(saved, tmp_path):
    """A link at the old predictable temporary names and at the target itself: the file it
    points to is untouched, the output is a regular file (Run.save, Trajectory.save, a run's
    figure, a video)."""
    path, arrays, meta = saved
    victim = tmp_path / "victim"
    victim.write_text("precious")
    run = load_run(path)
    cases = [
        ("r.npz", [], lambda t: run.save(t, csv=True)),
        ("p.npz", ["p.npz.tmp.npz"], lambda t: runtime.Trajectory.rest_to_rest(
            [[0.0], [1.0]], {"velocity": [1.0], "acceleration": [1.0], "jerk": [1.0]}).save(t)),
        ("f.png", [], lambda t: run.plot(t)),
    ]
    for name, temps, write in cases:
        target = tmp_path / name
        _plant_links(target, victim, temps)
        write(target)
        assert _intact(victim, target), name
    # the run's CSV beside it
    assert not (tmp_path / "r.csv").is_symlink() and (tmp_path / "r.csv").stat().st_size > 0


@pytest.mark.slow                   # renders a video
def test_a_video_leaves_a_planted_link_alone_and_an_unwritable_folder_is_refused_first(saved, tmp_path):
    path, arrays, meta = saved
    victim = tmp_path / "victim"
    victim.write_text("precious")
    target = tmp_path / "v.gif"
    _plant_links(target, victim, [".v.partial.gif"])
    p = cli("animate", str(path), "--out", str(target), "--fps", "10", "--size", "64", "48")
    assert p.returncode == 0, p.stderr
    assert _intact(victim, target) and target.read_bytes()[:3] == b"GIF"
    t0 = time.perf_counter()
    p = cli("animate", str(path), "--out", "/proc/v.gif")
    assert one_line_refusal(p) and time.perf_counter() - t0 < 30, p.stderr
    assert "Exception ignored" not in p.stderr and "rendering" not in p.stderr


# -- 3. every count bounded, refused at once -------------------------------------------------------

def test_counts_beyond_their_bounds_are_refused_at_once(saved, tmp_path):
    path, arrays, meta = saved
    t0 = time.perf_counter()
    for opts, match in (({"substeps": 10 ** 9}, "substeps: a whole number from 1 to 10000"),
                        ({"substeps": 2 ** 63 - 1}, "substeps: a whole number from 1 to 10000"),
                        ({"substeps": 0}, "substeps"), ({"integrator": 3}, "integrator")):
        with pytest.raises(ConfigError, match=match):
            runtime.SimOptions(mode="deployed", engine="mujoco", engine_options=opts)
    from runtime.media.video import animate
    with pytest.raises(ConfigError, match=r"fps a number in \(0, 240\]"):
        animate(load_run(path), tmp_path / "v.gif", fps=1e6)
    with pytest.raises(ConfigError, match="whole, from 16 to 4096"):
        animate(load_run(path), tmp_path / "v.gif", size=(100000, 100000))
    with pytest.raises(ConfigError, match="frames"):
        animate(load_run(path), tmp_path / "v.gif", fps=240, speed=1e-6)
    assert time.perf_counter() - t0 < 5 and not list(tmp_path.glob("*.gif"))


def _rr_with_limits(tmp_path):
    f = tmp_path / "rr_lim.toml"
    f.write_text((ROOT / "configs" / "plants" / "rr_elastic.toml").read_text() + """
[limits]
velocity = { q_e1 = 1.5, q_e2 = 1.5 }
acceleration = { q_e1 = 6.0, q_e2 = 6.0 }
jerk = { q_e1 = 60.0, q_e2 = 60.0 }
""")
    return f


def test_a_huge_waypoint_csv_absurd_waypoints_and_bad_tables_are_refused_at_once(tmp_path):
    from runtime.paths.waypoints import from_waypoints
    f = _rr_with_limits(tmp_path)
    big = tmp_path / "big.csv"
    with open(big, "w") as fh:
        fh.write("q_e1,q_e2\n")
        fh.write("0.1,0.2\n0.3,0.4\n" * 500_000)
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match="more than 65 rows"):
        from_waypoints(str(f), big)
    assert time.perf_counter() - t0 < 2
    lim = {"velocity": [1.0], "acceleration": [1.0], "jerk": [1.0]}
    for W in ([[0.0], [1e200]], [[0.0], [1e300], [0.0]]):
        for make in (runtime.Trajectory.rest_to_rest, runtime.Trajectory.through):
            with pytest.raises(ConfigError, match=r"beyond \+-1e\+06"):
                make(W, lim)
    with pytest.raises(ConfigError, match="more than 1e\\+06 s"):
        runtime.Trajectory.rest_to_rest([[0.0], [1e5]], {"velocity": [1e-3], "acceleration": [1.0], "jerk": [1.0]})
    with pytest.raises(ConfigError, match="knots and coefficients must be numbers"):
        runtime.Trajectory("ab", [[[0.0]]])


def test_a_spreadsheets_utf8_csv_with_a_byte_order_mark_is_read(tmp_path):
    from runtime.paths.waypoints import from_waypoints
    f = _rr_with_limits(tmp_path)
    (tmp_path / "w.csv").write_bytes("\ufeffq_e1,q_e2\n0.0,0.0\n0.5,-0.3\n".encode("utf-8"))
    tr = from_waypoints(str(f), tmp_path / "w.csv", method="rest")
    np.testing.assert_allclose(tr.evaluate(tr.duration)[0], [0.5, -0.3])


# -- 4. and 7. MJCF files checked against the plant, MuJoCo's messages kept -------------------------

def _mjcf_plant(tmp_path, xml_text, name="ftr.xml"):
    src = ROOT / "configs" / "plants"
    (tmp_path / name).write_text(xml_text)
    toml = (src / "flexible_tr.toml").read_text().replace('mjcf = "flexible_tr.xml"', f'mjcf = "{name}"')
    assert f'mjcf = "{name}"' in toml
    (tmp_path / "ftr.toml").write_text(toml)
    return str(tmp_path / "ftr.toml")


def test_mjcf_files_that_do_not_fit_the_plant_or_explode_are_refused_before_mujoco(tmp_path, monkeypatch):
    from runtime.simulation.mujoco_plant import mjcf_bodies
    monkeypatch.chdir(tmp_path)
    xml = (ROOT / "configs" / "plants" / "flexible_tr.xml").read_text()
    run = dict(algorithm="exact", adaptive=True, T=0.05, mode="deployed", engine="mujoco")
    bomb = tmp_path / "bomb.xml"
    bomb.write_text('<mujoco><worldbody><replicate count="2000"><replicate count="2000">'
                    '<body><geom size=".1"/></body></replicate></replicate></worldbody></mujoco>')
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match="more than 1000 bodies"):
        mjcf_bodies(bomb)
    with pytest.raises(ConfigError, match="more than 1000 bodies"):
        runtime.simulate(_mjcf_plant(tmp_path, bomb.read_text(), "bomb2.xml"), **run)
    assert time.perf_counter() - t0 < 10
    free = xml.replace('<joint name="q_s" type="slide" axis="0 1 0"/>', '<joint name="q_s" type="free"/>')
    assert free != xml
    with pytest.raises(ConfigError, match="joint 'q_s' is a free joint"):
        runtime.simulate(_mjcf_plant(tmp_path, free), **run)
    no_act = xml.replace('name="act_u_e"', 'name="other"')
    assert no_act != xml
    with pytest.raises(ConfigError, match=r"no actuator \['act_u_e'\]"):
        runtime.simulate(_mjcf_plant(tmp_path, no_act), **run)
    with pytest.raises(ConfigError, match="must be an .xml file"):
        runtime.simulate(_mjcf_plant(tmp_path, xml, "../secret"), **run)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists() and not (ROOT / "MUJOCO_LOG.TXT").exists()


# -- 6. and 8. refusals before any build, valid input accepted -------------------------------------

def test_observer_options_of_the_wrong_type_are_refused_before_any_build(monkeypatch):
    import codegen.emit.build as build

    def no_build(*a, **k):
        raise AssertionError("a library was built before the refusal")
    monkeypatch.setattr(build, "build_config", no_build)
    for ob, match in (({"omega": "fast"}, "observer omega"), ({"feed": "yes"}, "observer feed"),
                      ({"R": "big"}, "observer R"), ({"x0": 3.0}, "observer x0")):
        with pytest.raises(ConfigError, match=match):
            runtime.simulate("rr_elastic", "exact", True, T=0.1, mode="deployed",
                             sensors={"measured": ["q", "q_m"], "observer": ob})
    with pytest.raises(ConfigError, match="knots and coefficients must be numbers"):
        runtime.simulate("rr_elastic", "exact", True, T=0.1, reference={"knots": "ab", "coeffs": [[[0.0]]]})


def test_a_plant_file_naming_mujoco_takes_engine_options(tmp_path):
    src = ROOT / "configs" / "plants"
    (tmp_path / "flexible_tr.xml").write_text((src / "flexible_tr.xml").read_text())
    toml = (src / "flexible_tr.toml").read_text()
    assert "[engine]" in toml
    f = tmp_path / "ftr.toml"
    f.write_text(toml.replace("[engine]", '[engine]\nname = "mujoco"', 1))
    r = runtime.simulate(str(f), "exact", True, T=0.05, mode="deployed", engine_options={"substeps": 4})
    assert r.engine["name"] == "mujoco" and r.engine["options"]["substeps"] == 4
    with pytest.raises(ConfigError, match="engine_options belong to engine='mujoco'"):
        runtime.simulate("flexible_tr", "exact", True, T=0.05, mode="deployed", engine_options={"substeps": 4})


def test_the_documented_bounds_are_the_codes():
    import codegen.limits as L
    from codegen.derive.reference import CAP
    page = (ROOT / "docs" / "concepts" / "untrusted-inputs.md").read_text()
    rows = {line.split("|")[1].strip(): line.split("|")[2].strip() for line in page.splitlines()
            if line.startswith("| ") and not line.startswith("| what")}
    assert rows["MuJoCo substeps per controller sample (`substeps`)"] == str(L.MAX_SUBSTEPS)
    assert rows["frames per second of a video (`--fps`)"] == f"{L.MAX_FPS:g}"
    assert rows["frames of one video"] == str(L.MAX_FRAMES)
    assert rows["width or height of a video (`--size`) [px]"] == str(L.MAX_VIDEO_SIDE)
    assert rows["rows of a CSV read"] == str(L.MAX_CSV_ROWS)
    assert rows["rows of a waypoint CSV"].startswith(f"{CAP + 1} ")
    assert rows["bodies of an MJCF file"] == str(L.MAX_MJCF_BODIES)
    assert rows["size of an MJCF file"] == f"{L.MAX_MJCF_BYTES >> 20} MB"
    assert rows["magnitude of a waypoint coordinate [rad or m]"] == f"{L.MAX_WAYPOINT:g}"
    assert rows["duration of a constructed path [s]"] == f"{L.MAX_PATH_SECONDS:g}"
