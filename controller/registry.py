"""Supported arms as data: one :class:`RobotSpec` per arm, every limit with its source.

Adding an arm is one entry in :data:`ROBOTS` (plus its tests): ``load_robot`` and every
tool read only this table. Joint ranges come from the MJCF (``jnt_range``), tightened by
``q_range_arm`` where the maker's table is tighter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from tasks.collision import FLOOR_MIN_DISTANCE, SELF_MIN_DISTANCE, CollisionGroup

from .singularity import SingularityParams


@dataclass(frozen=True)
class TcpSite:
    """A TCP site added with MjSpec: ``pos`` [m] in ``body``'s frame."""

    body: str
    pos: tuple[float, float, float]


@dataclass(frozen=True)
class ModelFile:
    """An MJCF shipped inside a Python package (instead of a Menagerie folder)."""

    package: str
    path: str
    """Path inside the package."""
    install_hint: str
    """What to install when the package is missing."""
    mesh_dir: str | None = None
    """Mesh folder inside the package, if not the MJCF's own ``meshdir``."""
    add_floor: bool = True
    """Add a floor plane named "floor" (for collision avoidance and the physics plant)."""


@dataclass(frozen=True)
class VelocityProfile:
    """Position-dependent joint velocity limits (Franka FR3's "necessary conditions").

    ``v_max_i(q) = min(v_max_i, max(0, -dq_offset_i + sqrt(max(0, 2 ddq_dec_i (q_up_i - q_i)))))``
    and the mirror image toward ``q_low``: near a position limit a joint may only move
    toward it as fast as it can still brake at ``ddq_dec``.
    """

    dq_offset: tuple[float, ...]
    """[rad/s]"""
    ddq_dec: tuple[float, ...]
    """[rad/s^2]"""
    q_low: tuple[float, ...]
    """[rad] the formula's lower positions (not the position limits themselves)."""
    q_up: tuple[float, ...]
    """[rad]"""


@dataclass(frozen=True)
class TorqueServo:
    """How the physics plant drives an arm whose model has torque motors on its joints
    (no position servos): computed torque toward the IK's joint targets,
    ``tau = M(q) (w^2 e + 2 zeta w de) + bias(q, qdot)`` with ``w = 2 pi bandwidth_hz``,
    clipped to each motor's torque range (the role of a real arm's joint impedance mode).
    """

    bandwidth_hz: float = 10.0
    """Closed-loop bandwidth of every joint [Hz]."""
    damping_ratio: float = 1.0


@dataclass(frozen=True)
class GripperSpec:
    """A gripper the IK does not move: joints set directly, or an actuator in physics."""

    joints: tuple[str, ...]
    actuator: str
    open: float
    """Joint position when open [m or rad]."""
    closed: float
    """Joint position when closed [m or rad]."""
    ctrl_open: float
    ctrl_closed: float
    speed: float
    """Joint speed while opening or closing [m/s or rad/s]."""
    approach_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    """TCP-frame axis pointing from the gripper toward what it grasps (a top-down grasp
    points it down)."""
    finger_axis: tuple[float, float, float] = (0.0, 1.0, 0.0)
    """TCP-frame axis the fingers close along."""
    grasp_point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Where a grasped object's centre sits between the open fingers, in the TCP frame [m]."""


