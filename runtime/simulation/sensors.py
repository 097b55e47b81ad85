"""The sensors of a deployed run: quantization, Gaussian noise and delay of the measurements.

``sensors = dict(seed=..., noise={"q": ..., "qd": ..., "qdd": ..., "q3": ...},
quantum={...}, delay=k)``: per signal group a number (every coordinate) or a vector (one
per coordinate of the group: q and qd over all coordinates, qdd and q3 over the links).
The compiled deployed loop applies them (codegen/emit/templates/deploy/loop.c); this module
only validates and packs them.

What the robot measures (issue 32): ``measured=[...]`` of ``SENSORS`` (q, qd the links; q_m,
qd_m the motors; tau = k (q_m - q) the spring torques, taud their rates; default the plant
file's ``[sensors] measured``, else the whole state as above). The controller then reads the
state an observer gives (codegen/emit/templates/deploy/observer.c); ``noise`` and ``quantum``
are keyed by those sensor names, and ``observer=dict(filter="auto" | "ekf", Q=, R=, x0=, P0=,
feed=True)`` sets it up: Q the variance added per step to each state (default: an unmodelled
acceleration of ``ACCEL`` per step), R each measured row's (default its noise's sigma^2 +
quantum^2 / 12, at least ``R_MIN``), x0 and P0 the start estimate and covariance (default the
run's start, ``P0_KNOWN``; a given x0: ``P0_DEFAULT``), feed False the observer beside a
controller that reads the plant's state. "auto" takes the algebraic path where noise-free
measured rows give the positions (and velocities) exactly. A set whose linearization at the
start is not observable is refused, naming what it does not see.
"""
from __future__ import annotations

import math

import numpy as np

from codegen.plant.config import ConfigError, is_real

KEYS = ("seed", "noise", "quantum", "delay", "measured", "observer")
GROUPS = ("q", "qd", "qdd", "q3")
MAX_DELAY = 100_000


def _int(v, what, lo, hi):
    if isinstance(v, bool) or not (isinstance(v, (int, np.integer)) or (is_real(v) and float(v).is_integer())):
        raise ConfigError(f"sensors: {what} must be a whole number, got {v!r}")
    v = int(v)
    if not lo <= v <= hi:
        raise ConfigError(f"sensors: {what} must be between {lo} and {hi}, got {v}")
    return v


def groups(meta: dict, takes_measurements: bool) -> dict:
    """Signal group -> its coordinate names, in the order of the measured vector m
    (``takes_measurements``: the variant's capability, it also reads qdd_l and q3_l)."""
    g = {"q": list(meta["coordinates"]), "qd": list(meta["coordinates"])}
    if takes_measurements:
        g["qdd"] = list(meta["links"])
        g["q3"] = list(meta["links"])
    return g


def _per_signal(table, what, grp: dict) -> np.ndarray:
    out = []
    table = table or {}
    if not isinstance(table, dict):
        raise ConfigError(f"sensors: {what} must be a mapping of signal groups {list(grp)}, got {table!r}")
    bad = set(table) - set(grp)
    if bad:
        extra = (" (the approximated algorithm measures positions and velocities only)"
                 if bad & {"qdd", "q3"} else "")
        raise ConfigError(f"sensors: {what} has unknown group(s) {sorted(bad)}; groups: {list(grp)}{extra}")
    for name, coords in grp.items():
        v = table.get(name, 0.0)
        if is_real(v):
            v = [v] * len(coords)
        a = np.asarray(v, dtype=object).ravel() if isinstance(v, (list, tuple, np.ndarray)) else None
        if a is None or a.size != len(coords) or not all(is_real(x) for x in a):
            raise ConfigError(f"sensors: {what}[{name!r}] must be a number or {len(coords)} numbers "
                              f"(for {coords}), got {v!r}")
        a = a.astype(float)
        if not np.all(np.isfinite(a)) or np.any(a < 0):
            raise ConfigError(f"sensors: {what}[{name!r}] must be finite and not negative, got {a.tolist()}")
        out.append(a)
    return np.concatenate(out)


