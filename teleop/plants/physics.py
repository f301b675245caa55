"""The physics plant: the IK's joint targets go to the model's position actuators, ``mj_step``."""

from __future__ import annotations

import mujoco
import numpy as np

from controller.robot import Robot

from .base import Plant, PlantError


class PhysicsPlant(Plant):
    """Position servos tracking the IK's joint positions, simulated for the tick's duration."""

    mode = "physics"

    def __init__(self, robot: Robot):
        super().__init__(robot)
        self._arm_actuators = self._find_arm_actuators()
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
                raise PlantError(
                    f"--sim physics needs a position actuator on {jname} of {self.robot.name}; "
                    "use --sim kinematic"
                )
            ids.append(match[0])
        return np.array(ids)

    def reset(self, q: np.ndarray) -> None:
        """Put the plant at configuration ``q`` at rest."""
        self.data.qpos[:] = q
        self.data.qvel[:] = 0.0
        self.data.ctrl[self._arm_actuators] = q[self.robot.qpos_idx]
        mujoco.mj_forward(self.model, self.data)

    def apply(self, q: np.ndarray, qdot: np.ndarray, dt: float, gripper_closed: bool) -> None:
        """Servo toward the IK configuration ``q`` for ``dt`` [s] of simulated time."""
        robot = self.robot
        self.data.ctrl[self._arm_actuators] = q[robot.qpos_idx]
        if robot.gripper_actuator_id is not None:
            gripper = robot.spec.gripper
            ctrl = gripper.ctrl_closed if gripper_closed else gripper.ctrl_open
            self.data.ctrl[robot.gripper_actuator_id] = ctrl
        n_sub = max(1, round(dt / self.model.opt.timestep))
        mujoco.mj_step(self.model, self.data, nstep=n_sub)
