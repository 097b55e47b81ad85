"""Find, (re)build if needed, and load a plant's compiled library. No SymPy here.

A library is loaded only if its directory's fingerprint equals the one of the
current config and generator, and the checksums of its ``meta.json`` and
shared object match; anything else is rebuilt first (one call into codegen).
"""
from __future__ import annotations

import ctypes
import re
import shutil
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from codegen.plant import config as cfgmod
from codegen.plant.config import generated_dir
from codegen.errors import ConfigError
from codegen.processes import build_lock
from codegen.emit.fingerprint import is_valid, library_dir, read_meta, same_content
from codegen.derive.names import mode as mode_of, variant_name

from .signature import Signature


_dbl = ctypes.POINTER(ctypes.c_double)
_ll = ctypes.c_longlong
# long long run_<step>(N, h, x0, z0, theta, bound_x, bound_u, X, U, Y, info, opt, out, nout):
# codegen/emit/csource.py LOOP_ARGS
LOOP_ARGTYPES = [_ll, ctypes.c_double, _dbl, _dbl, _dbl, ctypes.c_double, ctypes.c_double,
                 _dbl, _dbl, _dbl, ctypes.POINTER(_ll), _dbl, _dbl, _ll]


@dataclass(frozen=True)
class Variant:
    """One compiled controller variant of a library: its name, signature and loops."""
    name: str
    signature: Signature
    loops: dict                   # mode -> C loop symbol
    n_instructions: dict
    capabilities: dict            # the registry's declaration (codegen.derive.names): takes_measurements, modes, ...


