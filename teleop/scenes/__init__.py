"""Task scenes added to a robot's Menagerie scene (``--scene NAME``)."""

from .base import Scene, SceneError
from .pick_cube import PickCube, PickCubeParams

SCENES: dict[str, type[Scene]] = {"pick_cube": PickCube}
"""Scenes by their ``--scene`` name."""

__all__ = ["SCENES", "PickCube", "PickCubeParams", "Scene", "SceneError"]
