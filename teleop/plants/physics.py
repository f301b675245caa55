"""The physics plant: the IK's joint targets drive the model's actuators, ``mj_step``.

Arms with position servos (Panda, FR3, UR5e, SO-ARM100) get the targets as their
controls. Arms whose model has torque motors (Menagerie's iiwa 14) get computed torque
toward the targets (the registry entry's ``torque_servo``), recomputed every physics
step along the tick's velocity: ``tau = M(q) (w^2 e + 2 zeta w de) + bias``, clipped to
each motor's range.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from controller.robot import Robot

from .base import Plant, PlantError


class PhysicsPlant(Plant):
    """Joint servos tracking the IK's joint positions, simulated for the tick's duration."""

    mode = "physics"

    def __init__(self, robot: Robot):
        super().__init__(robot)
        self._servo = robot.spec.torque_servo
        self._arm_actuators = self._find_arm_actuators(torque=self._servo is not None)
        if self._servo is not None:
            w = 2.0 * math.pi * self._servo.bandwidth_hz
            self._kp, self._kd = w * w, 2.0 * self._servo.damping_ratio * w
            m = self.model
            gear = m.actuator_gear[self._arm_actuators, 0]
            self._ctrl_per_torque = 1.0 / gear
            lo, hi = m.actuator_ctrlrange[self._arm_actuators].T
            limited = m.actuator_ctrllimited[self._arm_actuators].astype(bool)
            self._ctrl_lo = np.where(limited, lo, -np.inf)
            self._ctrl_hi = np.where(limited, hi, np.inf)
            self._qacc = np.zeros(m.nv)
            self._tau = np.zeros(m.nv)
        self._hold(robot.q_home)

    def _find_arm_actuators(self, torque: bool) -> np.ndarray:
        """Per arm joint its position servo (bias = -kp q), or with ``torque`` its motor
        (no bias, force = gear * ctrl).
        """
        m = self.model
        ids = []
        for jname in self.robot.arm_joints:
            jid = m.joint(jname).id
            match = [
                a
                for a in range(m.nu)
                if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                and m.actuator_trnid[a, 0] == jid
                and (
                    not m.actuator_biasprm[a].any() and m.actuator_gainprm[a, 0] > 0
                    if torque
                    else m.actuator_biasprm[a, 1] < 0
                )
            ]
            if not match:
                kind = "torque motor" if torque else "position actuator"
                raise PlantError(
                    f"--sim physics needs a {kind} on {jname} of {self.robot.name}; "
                    "use --sim kinematic"
                )
            ids.append(match[0])
        return np.array(ids)

    def _hold(self, q: np.ndarray) -> None:
        """Controls that hold ``q`` (position servos: the target; motors: set per step)."""
        if self._servo is None:
            self.data.ctrl[self._arm_actuators] = q[self.robot.qpos_idx]
        else:
            self.data.ctrl[self._arm_actuators] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def reset(self, q: np.ndarray) -> None:
        """Put the plant at configuration ``q`` at rest."""
        self.data.qpos[:] = q
        self.data.qvel[:] = 0.0
        self._hold(q)

    def apply(self, q: np.ndarray, qdot: np.ndarray, dt: float, gripper_closed: bool) -> None:
        """Servo toward the IK configuration ``q`` (joint velocity ``qdot``) for ``dt`` [s]
        of simulated time.
        """
        robot = self.robot
        if robot.gripper_actuator_id is not None:
            gripper = robot.spec.gripper
            ctrl = gripper.ctrl_closed if gripper_closed else gripper.ctrl_open
            self.data.ctrl[robot.gripper_actuator_id] = ctrl
        n_sub = max(1, round(dt / self.model.opt.timestep))
        if self._servo is None:
            self.data.ctrl[self._arm_actuators] = q[robot.qpos_idx]
            mujoco.mj_step(self.model, self.data, nstep=n_sub)
            return
        # The reference moves along the tick's velocity and reaches q at its end (as a real
        # arm's interpolator does), not a step to q held for the whole tick.
        q_end, v = q[robot.qpos_idx], qdot[robot.dof_idx]
        h = self.model.opt.timestep
        for k in range(n_sub):
            self._computed_torque(q_end - v * ((n_sub - 1 - k) * h), v)
            mujoco.mj_step(self.model, self.data)

    def _computed_torque(self, q_arm: np.ndarray, qdot_arm: np.ndarray) -> None:
        """Motor controls for ``tau = M (kp e + kd de) + bias`` toward the arm reference
        ``q_arm``, ``qdot_arm`` (n_arm,) at the current state (``M`` and ``qfrc_bias`` are
        those of the last forward pass: at most one physics step old).
        """
        robot, data = self.robot, self.data
        dofs = robot.dof_idx
        e = q_arm - data.qpos[robot.qpos_idx]
        de = qdot_arm - data.qvel[dofs]
        self._qacc[dofs] = self._kp * e + self._kd * de
        mujoco.mj_mulM(self.model, data, self._tau, self._qacc)
        tau = self._tau[dofs] + data.qfrc_bias[dofs]
        ctrl = tau * self._ctrl_per_torque
        data.ctrl[self._arm_actuators] = np.minimum(np.maximum(ctrl, self._ctrl_lo), self._ctrl_hi)
