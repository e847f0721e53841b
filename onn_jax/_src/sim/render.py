"""Frames of a rollout (Fig. 13): offscreen rendering with ``mujoco.Renderer``.

MuJoCo's GL backend is chosen by ``MUJOCO_GL`` when mujoco is first imported;
:mod:`onn_jax.sim` sets it to ``egl`` (Mesa on CPU machines, the NVIDIA driver on GPU
machines). ``MUJOCO_GL=osmesa`` needs the system package libosmesa6.
"""

from __future__ import annotations

import mujoco
import numpy as np

from onn_jax._src.atomic import replacing


class RenderUnavailable(RuntimeError):
    """No OpenGL backend could make a context (set MUJOCO_GL=egl or osmesa)."""


def render_frames(
    model: mujoco.MjModel,
    qpos: np.ndarray,
    *,
    every: int = 1,
    width: int = 480,
    height: int = 360,
    camera: str | None = None,
) -> np.ndarray:
    """RGB frames ``(F, height, width, 3)`` uint8 of ``qpos (T, nq)``, every
    ``every``-th step, from ``camera``: by default the model's camera named "side"
    (the biped's and the suite walker's follow the robot), else its first camera,
    else MuJoCo's free camera."""
    if camera is None:
        names = [model.camera(i).name for i in range(model.ncam)]
        camera = "side" if "side" in names else (names[0] if names else -1)
    qpos = np.asarray(qpos, np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise ValueError(f"qpos must have shape (T, {model.nq}), got {qpos.shape}")
    data = mujoco.MjData(model)
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as err:  # the GL backends raise several types
        raise RenderUnavailable(f"cannot render ({err}); try MUJOCO_GL=egl") from err
    frames = []
    try:
        for q in qpos[::every]:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            frames.append(renderer.render().copy())
    finally:
        renderer.close()
    return np.stack(frames)


def save_png(path: str, frame: np.ndarray) -> None:
    """One ``(H, W, 3)`` uint8 frame as a PNG at ``path``."""
    from PIL import Image

    with replacing(path) as tmp:
        Image.fromarray(frame).save(tmp)


def save_gif(path: str, frames: np.ndarray, fps: float = 25.0) -> None:
    """Frames ``(F, H, W, 3)`` uint8 as a looping GIF at ``fps`` frames a second."""
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    with replacing(path) as tmp:
        images[0].save(
            tmp, save_all=True, append_images=images[1:], duration=1000 / fps, loop=0
        )


def save_strip(
    path: str, frames: np.ndarray, num: int = 6, times: np.ndarray | None = None
) -> None:
    """``num`` frames side by side in one PNG (the layout of Fig. 13), each stamped
    with its time ``times[k]`` (s) when given. The side camera follows the biped and
    looks down at the chequered floor, so the ground moves from frame to frame."""
    from PIL import Image, ImageDraw

    pick = np.linspace(0, len(frames) - 1, num).round().astype(int)
    tiles = []
    for k in pick:
        tile = Image.fromarray(frames[k])
        if times is not None:
            ImageDraw.Draw(tile).text(
                (8, 8), f"t = {times[k]:.2f} s", fill=(255, 255, 255)
            )
        tiles.append(np.asarray(tile))
    save_png(path, np.concatenate(tiles, axis=1))
