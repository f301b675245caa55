"""The plant seam: what the controller's output drives, and where the measured state comes from.

The controller plans on its own reference ``q``; a plant reports what the simulation or
the hardware really did (``measured_q``). The session compares the two; nothing else
reaches into a plant.
"""

from __future__ import annotations

import abc

import mujoco
import numpy as np

from controller import Robot
from controller.exceptions import TeleopIKError


class PlantError(TeleopIKError):
    """A plant cannot be used or stopped working."""


class PlantConnectionError(PlantError):
    """The robot cannot be reached, or the connection was lost."""


class RobotFault(PlantError):
    """The robot refused or aborted a motion (a reflex, a libfranka ControlException)."""


class TrackingFault(PlantError):
    """The measured joints left the commanded reference by more than the threshold."""


class Plant(abc.ABC):
    """A simulated or real arm, stepped once per control tick.

    ``data`` is an ``MjData`` of ``robot.model`` showing the plant's state (the viewer
    and the HUD draw it). Angles [rad], velocities [rad/s], times [s].
    """

    mode: str = "plant"
    tracking_threshold: float | None = None
    """Largest measured-vs-reference joint deviation [rad] before a TrackingFault; None:
    not checked (the simulations follow their reference by construction)."""
    tracking_lag: float = 0.0
    """How late [s] the measured state may follow the reference path before its distance
    from it counts (a real arm's pipeline latency); 0: against the previous tick only."""
    is_real: bool = False
    """True for hardware (and its network twins): the session starts from the measured
    state and brings the arm to rest before it exits."""
    max_step: float | None = None
    """Longest step [s] one command can cover on a plant with a clock (how long the arm
    keeps moving on it); None: no bound beyond the controller's."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.model = robot.model
        self.data = mujoco.MjData(robot.model)
        self.data.qpos[:] = robot.q_home
        self.gripper_qpos = robot.gripper_open
        mujoco.mj_forward(self.model, self.data)

    def start(self) -> None:
        """Connect (hardware plants); raise a PlantError with a one-line fix if it cannot."""

    @abc.abstractmethod
    def reset(self, q: np.ndarray) -> None:
        """Put the plant at ``q`` (nq,) at rest (simulations) or check it is there."""

    @abc.abstractmethod
    def apply(self, q: np.ndarray, qdot: np.ndarray, dt: float, gripper_closed: bool) -> None:
        """Drive the plant toward the reference ``q`` (nq,) with velocity ``qdot`` (nv,)
        over ``dt``; raise a PlantError if it faults.
        """

    @property
    def measured_q(self) -> np.ndarray:
        """The measured configuration (nq,)."""
        return self.data.qpos.copy()

    def move_gripper(self, closed: bool, dt: float) -> float:
        """Move the gripper toward open/closed at its registry speed; return its joint
        position [m or rad] (no movement for arms without a gripper).
        """
        gripper = self.robot.spec.gripper
        if gripper is None:
            return self.gripper_qpos
        goal = gripper.closed if closed else gripper.open
        step = gripper.speed * dt
        self.gripper_qpos += float(np.clip(goal - self.gripper_qpos, -step, step))
        return self.gripper_qpos

    def clock(self) -> float | None:
        """The plant's own time [s] (a real arm's clock), or None: the wall clock paces."""
        return None

    def recover(self) -> None:
        """Clear a robot fault (only ever on the user's request)."""

    def stop(self) -> None:
        """Bring the arm to rest and release the plant (idempotent)."""
