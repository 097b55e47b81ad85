"""Sweeps and Monte Carlo on Dask: the same table locally and on a real cluster, resumption,
diverging points as rows, bad sweep files refused in one line."""
import os
import signal
import socket
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import runtime
from codegen.plant.config import ConfigError

from studies.sweep import load_sweep, run_sweep

pytestmark = pytest.mark.slow     # local and real Dask clusters (make test-fast skips it)

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


SMALL = '''plant = "flexible_tr"
algorithm = ["exact", "approximated"]
adaptive = [true]
T = 0.5
h = 1e-3
[grid]
"plant_params.m_e1" = [1.0, 3.0]
[random]
n = 2
seed = 11
"plant_params.k" = { uniform = [4000.0, 6000.0] }
'''


def _table(rows):
    return sorted(({k: v for k, v in r.items() if k != "wall_s"} for r in rows), key=lambda r: r["key"])


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_sweep_on_a_real_cluster_gives_exactly_the_local_table(tmp_path):
    f = _write(tmp_path / "s.toml", SMALL)
    sweep = load_sweep(f)
    assert len(sweep.runs) == 2 * 2 * 2
    local = run_sweep(sweep, tmp_path / "local", workers=1, progress=False)
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
    procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], cwd=tmp_path, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        time.sleep(1.0)
        for _ in range(2):
            procs.append(subprocess.Popen([str(BIN / "dask"), "worker", addr, "--nworkers", "1",
                                           "--nthreads", "1", "--no-dashboard"], cwd=ROOT, env=env,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from dask.distributed import Client
        with Client(addr, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        remote = run_sweep(load_sweep(f), tmp_path / "remote", scheduler=addr, progress=False)
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs:
            p.wait(timeout=30)
    assert _table(remote) == _table(local)
    assert all(r["status"] == "ok" and r["seed"] == 11 for r in local)
    assert {"final_error", "peak_u_s", "peak_u_e", "p_hat.m1", "plant_params.m_e1",
            "plant_params.k", "algorithm", "adaptive", "status", "wall_s", "seed"} <= set(local[0])


def test_a_killed_sweep_resumes_with_only_the_missing_runs(tmp_path):
    f = _write(tmp_path / "s.toml", SMALL.replace("T = 0.5", "T = 30.0").replace("n = 2", "n = 10"))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "actcrc", "sweep", str(f), "--out", str(out),
                             "--workers", "1"], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and not (out / "runs.parquet").exists():
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    import pyarrow.parquet as pq
    first = pq.read_table(out / "runs.parquet").to_pylist()
    total = len(load_sweep(f).runs)
    assert 0 < len(first) < total
    rows = run_sweep(load_sweep(f), out, workers=1, progress=False)
    assert len(rows) == total and len({r["key"] for r in rows}) == total
    kept = {r["key"]: r["wall_s"] for r in rows}
    assert all(kept[r["key"]] == r["wall_s"] for r in first)       # finished runs were not rerun


def test_a_diverging_point_is_a_row_not_an_exception(tmp_path):
    f = _write(tmp_path / "s.toml", 'plant = "flexible_tr"\nadaptive = true\nT = 1.0\n[grid]\nh = [1e-3, 2e-2]\n')
    rows = run_sweep(load_sweep(f), tmp_path / "o", workers=1, progress=False)
    by_h = {r["h"]: r for r in rows}
    assert by_h[1e-3]["status"] == "ok"
    assert "exceeded the bound" in by_h[2e-2]["status"] and "at t =" in by_h[2e-2]["status"]


def test_sensors_and_tolerances_are_sweep_variables(tmp_path):
    f = _write(tmp_path / "s.toml", 'plant = "flexible_tr"\nalgorithm = "approximated"\nT = 0.5\n'
               'mode = "deployed"\n[set]\n"sensors.seed" = 4\n[grid]\n'
               '"sensors.noise.qd" = [0.0, 1e-3]\n"lowpass" = [50.0, 200.0]\n')
    rows = run_sweep(load_sweep(f), tmp_path / "o", workers=1, progress=False)
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    for r in rows:          # each row is the run simulate() gives for its arguments
        run = runtime.simulate("flexible_tr", "approximated", False, T=0.5, mode="deployed",
                               lowpass=r["lowpass"], sensors={"seed": 4, "noise": {"qd": r["sensors.noise.qd"]}})
        last = run.t >= 0.9 * run.T
        assert r["final_error"] == float(np.abs(run.link_error[last]).max())
        assert r["activity_u_e"] == float(np.sqrt(np.mean(np.diff(run.u[last, 1]) ** 2)))
    by = {(r["lowpass"], r["sensors.noise.qd"]): r["activity_u_e"] for r in rows}
    for lp in (50.0, 200.0):           # velocity noise, differentiated: far more input activity
        assert by[lp, 1e-3] > 100 * by[lp, 0.0]
    f = _write(tmp_path / "v.toml", 'plant = "flexible_tr"\nT = 0.5\nmode = "variable"\n'
               '[grid]\nrtol = [1e-4, 1e-8]\n')
    rows = run_sweep(load_sweep(f), tmp_path / "v", workers=1, progress=False)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    bad = _write(tmp_path / "b.toml", 'plant = "flexible_tr"\nalgorithm = "approximated"\n'
                 'mode = "deployed"\n[grid]\n"sensors.noise.qdd" = [1.0]\n')
    with pytest.raises(ConfigError, match="measures positions and velocities only"):
        load_sweep(bad)


@pytest.mark.parametrize("text, message", [
    ('plant = "flexible_tr"\n[grid]\n"params.m_e1x" = [1.0]\n', "unknown key 'm_e1x'"),
    ('plant = "flexible_tr"\n[grid]\n"masses.m_e1" = [1.0]\n', "unknown variable 'masses.m_e1'"),
    ('plant = "flexible_tr"\n[grid]\n', "[grid]: is empty"),
    ('plant = "flexible_tr"\n[grid]\n"plant_params.k" = []\n', "'plant_params.k': expected a non-empty list"),
    ('plant = "flexible_tr"\n[random]\nn = 2\nseed = 1\n"plant_params.k" = { gauss = [1, 2] }\n',
     "'plant_params.k': expected one of"),
    ('plant = "flexible_tr"\n[random]\nn = 2\nseed = 1\n"plant_params.k" = { uniform = [2, 1] }\n',
     "low < high"),
    ('plant = "flexible_tr"\nalgorithms = ["exact"]\n', "unknown key 'algorithms'"),
    ('plant = "flexible_tr"\n[grid]\n"plant_params.m_e1" = [-1.0]\n', "must be positive"),
])
def test_bad_sweep_files_are_refused_in_one_line_naming_the_key(tmp_path, text, message):
    f = _write(tmp_path / "bad.toml", text)
    r = subprocess.run([sys.executable, "-m", "actcrc", "sweep", str(f), "--out", str(tmp_path / "o")],
                       cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and message in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()


TUNE = '''plant = "flexible_tr"
algorithm = "exact"
adaptive = true
T = 2.0
trials = TRIALS
seed = 1
[set]
"saturation.u_s" = 15.0
[[scenario]]
"plant_params.m_e1" = 2.0
[[scenario]]
"plant_params.m_e1" = 3.0
[bounds]
Lambda = [0.5, 8.0]
Gamma = [10.0, 5000.0]
'''


def test_tuning_lowers_the_cost_resumes_from_its_study_and_prints_toml(tmp_path):
    f = _write(tmp_path / "t.toml", TUNE.replace("TRIALS", "50"))     # --trials 4 overrides it
    out = tmp_path / "tune"
    r = subprocess.run([sys.executable, "-m", "actcrc", "tune", str(f), "--out", str(out), "--workers", "1",
                        "--trials", "4"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    best, config_J = map(float, re.search(r"best J = (\S+) \(config's gains: (\S+)\)", r.stdout).groups())
    assert best <= config_J                        # the search starts from the config's gains
    if best < config_J:
        assert "Lambda = [" in r.stdout and "Gamma = [" in r.stdout and "kappa = [250, 250, 250]" in r.stdout
        # the snippet holds Gamma: it names the table that takes it, [gains.adaptive]
        assert "[gains.adaptive]" in r.stdout and "[gains.fixed]" not in r.stdout
    else:
        assert "keep them" in r.stdout and "paste into" not in r.stdout
    import optuna
    study = optuna.load_study(study_name="flexible_tr-exact-adaptive", storage=f"sqlite:///{out / 'study.db'}")
    assert len(study.trials) == 4
    from studies.tune import tune
    res = tune(_write(tmp_path / "t.toml", TUNE.replace("TRIALS", "6")), out, workers=1, progress=False)
    assert res["trials"] == 6                     # resumed: two more, not six
    best = min(t.value for t in optuna.load_study(study_name="flexible_tr-exact-adaptive",
                                                  storage=f"sqlite:///{out / 'study.db'}").trials)
    assert res["J"] == best and (out / "tune.md").read_text().count("| tuned |") == 2
    for p in res["gains"]["Lambda"]:
        assert 0.5 <= p <= 8.0


@pytest.mark.slow                   # a Dask cluster and four runs
def test_tuning_says_so_and_suggests_nothing_when_the_config_gains_are_better(tmp_path):
    """Bounds that hold only far worse gains (a tiny Lambda): nothing is offered to paste."""
    text = TUNE.replace("TRIALS", "3").replace("Lambda = [0.5, 8.0]", "Lambda = [0.01, 0.011]")
    out = tmp_path / "tune"
    r = subprocess.run([sys.executable, "-m", "actcrc", "tune", str(_write(tmp_path / "t.toml", text)),
                        "--out", str(out), "--workers", "1"], cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    best, config_J = map(float, re.search(r"best J = (\S+) \(config's gains: (\S+)\)", r.stdout).groups())
    assert best > config_J and "keep them" in r.stdout and "paste into" not in r.stdout
    md = (out / "tune.md").read_text()
    assert "nothing to paste" in md and "Tuned gains" not in md and "thesis" not in md and "| config |" in md


@pytest.mark.parametrize("old, new, message", [
    ("Lambda = [0.5, 8.0]", "Lambda = [8.0, 0.5]", "0 < low < high"),
    ("Lambda = [0.5, 8.0]", "Lambdaa = [0.5, 8.0]", "unknown key 'Lambdaa'"),
    ('"plant_params.m_e1" = 3.0', '"plant_param.m_e1" = 3.0', "unknown variable"),
    ("[bounds]", "[cost]\ninput_weight = nan\n\n[bounds]", "input_weight: must be finite"),
    ("[bounds]", "[cost]\npenalty = inf\n\n[bounds]", "penalty: must be finite"),
])
def test_bad_tune_files_are_refused_in_one_line(tmp_path, old, new, message):
    f = _write(tmp_path / "t.toml", TUNE.replace("TRIALS", "2").replace(old, new))
    r = subprocess.run([sys.executable, "-m", "actcrc", "tune", str(f), "--out", str(tmp_path / "o")],
                       cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and message in r.stderr, r.stderr


def test_a_sweep_that_asks_for_too_many_runs_is_refused_before_anything_runs(tmp_path):
    f = _write(tmp_path / "big.toml", 'plant = "flexible_tr"\nT = 0.1\n[grid]\n'
               '"plant_params.m_e1" = [1.0, 2.0, 3.0, 4.0]\n"plant_params.k" = [4000.0, 5000.0]\n'
               '[random]\nn = 2000\nseed = 1\n"plant_params.m_s" = { uniform = [9.0, 11.0] }\n')
    r = subprocess.run([sys.executable, "-m", "actcrc", "sweep", str(f), "--out", str(tmp_path / "o")],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "asks for 16000 runs, more than the limit of 10000" in r.stderr and "--max-runs" in r.stderr
    assert not (tmp_path / "o").exists()
    with pytest.raises(ConfigError, match="asks for 16000 runs"):
        load_sweep(f, max_runs=100)


def test_a_sweep_report_labels_vector_values_and_splits_grid_from_draws(tmp_path):
    import pandas as pd
    from studies.sweep import COLUMNS, summarize
    f = _write(tmp_path / "s.toml", 'plant = "flexible_tr"\nadaptive = [true]\nT = 0.2\n[grid]\n'
               '"plant_params.m_e1" = [1.0, 2.0]\n"gains.Gamma" = [[1000.0, 4500.0, 4000.0], [500.0, 2250.0, 2000.0]]\n'
               '[random]\nn = 2\nseed = 3\n"plant_params.k" = { uniform = [4500.0, 5500.0] }\n')
    s = load_sweep(f)
    rows = run_sweep(s, tmp_path / "o", workers=1, progress=False)
    path = summarize(s, rows, tmp_path / "o")
    text = path.read_text()
    assert "- #1: `[1000.0, 4500.0, 4000.0]`" in text and "- #2: `[500.0, 2250.0, 2000.0]`" in text
    for name in ("final_error_vs_gains_Gamma.png", "final_error_vs_plant_params_m_e1.png",
                 "heatmap_exact_adaptive.png", "final_error_distribution.png"):
        assert (tmp_path / "o" / name).exists() and f"({name})" in text, name
    df = pd.read_parquet(tmp_path / "o" / "runs.parquet")
    assert len(df) == 8 and set(df["status"]) == {"ok"}

    def documented(col):
        return col in COLUMNS or col in s.variables or any(
            "<" in c and col.startswith(c.split("<")[0]) for c in COLUMNS)
    assert all(documented(c) for c in df.columns), list(df.columns)   # every column is described
    assert all(f"`{c}`" in text for c in COLUMNS)


def test_a_sweep_of_waypoints_runs_every_point_on_the_one_path_from_its_table(tmp_path):
    """A sweep file's waypoints (a CSV beside it) and method: each run follows that path,
    read at run time from the table library (issue 25)."""
    plant = tmp_path / "rr_lim.toml"
    plant.write_text((ROOT / "configs" / "plants" / "rr_elastic.toml").read_text() + """
[limits]
velocity = { q_e1 = 1.5, q_e2 = 1.5 }
acceleration = { q_e1 = 6.0, q_e2 = 6.0 }
jerk = { q_e1 = 60.0, q_e2 = 60.0 }
""")
    (tmp_path / "pick.csv").write_text("q_e1,q_e2\n0.3,-0.4\n0.9,0.2\n0.1,0.5\n")
    f = _write(tmp_path / "s.toml", f'plant = "{plant}"\nadaptive = true\nT = 1.0\nwaypoints = "pick.csv"\n'
                                    'method = "rest"\n[grid]\n"plant_params.m_p" = [0.5, 1.0]\n')
    sw = load_sweep(f)
    rows = run_sweep(sw, tmp_path / "o", workers=1, progress=False)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    tr = runtime.Trajectory.rest_to_rest(np.array([[0.3, -0.4], [0.9, 0.2], [0.1, 0.5]]), runtime.limits(str(plant)))
    r = runtime.simulate(str(plant), "exact", True, T=1.0, reference=runtime.Trajectory(**sw.runs[0]["kw"]["reference"]))
    np.testing.assert_allclose(r.q_d, tr.evaluate(r.t)[:, 0], rtol=0, atol=1e-12)
    bad = _write(tmp_path / "b.toml", f'plant = "{plant}"\nmethod = "rest"\n')
    with pytest.raises(ConfigError, match="'method' belongs to 'waypoints'"):
        load_sweep(bad)


def test_a_tune_file_of_waypoints_tunes_on_that_path(tmp_path):
    """A tune file's waypoints and method (issue 25): every scenario's runs take the path's
    table; a method without waypoints is refused."""
    from studies.tune import load_tune, tune
    plant = tmp_path / "rr_lim.toml"
    plant.write_text((ROOT / "configs" / "plants" / "rr_elastic.toml").read_text() + """
[limits]
velocity = { q_e1 = 1.5, q_e2 = 1.5 }
acceleration = { q_e1 = 6.0, q_e2 = 6.0 }
jerk = { q_e1 = 60.0, q_e2 = 60.0 }
""")
    text = (f'plant = "{plant}"\nalgorithm = "exact"\nadaptive = true\nT = 1.0\ntrials = 2\nseed = 1\n'
            'waypoints = [[0.3, -0.4], [0.9, 0.2]]\nmethod = "rest"\n[bounds]\nLambda = [1.0, 8.0]\n')
    t = load_tune(_write(tmp_path / "t.toml", text))
    tr = runtime.Trajectory(**t["runs"][0]["reference"])
    assert tr.knots.size == 2 and np.allclose(tr.evaluate(tr.knots[-1])[0], [0.9, 0.2])
    res = tune(tmp_path / "t.toml", tmp_path / "o", workers=1, progress=False)
    assert res["trials"] == 2 and np.isfinite(res["J"])
    with pytest.raises(ConfigError, match="'method' belongs to 'waypoints'"):
        load_tune(_write(tmp_path / "b.toml", text.replace("waypoints = [[0.3, -0.4], [0.9, 0.2]]\n", "")))


def test_a_sweep_of_a_plant_whose_own_path_is_a_csv_beside_it_runs_every_point(tmp_path):
    """Issue 45.3: the plant file's ``[trajectory] waypoints`` (a CSV in a folder below it)
    goes with the plant file to the workers; one outside the plant file's folder, or missing,
    is refused before any run, naming it."""
    base = (ROOT / "configs" / "plants" / "rr_elastic.toml").read_text() + """
[limits]
velocity = { q_e1 = 1.5, q_e2 = 1.5 }
acceleration = { q_e1 = 6.0, q_e2 = 6.0 }
jerk = { q_e1 = 60.0, q_e2 = 60.0 }
"""
    assert "[trajectory]" in base
    text = base.replace("[trajectory]", '[trajectory]\nwaypoints = "paths/pick.csv"\nmethod = "rest"', 1)
    (tmp_path / "paths").mkdir()
    (tmp_path / "paths" / "pick.csv").write_text("q_e1,q_e2\n0.3,-0.4\n0.9,0.2\n")
    plant = _write(tmp_path / "rr_path.toml", text)
    f = _write(tmp_path / "s.toml", f'plant = "{plant}"\nadaptive = true\nT = 0.5\n'
                                    '[grid]\n"plant_params.m_p" = [0.5, 1.0]\n')
    sw = load_sweep(f)
    assert list(sw.companions) == ["paths/pick.csv"]
    rows = run_sweep(sw, tmp_path / "o", workers=1, progress=False)
    assert [r["status"] for r in rows] == ["ok", "ok"], rows
    (tmp_path / "sub").mkdir()
    outside = _write(tmp_path / "sub" / "rr_out.toml", text.replace('"paths/pick.csv"', '"../paths/pick.csv"'))
    with pytest.raises(ConfigError, match="leaves the plant file's folder"):
        load_sweep(_write(tmp_path / "s2.toml", f'plant = "{outside}"\nT = 0.5\n'))
    (tmp_path / "paths" / "pick.csv").unlink()
    with pytest.raises(ConfigError, match=r"waypoints: (no file|cannot read) .*pick.csv"):
        load_sweep(f)


def test_a_plant_whose_urdf_comes_from_a_package_sends_no_companion():
    """A URDF named by a package (example-robot-data:...) is found on every worker as it is."""
    from studies.sweep import companions
    assert companions(ROOT / "configs" / "plants" / "panda_elastic.toml") == {}
