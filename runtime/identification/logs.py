"""Identification logs: CSV files with a header row, ``t`` [s] and one column per signal and
joint, ``<signal>_<joint>`` with the joint a link of the plant:

- ``q_<joint>`` the link position [rad or m] (always),
- ``q_m_<joint>`` the position of the motor that drives it (elastic joints),
- ``tau_<joint>`` the joint torque a torque sensor measures, the spring's K (q_m - q),
- ``u_<joint>`` the motor torque (the input that drives the joint);
- optional ``qd_``, ``qdd_``, ``qd_m_``, ``qdd_m_<joint>``: velocities and accelerations where
  they are measured (else the fit differentiates the positions); with ``cutoff=None`` (no
  filtering: a noise-free log) they are required.

A run file of this project (`runtime.Run.save`, ``.npz``) is a log too: its links' and motors'
positions and velocities, the spring torque K (q_m - q) at its plant's parameters and the
motor torques.

What a log holds decides what is identifiable (`runtime.identification.fit`). A log is data: its
header and numbers are parsed here (no evaluation), finite, at most MAX_CSV_ROWS rows, ``t``
strictly increasing at a uniform step.
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from codegen.limits import MAX_CSV_ROWS
from codegen.plant.config import ConfigError

SIGNALS = ("q", "qd", "qdd", "q_m", "qd_m", "qdd_m", "tau", "u")
MEASURED = ("q", "q_m", "tau", "u")      # what an arm with joint torque sensors logs


def read_log(path, joints) -> dict:
    """{"t": (N,), signal: (N, J) for each signal the log holds for every joint}; a signal given
    for some joints only, an unknown column or a bad number is refused in one line."""
    path = Path(path)
    if path.suffix == ".npz":
        return _run_log(path, joints)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"log {path}: cannot be read ({e})") from None
    if len(rows) < 3:
        raise ConfigError(f"log {path}: a header row and at least two rows of numbers are needed")
    if len(rows) - 1 > MAX_CSV_ROWS:
        raise ConfigError(f"log {path}: {len(rows) - 1} rows, more than {MAX_CSV_ROWS}; decimate it first")
    head = [h.strip() for h in rows[0]]
    known = {"t"} | {f"{s}_{j}" for s in SIGNALS for j in joints}
    bad = [h for h in head if h not in known]
    if bad or "t" not in head or len(set(head)) != len(head):
        raise ConfigError(f"log {path}: columns must be t and <signal>_<joint> with signal in {list(SIGNALS)} "
                          f"and joint in {list(joints)}" + (f"; unknown: {bad[:5]}" if bad else "")
                          + ("; t is missing" if "t" not in head else "")
                          + ("; a column repeats" if len(set(head)) != len(head) else ""))
    try:
        data = np.array([[float(v) for v in r] for r in rows[1:] if r], float)
    except ValueError as e:
        raise ConfigError(f"log {path}: not a number ({e})") from None
    if data.ndim != 2 or data.shape[1] != len(head) or not np.all(np.isfinite(data)):
        raise ConfigError(f"log {path}: every row must hold {len(head)} finite numbers")
    col = {h: data[:, i] for i, h in enumerate(head)}
    t = col["t"]
    dt = np.diff(t)
    if not np.all(dt > 0) or np.ptp(dt) > 1e-6 * dt.mean():
        raise ConfigError(f"log {path}: t must increase at a uniform step")
    out = {"t": t}
    for s in SIGNALS:
        have = [j for j in joints if f"{s}_{j}" in col]
        if have and len(have) != len(joints):
            missing = [j for j in joints if j not in have]
            raise ConfigError(f"log {path}: {s}_ is given for some joints only; missing {s}_{missing[0]}")
        if have:
            out[s] = np.column_stack([col[f"{s}_{j}"] for j in joints])
    if "q" not in out:
        raise ConfigError(f"log {path}: the link positions q_<joint> are needed")
    return out


def _run_log(path: Path, joints) -> dict:
    """A run file as a log (its state's positions and velocities, spring and motor torques)."""
    from ..results.reader import load_run
    run = load_run(path)
    if list(run.meta["links"]) != list(joints):
        raise ConfigError(f"log {path}: a run of {run.meta['plant']} whose links are {run.meta['links']}, "
                          f"not this plant's {list(joints)}")
    cols = run_columns(run)
    if run.t.size < 3:
        raise ConfigError(f"log {path}: a header row and at least two rows of numbers are needed")
    return {"t": np.asarray(run.t, float), **cols}


def run_columns(run, accelerations: bool = False) -> dict:
    """A simulated run's signals by log name, (N, links) each: q, qd, q_m, qd_m, tau (the
    true spring's K (q_m - q), at the run's plant parameters), u (where each link's motor has an
    input); with ``accelerations``, qdd and qdd_m too: the run's true plant's at each sample,
    H(q) qdd = tau - C(q, qd) qd - g(q) and J_m qdd_m = u - tau (ideal accelerometers; a plant
    without friction)."""
    meta = run.meta
    coords, links = meta["coordinates"], meta["links"]
    q = run.signature.x.get(run.x, "q")
    li = [coords.index(c) for c in links]
    motor = dict(meta["transmissions"])
    cols = {"q": q[:, li]}
    if motor:
        mi = [coords.index(motor[c]) for c in links]
        k = np.array([run.plant_params[f"k_{c}"] if f"k_{c}" in run.plant_params else run.plant_params["k"]
                      for c in links], float)
        cols["q_m"] = q[:, mi]
        cols["tau"] = (q[:, mi] - q[:, li]) * k
    u_of = {c: i for i, c in enumerate(meta["inputs"])}
    drive = [u_of.get(f"u_{c}", u_of.get(f"u_{motor.get(c, c)}")) for c in links]
    if None not in drive:
        cols["u"] = run.u[:, drive]
    if "qd" in run.signature.x.blocks:
        qd = run.signature.x.get(run.x, "qd")
        cols["qd"] = qd[:, li]
        if motor:
            cols["qd_m"] = qd[:, mi]
    if accelerations:
        cols.update(_accelerations(run, cols, links))
    return cols


def _accelerations(run, cols: dict, links) -> dict:
    if "friction" in run.signature.theta.blocks:
        raise ConfigError("exact accelerations of a log: written for a plant without friction only")
    if not {"tau", "u", "qd_m"} <= set(cols):
        raise ConfigError("exact accelerations of a log: every link elastic and driven by its motor's input")
    from ..compiled.dynamics import dynamics
    d = dynamics(run.plant_file or run.plant)
    # the run's true parameters through the regressor, W(q, qd, qd_r, qdd_r) p = H qdd_r + C qd_r + g
    p = np.array([1.0 if n == "known" else float(run.plant_params.get(n, v)) for n, v in zip(d.parameters, d.values)])
    q, qd, tau = cols["q"], cols["qd"], cols["tau"]
    M, n = q.shape
    W = d._W.map(M)
    zero = np.zeros((n, M))

    def Wp(qd_r, qdd_r):
        return np.array(W(q.T, qd.T, qd_r, qdd_r)).reshape(n, M, -1).transpose(1, 0, 2) @ p   # (M, n)
    g = Wp(zero, zero)
    H = np.stack([Wp(zero, np.tile(np.eye(n)[:, [i]], (1, M))) - g for i in range(n)], axis=2)   # (M, n, n)
    qdd = np.linalg.solve(H, (tau - Wp(qd.T, zero))[:, :, None])[:, :, 0]
    J_m = np.array([run.plant_params[f"J_m_{c}"] for c in links], float)
    return {"qdd": qdd, "qdd_m": (cols["u"] - tau) / J_m}


def write_log(run, path, signals=None, noise: dict | None = None, seed: int = 0,
              accelerations: bool = False) -> Path:
    """A simulated run as a log (`run_columns`: positions, velocities, the joint torque a torque
    sensor reads, the motor torque; with ``accelerations`` the true plant's accelerations), each
    signal with Gaussian noise of ``noise[signal]`` (standard deviation). ``signals``: which
    (default `MEASURED`, and with ``accelerations`` every signal)."""
    from codegen.files import atomic_path
    cols = run_columns(run, accelerations)
    signals = signals or (SIGNALS if accelerations else MEASURED)
    links = run.meta["links"]
    rng = np.random.default_rng(seed)
    names, data = ["t"], [run.t]
    for s in signals:
        if s not in cols:
            continue
        v = cols[s] + (rng.normal(0.0, noise[s], cols[s].shape) if noise and noise.get(s) else 0.0)
        names += [f"{s}_{c}" for c in links]
        data.append(v)
    with atomic_path(path) as part:
        np.savetxt(part, np.column_stack(data), delimiter=",", header=",".join(names), comments="", fmt="%.15g")
    return Path(path)
