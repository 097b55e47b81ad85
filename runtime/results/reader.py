"""Reading a saved run back: every field checked against the layout it claims, nothing followed.

A run file is data from anyone: `load_run` reads its arrays without pickles, parses its
metadata as JSON and checks every field's type, every number finite, every array's shape
against the signature the file states and the time grid against its step, before a `Run` is
made. A run file names no path that is opened or loaded: its library is found under the
generated folder by its fingerprint (`runtime.compiled.library.run_library`); the
``lib_dir`` an older file carries is ignored. Any defect is one `ConfigError` naming the file
and the field.
"""
from __future__ import annotations

import json
import math
import re
import zipfile
from pathlib import Path

import numpy as np

from codegen.derive.names import MODES, REGISTRY
from codegen.limits import MAX_SUBSTEPS
from codegen.plant.config import ENGINES, ConfigError

from ..compiled.signature import Signature
from .record import LIBRARY_KEYS, Run

ARRAYS = ("t", "x", "u", "y")
MAX_SAMPLES = 1 << 27                   # rows of a run file read back (2 GiB of x at 2 columns)
FINGERPRINT = re.compile(r"[0-9a-f]{64}\Z")
NAME = re.compile(r"[A-Za-z0-9_.\-]{1,200}\Z")


class _Bad(Exception):
    """A field of the file that is not what it must be (becomes one ConfigError)."""


def _arrays(path) -> dict:
    try:
        with np.load(path, allow_pickle=False) as z:
            if not hasattr(z, "files"):
                raise _Bad("not an NPZ archive")
            names = list(z.files)
            missing = [k for k in (*ARRAYS, "metadata") if k not in names]
            if missing:
                raise _Bad(f"no array {missing[0]!r}")
            return {k: z[k] for k in names}
    except _Bad:
        raise
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zipfile.LargeZipFile) as exc:
        raise _Bad(f"cannot be read as an NPZ archive ({type(exc).__name__}: {exc})") from None


def _num(m: dict, key: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    v = m.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
        raise _Bad(f"{key} must be a finite number in [{lo:g}, {hi:g}], got {v!r}")
    return float(v)


def _str(m: dict, key: str, pattern=NAME, optional: bool = False) -> str | None:
    v = m.get(key)
    if v is None and optional:
        return None
    if not isinstance(v, str) or (pattern is not None and not pattern.match(v)):
        raise _Bad(f"{key} must be a name, got {v!r}")
    return v


def _names(v, key: str) -> list:
    if not isinstance(v, list) or not all(isinstance(s, str) and len(s) <= 200 for s in v):
        raise _Bad(f"{key} must be a list of names, got {type(v).__name__}")
    return v


def _numbers(v, key: str, n: int | None = None, inf_ok: bool = False) -> np.ndarray:
    """A list of numbers (``n`` of them), finite (or, ``inf_ok``, infinite: a bound left open)."""
    if not isinstance(v, list) or not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in v):
        raise _Bad(f"{key} must be a list of numbers")
    a = np.array(v, dtype=float)
    if np.any(np.isnan(a)) or (not inf_ok and not np.all(np.isfinite(a))):
        raise _Bad(f"{key} must be {'numbers (not NaN)' if inf_ok else 'finite numbers'}")
    if n is not None and a.size != n:
        raise _Bad(f"{key} must be {n} numbers, got {a.size}")
    return a


def _values(v, key: str, inf_ok: bool = False, lists: bool = False) -> dict:
    """A mapping name -> finite number (or list of them; ``lists``: lists only, as the gains
    are saved; ``inf_ok``: bounds, infinite allowed)."""
    if not isinstance(v, dict):
        raise _Bad(f"{key} must be a mapping, got {type(v).__name__}")
    for k, x in v.items():
        if lists and not isinstance(x, list):
            raise _Bad(f"{key}.{k} must be a list of numbers, got {x!r}")
        if isinstance(x, list):
            _numbers(x, f"{key}.{k}", inf_ok=inf_ok)
        elif (isinstance(x, bool) or not isinstance(x, (int, float)) or math.isnan(x)
              or not (inf_ok or math.isfinite(x))):
            raise _Bad(f"{key}.{k} must be a {'' if inf_ok else 'finite '}number, got {x!r}")
    return v


