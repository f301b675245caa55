"""The scripted pick: its grasp orientation, and whole pick-and-place episodes per arm."""

from __future__ import annotations

import subprocess
import sys

import mujoco
import numpy as np
import pytest

from controller.registry import ROBOTS
from teleop.devices.pick_demo import grasp_rotation_error
from teleop.session_log import load_log


def rotation(axis, angle):
    R = np.empty(9)
    q = np.empty(4)
    axis = np.asarray(axis, float)
    mujoco.mju_axisAngle2Quat(q, axis / np.linalg.norm(axis), angle)
    mujoco.mju_quat2Mat(R, q)
    return R.reshape(3, 3)


def turned(R, w):
    """``exp(w) R``: the TCP after turning by the rotation vector ``w`` (world axes)."""
    angle = np.linalg.norm(w)
    return R if angle == 0 else rotation(w / angle, angle) @ R


@pytest.mark.parametrize("robot", ["panda", "so_arm100"])
@pytest.mark.parametrize("cube_yaw", [0.0, 0.4, -1.2])
def test_the_grasp_turn_points_the_gripper_down_onto_a_cube_face(robot, cube_yaw):
    gripper = ROBOTS[robot].gripper
    rng = np.random.default_rng(5)
    for _ in range(20):
        R = rotation(rng.normal(size=3), rng.uniform(0.0, 1.5))
        R_goal = turned(R, grasp_rotation_error(R, cube_yaw, gripper))
        np.testing.assert_allclose(R_goal @ gripper.approach_axis, [0, 0, -1], atol=1e-9)
        finger = R_goal @ gripper.finger_axis
        assert abs(finger[2]) < 1e-9
        off_face = (np.arctan2(finger[1], finger[0]) - cube_yaw) % (np.pi / 2)
        assert min(off_face, np.pi / 2 - off_face) < 1e-9  # on a face (every 90 deg)


def test_a_gripper_already_in_its_grasp_needs_no_turn():
    gripper = ROBOTS["panda"].gripper
    R = rotation([0, 0, 1], 0.3) @ rotation([1, 0, 0], np.pi)  # z down, fingers at 0.3 rad
    np.testing.assert_allclose(grasp_rotation_error(R, 0.3 + np.pi / 2, gripper), 0, atol=1e-9)
    # Only the yaw to the nearest face is left (the cube repeats every 90 deg).
    w = grasp_rotation_error(R, 0.3 + np.pi / 2 + 0.1, gripper)
    np.testing.assert_allclose(w, [0, 0, 0.1], atol=1e-9)


@pytest.mark.parametrize("robot", [name for name, spec in ROBOTS.items() if spec.gripper])
def test_the_scripted_pick_places_the_cube_on_each_arm(robot, tmp_path):
    log = tmp_path / "pick"
    r = subprocess.run(
        [sys.executable, "-m", "teleop", "--robot", robot, "--scene", "pick_cube", "--sim",
         "physics", "--script", "pick", "--episodes", "2", "--seed", "3", "--log", str(log),
         "--plot", str(tmp_path / "p.png")],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    episodes = load_log(f"{log}.npz").meta["episodes"]
    done = [e for e in episodes if e["outcome"] != "unfinished"]
    assert [e["outcome"] for e in done] == ["success", "success"]
    assert all(e["detected_success"] for e in done)  # the scene saw the cube in the square
