"""What every benchmark section shares: medians after warm-up, round-robin timing of cases side
by side, and the compiled C driver that times one controller evaluation."""
from __future__ import annotations

import ctypes
import platform
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np


from codegen.emit.csource import bench_driver
from runtime import initial_state


PLAIN_OPS = {"exact": 545, "approximated": 260}   # the adaptive laws' operations before the remedies


NS_PER_OP = 0.45                       # casadi-notes.md: generated C on this kind of machine


OPT_LEVELS = {"-O0": ["-O0"], "-O1": ["-O1"], "-O2": ["-O2"], "-O3 -march=native": ["-O3", "-march=native"]}


_dbl = ctypes.POINTER(ctypes.c_double)


def _round_robin(cases, reps, rounds):
    """Median ns per call of each (driver, setup), measured in interleaved rounds, so that a
    burst of load on this shared machine hits every case alike."""
    samples = [[] for _ in cases]
    for d, s in cases:
        d.eval_ns(s, reps=reps, repeat=1)                 # warm-up
    for _ in range(rounds):
        for i, (d, s) in enumerate(cases):
            samples[i].append(d.eval_ns(s, reps=reps, repeat=1, warm=False))
    return [statistics.median(x) for x in samples]


def _median(f, repeat, warm=True):
    if warm:
        f()                                      # warm-up
    return statistics.median(f() for _ in range(repeat))


def cpu_model() -> str:
    """The machine's CPU model name (for the benchmark page)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


class Driver:
    """The generated C of a library compiled with a timing driver, at one optimization level."""

    def __init__(self, lib, variant: str, flags, workdir: Path):
        import casadi as ca
        meta = lib.meta
        self.lib = lib
        fn, step = f"ctrl_{variant}", f"step_{variant}"
        f = lib.function(fn)
        self.fn, self.step = fn, step
        src = bench_driver(meta["plant"], f, step)
        d = Path(tempfile.mkdtemp(dir=workdir))
        csrc = meta["casadi_sources"]
        for name in [*csrc, *(c[:-2] + ".h" for c in csrc), f"{meta['plant']}.h", meta["header"], "loops.c"]:
            shutil.copy(lib.dir / name, d / name)
        (d / "driver.c").write_text(src)
        t0 = time.perf_counter()
        subprocess.run(["gcc", *flags, "-fPIC", "-shared", "-fno-semantic-interposition", "-o",
                        "bench.so", *csrc, "loops.c", "driver.c", "-lm"],
                       cwd=d, check=True, capture_output=True)
        self.compile_s = time.perf_counter() - t0
        self.cdll = ctypes.CDLL(str(d / "bench.so"))
        del ca

    def eval_ns(self, setup, reps=200_000, repeat=7, warm=True):
        """Median ns per controller evaluation at a state near the start of the run."""
        fn = getattr(self.cdll, f"bench_{self.fn}")
        fn.restype = ctypes.c_double
        fn.argtypes = [ctypes.c_longlong, ctypes.c_double, _dbl, _dbl, _dbl, ctypes.c_double, _dbl]
        sig = setup.variant.signature
        x = np.zeros(sig.x.size)
        x[:3] = [0.1, 0.2, 0.25] if x.size > 3 else x[:3]
        z = np.zeros(max(sig.z.size, 1))
        out = np.zeros(8)
        th = np.ascontiguousarray(setup.theta)
        ptr = lambda a: a.ctypes.data_as(_dbl)  # noqa: E731
        return _median(lambda: fn(reps, 0.3, ptr(x), ptr(z), ptr(th), 1e-3, ptr(out)), repeat, warm)

    def run_ns(self, setup, N, h, repeat=5, fresh=False):
        """Median ns of one whole run in C; ``fresh``: into newly allocated result buffers."""
        fn = getattr(self.cdll, f"bench_run_{self.step}")
        fn.restype = ctypes.c_double
        fn.argtypes = [ctypes.c_longlong, ctypes.c_double] + [_dbl] * 6 + [ctypes.c_int]
        sig = setup.variant.signature
        X, U, Y = (np.empty((N + 1, max(n, 1))) for n in (sig.x.size, sig.u.size, sig.y.size))
        x0 = initial_state(setup)
        z0 = np.zeros(max(sig.z.size, 1))
        ptr = lambda a: np.ascontiguousarray(a).ctypes.data_as(_dbl)  # noqa: E731
        return _median(lambda: fn(N, h, ptr(x0), ptr(z0), ptr(setup.theta), ptr(X), ptr(U), ptr(Y),
                                  int(fresh)), repeat)


def _time(f):
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def _interleaved(cases: dict, rounds: int) -> dict:
    """Median of each measurement (a function returning a number) over interleaved rounds,
    after one warm-up call each, so that a burst of load on this shared machine hits all alike."""
    for f in cases.values():
        f()
    samples = {k: [] for k in cases}
    for _ in range(rounds):
        for k, f in cases.items():
            samples[k].append(f())
    return {k: statistics.median(v) for k, v in samples.items()}