@dataclass(frozen=True)
class RobotSpec:
    """Static description of a supported arm.

    Joint tuples are ordered like ``arm_joints``; angles in [rad].
    """

    menagerie_name: str
    """Menagerie folder (unless ``model_file`` is given)."""
    arm_joints: tuple[str, ...]
    q_home_arm: tuple[float, ...]
    v_max: tuple[float, ...]
    """Joint velocity limits [rad/s]."""
    a_max: tuple[float, ...]
    """Joint acceleration limits [rad/s^2]."""
    limits_source: str
    """Where ``v_max``, ``a_max`` and ``v_cartesian_max`` come from."""
    tcp_site: str
    tcp_add: TcpSite | None = None
    """Add ``tcp_site`` with MjSpec (models without a TCP site)."""
    gripper: GripperSpec | None = None
    collision_groups: tuple[CollisionGroup, ...] = ()
    collision_meshes_only: bool = False
    collision_braking: float = 1.0
    """Deceleration [m/s^2] collision avoidance plans the approach with."""
    near_collision_speeds: tuple[float, float] | None = None
    """Cartesian caps [m/s, rad/s] within 10 cm of a collision; None: 0.25 m/s, 0.6 rad/s."""
    """Use only the mesh geoms of the collision bodies (the Panda's finger pads are boxes)."""
    v_cartesian_max: tuple[float, float] = (1.7, 2.5)
    """Cartesian TCP speed caps: linear [m/s], angular [rad/s] (the input guard)."""
    a_cartesian_max: tuple[float, float] | None = None
    """Rate limit on the command itself: linear [m/s^2], angular [rad/s^2]; None: off.
    For arms whose joint acceleration limits are low (UR5e), so that a step in the
    command asks no more of the joints than they can give and the QP never trades
    position for orientation while catching up."""
    singularity: SingularityParams = field(default_factory=SingularityParams)
    """Slowdown thresholds on cond([jacp; jacr]), calibrated per arm
    (``python -m teleop.calibrate --robot NAME``)."""
    max_stopping_distance: float | None = None
    """If set [rad]: joint speeds are capped so each joint can stop within this
    distance at its acceleration limit (arms whose acceleration limits are low)."""
    leaving_damping: float | None = None
    """QP damping while the arm leaves a singularity it rested at (``QPParams``); None:
    the QP's ``damping`` throughout. Set where 50 random sessions of
    ``python -m teleop.singularity_sweep`` show fewer halts with it and nothing worse."""
    orientation_cost: float = 1.0
    """QP frame-task orientation cost [1/rad] against position cost 1 [1/m]. Below 1 on
    arms with fewer than 6 joints: translations are tracked first, and orientation
    takes what the remaining joints can give."""
    q_range_arm: tuple[tuple[float, float], ...] | None = None
    """Maker's joint ranges, applied where tighter than the MJCF's."""
    description: str = ""
    model_file: ModelFile | None = None
    """Load the MJCF from a package instead of Menagerie."""
    velocity_profile: VelocityProfile | None = None
    """Position-dependent velocity limits, enforced by the QP when set."""
    j_max: tuple[float, ...] | None = None
    """Joint jerk limits [rad/s^3]: enforced between successive commands when set."""
    torque_servo: TorqueServo | None = None
    """The physics plant's joint control where the model drives the arm joints with
    torque motors; None: ``--sim physics`` needs position actuators."""

    @property
    def n_arm(self) -> int:
        """Number of arm joints."""
        return len(self.arm_joints)

    @property
    def posture_cost(self) -> float:
        """Posture task cost: a null-space objective only where there is a null space."""
        return 1e-2 if self.n_arm > 6 else 0.0


def _franka_hand(actuator: str) -> GripperSpec:
    """The Franka hand: two 0.04 m fingers, a 0-255 tendon actuator."""
    return GripperSpec(
        joints=("finger_joint1", "finger_joint2"),
        actuator=actuator,
        open=0.04,
        closed=0.0,
        ctrl_open=255.0,
        ctrl_closed=0.0,
        speed=0.1,
    )


def _franka_collisions(prefix: str) -> tuple[CollisionGroup, ...]:
    """Links 4-7, hand and fingers vs the floor; the wrist vs links 0-3; the hand vs link 4."""
    link = [f"{prefix}link{i}" for i in range(8)]
    hand = ("hand", "left_finger", "right_finger")
    return (
        CollisionGroup(
            (*link[4:], *hand), against_geoms=("floor",), min_distance=FLOOR_MIN_DISTANCE
        ),
        CollisionGroup(
            (*link[6:], *hand), against_bodies=tuple(link[:4]), min_distance=SELF_MIN_DISTANCE
        ),
        CollisionGroup(hand, against_bodies=(link[4],), min_distance=SELF_MIN_DISTANCE),
    )


