"""Where the viewer and the video look: a three-quarter view of each arm's workspace."""

from __future__ import annotations

import math

import mujoco

from controller import Robot


def workspace_camera(robot: Robot, cam: mujoco.MjvCamera | None = None) -> mujoco.MjvCamera:
    """Aim ``cam`` (a new one if None) at the arm's home TCP from behind and above.

    Scaled by the TCP's distance from the base, turned toward the side it reaches to: on
    the Panda (TCP at 0.31 m, 0.49 m up) it looks at (0.35, 0, 0.45) from 2 m.
    """
    cam = cam or mujoco.MjvCamera()
    data = mujoco.MjData(robot.model)
    data.qpos[:] = robot.q_home
    mujoco.mj_kinematics(robot.model, data)
    x, y, z = data.site_xpos[robot.tcp_site_id]
    reach = math.sqrt(x * x + y * y + z * z)
    cam.lookat[:] = [1.14 * x, 1.14 * y, 0.92 * z]
    cam.distance = 3.4 * reach
    cam.azimuth = 145.0 + math.degrees(math.atan2(y, x))
    cam.elevation = -20.0
    return cam
