"""The sensors of a deployed run: quantization, Gaussian noise and delay of the measurements.

``sensors = dict(seed=..., noise={"q": ..., "qd": ..., "qdd": ..., "q3": ...},
quantum={...}, delay=k)``: per signal group a number (every coordinate) or a vector (one
per coordinate of the group: q and qd over all coordinates, qdd and q3 over the links).
The compiled deployed loop applies them (codegen/emit/templates/deploy/loop.c); this module
only validates and packs them.
"""
from __future__ import annotations

import numpy as np

from codegen.plant.config import ConfigError, is_real

KEYS = ("seed", "noise", "quantum", "delay")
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
