"""What the IK output drives: a kinematic copy of the model, or a physics simulation."""

from __future__ import annotations

import mujoco
import numpy as np

from controller.exceptions import InvalidParameterError
from controller.robot import Robot


class Plant:
    """The displayed/simulated robot state.

    ``kinematic``: write the IK's qpos and run forward kinematics (the Day 3 lab's loop;
    ``mj_kinematics`` rather than the full ``mj_forward``: only poses are displayed).
    ``physics``: send the IK's joint positions to the model's position actuators and
    ``mj_step`` for the tick's duration.
    """

    def __init__(self, robot: Robot, mode: str = "kinematic"):
        if mode not in ("kinematic", "physics"):
            raise InvalidParameterError(f"sim mode must be kinematic or physics, got {mode!r}")
        self.robot = robot
        self.mode = mode
        self.model = robot.model
        self.data = mujoco.MjData(robot.model)
        self.data.qpos[:] = robot.q_home
        self.gripper_qpos = robot.gripper_open
        self._arm_actuators = self._find_arm_actuators() if mode == "physics" else None
        if self._arm_actuators is not None:
            self.data.ctrl[self._arm_actuators] = robot.q_home[robot.qpos_idx]
        mujoco.mj_forward(self.model, self.data)

    def _find_arm_actuators(self) -> np.ndarray:
        m = self.model
        ids = []
        for jname in self.robot.arm_joints:
            jid = m.joint(jname).id
            match = [
                a
                for a in range(m.nu)
                if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                and m.actuator_trnid[a, 0] == jid
                and m.actuator_biasprm[a, 1] < 0  # position servo: bias = -kp * q
            ]
            if not match:
                raise InvalidParameterError(
                    f"--sim physics needs a position actuator on {jname} of {self.robot.name}; "
                    "use --sim kinematic"
                )
            ids.append(match[0])
        return np.array(ids)

    def reset(self, q: np.ndarray) -> None:
        """Put the plant at configuration ``q`` at rest."""
        self.data.qpos[:] = q
        self.data.qvel[:] = 0.0
        if self._arm_actuators is not None:
            self.data.ctrl[self._arm_actuators] = q[self.robot.qpos_idx]
        mujoco.mj_forward(self.model, self.data)

    def move_gripper(self, closed: bool, dt: float) -> float:
        """Move the gripper toward open/closed at its registry speed; return its joint
        position [m or rad] (0 movement for arms without a gripper).
        """
        gripper = self.robot.spec.gripper
        if gripper is None:
            return self.gripper_qpos
        goal = gripper.closed if closed else gripper.open
        step = gripper.speed * dt
        self.gripper_qpos += float(np.clip(goal - self.gripper_qpos, -step, step))
        return self.gripper_qpos

    def apply(self, q: np.ndarray, dt: float, gripper_closed: bool) -> None:
        """Drive the plant to the IK configuration ``q`` over ``dt`` [s]."""
        robot = self.robot
        if self._arm_actuators is None:
            self.data.qpos[:] = q
            mujoco.mj_kinematics(self.model, self.data)  # poses are all the viewer needs
            return
        self.data.ctrl[self._arm_actuators] = q[robot.qpos_idx]
        if robot.gripper_actuator_id is not None:
            gripper = robot.spec.gripper
            ctrl = gripper.ctrl_closed if gripper_closed else gripper.ctrl_open
            self.data.ctrl[robot.gripper_actuator_id] = ctrl
        n_sub = max(1, round(dt / self.model.opt.timestep))
        mujoco.mj_step(self.model, self.data, nstep=n_sub)
