"""The step result's measures in one compiled call equal the numpy and MuJoCo formulas."""

import mujoco
import numpy as np
import pytest

from controller import load_robot
from controller.step_summary import SCRATCH, step_summary
from tasks.rotations import mat_to_quat, quat_angle


def formulas(robot, data, qdot, target_p, target_quat):
    """The measures as ``StepResult`` took them before (numpy and the bindings)."""
    q_arm = data.qpos[robot.qpos_idx]
    margins = np.minimum(q_arm - robot.q_min, robot.q_max - q_arm)
    sid = robot.tcp_site_id
    return (
        margins,
        min(margins.tolist()),
        max(map(abs, (qdot[robot.dof_idx] * (1.0 / robot.v_max)).tolist())),
        mujoco.mju_dist3(target_p, data.site_xpos[sid]),
        quat_angle(target_quat, mat_to_quat(data.site_xmat[sid])),
        mat_to_quat(data.site_xmat[sid]),
    )


@pytest.mark.parametrize("arm", ["panda", "so_arm100"])
def test_the_compiled_summary_equals_the_formulas_to_the_last_bit(arm):
    """Random configurations (some at or past a limit), speeds and targets, the target's
    arrays and the velocity as strided views too: every measure and the margins equal
    the formulas' bits.
    """
    robot = load_robot(arm)
    data = mujoco.MjData(robot.model)
    rng = np.random.default_rng(5)
    n, nv = robot.n_arm, robot.model.nv
    qpos_idx = np.array(robot.qpos_idx, dtype=np.int64)
    dof_idx = np.array(robot.dof_idx, dtype=np.int64)
    inv_v_max = 1.0 / robot.v_max
    q_min, q_max = robot.q_min, robot.q_max  # read-only arrays: taken as they are
    assert not q_min.flags.writeable
    quat_tcp, scratch, margins = np.empty(4), np.empty(SCRATCH), np.empty(n)
    pose = np.empty(7)
    for k in range(300):
        data.qpos[:] = robot.q_home
        data.qpos[robot.qpos_idx] = rng.uniform(robot.q_min - 0.01, robot.q_max + 0.01)
        mujoco.mj_kinematics(robot.model, data)
        qdot = rng.normal(0.0, 1.0, 2 * nv)[::2] if k % 2 else rng.normal(0.0, 1.0, nv)
        p_tcp = data.site_xpos[robot.tcp_site_id]
        target_p = p_tcp + rng.normal(0.0, 0.01, 3)
        target_quat = rng.normal(0.0, 1.0, 4)
        target_quat /= np.linalg.norm(target_quat)
        if k % 3 == 0:  # strided views of the same numbers
            target_p = np.repeat(target_p, 2)[::2]
            target_quat = np.repeat(target_quat, 2)[::2]
        got = step_summary(
            data.qpos, qpos_idx, q_min, q_max, qdot, dof_idx, inv_v_max, target_p,
            target_quat, data.site_xpos, data.site_xmat, robot.tcp_site_id, quat_tcp,
            scratch, margins, pose,
        )  # fmt: skip
        want_margins, *want, want_quat = formulas(robot, data, qdot, target_p, target_quat)
        assert got == tuple(want)
        np.testing.assert_array_equal(margins, want_margins)
        np.testing.assert_array_equal(quat_tcp, want_quat)
        np.testing.assert_array_equal(pose, np.concatenate((target_quat, target_p)))
