"""Robot models from MuJoCo Menagerie, prepared for differential IK from the registry."""

from __future__ import annotations

import dataclasses
import importlib.resources
import importlib.util
import pathlib
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import mujoco_menagerie as mm
import numpy as np

from .exceptions import (
    InvalidParameterError,
    ModelNotFoundError,
    UnknownRobotError,
    UnknownSiteError,
)
from .registry import ROBOTS, RobotSpec


@dataclass(frozen=True, eq=False)
class Robot:
    """A compiled arm model with the indices and limits the controllers need.

    Joint quantities named ``*_arm`` or with shape (n_arm,) are ordered like
    ``arm_joints``. Angles in [rad], velocities in [rad/s].
    """

    name: str
    model: mujoco.MjModel
    tcp_site: str
    tcp_site_id: int
    arm_joints: tuple[str, ...]
    qpos_idx: np.ndarray
    """qpos addresses of the arm joints, shape (n_arm,)."""
    dof_idx: np.ndarray
    """dof (qvel) addresses of the arm joints, shape (n_arm,)."""
    q_home: np.ndarray
    """Full home configuration, shape (nq,)."""
    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    v_cartesian_max: tuple[float, float]
    spec: RobotSpec
    """The registry entry this robot was built from."""
    gripper_actuator_id: int | None = None
    gripper_qpos_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    gripper_open: float = 0.0
    """Gripper joint position when open [m or rad]."""
    gripper_closed: float = 0.0
    """Gripper joint position when closed [m or rad]."""

    @property
    def dof_sel(self) -> slice | np.ndarray:
        """Selector of the arm dofs: a slice when they are contiguous (a view, no copy)."""
        return _selector(self.dof_idx)

    @property
    def n_arm(self) -> int:
        """Number of arm joints."""
        return len(self.arm_joints)

    def with_limits(
        self,
        v_max: np.ndarray | None = None,
        acceleration_factor: float = 1.0,
        a_max: np.ndarray | None = None,
    ) -> Robot:
        """The same robot with tighter limits: joint velocities [rad/s] capped at
        ``v_max`` and accelerations [rad/s^2] at ``a_max`` (e.g. a client's own), then
        the accelerations scaled by ``acceleration_factor`` in (0, 1] (like franky's
        relative dynamics factor).
        """
        if not 0.0 < acceleration_factor <= 1.0:
            raise InvalidParameterError(
                f"acceleration factor must be in (0, 1], got {acceleration_factor}"
            )
        v = self.v_max if v_max is None else np.minimum(self.v_max, np.asarray(v_max, float))
        a = self.a_max if a_max is None else np.minimum(self.a_max, np.asarray(a_max, float))
        a = a * acceleration_factor
        for arr in (v, a):
            arr.setflags(write=False)
        return dataclasses.replace(self, v_max=v, a_max=a)

    @property
    def qpos_sel(self) -> slice | np.ndarray:
        """Selector of the arm qpos entries: a slice when contiguous (a view, no copy)."""
        return _selector(self.qpos_idx)

    def arm_limit_margin(self, q: np.ndarray) -> np.ndarray:
        """Distance of each arm joint to its nearer limit [rad]; negative if violated."""
        q_arm = q[self.qpos_idx]
        return np.minimum(q_arm - self.q_min, self.q_max - q_arm)


def _selector(idx: np.ndarray) -> slice | np.ndarray:
    """``idx`` as a slice when it is a contiguous ascending range, else as is."""
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


def site_names(model: mujoco.MjModel) -> list[str]:
    """Named sites of a model."""
    names = (model.site(i).name for i in range(model.nsite))
    return [n for n in names if n]


def _load_spec(spec: RobotSpec) -> mujoco.MjSpec:
    if spec.model_file is not None:
        return _load_packaged(spec)
    try:
        return mm.get(spec.menagerie_name).spec()
    except mm.MenagerieError as exc:
        raise ModelNotFoundError(
            f"cannot load the {spec.menagerie_name!r} model ({exc}); set MENAGERIE_ROOT to a "
            "local Menagerie folder (e.g. export MENAGERIE_ROOT=../shared/menagerie)"
        ) from None
    except (OSError, ValueError) as exc:
        raise ModelNotFoundError(
            f"cannot read the {spec.menagerie_name!r} model: {exc}; check MENAGERIE_ROOT"
        ) from None


