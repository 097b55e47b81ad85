"""The desired path as data (issue 25): the C evaluator of a reference table per sample, a
Panda run with a table reference against the same run with its compiled expression, and
the time from a new waypoint file to the first run on a cached library.

``python -m bench.references`` runs this section alone (prints its figures as JSON)."""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from codegen.emit.csource import render
from runtime import prepare, simulate
from runtime.compiled.library import get_library
from runtime.paths.trajectory import Trajectory
from runtime.paths.waypoints import from_waypoints, read_csv

from .common import _interleaved

PANDA = "panda_elastic"
# a pick-and-place cycle of the Panda: home, above the pick, the place, home (rad)
PICK = np.array([[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
                 [0.5, -0.3, 0.2, -2.0, 0.1, 1.8, 0.6],
                 [-0.4, -0.6, -0.2, -2.4, -0.1, 1.4, 1.0],
                 [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]])

QUICK = "flexible_tr"              # quick mode (the tests): a plant without [limits], given here
QUICK_PICK = np.array([[0.0, 0.0], [0.2, 0.4], [-0.1, 0.2]])
QUICK_LIMITS = {"joints": ["q_s", "q_e"], "velocity": [1.0, 1.0], "acceleration": [4.0, 4.0], "jerk": [40.0, 40.0]}


def _through(plant, rows) -> Trajectory:
    """The path through ``rows`` (or a CSV of them) within the plant's limits (QUICK's here)."""
    if plant != QUICK:
        return from_waypoints(plant, rows, "through")
    if isinstance(rows, str):
        rows = read_csv(rows, QUICK_LIMITS["joints"])
    return Trajectory.through(rows, QUICK_LIMITS)




def _evaluator_ns(work: Path, lib, traj, quick) -> float:
    """ns per call of the library's C evaluator (the exported one) for the Panda's 7 joints."""
    fn = f"{lib.meta['plant']}_exact_adaptive_reference"
    tab = traj.table()
    (work / "table.txt").write_text("".join(f"{float(v)!r}\n" for v in tab))
    src = work / "bench_ref.c"
    src.write_text(render("bench_reference.c", fn=fn, size=tab.size, nref=5 * len(lib.meta["links"])))
    exe = work / "bench_ref"
    subprocess.run(["gcc", "-O2", "-o", str(exe), str(src), str(lib.dir / lib.meta["library"]),
                    f"-Wl,-rpath,{lib.dir}", "-lm"], check=True, capture_output=True)
    N = 100_000 if quick else 2_000_000
    runs = [float(subprocess.run([str(exe), str(work / "table.txt"), str(N)], check=True,
                                 capture_output=True, text=True).stdout.split()[0]) for _ in range(5)]
    return float(np.median(runs))


def bench_references(work, quick=False) -> dict:
    """The figures of the module's doc (quick: the flexible TR-robot instead of the Panda, so
    the tests build no Panda library for it)."""
    work = Path(work)
    T, h = (2.0, 1e-3) if quick else (10.0, 1e-3)
    plant, pick = (QUICK, QUICK_PICK) if quick else (PANDA, PICK)
    traj = _through(plant, pick)
    table_lib, _ = get_library(plant, reference="table")
    get_library(plant)
    out = {"segments": int(traj.knots.size - 1), "duration_s": traj.duration,
           "evaluator_ns": _evaluator_ns(work, table_lib, traj, quick), "T": T, "h": h}
    csv = work / "pick.csv"
    csv.write_text(",".join(table_lib.meta["links"]) + "\n"
                   + "".join(",".join(repr(float(v)) for v in row) + "\n" for row in pick[::-1]))
    t0 = time.perf_counter()                 # a new waypoint file to the first run's start
    fresh = _through(plant, str(csv))
    s = prepare(plant, "exact", True, reference=fresh)
    out["waypoints_to_prepared_s"] = time.perf_counter() - t0
    simulate(plant, "exact", True, T=round(fresh.duration + 0.5, 3), h=h, reference=fresh)
    out["waypoints_to_first_run_done_s"] = time.perf_counter() - t0
    out["first_run_T"] = round(fresh.duration + 0.5, 3)
    del s
    loops = {"expression": [], "table": []}

    def timed(name, **kw):
        def f():
            t0 = time.perf_counter()
            r = simulate(plant, "exact", True, T=T, h=h, **kw)
            loops[name].append(r.wall_time)                 # the compiled loop alone
            return time.perf_counter() - t0
        return f
    med = _interleaved({"expression": timed("expression"), "table": timed("table", reference=traj)},
                       2 if quick else 7)
    loop = {k: float(np.median(v[1:])) for k, v in loops.items()}       # after the warm-up
    out.update({"expression_run_s": med["expression"], "table_run_s": med["table"],
                "expression_loop_s": loop["expression"], "table_loop_s": loop["table"],
                "table_over_expression": med["table"] / med["expression"],
                "loop_table_over_expression": loop["table"] / loop["expression"],
                "meets": loop["table"] <= 1.05 * loop["expression"] and out["evaluator_ns"] <= 100.0
                and out["waypoints_to_prepared_s"] < 1.0})
    return out


if __name__ == "__main__":
    import tempfile
    with tempfile.TemporaryDirectory() as w:
        print(json.dumps(bench_references(w, "--quick" in sys.argv), indent=1))
