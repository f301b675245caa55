"""``--scene pick_cube``: a table in front of the arm, a cube, and a target square.

The cube (4.5 cm, 50 g, free joint) is placed on the table from a seeded range of
positions and yaw angles; success is the cube resting inside the target square with the
gripper open (released). Two cameras for datasets: ``front`` (fixed, facing the arm
across the table) and ``wrist`` (on the hand, looking along the fingers).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from controller.registry import ROBOTS, RobotSpec

from .base import Scene, SceneError


def look_at_quat(pos: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Quaternion (w, x, y, z) of a MuJoCo camera at ``pos`` looking at ``target``.

    A MuJoCo camera looks along its -z axis with +y up in the image.
    """
    z = np.asarray(pos, float) - np.asarray(target, float)
    z /= np.linalg.norm(z)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([x, y, z]).ravel())
    return quat


@dataclass(frozen=True)
class PickCubeParams:
    """Geometry of the task [m, rad, kg], in the robot's base (world) frame."""

    table_center: tuple[float, float] = (0.55, 0.0)
    table_half: tuple[float, float] = (0.3, 0.45)
    table_height: float = 0.2
    cube_half: float = 0.0225
    cube_mass: float = 0.05
    cube_friction: tuple[float, float, float] = (1.5, 0.01, 0.001)
    cube_x: tuple[float, float] = (0.45, 0.6)
    cube_y: tuple[float, float] = (-0.2, 0.05)
    cube_yaw: tuple[float, float] = (-0.6, 0.6)
    target_center: tuple[float, float] = (0.5, 0.25)
    target_half: float = 0.06
    rest_tolerance: float = 0.01
    """Cube centre within this of resting on the table [m]."""
    rest_speed: float = 0.05
    """Cube counted at rest below this speed [m/s]."""
    front_camera: tuple[float, float, float] = (0.75, 0.1, 0.65)
    """The front camera's position [m] from the table centre (at its top)."""
    front_look: tuple[float, float, float] = (-0.1, 0.05, 0.12)
    """Where it looks [m], from the table centre (at its top)."""
    wrist_camera: tuple[float, float, float] = (-0.07, 0.0, 0.05)
    """The wrist camera's position [m] in the frame of the body that carries the TCP."""
    wrist_look: tuple[float, float, float] = (0.04, 0.0, 0.1)
    """Where it looks [m], from the TCP, in that frame."""
    wrist_up: tuple[float, float, float] = (1.0, 0.0, 0.0)
    """Its image's up direction, in that frame."""
    hover: float = 0.12
    """Height above the cube (and the target) a pick approaches from [m]."""


LAYOUTS: dict[str, PickCubeParams] = {
    # The SO-ARM100 faces -y, reaches about 0.25 m with its jaw pointing down, and stands
    # on the floor: a low table in front of it, a 3 cm cube (its jaw opens 5 cm).
    "so_arm100": PickCubeParams(
        table_center=(0.0, -0.23),
        table_half=(0.2, 0.1),  # its near edge clear of the base's turning link
        table_height=0.04,
        cube_half=0.015,
        cube_mass=0.02,
        cube_x=(-0.05, 0.05),
        cube_y=(-0.23, -0.18),
        target_center=(0.12, -0.19),
        target_half=0.04,
        front_camera=(0.05, -0.42, 0.3),
        front_look=(0.0, 0.05, 0.03),
        wrist_camera=(-0.03, 0.0, 0.05),  # over the jaw's back, looking past its tip
        wrist_look=(-0.015, -0.05, 0.0),
        wrist_up=(0.0, -1.0, 0.0),
        hover=0.05,  # higher, a top-down jaw runs into the wrist pitch's limit
    ),
}
"""Each arm's layout (its reach, its facing, its gripper); the Panda's and the FR3's by
default."""


