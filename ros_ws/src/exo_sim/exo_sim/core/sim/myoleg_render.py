"""Offscreen pictures of a MyoLeg walk: a video (MP4 or GIF) and a strip of gait snapshots.

MuJoCo renders offscreen through the OpenGL platform named by ``MUJOCO_GL`` (``egl`` when
unset, or ``osmesa``); here Mesa's EGL (``libegl1`` / ``libegl-mesa0`` of Debian) works
without a display. Frames come from a camera that tracks the root body
from the person's left side. Videos: ``.mp4`` is H.264 (yuv420p, plays in browsers and
players) through imageio's FFMPEG plugin with the ffmpeg binary that the ``imageio-ffmpeg``
wheel ships (no system ffmpeg needed); ``.gif`` and the PNG snapshots are written with
Pillow. Without a working GL platform :func:`check_gl` raises :class:`RenderError` naming
the platform tried and what to install.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from exo_sim.core.errors import ExoSimError


class RenderError(ExoSimError):
    """Offscreen rendering is not available (no OpenGL platform) or the file type is unknown."""


def _gl_context(width: int, height: int):
    """Make an offscreen GL context current: ``MUJOCO_GL`` = egl (default) or osmesa."""
    name = os.environ.get('MUJOCO_GL', 'egl').lower()
    try:
        if name == 'osmesa':
            from mujoco.osmesa import GLContext
        else:
            name = 'egl'
            from mujoco.egl import GLContext
        ctx = GLContext(width, height)
        ctx.make_current()
    except Exception as err:  # the platform libraries raise several kinds
        raise RenderError(f'offscreen rendering with MUJOCO_GL={name} failed ({err}); install '
                          "Mesa's EGL (Debian: libegl1 libegl-mesa0) or OSMesa "
                          '(libosmesa6, MUJOCO_GL=osmesa)') from err
    return ctx


def check_gl() -> None:
    """Create and free a tiny offscreen context; raise :class:`RenderError` if none works."""
    _gl_context(16, 16).free()


class FrameRecorder:
    """Render frames of a model's data from a side camera that tracks ``body_id``.

    The GL context is made here (not through ``mujoco.Renderer``, whose platform is fixed
    when mujoco is imported), so ``MUJOCO_GL`` may be unset.

    :param width, height: pixels. :param distance_m: camera distance from the body.
    """

    def __init__(self, model, body_id: int, *, width: int = 320, height: int = 320,
                 distance_m: float = 3.0) -> None:
        import mujoco
        self._mj = mujoco
        self.width, self.height = width, height
        self._ctx = _gl_context(width, height)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        self._scene = mujoco.MjvScene(model, maxgeom=10000)
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._model = model
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.camera.trackbodyid = body_id
        self.camera.distance = distance_m
        self.camera.azimuth = 90.0   # looking at the person's left side (from +y)
        self.camera.elevation = -10.0
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.empty((height, width, 3), dtype=np.uint8)
        self.frames: list[np.ndarray] = []

    def capture(self, data) -> None:
        """Render the current state and keep the frame (H, W, 3) uint8."""
        mj = self._mj
        self._ctx.make_current()
        mj.mjv_updateScene(self._model, data, self._opt, self._pert, self.camera,
                           mj.mjtCatBit.mjCAT_ALL, self._scene)
        mj.mjr_render(self._rect, self._scene, self._con)
        mj.mjr_readPixels(self._rgb, None, self._rect, self._con)
        self.frames.append(np.flipud(self._rgb).copy())

    def close(self) -> None:
        """Free the GL context."""
        self._con.free()
        self._ctx.free()


#: video file types :func:`save_animation` writes
VIDEO_SUFFIXES = ('.mp4', '.gif')


def check_video_path(path: str | os.PathLike) -> Path:
    """Return ``path`` as a Path if its type is one of :data:`VIDEO_SUFFIXES`.

    :raises RenderError: another suffix (checked before a walk is simulated).
    """
    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise RenderError(f'{path}: the walk video is written as one of '
                          f"{', '.join(VIDEO_SUFFIXES)}, got {path.suffix or 'no suffix'!r}")
    return path


def save_animation(frames: list[np.ndarray], path: str | os.PathLike, fps: float) -> Path:
    """Write frames (H, W, 3) uint8 as a video, ``fps`` frames per second of the file.

    ``.mp4``: H.264, yuv420p (frame sides rounded up to a multiple of 16 by the encoder);
    ``.gif``: Pillow, looping.

    :raises RenderError: unknown suffix, no frames, or the MP4 encoder missing.
    """
    path = check_video_path(path)
    if not frames:
        raise RenderError(f'{path}: no frames to write')
    if path.suffix.lower() == '.mp4':
        return _save_mp4(frames, path, fps)
    from PIL import Image
    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:],
                   duration=int(round(1000.0 / fps)), loop=0)
    return path


def _save_mp4(frames: list[np.ndarray], path: Path, fps: float) -> Path:
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401 (the plugin's ffmpeg binary)
    except ImportError as err:
        raise RenderError(f'{path}: writing .mp4 needs imageio and imageio-ffmpeg '
                          f'(requirements.txt; {err}); .gif needs only Pillow') from err
    imageio.mimwrite(path, frames, format='FFMPEG', fps=fps, codec='libx264',
                     pixelformat='yuv420p', macro_block_size=16)
    return path


def save_strip(frames: list[np.ndarray], path: str | os.PathLike, count: int = 8) -> Path:
    """Write ``count`` evenly spaced frames side by side as one PNG (gait snapshots)."""
    from PIL import Image
    if not frames:
        raise RenderError(f'{path}: no frames to write')
    pick = np.linspace(0, len(frames) - 1, min(count, len(frames))).round().astype(int)
    strip = np.concatenate([frames[i] for i in pick], axis=1)
    Image.fromarray(strip).save(path)
    return Path(path)


__all__ = ['FrameRecorder', 'RenderError', 'VIDEO_SUFFIXES', 'check_gl', 'check_video_path',
           'save_animation', 'save_strip']
