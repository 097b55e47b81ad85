"""A run on video: a URDF arm rendered offscreen by MuJoCo (its collision meshes, the
desired and the actual hand paths as traces, a time stamp), a planar plant as a 2D
matplotlib animation of its bodies; written to MP4 or GIF with imageio.

The frames show the run's own states (kinematics only: nothing is simulated again). The
file is written through `codegen.files.atomic_path` (a fresh temporary file in its folder,
renamed when complete), so an interrupted render leaves nothing half-written.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from codegen.files import atomic_path
from codegen.limits import MAX_FPS, MAX_FRAMES, MAX_VIDEO_SIDE
from codegen.plant.config import ConfigError

FORMATS = (".mp4", ".gif")
DESIRED_RGBA = (0.1, 0.7, 0.2, 1.0)        # desired hand path: green
ACTUAL_RGBA = (0.85, 0.15, 0.1, 1.0)       # actual hand path: red
TRACE_POINTS = 120                         # at most this many segments per trace


def check_output(out, made=None) -> Path:
    """The video's path, checked before any rendering: a known format, an existing folder (or
    ``made``, a folder the caller creates first), and the encoder the format needs."""
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise ConfigError(f"video {str(out)!r}: the file name must end in {' or '.join(FORMATS)}")
    if not out.parent.is_dir() and not (made is not None and out.parent.resolve() == Path(made).resolve()):
        raise ConfigError(f"video {str(out)!r}: no folder {str(out.parent)!r} (create it first)")
    if out.suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ConfigError("an MP4 video needs the imageio-ffmpeg package (pip install imageio-ffmpeg), "
                              "or ask for a .gif") from None
    return out


def frame_times(run, fps: float, speed: float) -> np.ndarray:
    """Indices of the run's samples shown at ``fps`` frames per second of video, ``speed``
    seconds of the run per second of video."""
    try:
        fps, speed = float(fps), float(speed)
    except (TypeError, ValueError):
        raise ConfigError(f"video: fps and speed must be numbers, got fps={fps!r}, speed={speed!r}") from None
    if not (math.isfinite(fps) and 0 < fps <= MAX_FPS) or not (math.isfinite(speed) and speed > 0):
        raise ConfigError(f"video: fps and speed must be positive (fps a number in (0, {MAX_FPS:g}]), "
                          f"got fps={fps!r}, speed={speed!r}")
    if len(run.t) < 2:
        raise ConfigError("video: the run has fewer than two samples")
    n = math.floor(run.t[-1] * fps / speed) + 1
    if n > MAX_FRAMES:
        raise ConfigError(f"video: {n} frames ({run.t[-1]:g} s of run at {fps:g} fps and speed {speed:g}), "
                          f"more than {MAX_FRAMES}; lower fps or raise speed")
    t = np.arange(0.0, run.t[-1] + 1e-12, speed / fps)
    return np.minimum(np.round(t / run.h).astype(int), len(run.t) - 1)


def animate(run, out, fps: float = 25.0, speed: float = 1.0, size=(640, 480), progress: bool = True) -> Path:
    """Render ``run`` (a `runtime.Run`, or the path of a saved one) to ``out`` (.mp4 or
    .gif) at ``fps`` frames per second, ``speed`` run seconds per video second, ``size``
    (width, height) [px]; shows a progress bar. Returns the file."""
    import imageio.v2 as imageio
    from tqdm import tqdm
    from ..results.reader import load_run
    if isinstance(run, (str, os.PathLike)):
        run = load_run(run)
    out = check_output(out)
    idx = frame_times(run, fps, speed)
    cfg = plant_config(run)
    w, h = video_size(size)
    kw = {"fps": fps, "macro_block_size": 1} if out.suffix.lower() == ".mp4" else {"duration": 1000.0 / fps, "loop": 0}
    with atomic_path(out) as tmp:             # the folder checked writable before any frame
        frames = (_ArmFrames if cfg.is_urdf else _PlanarFrames)(run, cfg, idx, w, h)
        try:
            with imageio.get_writer(tmp, **kw) as writer:
                for k in tqdm(range(len(idx)), desc=f"rendering {out.name}", unit="frame", disable=not progress):
                    writer.append_data(frames.frame(k))
        finally:
            frames.close()
    return out


def no_gl(why: str) -> str:
    """The one line a video gives where MuJoCo finds no offscreen OpenGL (``why``: its error)."""
    return (f"video: no offscreen OpenGL for MuJoCo (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}: "
            f"{why}); install EGL (apt-get install libegl1 libgl1-mesa-dri) or OSMesa (libosmesa6, "
            "and MUJOCO_GL=osmesa)")


def video_size(size) -> tuple[int, int]:
    """(width, height) [px]: even whole numbers from 16 to MAX_VIDEO_SIDE."""
    try:
        w, h = size
        ok = all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in (w, h))
    except (TypeError, ValueError):
        ok = False
    if not ok or not all(16 <= v <= MAX_VIDEO_SIDE and v % 2 == 0 for v in (w, h)):
        raise ConfigError(f"video size: width and height must be even numbers of pixels (whole, from 16 to "
                          f"{MAX_VIDEO_SIDE}), got {size!r}")
    return int(w), int(h)


def plant_config(run):
    """The plant file of a run (as the run recorded it)."""
    from codegen.plant import config as cfgmod
    where = run.plant_file or run.plant
    try:
        return cfgmod.load(where)
    except ConfigError as e:
        raise ConfigError(f"video: the run's plant {where!r} cannot be loaded ({e})") from None


def _stamp(img: np.ndarray, text: str) -> np.ndarray:
    """``img`` with ``text`` written in its top-left corner."""
    from PIL import Image, ImageDraw
    im = Image.fromarray(img)
    d = ImageDraw.Draw(im)
    d.rectangle([4, 4, 12 + 7 * len(text), 22], fill=(255, 255, 255))
    d.text((8, 7), text, fill=(0, 0, 0))
    return np.asarray(im)


class _ArmFrames:
    """Frames of a URDF arm: MuJoCo's model of it with its collision meshes, posed at each
    sample, with the hand's desired (green) and actual (red) paths."""

    def __init__(self, run, cfg, idx, w, h):
        from ..simulation.mujoco_plant import MujocoPlant
        from ..simulation.engine_options import parse_options
        self.run, self.idx = run, idx
        self.plant = MujocoPlant(cfg, run.meta, run.plant_params, parse_options({}, run.meta["links"]), run.h,
                                 geometry=True)
        mj, model = self.plant.mj, self.plant.model
        model.vis.global_.offwidth, model.vis.global_.offheight = max(w, 640), max(h, 480)
        self.hand = model.body(cfg.model.get("payload") or _last_body(self.plant, run.meta["links"][-1])).id
        nq = len(run.meta["coordinates"])
        self.q = run.signature.x.get(run.x, "q")[:, :nq]
        links = [run.meta["coordinates"].index(c) for c in run.meta["links"]]
        qd = self.q.copy()
        qd[:, links] = run.q_d
        self.actual = self._hand_path(self.q)
        self.desired = self._hand_path(qd)
        self.camera = self._camera(mj)
        try:
            self.renderer = mj.Renderer(model, h, w, max_geom=10000)
        except Exception as e:             # no GL: one line naming what to install
            raise ConfigError(no_gl(str(e).splitlines()[0])) from None

    def _hand_path(self, Q):
        """The hand's position [m] at every sample of the run (MuJoCo's forward kinematics)."""
        mj, p = self.plant.mj, self.plant
        out = np.empty((len(Q), 3))
        for n, q in enumerate(Q):
            p.data.qpos[p.q_index] = q
            mj.mj_kinematics(p.model, p.data)
            out[n] = p.data.xpos[self.hand]
        return out

    def _camera(self, mj):
        cam = mj.MjvCamera()
        lo, hi = np.minimum(self.actual.min(0), 0.0), np.maximum(self.actual.max(0), 0.0)
        cam.lookat[:] = 0.5 * (lo + hi)
        cam.lookat[2] = max(cam.lookat[2], 0.3)
        cam.distance = 1.0 + 1.2 * float(np.linalg.norm(hi - lo))
        cam.azimuth, cam.elevation = 135.0, -20.0
        return cam

    def _trace(self, scene, path, rgba, upto, width):
        mj = self.plant.mj
        step = max(1, upto // TRACE_POINTS)
        pts = path[:upto + 1:step]
        for a, b in zip(pts[:-1], pts[1:]):
            if scene.ngeom >= scene.maxgeom:
                return
            g = scene.geoms[scene.ngeom]
            mj.mjv_initGeom(g, mj.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                            np.array(rgba, np.float32))
            mj.mjv_connector(g, mj.mjtGeom.mjGEOM_LINE, width, a, b)
            scene.ngeom += 1

    def frame(self, k: int) -> np.ndarray:
        n = int(self.idx[k])
        p = self.plant
        p.data.qpos[p.q_index] = self.q[n]
        p.mj.mj_kinematics(p.model, p.data)
        self.renderer.update_scene(p.data, self.camera)
        self._trace(self.renderer.scene, self.desired, DESIRED_RGBA, len(self.desired) - 1, 6.0)  # under
        self._trace(self.renderer.scene, self.actual, ACTUAL_RGBA, n, 2.5)
        return _stamp(self.renderer.render(), f"t = {self.run.t[n]:6.2f} s   desired: green, actual: red")

    def close(self):
        r = getattr(self, "renderer", None)
        if r is not None:
            r.close()


def _last_body(plant, joint: str) -> str:
    """The body a joint moves (the hand, for the last link joint)."""
    m = plant.model
    return m.body(m.jnt_bodyid[m.joint(joint).id]).name


class _PlanarFrames:
    """Frames of a planar plant: its bodies (the points the plant file gives positions of) as
    dots joined from the origin, the last body's desired and actual paths."""

    def __init__(self, run, cfg, idx, w, h):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        self.run, self.idx = run, idx
        pos = body_positions(run, cfg)                     # name -> (N+1, 2) [m]
        if not pos:
            raise ConfigError(f"video: plant {cfg.name} has no bodies with positions to draw")
        # joined from the origin outwards: the farthest body (the tip) last
        self.pos = dict(sorted(pos.items(), key=lambda kv: float(np.linalg.norm(kv[1], axis=1).mean())))
        qd = run.signature.x.get(run.x, "q").copy()
        links = [run.meta["coordinates"].index(c) for c in run.meta["links"]]
        qd[:, links] = run.q_d
        tip = list(self.pos)[-1]
        self.desired = body_positions(run, cfg, qd)[tip]
        allp = np.vstack([*self.pos.values(), self.desired, np.zeros((1, 2))])
        lo, hi = allp.min(0), allp.max(0)
        pad = 0.1 * max(float((hi - lo).max()), 0.1)
        self.fig, self.ax = plt.subplots(figsize=(w / 100, h / 100), dpi=100, constrained_layout=True)
        ax = self.ax
        ax.set(xlim=(lo[0] - pad, hi[0] + pad), ylim=(lo[1] - pad, hi[1] + pad), aspect="equal",
               xlabel="x [m]", ylabel="y [m]")
        ax.grid(True, alpha=0.3)
        ax.plot(*self.desired.T, color="C2", lw=1, label=f"{tip}: desired path")
        (self.trace,) = ax.plot([], [], color="C3", lw=1, label=f"{tip}: actual path")
        (self.chain,) = ax.plot([], [], "-o", color="0.3", ms=7, lw=2, label="bodies")
        ax.legend(loc="upper right", fontsize=8)
        self.title = ax.set_title("")
        self.plt = plt

    def frame(self, k: int) -> np.ndarray:
        n = int(self.idx[k])
        pts = np.vstack([np.zeros((1, 2))] + [p[n:n + 1] for p in self.pos.values()])
        self.chain.set_data(pts[:, 0], pts[:, 1])
        tip = list(self.pos.values())[-1]
        self.trace.set_data(tip[:n + 1, 0], tip[:n + 1, 1])
        self.title.set_text(f"{self.run.plant}, {self.run.algorithm} ({self.run.mode}): t = {self.run.t[n]:.2f} s")
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()

    def close(self):
        self.plt.close(self.fig)


def body_positions(run, cfg, Q=None) -> dict:
    """Each body of a planar plant file that has a position: name -> (samples, 2) [m], at the
    run's coordinates (or ``Q``, (samples, coordinates)), with the run's true plant parameters.
    The positions are the plant file's expressions, parsed by the project's own grammar."""
    import sympy as sp
    from codegen.energy.expr import parse_expression
    coords = run.meta["coordinates"]
    Q = run.signature.x.get(run.x, "q")[:, :len(coords)] if Q is None else Q
    values = {**cfg.parameters, **run.plant_params}
    syms = {c: sp.Symbol(c, real=True) for c in coords}
    syms.update({p: sp.Symbol(p, real=True) for p in cfg.model.get("parameters", [])})
    out = {}
    for i, b in enumerate(cfg.model.get("bodies", [])):
        if "position" not in b:
            continue
        xy = [parse_expression(e, syms, f"{cfg.where} body {b.get('name', i)} position")
              for e in list(b["position"]) + ["0"] * (2 - len(b["position"]))][:2]
        xy = [e.subs({syms[p]: float(values[p]) for p in syms if p in values}) for e in xy]
        f = sp.lambdify([syms[c] for c in coords], xy, "numpy")
        cols = f(*Q.T)
        out[b.get("name", f"body {i}")] = np.column_stack([np.broadcast_to(np.asarray(c, float), (len(Q),))
                                                          for c in cols])
    return out