class Library:
    """A loaded plant library: its meta data, variants, ctypes loops and CasADi functions."""

    def __init__(self, directory: Path, meta: dict | None = None):
        self.dir = Path(directory)
        self.meta = meta if meta is not None else read_meta(self.dir)
        if self.meta is None:
            raise ConfigError(f"{self.dir}: no intact meta.json (its checksum does not match)")
        self.path = self.dir / self.meta["library"]
        self._cdll = ctypes.CDLL(str(self.path))
        self._funcs = {}
        self._loops = {}
        self.status = {v: k for k, v in self.meta["status"].items()}     # code -> name
        self.variants = {n: Variant(n, Signature(n, v["signature"]), v["loops"], v["n_instructions"],
                                    v["capabilities"])
                         for n, v in self.meta["variants"].items()}

    def function(self, name):
        """CasADi Function ``name`` from the library (ordinary Python calls, ~40 us each)."""
        f = self._funcs.get(name)
        if f is None:
            import casadi as ca
            f = self._funcs[name] = ca.external(name, str(self.path.resolve()))
        return f

    def substepped(self, step: str, m: int):
        """The compiled ``step`` (t, x, z, theta, h) -> (x_next, u, y, z_next) with the plant's RK4
        in ``m`` substeps of h / m, as the C loops take it (opt[0] = m): the sampled step's
        controller once, its input clipped and held, the closed loop's right-hand side in every
        stage (each substep projected where the step projects); the continuous step m times."""
        key = (step, "substeps", m)
        f = self._funcs.get(key)
        if f is not None:
            return f
        import casadi as ca
        part = next(v["substeps"][step] for v in self.meta["variants"].values() if step in v.get("substeps", {}))
        base = self.function(step)
        t, h = ca.MX.sym("t"), ca.MX.sym("h")
        x, z, th = (ca.MX.sym(n, base.size1_in(i)) for n, i in (("x", 1), ("z", 2), ("theta", 3)))
        hs = h / m
        if part["continuous"]:
            xn, u, y, zn = base(t, x, z, th, hs)
            for j in range(1, m):
                xn = base(t + j * hs, xn, z, th, hs)[0]
        else:
            ctrl, dyn = self.function(part["ctrl"]), self.function(part["dyn"])
            u, y, zn = ctrl(t, x, z, th, h)
            umax = th[base.size1_in(3) - base.size1_out(1):]
            u = ca.fmin(ca.fmax(u, -umax), umax)
            xn = x
            for j in range(m):
                tj = t + j * hs
                k1 = dyn(tj, xn, u, th)
                k2 = dyn(tj + hs / 2, xn + hs / 2 * k1, u, th)
                k3 = dyn(tj + hs / 2, xn + hs / 2 * k2, u, th)
                k4 = dyn(tj + hs, xn + hs * k3, u, th)
                xn = xn + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                if part["proj"]:
                    xn = self.function(part["proj"])(xn, th)
            if part.get("rows"):                    # rates held over the sample (Euler)
                xo, yo, n = part["rows"]
                xn = ca.vertcat(xn[:xo], x[xo:xo + n] + h * y[yo:yo + n], xn[xo + n:])
        f = self._funcs[key] = ca.Function(f"{step}_x{m}", [t, x, z, th, h], [xn, u, y, zn],
                                           base.name_in(), base.name_out())
        return f

    def mapped(self, name, n):
        """``function(name).map(n)``, built once per size."""
        key = (name, n)
        f = self._funcs.get(key)
        if f is None:
            if isinstance(name, tuple):           # (step, m): `substepped`
                f = self._funcs[key] = self.substepped(*name).map(n)
            else:
                f = self._funcs[key] = self.function(name).map(n)
        return f

    def variant(self, algorithm: str, adaptive: bool, measurement: str = "plant") -> Variant:
        """The variant of this library for an algorithm, adaptive flag and measurement (ConfigError if it has none)."""
        name = variant_name(algorithm, adaptive, measurement)
        try:
            return self.variants[name]
        except KeyError:
            raise ConfigError(f"plant '{self.meta['plant']}' has no variant {name!r} "
                              f"(variants: {sorted(self.variants)})") from None

    def _loop(self, symbol):
        fn = self._loops.get(symbol)
        if fn is None:
            fn = getattr(self._cdll, symbol)
            fn.restype, fn.argtypes = _ll, LOOP_ARGTYPES
            self._loops[symbol] = fn
        return fn

    def run(self, variant: Variant, mode: str, N: int, h: float, x0, z0, theta, X, U, Y,
            bound_x: float, bound_u: float, opt=None, out=None):
        """Call the compiled whole-run loop of ``variant`` in ``mode``; returns info [rows, status, signal].

        Every array is checked against the variant's signature first: the C loop reads
        exactly ``x0``, ``z0``, ``theta`` and writes exactly ``N + 1`` rows of X, U, Y.
        ``opt``: the mode's options (variable: [rtol, atol, max step, first step, max steps,
        per-stage differences (1) or held (0)];
        deployed: the sensors, `runtime.simulation.sensors.options`); ``out``: a float64 array the
        loop may write (variable: statistics and accepted steps; deployed: the delay line).
        """
        opt = np.zeros(1) if opt is None else np.ascontiguousarray(opt, dtype=np.float64)
        variable = mode_of(mode).variable_step
        if variable and opt.size != 6:
            raise ConfigError(f"the variable-step loop takes 6 options, got {opt.size}")
        if out is None:
            out = np.zeros(5 if variable else 1)
        if (not isinstance(out, np.ndarray) or out.dtype != np.float64 or out.ndim != 1
                or not out.flags.c_contiguous or not out.flags.writeable
                or (variable and out.size < 5)):
            raise ConfigError("out: expected a writeable contiguous float64 vector")
        sig = variant.signature
        if mode not in variant.loops:
            raise ConfigError(f"variant {variant.name} has no {mode} loop (loops: {sorted(variant.loops)})")
        N = int(N)
        if N < 0:
            raise ConfigError(f"N must not be negative, got {N}")
        ins = []
        for what, a, n in (("x0", x0, sig.x.size), ("z0", z0, sig.z.size), ("theta", theta, sig.theta.size)):
            a = np.asarray(a)
            if a.dtype.kind not in "fiu" or a.ndim != 1 or a.size != n:
                raise ConfigError(f"{what}: expected {n} real numbers ({variant.name}), got shape "
                                  f"{a.shape} of {a.dtype}")
            ins.append(np.ascontiguousarray(a, dtype=np.float64) if n else np.zeros(1))
        for what, a, n in (("X", X, sig.x.size), ("U", U, sig.u.size), ("Y", Y, sig.y.size)):
            if (not isinstance(a, np.ndarray) or a.dtype != np.float64 or a.shape != (N + 1, n)
                    or not a.flags.c_contiguous or not a.flags.writeable):
                raise ConfigError(f"{what}: expected a writeable C-contiguous float64 array of shape "
                                  f"{(N + 1, n)}, got {getattr(a, 'shape', type(a).__name__)}")
        info = np.zeros(3, dtype=np.int64)
        self._loop(variant.loops[mode])(
            N, float(h), *(a.ctypes.data_as(_dbl) for a in ins), float(bound_x), float(bound_u),
            *(a.ctypes.data_as(_dbl) for a in (X, U, Y)), info.ctypes.data_as(ctypes.POINTER(_ll)),
            opt.ctypes.data_as(_dbl), out.ctypes.data_as(_dbl), out.size)
        return info


