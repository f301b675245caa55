"""Task scenes: every arm with a gripper gets a layout it can work in."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from controller.registry import ROBOTS
from teleop.scenes import SCENES, scene_robot
from teleop.scenes.pick_cube import LAYOUTS, PickCubeParams

WITH_GRIPPER = [name for name, spec in ROBOTS.items() if spec.gripper is not None]


@pytest.mark.parametrize("robot", WITH_GRIPPER)
def test_the_arm_at_home_clears_the_table_and_the_cube_rests_on_it(robot):
    arm = scene_robot(robot, "pick_cube")
    scene = SCENES["pick_cube"].for_robot(robot)
    model, data = arm.model, mujoco.MjData(arm.model)
    data.qpos[:] = arm.q_home
    scene.reset(model, data, np.random.default_rng(0))
    table = model.geom("table").id
    cube_body = model.body("cube").id
    touching = [
        (model.geom(c.geom1).name, model.geom(c.geom2).name)
        for c in data.contact[: data.ncon]
        if table in (c.geom1, c.geom2) and cube_body not in model.geom_bodyid[[c.geom1, c.geom2]]
    ]
    assert touching == []  # (the first SO-ARM100 layout put the table into its base)
    for _ in range(200):  # the cube settles on the table, inside it
        mujoco.mj_step(model, data)
    p = scene.params
    cube, _ = scene.cube_pose(model, data)
    assert abs(cube[2] - (p.table_height + p.cube_half)) < p.rest_tolerance
    assert np.all(np.abs(cube[:2] - p.table_center) < p.table_half)


def test_layouts_are_the_robots_and_the_default_is_the_frankas():
    assert set(LAYOUTS) <= set(WITH_GRIPPER)
    assert SCENES["pick_cube"].for_robot("panda").params == PickCubeParams()
    assert SCENES["pick_cube"].for_robot("so_arm100").params == LAYOUTS["so_arm100"]
