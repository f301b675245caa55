"""Robot models from MuJoCo Menagerie, with a TCP site and datasheet limits."""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import mujoco_menagerie as mm
import numpy as np

from .exceptions import ModelNotFoundError, UnknownRobotError, UnknownSiteError


@dataclass(frozen=True)
class RobotSpec:
    """Static description of a supported robot (names, home pose, datasheet limits)."""

    menagerie_name: str
    arm_joints: tuple[str, ...]
    q_home_arm: tuple[float, ...]
    v_max: tuple[float, ...]
    """Joint velocity limits in [rad/s]."""
    a_max: tuple[float, ...]
    """Joint acceleration limits in [rad/s^2]."""
    default_site: str
    tcp_offset: tuple[str, tuple[float, float, float]] | None = None
    """(body, position in body frame [m]) of a TCP site to add with MjSpec, if any."""
    gripper_actuator: str | None = None
    gripper_joints: tuple[str, ...] = ()
    gripper_open: float = 0.04
    """Finger joint position [m] when the gripper is open."""
    v_cartesian_max: tuple[float, float] = (1.7, 2.5)
    """Cartesian TCP speed limits: linear [m/s], angular [rad/s]."""


_PANDA_JOINTS = tuple(f"joint{i}" for i in range(1, 8))

SPECS: dict[str, RobotSpec] = {
    "panda": RobotSpec(
        menagerie_name="franka_emika_panda",
        arm_joints=_PANDA_JOINTS,
        # Franka's standard "ready" pose.
        q_home_arm=(0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4),
        # Franka Emika, "Robot and interface specifications" (FCI docs), joint space
        # limits: qdot_max = 2.1750 rad/s (joints 1-4), 2.6100 rad/s (joints 5-7);
        # qddot_max = 15, 7.5, 10, 12.5, 15, 20, 20 rad/s^2.
        v_max=(2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61),
        a_max=(15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),
        default_site="tcp",
        # Fingertip centre: 0.1034 m along the hand's z axis (Franka hand datasheet).
        tcp_offset=("hand", (0.0, 0.0, 0.1034)),
        gripper_actuator="actuator8",
        gripper_joints=("finger_joint1", "finger_joint2"),
        # Franka Cartesian limits: 1.7 m/s translation, 2.5 rad/s rotation.
        v_cartesian_max=(1.7, 2.5),
    ),
    "iiwa14": RobotSpec(
        menagerie_name="kuka_iiwa_14",
        arm_joints=_PANDA_JOINTS,
        q_home_arm=(0.0, 0.5, 0.0, -1.2, 0.0, 1.0, 0.0),
        # KUKA LBR iiwa 14 R820 data sheet: 85, 85, 100, 75, 130, 135, 135 deg/s.
        v_max=tuple(np.deg2rad([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0]).tolist()),
        # The iiwa data sheet gives no joint accelerations; these are conservative
        # choices (the Panda's smallest values scaled to the iiwa's lower speeds).
        a_max=(5.0, 5.0, 6.0, 5.0, 8.0, 8.0, 8.0),
        default_site="attachment_site",
        # KUKA: 2 m/s is the typical Cartesian speed cap for the LBR family.
        v_cartesian_max=(2.0, 2.5),
    ),
}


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
    gripper_actuator_id: int | None = None
    gripper_qpos_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    gripper_open: float = 0.0

    @property
    def dof_sel(self) -> slice | np.ndarray:
        """Selector of the arm dofs: a slice when they are contiguous (a view, no copy)."""
        d = self.dof_idx
        if len(d) and np.array_equal(d, np.arange(d[0], d[0] + len(d))):
            return slice(int(d[0]), int(d[0]) + len(d))
        return d

    @property
    def n_arm(self) -> int:
        """Number of arm joints."""
        return len(self.arm_joints)

    def arm_limit_margin(self, q: np.ndarray) -> np.ndarray:
        """Distance of each arm joint to its nearer limit [rad]; negative if violated."""
        q_arm = q[self.qpos_idx]
        return np.minimum(q_arm - self.q_min, self.q_max - q_arm)


def site_names(model: mujoco.MjModel) -> list[str]:
    """Named sites of a model."""
    names = (model.site(i).name for i in range(model.nsite))
    return [n for n in names if n]


def _load_spec(spec: RobotSpec) -> mujoco.MjSpec:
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


def load_robot(name: str = "panda", site: str | None = None) -> Robot:
    """Load a supported robot's Menagerie scene and prepare it for differential IK.

    Args:
        name: Robot name, one of ``SPECS`` ("panda", "iiwa14").
        site: End-effector site; defaults to the robot's TCP ("tcp" on the Panda, a
            site this function adds 0.1034 m along the hand's z axis).

    Raises:
        UnknownRobotError: If ``name`` is not supported.
        ModelNotFoundError: If the model cannot be found or downloaded.
        UnknownSiteError: If ``site`` is not a site of the model.

    """
    if name not in SPECS:
        raise UnknownRobotError(name, sorted(SPECS))
    spec = SPECS[name]
    mjspec = _load_spec(spec)
    if spec.tcp_offset is not None:
        body_name, pos = spec.tcp_offset
        mjspec.body(body_name).add_site(name=spec.default_site, pos=list(pos), size=[0.005] * 3)
    model = mjspec.compile()

    site = spec.default_site if site is None else site
    site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    if site_id < 0:
        raise UnknownSiteError(site, name, site_names(model))

    joint_ids = [model.joint(j).id for j in spec.arm_joints]
    qpos_idx = model.jnt_qposadr[joint_ids].copy()
    dof_idx = model.jnt_dofadr[joint_ids].copy()
    q_home = model.qpos0.copy()
    q_home[qpos_idx] = spec.q_home_arm
    grip_act = None
    grip_idx = np.zeros(0, dtype=int)
    if spec.gripper_actuator is not None:
        grip_act = model.actuator(spec.gripper_actuator).id
        grip_idx = model.jnt_qposadr[[model.joint(j).id for j in spec.gripper_joints]].copy()
        q_home[grip_idx] = spec.gripper_open
    arrays = {
        "qpos_idx": qpos_idx,
        "dof_idx": dof_idx,
        "q_home": q_home,
        "q_min": model.jnt_range[joint_ids, 0].copy(),
        "q_max": model.jnt_range[joint_ids, 1].copy(),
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
        gripper_actuator_id=grip_act,
        gripper_open=spec.gripper_open,
        **arrays,
    )