def _load_packaged(spec: RobotSpec) -> mujoco.MjSpec:
    """The MJCF a package ships (e.g. franky-sim's FR3), with a floor added if asked."""
    source = spec.model_file
    if importlib.util.find_spec(source.package) is None:
        raise ModelNotFoundError(f"the {spec.menagerie_name} model needs {source.install_hint}")
    path = importlib.resources.files(source.package) / source.path
    try:
        mjspec = mujoco.MjSpec.from_file(str(path))
    except (OSError, ValueError) as exc:
        raise ModelNotFoundError(f"cannot read {path}: {exc}") from None
    root = importlib.resources.files(source.package)
    folder = pathlib.Path(str(path)).parent
    # Resolved here, not against the current folder.
    mjspec.meshdir = (
        str(root / source.mesh_dir) if source.mesh_dir else str(folder / mjspec.meshdir)
    )
    if source.add_floor:
        mjspec.worldbody.add_geom(
            name="floor",
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[0, 0, 0.05],
            rgba=[0.3, 0.35, 0.4, 1],
        )
        mjspec.worldbody.add_light(pos=[0, 0, 3], dir=[0, 0, -1])
    return mjspec


def load_robot(
    name: str = "panda",
    site: str | None = None,
    edit: Callable[[mujoco.MjSpec, RobotSpec], None] | None = None,
) -> Robot:
    """Load a supported robot's Menagerie scene and prepare it for differential IK.

    Args:
        name: Robot name, a key of :data:`controller.registry.ROBOTS`.
        site: End-effector site; defaults to the entry's TCP (added with MjSpec where
            the model has none, e.g. the Panda's 0.1034 m along the hand's z axis).
        edit: Adds to the scene before it is compiled (a task's table, objects and
            cameras), given the MjSpec and the registry entry.

    Raises:
        UnknownRobotError: If ``name`` is not supported.
        ModelNotFoundError: If the model cannot be found or downloaded.
        UnknownSiteError: If ``site`` is not a site of the model.

    """
    if name not in ROBOTS:
        raise UnknownRobotError(name, sorted(ROBOTS))
    spec = ROBOTS[name]
    mjspec = _load_spec(spec)
    if spec.tcp_add is not None:
        mjspec.body(spec.tcp_add.body).add_site(
            name=spec.tcp_site, pos=list(spec.tcp_add.pos), size=[0.005] * 3
        )
    if edit is not None:
        edit(mjspec, spec)
    model = mjspec.compile()

    site = spec.tcp_site if site is None else site
    site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    if site_id < 0:
        raise UnknownSiteError(site, name, site_names(model))

    joint_ids = [model.joint(j).id for j in spec.arm_joints]
    qpos_idx = model.jnt_qposadr[joint_ids].copy()
    dof_idx = model.jnt_dofadr[joint_ids].copy()
    q_min = model.jnt_range[joint_ids, 0].copy()
    q_max = model.jnt_range[joint_ids, 1].copy()
    if spec.q_range_arm is not None:
        maker = np.array(spec.q_range_arm, dtype=float)
        q_min, q_max = np.maximum(q_min, maker[:, 0]), np.minimum(q_max, maker[:, 1])
    q_home = model.qpos0.copy()
    q_home[qpos_idx] = spec.q_home_arm
    grip_act = None
    grip_idx = np.zeros(0, dtype=int)
    if spec.gripper is not None:
        grip_act = model.actuator(spec.gripper.actuator).id
        grip_idx = model.jnt_qposadr[[model.joint(j).id for j in spec.gripper.joints]].copy()
        q_home[grip_idx] = spec.gripper.open
    arrays = {
        "qpos_idx": qpos_idx,
        "dof_idx": dof_idx,
        "q_home": q_home,
        "q_min": q_min,
        "q_max": q_max,
        "v_max": np.array(spec.v_max),
        "a_max": np.array(spec.a_max),
        "gripper_qpos_idx": grip_idx,
    }
    for a in arrays.values():
        a.setflags(write=False)
    return Robot(
        name=name,
        model=model,
        tcp_site=site,
        tcp_site_id=site_id,
        arm_joints=spec.arm_joints,
        v_cartesian_max=spec.v_cartesian_max,
        spec=spec,
        gripper_actuator_id=grip_act,
        gripper_open=spec.gripper.open if spec.gripper else 0.0,
        gripper_closed=spec.gripper.closed if spec.gripper else 0.0,
        **arrays,
    )
