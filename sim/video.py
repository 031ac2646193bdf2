"""Camera frames of a run, rendered offscreen by dm_control, added to its Rerun recording.

``render_frames(plan, scene, ...)`` replays the plan through :func:`sim.dm_env.make_env`
(the same trajectory as :func:`sim.simulator.simulate`, bit for bit) and renders every n-th
control step from a camera; ``log_video(rec_or_path, t, frames)`` sends the frames to a Rerun
recording on the ``time`` timeline, one bulk ``send_columns`` call, as JPEG
``rr.EncodedImage`` (or raw ``rr.Image``). ``add_video(plan, rrd_path, ...)`` does both for
the CLI's ``--video``.

Headless rendering needs an OpenGL offscreen backend: with no display, importing
:mod:`sim.dm_env` sets ``MUJOCO_GL=egl`` unless ``MUJOCO_GL`` is already set (``osmesa``
works too with Debian's ``libosmesa6``). :func:`renderer_status` tells whether rendering
works here, and why not; failures raise :class:`RenderingError` naming the backend.

Default camera: the scene's first ``<camera>`` if it has one (the belt's ``overview``), else
a free camera looking down the −z axis at the model's centre, i.e. onto the x–y plane the
thesis rigs move in (the arms' vertical plane, the gantries' table).
"""

from __future__ import annotations

import copy
import importlib.util
import io
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr

from sim import dm_env as _dm_env  # chooses the GL backend before dm_control is imported
from sim.dm_env import dm_mujoco

from models.errors import ParameterError, TwinrigError  # noqa: E402
from models.validate import positive  # noqa: E402
from planners.plan import Plan  # noqa: E402
from sim.recording import RecordingError, time_column  # noqa: E402
from sim.scene import Scene, SceneError, load_scene, scene_from_model  # noqa: E402

#: Entity the frames are logged at.
VIDEO_ENTITY = "camera"

#: Default frame rate of a rendered run, frames per simulated second.
DEFAULT_FPS = 25.0

#: Free-camera pose used for scenes without a camera: azimuth, elevation (deg), distance as a
#: multiple of the model's extent.
FREE_VIEW = (90.0, -90.0, 1.2)

_STATUS: dict[str, str | None] = {}


class RenderingError(TwinrigError):
    """Offscreen rendering is not available or failed."""


def gl_backend() -> str:
    """The OpenGL backend dm_control uses (``egl``, ``osmesa``, ``glfw``)."""
    from dm_control import _render

    return str(_render.BACKEND or os.environ.get("MUJOCO_GL", "none"))


def renderer_status() -> str | None:
    """None if offscreen rendering works here, else why not (one line). Cached per process."""
    if "status" not in _STATUS and _dm_env.GL_IMPORT_ERROR is not None:
        _STATUS["status"] = _dm_env.GL_IMPORT_ERROR
    if "status" not in _STATUS:
        try:
            m = mujoco.MjModel.from_xml_string(
                "<mujoco><worldbody><light pos='0 0 1'/><geom type='sphere' size='0.1'/>"
                "</worldbody></mujoco>")
            p = dm_mujoco.Physics.from_model(dm_mujoco.wrapper.MjModel(m))
            img = p.render(height=16, width=16, camera_id=-1)
            p.free()
            _STATUS["status"] = None if img.shape == (16, 16, 3) else f"bad image {img.shape}"
        except Exception as e:  # every backend fails differently (ImportError, RuntimeError, ...)
            _STATUS["status"] = f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
    return _STATUS["status"]


def _need_renderer() -> None:
    why = renderer_status()
    if why is not None:
        raise RenderingError(
            f"no offscreen OpenGL renderer (MUJOCO_GL={os.environ.get('MUJOCO_GL', 'unset')}, "
            f"dm_control backend {gl_backend()}): {why}. Headless, use MUJOCO_GL=egl (GPU or "
            "Mesa's EGL) or MUJOCO_GL=osmesa (apt-get install libosmesa6)")


