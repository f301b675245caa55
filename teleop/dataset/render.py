"""Offscreen frames of logged MuJoCo states, one worker process per core.

Each worker builds the session's model once (the robot and its scene, as recorded),
then for each frame sets the logged full physics state, runs ``mj_forward`` and renders
every camera at ``size`` x ``size``.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..scenes import scene_robot

_worker: dict = {}


def init_worker(robot: str, scene: str, size: int, shadows: bool = False) -> None:
    """Per-process set-up: the model, a data and a renderer.

    Shadows are off unless asked: a software GL (no GPU) spends ~100 ms per frame on
    the shadow map, against ~16 ms for the whole 256 px frame without it.
    """
    model = scene_robot(robot, scene).model
    renderer = mujoco.Renderer(model, size, size)
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    option = mujoco.MjvOption()
    option.sitegroup[:] = 0  # the TCP marker is not in the scene a camera would see
    _worker.update(model=model, data=mujoco.MjData(model), renderer=renderer, option=option)


def render_states(states: np.ndarray, cameras: list[str]) -> dict[str, np.ndarray]:
    """(N, H, W, 3) uint8 frames per camera for (N, k) full physics states."""
    model, data, renderer = _worker["model"], _worker["data"], _worker["renderer"]
    option = _worker["option"]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    frames = {
        c: np.empty((len(states), renderer.height, renderer.width, 3), np.uint8) for c in cameras
    }
    for i, state in enumerate(states):
        mujoco.mj_setState(model, data, state, spec)
        mujoco.mj_forward(model, data)
        for camera in cameras:
            renderer.update_scene(data, camera=camera, scene_option=option)
            frames[camera][i] = renderer.render()
    return frames