def options(sensors, meta: dict, takes_measurements: bool):
    """(opt, ring size) for the deployed loop: opt = [on, seed, delay, sigma..., quantum...]."""
    grp = groups(meta, takes_measurements)
    nm = sum(len(c) for c in grp.values())
    if sensors is None:
        return np.zeros(3 + 2 * nm), 1
    if not isinstance(sensors, dict):
        raise ConfigError(f"sensors must be a mapping with keys {list(KEYS)}, got {type(sensors).__name__}")
    bad = set(sensors) - set(KEYS)
    if bad:
        raise ConfigError(f"sensors: unknown key(s) {sorted(bad)}; keys: {list(KEYS)}")
    seed = _int(sensors.get("seed", 0), "seed", 0, 2**53 - 1)
    k = _int(sensors.get("delay", 0), "delay", 0, MAX_DELAY)
    sigma = _per_signal(sensors.get("noise"), "noise", grp)
    quantum = _per_signal(sensors.get("quantum"), "quantum", grp)
    # given sensors always run through the sensor path: with zeros it passes values unchanged
    return np.concatenate([[1.0, float(seed), float(k)], sigma, quantum]), (k + 1) * nm


# --- what the robot measures and the observer (issue 32) -----------------------------------
OBSERVER_KEYS = ("filter", "Q", "R", "x0", "P0", "feed", "omega")
FILTERS = ("auto", "ekf", "tomei")
OMEGA = 200.0          # [rad/s] Tomei's observer: the bandwidth of its error (double pole)
R_MIN = 1e-12          # the smallest measurement variance (a noise-free sensor's)
ACCEL = 1.0            # [unit/s^2] the unmodelled acceleration the default Q allows per step
P0_DEFAULT = 1e-2      # the start covariance's diagonal for a given x0 (0.1 rad or m, 0.1 per s)
P0_KNOWN = 1e-10       # ... where x0 is the run's own start (known to 1e-5)


def _vector(v, n: int, what: str, positive=False) -> np.ndarray:
    if is_real(v):
        v = [v] * n
    a = np.asarray(v, dtype=object).ravel() if isinstance(v, (list, tuple, np.ndarray)) else None
    if a is None or a.size != n or not all(is_real(x) for x in a):
        raise ConfigError(f"sensors: {what} must be a number or {n} numbers, got {v!r}")
    a = a.astype(float)
    if not np.all(np.isfinite(a)) or np.any(a <= 0 if positive else a < 0):
        raise ConfigError(f"sensors: {what} must be finite and {'positive' if positive else 'not negative'} "
                          f"(a covariance's diagonal), got {a.tolist()}")
    return a


def check_set(sensors: dict, elastic: bool):
    """The checks of a sensor set that need no library: its names and its observer's keys."""
    from codegen.plant.config import measured_set
    measured_set(sensors["measured"], elastic, "sensors: measured")
    ob = sensors.get("observer") or {}
    if not isinstance(ob, dict):
        raise ConfigError(f"sensors: observer must be a mapping with keys {list(OBSERVER_KEYS)}, got {ob!r}")
    bad = set(ob) - set(OBSERVER_KEYS)
    if bad:
        raise ConfigError(f"sensors: observer has unknown key(s) {sorted(bad)}; keys: {list(OBSERVER_KEYS)}")
    if not isinstance(ob.get("filter", "auto"), str) or ob.get("filter", "auto") not in FILTERS:
        raise ConfigError(f"sensors: observer filter must be one of {list(FILTERS)}, got {ob.get('filter')!r}")
    # every value's type, before any library is built (its sizes need the library: `observed`)
    if "feed" in ob and not isinstance(ob["feed"], bool):
        raise ConfigError(f"sensors: observer feed must be true or false, got {ob['feed']!r}")
    if "omega" in ob and not (is_real(ob["omega"]) and math.isfinite(ob["omega"]) and ob["omega"] > 0):
        raise ConfigError(f"sensors: observer omega must be a positive bandwidth [rad/s], got {ob['omega']!r}")
    for key, what in (("R", "measurement variances"), ("Q", "process variances per step"),
                      ("P0", "start covariance"), ("x0", "start estimate [q; qd]")):
        v = ob.get(key)
        if v is None:
            continue
        seq = v if isinstance(v, (list, tuple)) else [v] if key != "x0" else None
        if seq is None or not seq or not all(is_real(e) for e in seq):
            raise ConfigError(f"sensors: observer {key} ({what}) must be "
                              f"{'a list of' if key == 'x0' else 'a number or'} numbers, got {v!r}")
        signs = [e > 0 if key == "R" else e >= 0 if key != "x0" else True for e in seq]  # x0: any sign
        if not all(math.isfinite(e) for e in seq) or not all(signs):
            rule = {"R": " and positive", "x0": ""}.get(key, " and not negative")
            raise ConfigError(f"sensors: observer {key} ({what}) must be finite{rule}, got {v!r}")


