"""A scripted demonstrator for ``--scene pick_cube``: Cartesian twists, like an operator.

It flies the TCP through the QP exactly as a person on a device would (a world twist
each tick, the gripper and episode keys as actions): above the cube with the gripper
pointing down and the fingers turned to its faces, down, close, lift, over the target,
down, open, up, then Enter. Where the gripper points and how its fingers close come from
the robot's registry entry (``GripperSpec``), the heights from the scene's layout.
A phase that does not converge within ``phase_timeout`` ends the episode as a failure
(Backspace). ``observe`` returns the TCP pose and the cube's pose from the plant.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from controller.registry import GripperSpec
from tasks.rotations import mat_to_quat, quat_error

from ..keymap import Action
from ..scenes import PickCubeParams
from .base import FULL_SPEED, CommandSource, DeviceCommand

Observation = tuple[np.ndarray, np.ndarray, np.ndarray, float]
"""(p_world_tcp [m], R_world_tcp, p_world_cube [m], cube yaw [rad])."""


@dataclass(frozen=True)
class PickDemoParams:
    """Gains, speeds and heights of the scripted pick [1/s, m/s, m, s]."""

    gain: float = 3.0
    v_max: float = FULL_SPEED[0]
    w_max: float = FULL_SPEED[1]
    grasp_depth: float = 0.005
    """The gripper's grasp point below the cube's centre when grasping."""
    tolerance: float = 0.006
    angle_tolerance: float = 0.03
    """Largest turn [rad] left to the grasp orientation when a phase counts as reached."""
    close_time: float = 0.8
    open_time: float = 0.6
    phase_timeout: float = 8.0


def _finger_angle(R_world_tcp: np.ndarray, finger_axis) -> float:
    """Heading [rad] of the finger axis (TCP frame) in the world's xy plane."""
    finger = R_world_tcp @ finger_axis
    return float(np.arctan2(finger[1], finger[0]))


def _to_nearest_face(angle: float, cube_yaw: float) -> float:
    """Turn [rad] from heading ``angle`` to the nearest of the cube's four face normals."""
    return float((cube_yaw - angle + np.pi / 4) % (np.pi / 2) - np.pi / 4)


def grasp_rotation_error(
    R_world_tcp: np.ndarray, cube_yaw: float, gripper: GripperSpec
) -> np.ndarray:
    """Rotation vector [rad, world axes] from the TCP's orientation to a top-down grasp of
    the cube: the approach axis straight down, the finger axis on the nearest cube face
    normal.
    """
    a, f = np.array(gripper.approach_axis), np.array(gripper.finger_axis)
    angle = _finger_angle(R_world_tcp, f)
    yaw = angle + _to_nearest_face(angle, cube_yaw)
    a_world = np.array([0.0, 0.0, -1.0])
    f_world = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    world = np.column_stack([a_world, f_world, np.cross(a_world, f_world)])
    tcp = np.column_stack([a, f, np.cross(a, f)])
    R_goal = world @ tcp.T
    return quat_error(mat_to_quat(R_goal.ravel()), mat_to_quat(R_world_tcp.ravel()))


class PickDemoSource(CommandSource):
    """Scripted pick-and-place episodes, ``episodes`` of them, then finished."""

    name = "pick_demo"
    raw_names = ("phase",)

    def __init__(
        self,
        scene: PickCubeParams,
        gripper: GripperSpec,
        rate: float,
        episodes: int = 3,
        observe: Callable[[], Observation] | None = None,
        params: PickDemoParams | None = None,
    ):
        self.scene = scene
        self.gripper = gripper
        self.dt = 1.0 / rate
        self.episodes = episodes
        self.observe = observe
        self.params = params or PickDemoParams()
        self.done = 0
        self._phase = 0
        self._phase_time = 0.0
        self._hold = 0.0
        self._grasp_xy = np.zeros(2)

    @property
    def finished(self) -> bool:
        """True after the last episode was ended."""
        return self.done >= self.episodes

    def __len__(self) -> int:
        """A tick budget: every phase timing out in every episode."""
        return int(self.episodes * 10 * self.params.phase_timeout / self.dt)

    def _goal(self, p_cube: np.ndarray) -> np.ndarray | None:
        p, s = self.params, self.scene
        table = s.table_height + s.cube_half
        target = np.array([*s.target_center, table])
        goals = {
            0: p_cube + [0, 0, s.hover],
            1: p_cube - [0, 0, p.grasp_depth],
            3: np.r_[self._grasp_xy, table + s.hover],
            4: target + [0, 0, s.hover],
            5: target + [0, 0, 0.004],
            7: target + [0, 0, s.hover],
        }
        return goals.get(self._phase)

    def poll(self, now: float) -> DeviceCommand:
        """The next twist or action of the scripted operator."""
        if self.finished or self.observe is None:
            return DeviceCommand(fresh=False)
        p = self.params
        p_tcp, R_tcp, p_cube, cube_yaw = self.observe()
        self._phase_time += self.dt
        twist = np.zeros(6)
        actions: tuple[Action, ...] = ()
        goal = self._goal(p_cube)
        if goal is not None:
            error = goal - (p_tcp + R_tcp @ self.gripper.grasp_point)
            v = p.gain * error
            speed = np.linalg.norm(v)
            twist[:3] = v if speed <= p.v_max else v * (p.v_max / speed)
            turn = np.zeros(3)
            if self._phase <= 1:  # after the grasp the orientation is held
                turn = grasp_rotation_error(R_tcp, cube_yaw, self.gripper)
            w = p.gain * turn
            w_norm = np.linalg.norm(w)
            twist[3:] = w if w_norm <= p.w_max else w * (p.w_max / w_norm)
            if np.linalg.norm(error) < p.tolerance and np.linalg.norm(turn) < p.angle_tolerance:
                if self._phase == 1:
                    self._grasp_xy = p_cube[:2].copy()
                self._next_phase()
                if self._phase in (2, 6):
                    actions = (Action.GRIPPER,)
        elif self._phase in (2, 6):  # the gripper closes / opens
            if self._phase_time >= (p.close_time if self._phase == 2 else p.open_time):
                self._next_phase()
        elif self._phase == 8:
            actions = (Action.EPISODE_SUCCESS,)
            self._end_episode()
        if self._phase_time > p.phase_timeout and not actions:
            actions = (Action.EPISODE_FAILURE,)
            self._end_episode()
        return DeviceCommand(
            twist=twist, actions=actions, raw=np.array([float(self._phase)]), in_world=True
        )

    def _next_phase(self) -> None:
        self._phase += 1
        self._phase_time = 0.0

    def _end_episode(self) -> None:
        self.done += 1
        self._phase = 0
        self._phase_time = 0.0
