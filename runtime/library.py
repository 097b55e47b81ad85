"""Find, (re)build if needed, and load a plant's compiled library. No SymPy here.

A library is loaded only if its directory's fingerprint equals the one of the
current config and generator, and the shared object's checksum matches its
``meta.json``; anything else is rebuilt first.
"""
from __future__ import annotations

import ctypes
import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from codegen import config as cfgmod
from codegen.errors import ConfigError
from codegen.fingerprint import is_valid, library_dir

import os

GENERATED = cfgmod.ROOT / "generated"


def generated_dir(out_dir=None) -> Path:
    """Where libraries live: ``out_dir``, else $ACTCRC_GENERATED_DIR, else generated/."""
    return Path(out_dir or os.environ.get("ACTCRC_GENERATED_DIR") or GENERATED)

_dbl = ctypes.POINTER(ctypes.c_double)
_ll = ctypes.c_longlong


class Library:
    """A loaded plant library: its meta data, ctypes loops and CasADi functions."""

    def __init__(self, directory: Path):
        self.dir = Path(directory)
        self.meta = json.loads((self.dir / "meta.json").read_text())
        self.path = self.dir / self.meta["library"]
        self._cdll = ctypes.CDLL(str(self.path))
        self._funcs = {}

    def function(self, name):
        """CasADi Function ``name`` from the library (ordinary Python calls, ~40 us each)."""
        f = self._funcs.get(name)
        if f is None:
            import casadi as ca
            f = self._funcs[name] = ca.external(name, str(self.path.resolve()))
        return f

    def mapped(self, name, n):
        """``function(name).map(n)``, built once per size."""
        key = (name, n)
        f = self._funcs.get(key)
        if f is None:
            f = self._funcs[key] = self.function(name).map(n)
        return f

    def variant(self, algorithm: str, adaptive: bool, measurement: str = "plant") -> dict:
        name = f"{algorithm}_{'adaptive' if adaptive else 'fixed'}"
        name += "_model" if measurement == "model" else ""
        try:
            return self.meta["variants"][name]
        except KeyError:
            have = sorted(self.meta["variants"])
            raise ConfigError(f"plant '{self.meta['plant']}' has no variant {name!r} "
                              f"(variants: {have})") from None

    def run(self, step_name, N, h, x0, z0, theta, X, U, Y, bound_x, bound_u):
        """Call the compiled loop ``run_<step_name>``; returns info [rows, code, signal]."""
        fn = getattr(self._cdll, f"run_{step_name}")
        fn.restype = _ll
        fn.argtypes = [_ll, ctypes.c_double, _dbl, _dbl, _dbl, ctypes.c_double, ctypes.c_double,
                       _dbl, _dbl, _dbl, ctypes.POINTER(_ll)]
        info = np.zeros(3, dtype=np.int64)
        arrays = [np.ascontiguousarray(a, dtype=float) for a in (x0, z0, theta)]
        for a in (X, U, Y):
            assert a.flags.c_contiguous and a.dtype == np.float64
        fn(N, h, *(a.ctypes.data_as(_dbl) for a in arrays), bound_x, bound_u,
           *(a.ctypes.data_as(_dbl) for a in (X, U, Y)),
           info.ctypes.data_as(ctypes.POINTER(_ll)))
        return info


def get_library(plant: str, config_dir=None, out_dir=None, log=None, estimate=None,
                measurement="plant"):
    """(library, config) of ``plant``; generates and compiles it first if missing or stale."""
    cfg = cfgmod.load(plant, config_dir)
    out = generated_dir(out_dir)
    dest, fp = library_dir(cfg, out, estimate, measurement=measurement)
    if not is_valid(dest, fp):
        from codegen.build import build      # SymPy only when something must be generated
        dest = build(plant, config_dir=config_dir, out_dir=out, log=log, estimate=estimate,
                     measurement=measurement)
    return _load(str(dest), fp), cfg


@lru_cache(maxsize=None)
def _load(directory: str, fp: str) -> Library:
    return Library(Path(directory))
