"""A task scene: what is added to the robot's Menagerie scene, how it resets, when it succeeds."""

from __future__ import annotations

import abc

import mujoco
import numpy as np

from controller.exceptions import TeleopIKError
from controller.registry import RobotSpec


class SceneError(TeleopIKError):
    """A scene cannot be built for this robot or this plant."""


class Scene(abc.ABC):
    """Objects and cameras added with MjSpec, a seeded reset and a success test."""

    name: str = "scene"
    cameras: tuple[str, ...] = ()
    """Named cameras the scene adds (rendered by the dataset export)."""

    @classmethod
    def for_robot(cls, robot: str) -> Scene:
        """The scene for ``robot`` (a registry name): the same for every arm by default."""
        return cls()

    @abc.abstractmethod
    def edit(self, mjspec: mujoco.MjSpec, robot: RobotSpec) -> None:
        """Add the scene to the robot's MjSpec before it is compiled."""

    @abc.abstractmethod
    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> dict:
        """Place the objects for a new episode (the arm is set by the caller); return
        what was drawn (logged with the episode).
        """

    @abc.abstractmethod
    def success(self, model: mujoco.MjModel, data: mujoco.MjData, gripper_closed: bool) -> bool:
        """True when the task is done in ``data``'s state."""