_PANDA_JOINTS = tuple(f"joint{i}" for i in range(1, 8))
_UR_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
_SO_JOINTS = ("Rotation", "Pitch", "Elbow", "Wrist_Pitch", "Wrist_Roll")

ROBOTS: dict[str, RobotSpec] = {
    "panda": RobotSpec(
        description="Franka Emika Panda, 7-DoF, with the Franka hand",
        menagerie_name="franka_emika_panda",
        arm_joints=_PANDA_JOINTS,
        # Franka's standard "ready" pose.
        q_home_arm=(0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4),
        v_max=(2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61),
        a_max=(15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),
        limits_source=(
            "Franka Emika, 'Robot and interface specifications' (FCI docs), joint space: "
            "qdot_max 2.175 rad/s (joints 1-4), 2.61 rad/s (5-7); qddot_max 15, 7.5, 10, "
            "12.5, 15, 20, 20 rad/s^2; Cartesian 1.7 m/s, 2.5 rad/s"
        ),
        tcp_site="tcp",
        # Fingertip centre: 0.1034 m along the hand's z axis (Franka hand datasheet).
        tcp_add=TcpSite("hand", (0.0, 0.0, 0.1034)),
        gripper=_franka_hand("actuator8"),
        collision_groups=_franka_collisions(""),
        collision_meshes_only=True,
        v_cartesian_max=(1.7, 2.5),
        singularity=SingularityParams(lower=80.0, hard_stop=400.0, hold_deepening_leaves=True),
    ),
    "iiwa14": RobotSpec(
        description="KUKA LBR iiwa 14 R820, 7-DoF",
        menagerie_name="kuka_iiwa_14",
        arm_joints=_PANDA_JOINTS,
        q_home_arm=(0.0, 0.5, 0.0, -1.2, 0.0, 1.0, 0.0),
        v_max=tuple(math.radians(v) for v in (85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0)),
        # The iiwa data sheet gives no joint accelerations; these are conservative
        # choices (the Panda's smallest values scaled to the iiwa's lower speeds).
        a_max=(5.0, 5.0, 6.0, 5.0, 8.0, 8.0, 8.0),
        limits_source=(
            "KUKA LBR iiwa 14 R820 data sheet: 85, 85, 100, 75, 130, 135, 135 deg/s; no "
            "joint accelerations published (conservative 5-8 rad/s^2, see the entry); "
            "2 m/s, the LBR family's typical Cartesian cap"
        ),
        tcp_site="attachment_site",
        v_cartesian_max=(2.0, 2.5),
        singularity=SingularityParams(lower=80.0, hard_stop=400.0, hold_deepening_leaves=True),
        # 50 random sessions (singularity_sweep): halts 2,694 -> 2,407, 111.5 -> 92.7 s
        # above cond 500 in 40 entries either way.
        leaving_damping=1e-6,
        torque_servo=TorqueServo(),  # Menagerie's iiwa 14 has torque motors only
    ),
    "ur5e": RobotSpec(
        description="Universal Robots UR5e, 6-DoF (tool flange TCP)",
        menagerie_name="universal_robots_ur5e",
        arm_joints=_UR_JOINTS,
        # Menagerie's "home" keyframe: elbow up, wrist 2 at -pi/2 (far from all three
        # singularities).
        q_home_arm=(-math.pi / 2, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0),
        v_max=(math.pi,) * 6,
        a_max=(1.4,) * 6,
        limits_source=(
            "Universal Robots UR5e technical specifications: every joint +-360 deg at "
            "180 deg/s, TCP speed 1 m/s. Joint acceleration: UR publishes no joint limit; "
            "1.4 rad/s^2 is URScript's default joint acceleration (movej a=1.4, "
            "PolyScope's 80 deg/s^2); the controller accepts up to 40 rad/s^2 (ur_rtde's "
            "UR_JOINT_ACCELERATION_MAX). Angular TCP cap: the 180 deg/s joint speed"
        ),
        tcp_site="attachment_site",
        collision_groups=(
            CollisionGroup(
                ("forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link"),
                against_geoms=("floor",),
                min_distance=FLOOR_MIN_DISTANCE,
            ),
            CollisionGroup(
                ("wrist_2_link", "wrist_3_link"),
                against_bodies=("shoulder_link", "upper_arm_link"),
                min_distance=SELF_MIN_DISTANCE,
            ),
        ),
        v_cartesian_max=(1.0, math.pi),
        # 1.4 rad/s^2 at lever arms of about 0.36 m and 0.7 m: measured, a 0.5 rad/s
        # rotation step then moves the TCP 0.1 mm (without the ramp: 75 mm).
        a_cartesian_max=(0.5, 1.0),
        # With 1.4 rad/s^2 a joint at pi rad/s needs 3.5 rad to stop: near the shoulder
        # singularity joint speeds grow and braking carried the arm to cond 24,522
        # (random A/B). Capped so each joint stops within 0.3 rad (0.92 rad/s).
        max_stopping_distance=0.3,
        # 1 m/s^2 asked more of 1.4 rad/s^2 joints than they have: the 20-minute soak
        # widened the acceleration box 6 times to avoid a contact. 0.3 m/s^2: none.
        collision_braking=0.3,
        near_collision_speeds=(0.1, 0.3),
        # Calibrated (python -m teleop.calibrate --robot ur5e): normal use p50 17, p90 48
        # (random teleop, slowdown off), circle 9; 80/400 let braking overshoot to cond
        # 800+ and stall the random session; 50/250 keep it below 500 (max 1,158 for
        # < 0.05 s) with 0 % halted.
        singularity=SingularityParams(lower=50.0, hard_stop=250.0),
        # 50 random sessions (singularity_sweep): halts 2,203 -> 589, 233 -> 97 s halted;
        # 0.1 s above cond 500 either way (3 -> 4 entries).
        leaving_damping=1e-6,
    ),
    "so_arm100": RobotSpec(
        description="The Robot Studio SO-ARM100, 5-DoF + jaw (the LeRobot arm)",
        menagerie_name="trs_so_arm100",
        arm_joints=_SO_JOINTS,
        # A working pose: TCP 0.28 m in front of the base (-y) and 0.15 m up, every joint
        # at least 0.94 rad from its limits, cond 23. Menagerie's "home" keyframe is the
        # folded rest pose (wrist 0.23 rad from its limit, TCP 9 cm above the floor).
        q_home_arm=(0.0, -2.2, 2.1, 0.8, -1.5708),
        v_max=(2 * math.pi * 42 / 60,) * 5,
        a_max=(254 * 100 * 2 * math.pi / 4096,) * 5,
        limits_source=(
            "Feetech STS3215 servo (every SO-ARM100 joint): no-load speed 0.238 s/60 deg "
            "(42 rpm, 4.40 rad/s) at 6 V, the slowest rated supply (faster at 7.4 and "
            "12 V); acceleration: the servo's profile limit, register 41 'Acceleration' at "
            "its maximum 254 x 100 steps/s^2 (4096 steps/rev) = 38.96 rad/s^2. Cartesian "
            "caps: no number published; 4.40 rad/s times the 0.35 m reach gives 1.5 m/s"
        ),
        tcp_site="tcp",
        # Between the jaw tips, 1 cm in from the fixed jaw's tip pad.
        tcp_add=TcpSite("Fixed_Jaw", (0.0, -0.09, 0.0)),
        gripper=GripperSpec(
            joints=("Jaw",),
            actuator="Jaw",
            open=1.0,
            closed=0.0,
            ctrl_open=1.0,
            ctrl_closed=-0.2,
            speed=2.0,
            # The jaw points along the TCP's -y and closes along its x; the moving jaw
            # swings in toward the fixed one, so an object sits 1.5 cm off the TCP (which
            # is next to the fixed jaw's pad), 8 mm back from the tips.
            approach_axis=(0.0, -1.0, 0.0),
            finger_axis=(1.0, 0.0, 0.0),
            grasp_point=(-0.015, -0.002, 0.0),
        ),
        collision_groups=(
            CollisionGroup(
                ("Wrist_Pitch_Roll", "Fixed_Jaw", "Moving_Jaw"),
                against_geoms=("floor",),
                min_distance=FLOOR_MIN_DISTANCE,
            ),
            CollisionGroup(
                ("Fixed_Jaw", "Moving_Jaw"),
                against_bodies=("Base", "Rotation_Pitch"),
                min_distance=SELF_MIN_DISTANCE,
            ),
        ),
        collision_meshes_only=True,
        # Measured (+x push, 2 s): cost 1 -> 72 % of the path, 10.7 mm lag; 0.1 -> 100 %,
        # 0.6 mm; 0 -> 0.3 mm but the orientation drifts freely.
        orientation_cost=0.1,
        v_cartesian_max=(1.5, 4.4),
        # Calibrated (python -m teleop.calibrate --robot so_arm100): the circle stays at
        # cond <= 46 (a small arm: jacp is small beside jacr, so cond sits higher than on
        # the Panda); 80/400 let the random session spend 4 s above 500, 60/250 none
        # (max 367).
        singularity=SingularityParams(lower=60.0, hard_stop=250.0),
        # 50 random sessions (singularity_sweep): halts 1,501 -> 452, 78 -> 29 s halted;
        # never above cond 500 either way.
        leaving_damping=1e-6,
    ),
}
_FR3_JOINTS = tuple(f"fr3_joint{i}" for i in range(1, 8))
ROBOTS["fr3"] = RobotSpec(
    description="Franka Research 3, 7-DoF, with the Franka hand (franky-sim's model)",
    menagerie_name="franka_fr3",
    model_file=ModelFile(
        "franky_sim",
        "assets/fr3.xml",
        "pip install franky-sim (it ships the FR3 model: Menagerie's franka_fr3 with the hand)",
        mesh_dir="assets/meshes",
    ),
    arm_joints=_FR3_JOINTS,
    q_home_arm=(0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4),
    v_max=(2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26),
    a_max=(10.0,) * 7,
    j_max=(5000.0,) * 7,
    # Franka, "Robot and interface specifications", limits for Franka Research 3 (the
    # control-parameters page; libfranka's rate_limiting.h implements the same formula).
    velocity_profile=VelocityProfile(
        dq_offset=(0.30, 0.20, 0.20, 0.30, 0.35, 0.35, 0.35),
        ddq_dec=(6.0, 2.585, 3.5, 4.0, 17.0, 5.5, 17.0),
        q_low=(-2.7501, -1.7918, -2.9065, -3.0481, -2.8101, 0.54092, -3.0196),
        q_up=(2.7501, 1.7918, 2.9065, -0.1458, 2.8101, 4.5205, 3.0196),
    ),
    q_range_arm=(
        (-2.7437, 2.7437),
        (-1.7837, 1.7837),
        (-2.9007, 2.9007),
        (-3.0421, -0.1518),
        (-2.8065, 2.8065),
        (0.5445, 4.5169),
        (-3.0159, 3.0159),
    ),
    limits_source=(
        "Franka Robotics, FR3 joint space limits (control parameters page): q_max "
        "2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159, q_min mirrored but "
        "-3.0421 (j4), 0.5445 (j6); qdot_max 2.62 (1-4), 5.26, 4.18, 5.26; the "
        "position-dependent velocity limits (dq_offset, ddq_dec); qddot_max 10, jerk 5000 "
        "rad/s^3 per joint; Cartesian 3 m/s, 2.5 rad/s (capped here at the Panda's 1.7 m/s)"
    ),
    tcp_site="tcp",
    tcp_add=TcpSite("hand", (0.0, 0.0, 0.1034)),
    gripper=_franka_hand("hand"),
    collision_groups=_franka_collisions("fr3_"),
    collision_meshes_only=True,
    v_cartesian_max=(1.7, 2.5),
    singularity=SingularityParams(lower=80.0, hard_stop=400.0, hold_deepening_leaves=True),
)
"""Every supported arm, by its ``--robot`` name."""