def get_library(plant: str, config_dir=None, out_dir=None, log=None, estimate=None,
                measurement="plant", remedies=False, reference="expression", law="gradient",
                observer=False):
    """(library, config) of ``plant``; generates and compiles it first if missing or stale.
    ``remedies``: the library whose variants carry projection, freezing and low-pass; ``law``:
    the one whose adaptive variants have that adaptive law; ``observer``: the one whose deployed
    variants carry the observer of a sensor set."""
    cfg = cfgmod.load(plant, config_dir)
    return library_for(cfg, out_dir, log, estimate, measurement, remedies, reference, law, observer), cfg


KEEP = 3          # libraries of one plant and options kept when a new one is built


def library_for(cfg: cfgmod.PlantConfig, out_dir=None, log=None, estimate=None, measurement="plant",
                remedies=False, reference="expression", law="gradient", observer=False) -> Library:
    """The library of a loaded config, built first if missing or stale (saying so on stderr)."""
    out = generated_dir(out_dir)
    dest, fp = library_dir(cfg, out, estimate, measurement=measurement, remedies=remedies,
                           reference=reference, law=law, observer=observer)
    if not is_valid(dest, fp):
        dest = same_content(out, fp) or dest        # the same model under another file name
    if not is_valid(dest, fp):
        stem = dest.name[:-17]
        with build_lock(dest, lambda: print(f"waiting for another process building {stem} ...",
                                            file=sys.stderr, flush=True)):
            dest = same_content(out, fp) or dest    # built meanwhile, perhaps under another name
            if not is_valid(dest, fp):
                from codegen.emit.build import build_config      # SymPy only when something must be generated
                older = _siblings(out, stem)
                why = ("library damaged" if dest.exists() else
                       "model, options or generator changed" if older else "no library yet")
                print(f"building {stem} ({why}) ...", file=sys.stderr, flush=True)
                dest = build_config(cfg, out_dir=out, log=log, estimate=estimate, measurement=measurement,
                                    remedies=remedies, reference=reference, law=law, observer=observer)
                prune(out, stem, keep=KEEP)
    return _load(str(dest), fp)


def _siblings(out: Path, stem: str) -> list[Path]:
    pat = re.compile(re.escape(stem) + r"-[0-9a-f]{16}\Z")
    try:
        return [d for d in Path(out).iterdir() if d.is_dir() and pat.match(d.name)]
    except OSError:
        return []


def prune(out, stem: str, keep: int = KEEP) -> list[Path]:
    """Remove all but the ``keep`` newest libraries of one plant and options; returns the removed."""
    dirs = sorted(_siblings(Path(out), stem), key=lambda d: d.stat().st_mtime_ns, reverse=True)
    for d in dirs[keep:]:
        shutil.rmtree(d, ignore_errors=True)
    return dirs[keep:]


def clean(out_dir=None, keep: int = 1) -> list[Path]:
    """``actcrc clean``: keep the ``keep`` newest libraries of each plant and options."""
    out = generated_dir(out_dir)
    stems = {d.name[:-17] for d in out.iterdir() if d.is_dir() and re.search(r"-[0-9a-f]{16}\Z", d.name)} \
        if out.is_dir() else set()
    removed = []
    for stem in sorted(stems):
        removed += prune(out, stem, keep)
    return removed


FINGERPRINT = re.compile(r"[0-9a-f]{64}\Z")


def run_library(run, out_dir=None) -> Library | None:
    """The library a run ran on: a fresh run's own folder (``run.lib_dir``, set by `simulate`),
    a loaded run's found under the generated folder by its fingerprint (a run file names no path
    that is loaded); None where no intact library of that fingerprint is there."""
    fp = str(run.meta.get("fingerprint", ""))
    if not FINGERPRINT.match(fp):
        return None
    if run.lib_dir:
        return _load(str(run.lib_dir), fp)
    found = same_content(generated_dir(out_dir), fp)
    return None if found is None else _load(str(found), fp)


@lru_cache(maxsize=None)
def _load(directory: str, fp: str) -> Library:
    return Library(Path(directory))