def _with_offscreen(scene: Scene, width: int, height: int) -> Scene:
    """The scene with an offscreen buffer of at least width × height (a copy if enlarged)."""
    g = scene.model.vis.global_
    if g.offwidth >= width and g.offheight >= height:
        return scene
    m = copy.copy(scene.model)
    m.vis.global_.offwidth = max(int(g.offwidth), width)
    m.vis.global_.offheight = max(int(g.offheight), height)
    return scene_from_model(scene.name, m)


def _camera(physics: dm_mujoco.Physics, camera: str | int | None, width: int,
            height: int) -> dm_mujoco.Camera:
    m = physics.model
    if camera is None:
        if m.ncam > 0:
            return dm_mujoco.Camera(physics, height, width, camera_id=0)
        cam = dm_mujoco.MovableCamera(physics, height, width)
        az, el, dist = FREE_VIEW
        cam.set_pose(np.array(m.stat.center), dist * float(m.stat.extent), az, el)
        return cam
    names = [m.ptr.camera(i).name for i in range(m.ncam)]
    if isinstance(camera, str):
        if camera not in names:
            raise SceneError(f"scene has no camera {camera!r}; cameras: {names} (or None for "
                             "the default view, -1 for the free camera)")
    elif not (-1 <= int(camera) < m.ncam):
        raise ParameterError(f"camera must be -1 (free) or 0..{m.ncam - 1}, got {camera}")
    return dm_mujoco.Camera(physics, height, width, camera_id=camera)


