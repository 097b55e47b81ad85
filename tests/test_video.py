"""Runs on video (issue 26): a rendered video has the requested frames, they are not blank,
and the arm moves between the first and the last; bad requests get one line before anything
is rendered, and nothing half-written is left."""
import os
import subprocess
import sys
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest

import runtime
from codegen.plant.config import ConfigError
from runtime.media.video import animate, body_positions, frame_times, plant_config

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def planar_run():
    return runtime.simulate("flexible_tr", "exact", True, T=2.0, h=1e-3)


def _moved(frames):
    """Pixels that differ between the first and the last frame (fraction)."""
    a, b = frames[0].astype(int), frames[-1].astype(int)
    return float((np.abs(a - b).sum(axis=2) > 30).mean())


def _mp4_frames(path):
    import imageio_ffmpeg
    gen = imageio_ffmpeg.read_frames(str(path))
    w, h = next(gen)["size"]
    return [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen]


def _not_blank(frames):
    return all(float(f.std()) > 5.0 for f in frames)


def test_a_planar_plant_is_drawn_frame_by_frame_and_its_tip_moves(planar_run, tmp_path):
    out = animate(planar_run, tmp_path / "ftr.gif", fps=10, progress=False)
    frames = imageio.mimread(out)
    assert len(frames) == len(frame_times(planar_run, 10, 1.0)) == 21
    assert frames[0].shape == (480, 640, 3) and _not_blank(frames)
    tip = body_positions(planar_run, plant_config(planar_run))["payload"]
    assert np.linalg.norm(tip[-1] - tip[0]) > 0.05            # the payload moved [m] ...
    assert _moved(frames) > 1e-3                              # ... and so did the picture
    assert [p.name for p in tmp_path.iterdir()] == ["ftr.gif"]   # no temporary file left


def test_the_bodies_drawn_are_the_plant_files_positions(planar_run):
    """flexible_tr: the slider at (0, q_s), the payload at (l sin q_e, q_s + l cos q_e)."""
    pos = body_positions(planar_run, plant_config(planar_run))
    q = planar_run.signature.x.get(planar_run.x, "q")
    c = planar_run.meta["coordinates"]
    qs, qe, l = q[:, c.index("q_s")], q[:, c.index("q_e")], planar_run.plant_params["l"]
    assert np.allclose(pos["payload"], np.column_stack([l * np.sin(qe), qs + l * np.cos(qe)]), atol=1e-12)


@pytest.mark.parametrize("out, match", [("nofolder/x.gif", "no folder"), ("x.avi", "must end in .mp4 or .gif")])
def test_bad_video_paths_get_one_line_before_rendering(planar_run, tmp_path, out, match):
    with pytest.raises(ConfigError, match=match):
        animate(planar_run, tmp_path / out, progress=False)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kw, match", [({"fps": 0}, "fps and speed must be positive"),
                                       ({"speed": -1.0}, "fps and speed must be positive"),
                                       ({"size": (641, 480)}, "even numbers")])
def test_bad_video_settings_get_one_line(planar_run, tmp_path, kw, match):
    with pytest.raises(ConfigError, match=match):
        animate(planar_run, tmp_path / "x.gif", progress=False, **kw)
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def panda_run(tmp_path_factory):
    r = runtime.simulate("panda_elastic", "exact", True, T=2.0, h=1e-3, mode="deployed", engine="mujoco")
    path = tmp_path_factory.mktemp("panda") / "panda.npz"
    r.save(path)
    return path


@pytest.mark.slow                   # builds the elastic Panda's library, renders with MuJoCo
def test_the_arm_is_rendered_by_mujoco_from_a_saved_run_and_its_hand_moves(panda_run, tmp_path):
    out = tmp_path / "panda.mp4"
    p = subprocess.run([sys.executable, "-m", "actcrc", "animate", str(panda_run), "--out", str(out), "--fps", "10"],
                       cwd=ROOT, capture_output=True, text=True, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    assert p.returncode == 0, p.stderr
    frames = _mp4_frames(out)
    assert len(frames) == 21 and frames[0].shape == (480, 640, 3) and _not_blank(frames)
    assert _moved(frames) > 1e-3
    # the arm, not only the background: the frames are not a single colour where the arm stands
    assert len(np.unique(frames[10].reshape(-1, 3) // 16, axis=0)) > 20


@pytest.mark.slow
@pytest.mark.skipif(bool(__import__("ctypes.util").util.find_library("OSMesa")),
                    reason="OSMesa is installed here: no missing back end to show")
def test_without_an_offscreen_gl_the_render_ends_in_one_line(panda_run, tmp_path):
    out = tmp_path / "x.gif"
    p = subprocess.run([sys.executable, "-m", "actcrc", "animate", str(panda_run), "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True,
                       env={**os.environ, "MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa",
                            "OPENBLAS_NUM_THREADS": "1"})
    assert p.returncode == 2 and p.stderr.strip().startswith("error: video: no offscreen OpenGL"), p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and list(tmp_path.iterdir()) == []
