"""Task scenes added to a robot's Menagerie scene (``--scene NAME``)."""

from controller import Robot, load_robot

from .base import Scene, SceneError
from .pick_cube import PickCube, PickCubeParams

SCENES: dict[str, type[Scene]] = {"pick_cube": PickCube}
"""Scenes by their ``--scene`` name."""


def scene_robot(robot: str, scene: str | None) -> Robot:
    """The robot in a scene (the plain robot for None): what a session with them ran."""
    return load_robot(robot, edit=None if scene is None else SCENES[scene].for_robot(robot).edit)


__all__ = ["SCENES", "PickCube", "PickCubeParams", "Scene", "SceneError", "scene_robot"]