def render_frames(plan: Plan, scene: Scene | str | None = None, camera: str | int | None = None,
                  every_n: int | None = None, width: int = 320, height: int = 240, *,
                  settle: float = 0.0, fps: float = DEFAULT_FPS,
                  progress: Callable[[float], None] | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Replay ``plan`` on ``scene`` and render camera frames.

    Args:
        plan: the plan (played by the replay agent of :mod:`sim.dm_env`).
        scene: Scene, scene name, or None for the rig's scene.
        camera: camera name or index (−1: free camera); None: the default view (module doc).
        every_n: render every n-th control step (steps of ``plan.ts``); None: every
            ``round(1/(fps·ts))`` steps.
        width, height: image size, pixels (the offscreen buffer is enlarged if needed).
        settle: extra time after the plan, s, as in :func:`sim.simulator.simulate`.
        fps: frame rate used when ``every_n`` is None, frames per simulated second.
        progress: called with the fraction of the replay done (control steps played, 0..1),
            about a hundred times and at the last step (``twinrig sim --video``'s bar).
    Returns:
        ``(t, frames)``: t (F,) sample times, s (k·ts for every n-th k, the first and the last
        step included); frames (F, height, width, 3) uint8 RGB.
    Raises:
        RenderingError: no offscreen renderer (see :func:`renderer_status`).
    """
    for nm, v in (("width", width), ("height", height)):
        if not isinstance(v, (int, np.integer)) or not 1 <= v <= 8192:
            raise ParameterError(f"{nm} must be a whole number of pixels in [1, 8192], got {v!r}")
    if every_n is None:
        fps = positive("fps", fps, "frames/s")
        every_n = max(1, int(round(1.0 / (fps * plan.ts))))
    elif not isinstance(every_n, (int, np.integer)) or every_n < 1:
        raise ParameterError(f"every_n must be a whole number of control steps ≥ 1, got "
                             f"{every_n!r}")
    _need_renderer()
    if scene is None:
        scene = _dm_env.default_scene(plan)
    elif not isinstance(scene, Scene):
        scene = load_scene(scene)
    env = _dm_env.make_env(plan, _with_offscreen(scene, int(width), int(height)), settle=settle)
    last = env.task.n_steps
    times: list[float] = []
    frames: list[np.ndarray] = []
    cam: list[dm_mujoco.Camera] = []

    tick = max(1, last // 100)

    def grab(k: int, physics: dm_mujoco.Physics) -> None:
        if progress is not None and (k % tick == 0 or k == last):
            progress(k / last if last else 1.0)
        if k % every_n and k != last:
            return
        try:
            if not cam:
                cam.append(_camera(physics, camera, int(width), int(height)))
            frames.append(cam[0].render().copy())
        except (SceneError, ParameterError):
            raise
        except Exception as e:  # backend failures come as RuntimeError, FatalError, GLError
            raise RenderingError(f"rendering frame at t = {k * plan.ts:.6g} s failed with "
                                 f"backend {gl_backend()}: {e}") from None
        times.append(k * plan.ts)

    _dm_env.run_episode(env, render=grab)
    env.physics.free()
    return np.asarray(times), np.stack(frames)


def _encode_jpeg(frames: np.ndarray, quality: int) -> list[bytes]:
    from PIL import Image

    out = []
    for f in frames:
        buf = io.BytesIO()
        Image.fromarray(f).save(buf, format="JPEG", quality=quality)
        out.append(buf.getvalue())
    return out


def _send(rec: rr.RecordingStream, t: np.ndarray, frames: np.ndarray, entity: str,
          encoding: str, jpeg_quality: int) -> None:
    n, h, w, _ = frames.shape
    if encoding == "jpeg":
        rec.log(entity, rr.EncodedImage.from_fields(media_type="image/jpeg"), static=True)
        cols = rr.EncodedImage.columns(blob=_encode_jpeg(frames, jpeg_quality))
    else:
        fmt = rr.components.ImageFormat(width=w, height=h, color_model="RGB",
                                        channel_datatype="U8")
        rec.log(entity, rr.Image.from_fields(format=fmt), static=True)
        cols = rr.Image.columns(buffer=frames.reshape(n, -1))
    rr.send_columns(entity, indexes=[time_column(t)], columns=cols, recording=rec)


def log_video(rec_or_path: rr.RecordingStream | str | Path, t: np.ndarray, frames: np.ndarray,
              entity: str = VIDEO_ENTITY, *, encoding: str = "jpeg",
              jpeg_quality: int = 85) -> None:
    """Add camera frames to a Rerun recording on the ``time`` timeline.

    Args:
        rec_or_path: an open ``rr.RecordingStream``, or a ``.rrd`` file: a new file is
            created; an existing one (the run's ``run.rrd``) gets the frames added to its
            recording, keeping its application id, recording id and blueprint (the file is
            rewritten through ``rerun rrd merge``, the CLI shipped with rerun-sdk).
        t: (F,) frame times, s. frames: (F, H, W, 3) uint8 RGB.
        entity: entity path of the images.
        encoding: ``"jpeg"`` (``rr.EncodedImage``, ~20× smaller; needs Pillow) or ``"raw"``
            (``rr.Image``).
        jpeg_quality: 1..100.
    Raises:
        ParameterError: bad frames/times; RecordingError: the file cannot be written/merged.
    """
    t = np.asarray(t, dtype=float)
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ParameterError(f"frames must be (F, H, W, 3) uint8 RGB, got shape {frames.shape} "
                             f"dtype {frames.dtype}")
    if t.shape != (frames.shape[0],) or not np.all(np.isfinite(t)):
        raise ParameterError(f"t must be ({frames.shape[0]},) finite frame times, s, got shape "
                             f"{t.shape}")
    if encoding not in ("jpeg", "raw"):
        raise ParameterError(f"encoding must be 'jpeg' or 'raw', got {encoding!r}")
    if encoding == "jpeg" and importlib.util.find_spec("PIL") is None:
        encoding = "raw"  # stated: without Pillow the frames go uncompressed
    if not (isinstance(jpeg_quality, int) and 1 <= jpeg_quality <= 100):
        raise ParameterError(f"jpeg_quality must be a whole number in [1, 100], got "
                             f"{jpeg_quality!r}")
    if isinstance(rec_or_path, rr.RecordingStream):
        _send(rec_or_path, t, frames, entity, encoding, jpeg_quality)
        return
    path = Path(rec_or_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists():
        rec = rr.RecordingStream("twinrig")
        rec.save(str(path))
        _send(rec, t, frames, entity, encoding, jpeg_quality)
        rec.flush()
        rec.disconnect()
        return
    _append(path, t, frames, entity, encoding, jpeg_quality)


def _append(path: Path, t: np.ndarray, frames: np.ndarray, entity: str, encoding: str,
            jpeg_quality: int) -> None:
    """Add frames to an existing .rrd: write them under its recording id, then merge."""
    from rerun.chunk import RrdReader

    try:
        recs = RrdReader(path).recordings()
    except Exception as e:
        raise RecordingError(f"{path}: cannot read the recording to add video to ({e})") from None
    if not recs:
        raise RecordingError(f"{path}: holds no recording to add video to")
    entry = recs[0]
    part = path.with_name(path.stem + ".video-part.rrd")
    merged = path.with_name(path.stem + ".merged-part.rrd")
    try:
        rec = rr.RecordingStream(entry.application_id, recording_id=entry.recording_id)
        rec.save(str(part))
        _send(rec, t, frames, entity, encoding, jpeg_quality)
        rec.flush()
        rec.disconnect()
        with open(merged, "wb") as out:
            r = subprocess.run([sys.executable, "-m", "rerun_cli", "rrd", "merge", str(path),
                                str(part)], stdout=out, stderr=subprocess.PIPE, timeout=300)
        if r.returncode != 0:
            tail = r.stderr.decode(errors="replace").strip().splitlines()[-1:]
            raise RecordingError(f"{path}: 'rerun rrd merge' failed ({r.returncode}): {tail}")
        os.replace(merged, path)
    finally:
        for p in (part, merged):
            p.unlink(missing_ok=True)


def add_video(plan: Plan, rrd_path: str | Path, scene: Scene | str | None = None, *,
              settle: float = 0.0, camera: str | int | None = None, every_n: int | None = None,
              width: int = 320, height: int = 240, fps: float = DEFAULT_FPS,
              entity: str = VIDEO_ENTITY, encoding: str = "jpeg",
              progress: Callable[[float], None] | None = None) -> int:
    """Render the run of ``plan`` and add its frames to the recording at ``rrd_path``.

    What ``twinrig sim <rig> --video`` calls after writing ``run.rrd``; pass the same scene
    and settle time as the simulation so the frames show that run. ``progress``: the
    rendering's, as in :func:`render_frames` (the rendering is most of the work; encoding and
    merging the frames into the file follow it). Returns the frame count.
    """
    t, frames = render_frames(plan, scene, camera, every_n, width, height, settle=settle,
                              fps=fps, progress=progress)
    log_video(rrd_path, t, frames, entity, encoding=encoding)
    return int(t.size)


def read_frames(path: str | Path, entity: str = VIDEO_ENTITY) -> tuple[np.ndarray, list[bytes]]:
    """The frame times (s) and encoded/raw image blobs at ``entity`` of a ``.rrd`` file."""
    from rerun.chunk import RrdReader

    ts: list[np.ndarray] = []
    blobs: list[bytes] = []
    for ch in RrdReader(Path(path)).stream():
        if ch.entity_path.lstrip("/") != entity.strip("/") or ch.is_static:
            continue
        rb = ch.to_record_batch()
        col = next((c for c in ("EncodedImage:blob", "Image:buffer") if c in rb.schema.names),
                   None)
        if col is None or "time" not in rb.schema.names:
            continue
        ts.append(rb.column("time").cast("int64").to_numpy() * 1e-9)
        for v in rb.column(col).to_pylist():
            blobs.append(bytes(v[0]) if v else b"")
    t = np.concatenate(ts) if ts else np.empty(0)
    order = np.argsort(t, kind="stable")
    return t[order], [blobs[i] for i in order]