def observed(sensors, lib, obs: dict, x_blocks: list, x0, h: float, N: int, nominal):
    """(observer tail of the deployed loop's opt, ring width, record length, algebraic) for a
    run whose ``sensors`` name what is ``measured``; ``obs``: the variant's observer (meta.json);
    ``nominal``: the plant parameters the observer's model has (the plant blocks of theta)."""
    meta = lib.meta
    from codegen.plant.config import POSITION_SENSORS, SENSORS, measured_set
    check_set(sensors, bool(meta["transmissions"]))
    measured = measured_set(sensors["measured"], bool(meta["transmissions"]), "sensors: measured")
    grp = {g: obs["sensors"][g] for g in SENSORS}
    if not any(g in POSITION_SENSORS for g in measured):
        raise ConfigError(f"sensors: measured {list(measured)} has no position sensor (q, q_m or tau): "
                          "velocities alone leave the positions unobservable")
    if "q_mr" in x_blocks and not {"q", "qd"} & set(measured):
        raise ConfigError(f"sensors: measured {list(measured)} sees the links only through the stiffness, "
                          "and the run estimates the stiffness: the links are not observable; measure q or qd")
    nq = len(meta["coordinates"])
    no, nys = 2 * nq, sum(len(v) for v in grp.values())
    mine = {g: grp[g] for g in measured}
    sigma = _per_signal(sensors.get("noise"), "noise", mine)
    quantum = _per_signal(sensors.get("quantum"), "quantum", mine)
    ob = sensors.get("observer") or {}
    filt, feed = ob.get("filter", "auto"), ob.get("feed", True)
    if not isinstance(feed, bool):
        raise ConfigError(f"sensors: observer feed must be true (the controller reads the observer's state) "
                          f"or false (it reads the plant's, the observer runs beside it), got {feed!r}")
    R = (_vector(ob["R"], sigma.size, "observer R (measurement variances)", positive=True) if "R" in ob
         else np.maximum(sigma ** 2 + quantum ** 2 / 12.0, R_MIN))
    Q = (_vector(ob["Q"], no, "observer Q (process variances per step)") if "Q" in ob else
         np.r_[np.full(nq, (ACCEL * h * h / 2) ** 2), np.full(nq, (ACCEL * h) ** 2)])
    P0 = _vector(ob.get("P0", P0_DEFAULT if "x0" in ob else P0_KNOWN), no, "observer P0 (start covariance)")
    xo0 = np.asarray(x0, float)[:no]
    if "x0" in ob:
        v = ob["x0"]
        if (not isinstance(v, (list, tuple, np.ndarray)) or len(v) != no or not all(is_real(e) for e in v)
                or not np.all(np.isfinite(np.asarray(v, float)))):
            raise ConfigError(f"sensors: observer x0 (start estimate [q; qd]) must be {no} finite numbers, got {v!r}")
        xo0 = np.asarray(v, float)
    rows = {"pos": sum(len(grp[g]) for g in measured if g in POSITION_SENSORS),
            "vel": sum(len(grp[g]) for g in measured if g not in POSITION_SENSORS)}
    # the algebraic path (filter "auto", noise-free sensors): 1 the whole state, 2 its positions
    # (the filter the velocities); noisy sensors are filtered
    exact = not np.any(sigma) and not np.any(quantum)
    algebraic = 0 if filt != "auto" or not exact or rows["pos"] != nq else (1 if rows["vel"] == nq else 2)
    omega = ob.get("omega", OMEGA)
    if filt == "tomei":
        if rows["pos"] != nq:
            raise ConfigError(f"sensors: Tomei's observer needs every position measured (q and q_m, or q and "
                              f"tau); measured {list(measured)} gives {rows['pos']} of {nq}")
        if not is_real(omega) or not math.isfinite(omega) or not 0 < omega < 1.0 / h:
            raise ConfigError(f"sensors: observer omega must be a bandwidth between 0 and 1/h = {1 / h:g} "
                              f"rad/s, got {omega!r}")
        algebraic = 3
    full = lambda part: np.concatenate([part[g] if g in measured else np.zeros(len(grp[g])) for g in SENSORS])
    split = {}
    k = 0
    for name, arr in (("sigma", sigma), ("quantum", quantum), ("R", R)):
        parts, k = {}, 0
        for g in measured:
            parts[g] = arr[k:k + len(grp[g])]
            k += len(grp[g])
        split[name] = full(parts)
    mask = full({g: np.ones(len(grp[g])) for g in measured})
    if algebraic not in (1, 3):
        check_observable(lib, mask, x0, nominal, measured, "sensors: measured")
    tail = np.concatenate([[1.0, float(algebraic)], mask, split["sigma"], split["quantum"],
                           np.where(mask > 0, split["R"], 1.0), Q, xo0, P0, nominal, [1.0 if feed else 0.0],
                           [2.0 * float(omega), float(omega) ** 2]])
    return tail, nys, 2 * (N + 1) * no, algebraic