def _signature(m: dict, variant: str) -> Signature:
    rows = m.get("signature")
    if rows is None:
        raise _Bad("no layout (saved by an older version; simulate it again)")
    if not isinstance(rows, dict):
        raise _Bad("signature must be a mapping of vectors")
    for vec, blocks in rows.items():
        if not isinstance(blocks, list) or not all(
                isinstance(b, dict) and isinstance(b.get("block"), str) and isinstance(b.get("offset"), int)
                and isinstance(b.get("size"), int) and isinstance(b.get("names"), list)
                and all(isinstance(n, str) for n in b["names"]) for b in blocks):
            raise _Bad(f"signature.{vec} must be a list of blocks (block, offset, size, names)")
    try:
        return Signature(variant, rows)
    except ConfigError as exc:
        raise _Bad(str(exc)) from None


def _library(m: dict) -> dict:
    lib = m.get("library")
    if not isinstance(lib, dict):
        raise _Bad("library must be a mapping (the library's description)")
    for k in ("coordinates", "links", "inputs", "parameters", "p"):
        _names(lib.get(k), f"library.{k}")
    if not FINGERPRINT.match(str(lib.get("fingerprint", ""))):
        raise _Bad("library.fingerprint must be 64 hexadecimal digits")
    tr = lib.get("transmissions", [])
    if not isinstance(tr, list) or not all(isinstance(p, list) and len(p) == 2 and all(isinstance(s, str) for s in p)
                                           for p in tr):
        raise _Bad("library.transmissions must be (link, motor) pairs")
    if not set(lib["links"]) <= set(lib["coordinates"]) or not all(mo in lib["coordinates"] for _, mo in tr):
        raise _Bad("library.links and motors must be among its coordinates")
    return {k: lib[k] for k in LIBRARY_KEYS if k in lib}


def _name_in(v, names) -> bool:
    """Whether ``v`` is a string among ``names`` (a list or a dict of unhashable JSON is not)."""
    return isinstance(v, str) and v in names