class PickCube(Scene):
    """Pick the cube and place it in the target square (robots with a gripper)."""

    name = "pick_cube"
    cameras = ("front", "wrist")
    task = "pick the cube and place it in the green square"

    def __init__(self, params: PickCubeParams | None = None):
        self.params = params or PickCubeParams()

    @classmethod
    def for_robot(cls, robot: str) -> PickCube:
        """The scene laid out for ``robot`` (a registry name)."""
        return cls(LAYOUTS.get(robot))

    def edit(self, mjspec: mujoco.MjSpec, robot: RobotSpec) -> None:
        """Add the table, the cube, the target square and the two cameras."""
        if robot.gripper is None:
            with_gripper = ", ".join(name for name, spec in ROBOTS.items() if spec.gripper)
            raise SceneError(
                f"--scene {self.name} needs a robot with a gripper ({with_gripper}), not "
                f"the {robot.description}"
            )
        p = self.params
        G = mujoco.mjtGeom
        top = p.table_height
        world = mjspec.worldbody
        world.add_geom(
            name="table",
            type=G.mjGEOM_BOX,
            pos=[*p.table_center, top / 2],
            size=[*p.table_half, top / 2],
            rgba=[0.55, 0.42, 0.3, 1],
        )
        world.add_geom(
            name="target",
            type=G.mjGEOM_BOX,
            pos=[*p.target_center, top + 0.0005],
            size=[p.target_half, p.target_half, 0.0005],
            rgba=[0.1, 0.8, 0.2, 0.6],
            contype=0,
            conaffinity=0,
        )
        cube = world.add_body(
            name="cube", pos=[np.mean(p.cube_x), np.mean(p.cube_y), top + p.cube_half]
        )
        cube.add_freejoint(name="cube_joint")
        cube.add_geom(
            name="cube",
            type=G.mjGEOM_BOX,
            size=[p.cube_half] * 3,
            mass=p.cube_mass,
            friction=list(p.cube_friction),
            condim=4,
            rgba=[0.85, 0.15, 0.1, 1],
        )
        centre = np.array([*p.table_center, top])
        front, look = centre + p.front_camera, centre + p.front_look
        world.add_camera(name="front", pos=front, quat=look_at_quat(front, look), fovy=50)
        tcp = robot.tcp_add.pos if robot.tcp_add else (0.0, 0.0, 0.1)
        wrist_pos = np.array(p.wrist_camera)
        mjspec.body(robot.tcp_add.body if robot.tcp_add else "hand").add_camera(
            name="wrist",
            pos=wrist_pos,
            quat=look_at_quat(wrist_pos, np.array(tcp) + p.wrist_look, up=p.wrist_up),
            fovy=75,
        )

    def _cube_qpos(self, model: mujoco.MjModel) -> slice:
        adr = model.jnt_qposadr[model.joint("cube_joint").id]
        return slice(adr, adr + 7)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> dict:
        """A new cube pose on the table, at rest."""
        p = self.params
        x, y = rng.uniform(*p.cube_x), rng.uniform(*p.cube_y)
        yaw = rng.uniform(*p.cube_yaw)
        data.qpos[self._cube_qpos(model)] = [
            x, y, p.table_height + p.cube_half, np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)
        ]  # fmt: skip
        dof = model.jnt_dofadr[model.joint("cube_joint").id]
        data.qvel[dof : dof + 6] = 0.0
        mujoco.mj_forward(model, data)
        return {"cube_x": float(x), "cube_y": float(y), "cube_yaw": float(yaw)}

    def cube_pose(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, float]:
        """The cube's centre [m] and yaw [rad] in the world."""
        qpos = data.qpos[self._cube_qpos(model)]
        w, _, _, z = qpos[3:]
        return qpos[:3].copy(), float(2 * np.arctan2(z, w))

    def success(self, model: mujoco.MjModel, data: mujoco.MjData, gripper_closed: bool) -> bool:
        """The cube rests in the target square and the gripper is open."""
        p = self.params
        pos, _ = self.cube_pose(model, data)
        dof = model.jnt_dofadr[model.joint("cube_joint").id]
        inside = np.all(np.abs(pos[:2] - p.target_center) <= p.target_half - p.cube_half / 2)
        resting = abs(pos[2] - (p.table_height + p.cube_half)) < p.rest_tolerance
        still = np.linalg.norm(data.qvel[dof : dof + 3]) < p.rest_speed
        return bool(inside and resting and still and not gripper_closed)
