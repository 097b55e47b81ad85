"""The plant as MuJoCo (issue 26): a 10 s elastic Panda run at 1 kHz on the engine with ten
RK4 substeps (the default), with one, and with ten of MuJoCo's implicitfast; the same run on
the model; the time split between the engine, the controller and the loop, each run's
largest link difference from the model's; offscreen rendering at 640x480.

``python -m bench.engine`` runs this section alone (prints its figures as JSON)."""
from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from runtime import initial_state, prepare, simulate
from runtime.simulation.engine import engine_plant
from runtime.simulation.engine_options import parse_options

from .common import _interleaved

PANDA = "panda_elastic"
QUICK = "flexible_tr"              # quick mode (the tests): the planar plant's own MJCF


CASES = {"rk4, the rule's substeps": {}, "rk4, 10 substeps": {"substeps": 10}, "rk4, 1 substep": {"substeps": 1},
         "implicitfast, 10 substeps": {"integrator": "implicitfast", "substeps": 10}}


def _engine_alone(s, options, N, h) -> float:
    """[s] N samples of the engine alone (its steps through the Python binding, the input
    zero), as the loop's callback takes them."""
    plant = engine_plant(s, parse_options(options, s.lib.meta["links"]), h, initial_state(s))
    u = np.zeros(len(s.lib.meta["inputs"]))
    t0 = time.perf_counter()
    for _ in range(N):
        plant.step(u)
        plant.data.qpos[plant.q_index], plant.data.qvel[plant.v_index]    # the loop's reads
    return time.perf_counter() - t0


def _render_fps(run, frames) -> dict:
    """Frames per second at 640x480: rendering alone, and into an MP4 file (encoding too)."""
    from runtime.media.video import _ArmFrames, _PlanarFrames, animate, frame_times, plant_config
    cfg = plant_config(run)
    idx = frame_times(run, frames / run.T, 1.0)
    f = (_ArmFrames if cfg.is_urdf else _PlanarFrames)(run, cfg, idx, 640, 480)
    try:
        f.frame(0)
        t0 = time.perf_counter()
        for k in range(len(idx)):
            f.frame(k)
        render = len(idx) / (time.perf_counter() - t0)
    finally:
        f.close()
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        animate(run, Path(d) / "run.mp4", fps=frames / run.T, progress=False)
        whole = len(idx) / (time.perf_counter() - t0)
    return {"render_fps": render, "mp4_fps": whole, "frames": int(len(idx))}


def bench_engine(work=None, quick=False) -> dict:
    """The figures of the module's doc (quick: the flexible TR-robot on its MJCF, 1 s)."""
    plant, T, h = (QUICK, 1.0, 1e-3) if quick else (PANDA, 10.0, 1e-3)
    N = int(round(T / h))
    s = prepare(plant, "exact", True)
    links = [s.lib.meta["coordinates"].index(c) for c in s.lib.meta["links"]]
    last = {}

    def timed(name, **kw):
        def f():
            r = simulate(plant, "exact", True, T=T, h=h, mode="deployed", **kw)
            last[name] = r.x[:, links]
            return r.wall_time                              # the loop alone (no preparation)
        return f
    med = _interleaved({**{name: timed(name, engine="mujoco", engine_options=o) for name, o in CASES.items()},
                        "model": timed("model")}, 1 if quick else 3)
    out = {"plant": plant, "T": T, "h": h, "model_run_s": med["model"], "cases": {}}
    for name, o in CASES.items():
        alone = float(np.median([_engine_alone(s, o, N, h) for _ in range(1 if quick else 3)]))
        total = med[name]
        out["cases"][name] = {"run_s": total, "realtime": T / total, "engine_s": alone,
                              "controller_and_loop_s": total - alone, "engine_share": alone / total,
                              "max_link_difference": float(np.abs(last[name] - last["model"]).max())}
    out["meets"] = out["cases"]["rk4, 10 substeps"]["realtime"] >= 10.0
    run = simulate(plant, "exact", True, T=min(T, 4.0), h=h, mode="deployed")
    out["render"] = _render_fps(run, 20 if quick else 80)
    return out


if __name__ == "__main__":
    print(json.dumps(bench_engine(quick="--quick" in sys.argv), indent=1))
