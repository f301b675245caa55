"""Offscreen video of a session, rendered from its log with the HUD burned in."""

from __future__ import annotations

import pathlib

import imageio.v2 as imageio
import mujoco
import numpy as np
from mink import SE3, SO3
from PIL import Image, ImageDraw
from tqdm import tqdm

from controller import Robot
from controller.exceptions import TeleopIKError
from controller.kinematics import tcp_jacobian

from .camera import workspace_camera
from .hud import draw_markers

WIDTH, HEIGHT = 640, 480


class RecordingError(TeleopIKError):
    """The video could not be rendered or written."""


def _hud_text(arrays: dict[str, np.ndarray], i: int) -> str:
    return (
        f"t {arrays['t'][i]:5.2f} s   {arrays['controller'][i].upper()}\n"
        f"cond(J) {arrays['cond'][i]:,.0f}   sigma_min {arrays['sigma_min'][i]:.4f}\n"
        f"limit margin {arrays['limit_margin'][i]:.3f} rad   |qdot|/vmax {arrays['vel_ratio'][i]:.2f}\n"
        f"status: {arrays['status'][i]}"
    )


def record_video(
    robot: Robot,
    arrays: dict[str, np.ndarray],
    rate: float,
    path: str | pathlib.Path,
    fps: float = 30.0,
    progress: bool = True,
) -> pathlib.Path:
    """Render every ``rate/fps``-th logged tick to an MP4 at ``path``."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stride = max(1, round(rate / fps))
    frames = range(0, len(arrays["t"]), stride)
    model = robot.model
    data = mujoco.MjData(model)
    try:
        renderer = mujoco.Renderer(model, HEIGHT, WIDTH)
    except Exception as exc:
        raise RecordingError(
            f"cannot render offscreen ({exc}); set MUJOCO_GL=egl (or osmesa) on a headless machine"
        ) from None
    cam = workspace_camera(robot)
    writer = imageio.get_writer(
        path, fps=rate / stride, codec="libx264", quality=7, macro_block_size=16
    )
    try:
        for i in tqdm(frames, desc=f"recording {path.name}", unit="frame", disable=not progress):
            data.qpos[:] = arrays["q_plant"][i]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=cam)
            target = SE3.from_rotation_and_translation(
                SO3(wxyz=arrays["target_quat"][i]), arrays["target_pos"][i]
            )
            jac = tcp_jacobian(model, data, robot.tcp_site_id, robot.dof_idx)
            draw_markers(
                renderer.scene,
                target,
                data.site_xpos[robot.tcp_site_id],
                jac[:3],
                float(arrays["cond"][i]),
            )
            image = Image.fromarray(renderer.render())
            draw = ImageDraw.Draw(image)
            draw.rectangle([0, 0, 330, 68], fill=(0, 0, 0))
            draw.multiline_text((6, 4), _hud_text(arrays, i), fill=(255, 255, 255))
            writer.append_data(np.asarray(image))
    finally:
        writer.close()
        renderer.close()
    return path