def no_observer(meta: dict, obs: dict | None) -> np.ndarray:
    """The observer tail of a run that reads the plant's state (a library with an observer)."""
    if not obs:
        return np.zeros(0)
    nq = len(meta["coordinates"])
    nys = sum(len(v) for v in obs["sensors"].values())
    return np.zeros(2 + 4 * nys + 6 * nq + int(obs["npp"]) + 3)


OBSERVABLE_TOL = 1e-9      # singular values of the unit-row observability matrix below this: unseen


def _unit_rows(M: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(M, axis=1)
    return M[norms > 0] / norms[norms > 0, None]


def unobservable(A: np.ndarray, C: np.ndarray) -> np.ndarray:
    """An orthonormal basis (columns) of the unobservable subspace of (A, C): the null space
    of the observability matrix [C; C A_s; ...; C A_s^(n-1)] of the time-scaled A_s = A / rho
    (rho: A's spectral radius; the same subspace, without the factors rho^k of a stiff spring)
    with every row scaled to unit length. The test does not depend on the sensors' units or
    gains (a torque-rate row is k times a position row), and adding a sensor adds rows, which
    can only raise each singular value against the absolute threshold: a superset of an
    observable set is observable."""
    n = A.shape[0]
    rho = float(np.abs(np.linalg.eigvals(A)).max())
    As = A / rho if rho > 0 else A
    blocks, M = [], _unit_rows(C)
    for _ in range(n):
        blocks.append(M)
        M = _unit_rows(M @ As)
    _, sv, Vt = np.linalg.svd(np.vstack(blocks))
    rank = int(np.sum(sv > OBSERVABLE_TOL))
    return Vt[rank:].T


def check_observable(lib, mask: np.ndarray, x0, nominal, measured, what: str):
    """Refuse a sensor set whose linearization at the start (the nominal model at x0, input 0)
    is not observable (`unobservable`: A = d [qd; qdd] / d [q; qd], C the measured rows); the
    rank named is that of the observability matrix, n less the unseen directions."""
    meta = lib.meta
    coords, plant = meta["coordinates"], meta["plant"]
    nq = len(coords)
    xo = np.asarray(x0, float)[:2 * nq]
    u0 = np.zeros(len(meta["inputs"]))
    H, n = (np.array(v) for v in lib.function(f"{plant}_obs_terms")(0.0, xo[:nq], xo[nq:], u0, nominal))
    JT = np.array(lib.function(f"{plant}_obs_jac")(0.0, xo[:nq], xo[nq:], u0, nominal, np.linalg.solve(H, -n)))
    C = np.array(lib.function(f"{plant}_obs_rows")(nominal)).T   # (stored transposed)
    A = np.block([[np.zeros((nq, nq)), np.eye(nq)], [-np.linalg.solve(H, JT.T)]])
    n = 2 * nq
    basis = unobservable(A, C[mask > 0])
    rank = n - basis.shape[1]
    if rank < n:
        unseen = np.abs(basis).max(axis=1)
        names = [nm for nm, w in zip(list(coords) + [f"{c}_dot" for c in coords], unseen) if w > 1e-6]
        raise ConfigError(f"{what}: the sensor set {list(measured)} does not observe the state: the "
                          f"observability matrix at the start has rank {rank} of {n}; unseen: "
                          f"{', '.join(names)}; measure more")