def _checked(d: dict, m) -> Run:
    """The Run of arrays ``d`` and metadata ``m``, every field checked."""
    if not isinstance(m, dict):
        raise _Bad(f"the metadata must be a JSON object, got {type(m).__name__}")
    variant, plant = _str(m, "variant"), _str(m, "plant", pattern=None)
    if not plant or len(plant) > 4096:
        raise _Bad("plant must be a plant name or file")
    algorithm = m.get("algorithm")
    if not _name_in(algorithm, REGISTRY):
        raise _Bad(f"algorithm must be one of {sorted(REGISTRY)}, got {algorithm!r}")
    if not isinstance(m.get("adaptive"), bool):
        raise _Bad("adaptive must be true or false")
    if not _name_in(m.get("mode"), MODES):
        raise _Bad(f"mode must be one of {sorted(MODES)}, got {m.get('mode')!r}")
    h = _num(m, "h", 1e-9, 10.0)
    sig = _signature(m, variant)
    lib = _library(m)
    for k in ARRAYS:
        a = d[k]
        if a.dtype.kind != "f" or a.ndim != (1 if k == "t" else 2) or not np.all(np.isfinite(a)):
            raise _Bad(f"array {k!r} must be finite floats of {1 if k == 't' else 2} dimensions, "
                       f"got {a.dtype} of shape {a.shape}")
    rows = d["t"].size
    if not 1 <= rows <= MAX_SAMPLES:
        raise _Bad(f"t must have 1 to {MAX_SAMPLES} samples, got {rows}")
    for k, layout in (("x", sig.x), ("u", sig.u), ("y", sig.y)):
        if d[k].shape != (rows, layout.size):
            raise _Bad(f"array {k!r} has shape {d[k].shape}; its layout says ({rows}, {layout.size})")
    if not np.allclose(d["t"], np.arange(rows) * h, rtol=1e-9, atol=1e-9 * h):
        raise _Bad("t is not the grid n h of the run's step h")
    if "q" not in sig.x or sig.x["q"].size != len(lib["coordinates"]):
        raise _Bad("the state's layout has no block q of the library's coordinates")
    if "q_ld" not in sig.y or sig.y["q_ld"].size != len(lib["links"]):
        raise _Bad("the outputs' layout has no block q_ld of the library's links")
    n_p = len(lib["p"])
    p_true, p_model = _numbers(m.get("p_true"), "p_true", n_p), _numbers(m.get("p_model"), "p_model", n_p)
    theta = None if m.get("theta") is None else _numbers(m["theta"], "theta", sig.theta.size, inf_ok=True)
    engine = m.get("engine", {"name": "model"})
    if not isinstance(engine, dict) or not _name_in(engine.get("name"), ENGINES):
        raise _Bad(f"engine must be a mapping whose name is one of {list(ENGINES)}")
    stats = m.get("step_stats", {})
    if not isinstance(stats, dict):
        raise _Bad("step_stats must be a mapping")
    adaptation = m.get("adaptation", "gradient" if m["adaptive"] else None)
    if adaptation is not None and not isinstance(adaptation, str):
        raise _Bad("adaptation must be a name")
    steps = d.get("steps")
    if steps is not None and (steps.dtype.kind != "f" or steps.ndim != 1 or not np.all(np.isfinite(steps))):
        raise _Bad("steps must be finite floats")
    plant_file = m.get("plant_file", "")
    if not isinstance(plant_file, str):
        raise _Bad("plant_file must be text")
    meta = {**lib, "variants": {variant: {"signature": m["signature"]}}}
    run = Run(plant, algorithm, m["adaptive"], m["mode"], h, d["t"], d["x"], d["u"], d["y"], sig,
              p_true, p_model, _num(m, "wall_time_s", 0.0), meta, _values(m.get("params", {}), "params"),
              _values(m.get("plant_params", {}), "plant_params"), _values(m.get("gains", {}), "gains", lists=True),
              _values(m.get("saturation", {}), "saturation", inf_ok=True), "", variant, theta, steps, stats, engine,
              plant_file, adaptation)
    run.observer = _observer(d, m, rows, len(lib["coordinates"]))
    sub, fast = m.get("substeps"), m.get("fastest_mode")
    if sub is not None:
        run.substeps = int(_num(m, "substeps", 1, MAX_SUBSTEPS))
        if run.substeps != m["substeps"]:
            raise _Bad("substeps must be a whole number")
    if fast is not None:
        run.fastest_mode = _num(m, "fastest_mode", 0.0, 1e300)
    return run


def _observer(d: dict, m: dict, rows: int, nq: int) -> dict | None:
    obs = m.get("observer")
    if obs is None or "observer_x_hat" not in d:
        return None
    if not isinstance(obs, dict) or not isinstance(obs.get("algebraic"), int):
        raise _Bad("observer must be a mapping with an integer 'algebraic'")
    _names(obs.get("measured"), "observer.measured")
    for k in ("observer_x_hat", "observer_P_diag"):
        a = d.get(k)
        if a is None or a.dtype.kind != "f" or a.shape != (rows, 2 * nq):
            raise _Bad(f"array {k!r} must have shape ({rows}, {2 * nq})")
    return {"algebraic": obs["algebraic"], "measured": obs["measured"], "x_hat": d["observer_x_hat"],
            "P_diag": d["observer_P_diag"]}


def load_run(path):
    """The saved run at ``path`` as a `runtime.Run` (same fields and methods as a fresh one;
    ``run.metadata`` is the saved metadata), every field checked first.

    Parameters
    ----------
    path : path
        A run file written by ``Run.save`` (``.npz``).

    Returns
    -------
    Run
        The run; its library, where a method needs it, is found by fingerprint.

    Raises
    ------
    ConfigError
        The file cannot be read, or a field is missing, of the wrong type, not finite, or
        inconsistent with the layout the file states (named).
    """
    try:
        d = _arrays(path)
        meta = d["metadata"]
        if meta.dtype.kind not in "US" or meta.ndim != 0:
            raise _Bad("metadata must be one JSON text")
        try:
            m = json.loads(str(meta))
        except ValueError as exc:
            raise _Bad(f"metadata is not JSON ({exc})") from None
        return _checked(d, m)
    except _Bad as exc:
        raise ConfigError(f"{Path(path)}: not a valid saved run: {exc}") from None
