"""A Franka arm through franky (libfranka's 1 kHz loop, Ruckig smoothing), or franky-sim.

Each tick sends the QP's arm velocity as an asynchronous ``JointVelocityMotion`` held for
``hold`` seconds: if the loop stalls, the motion ends and franky brings the arm to rest.
The measured joint state is read back every tick; the session turns a deviation from the
reference into a TrackingFault. A libfranka error (a reflex, a refused waypoint) is a
RobotFault with its message; ``recover`` (``recover_from_errors``) runs only when the
user asks. ``stop`` brings the arm to rest before the process exits.
"""

from __future__ import annotations

import socket

import numpy as np

from controller import Robot

from .base import Plant, PlantConnectionError, PlantError, RobotFault
from .limit_filter import LimitFilter

try:
    import franky
except ImportError:  # the "robot" extra: a clear error at start()
    franky = None

VELOCITY_HEADROOM = 0.9
"""The controllers' joint velocity limit as a fraction of what franky accepts."""

FRANKY_DYNAMICS_HEADROOM = 1.6
"""franky's relative dynamics factor over the controllers' (at most 1): franky's
smoothing must be able to accelerate harder than the controllers plan, or it cannot
catch up a lagging arm (measured on franky-sim with the same bound on both: the arm
overran a halt by 0.1 rad and tripped the tracking fault). franky's own acceleration
and jerk limits are first set to the arm's published ones (franky's built-in table is
the Panda's: 20 rad/s^2 on joint 7, above the FR3's 10), so the headroom never takes
franky past them."""

FCI_PORT = 1337
"""libfranka's TCP port on the robot (franky-sim listens on it too)."""


class FrankyPlant(Plant):
    """The FR3 (or franky-sim) at ``host``."""

    mode = "franky"
    is_real = True
    tracking_threshold = 0.05
    tracking_lag = 0.1
    """franky's velocity motions (Ruckig) and the arm's servo follow a change of the
    commanded velocity about 40-100 ms late (measured on franky-sim in a stretch halt)."""

    def __init__(
        self,
        robot: Robot,
        host: str,
        realtime: bool = True,
        limit_filter: bool = True,
        hold: float = 0.05,
        connect_timeout: float = 3.0,
        feedback_gain: float = 5.0,
        dynamics_factor: float = 0.5,
        tracking_threshold: float = 0.05,
    ):
        if robot.spec.velocity_profile is None or robot.spec.j_max is None:
            raise PlantError(
                f"--plant franky drives a Franka arm: use --robot fr3 (not {robot.name})"
            )
        super().__init__(robot)
        self.host = host
        self.realtime = realtime
        self.filter = LimitFilter(robot) if limit_filter else None
        self.hold = hold
        self.max_step = hold  # past it the motion has ended and franky stops the arm
        self.feedback_gain = feedback_gain
        """[1/s]: the velocity sent is the reference's plus this times the position error
        (reference minus measured, both at the time of the last reading), so the arm
        converges onto the reference instead of lagging it by the pipeline's latency."""
        self._q_ref_at_reading: np.ndarray | None = None
        """The arm reference [rad] for the moment of the last reading (the start of the
        interval the last command covered). Comparing the reading with the newest
        reference instead, a tick or two ahead, biased the command by gain x dt x v:
        franky-sim's arm ran 8 % faster than the reference at the velocity cap and drifted
        0.05 rad ahead."""
        self.connect_timeout = connect_timeout
        self.tracking_threshold = tracking_threshold
        self.dynamics_factor = dynamics_factor
        """Fraction of the published velocity and acceleration limits the controllers may
        use on the arm, like franky's relative dynamics factor (its examples use 0.05-0.2
        for first runs): the published limits are necessary conditions, not a comfortable
        operating point."""
        self.franky_robot = None
        self.gripper = None
        self._gripper_closed = False
        self.commands_sent = 0

    def start(self) -> None:
        """Connect; PlantConnectionError within ``connect_timeout`` if unreachable."""
        if franky is None:
            raise PlantError("--plant franky needs franky: pip install franky-control")
        try:
            with socket.create_connection((self.host, FCI_PORT), timeout=self.connect_timeout):
                pass
        except OSError as exc:
            raise PlantConnectionError(
                f"cannot reach the robot at {self.host}:{FCI_PORT} within "
                f"{self.connect_timeout:g} s ({exc.strerror or exc}): check the network cable "
                "and address, that FCI is enabled in Desk and the brakes are open"
            ) from None
        config = franky.RealtimeConfig.Enforce if self.realtime else franky.RealtimeConfig.Ignore
        try:
            self.franky_robot = franky.Robot(self.host, realtime_config=config)
        except Exception as exc:
            raise PlantConnectionError(f"franky could not connect to {self.host}: {exc}") from None
        try:
            self.gripper = franky.Gripper(self.host)
        except Exception:
            self.gripper = None  # an arm without a hand (or a hand that is off)
        # Command nothing the client would refuse: the tighter of the registry's and
        # franky's own joint velocity limits (the controllers are built on plant.robot).
        # franky's own motions (its smoothing, the final stop) at the same fraction: its
        # built-in limits are the Panda's (12.5 rad/s^2 on joint 4, above the FR3's 10).
        fr = self.franky_robot
        spec = self.robot.spec
        a_arm = np.minimum(np.asarray(fr.joint_acceleration_limit.max, float), spec.a_max)
        fr.joint_acceleration_limit.set(a_arm.tolist())
        fr.joint_jerk_limit.set(
            np.minimum(np.asarray(fr.joint_jerk_limit.max, float), spec.j_max).tolist()
        )
        franky_factor = min(1.0, FRANKY_DYNAMICS_HEADROOM * self.dynamics_factor)
        fr.relative_dynamics_factor = franky_factor
        franky_max = np.asarray(fr.joint_velocity_limit.max, float)
        # The filter allows franky's whole envelope; the controllers plan at 90 % of its
        # velocity and at 1/1.6 of its acceleration, so the feedback term has room to pull
        # a lagging arm back (measured on franky-sim: with the filter at the controllers'
        # own bounds, the arm overran a halt from 1.7 rad/s by 0.05 rad, the feedback
        # clipped away; at the velocity cap the lag grew into a tracking fault).
        envelope = self.robot.with_limits(franky_max, franky_factor, a_arm)
        if self.filter is not None:
            self.filter = LimitFilter(envelope)
        self.robot = self.robot.with_limits(
            VELOCITY_HEADROOM * franky_max, self.dynamics_factor, a_arm
        )
        self._read()

    def _read(self) -> None:
        try:
            state = self.franky_robot.current_joint_state
        except Exception as exc:
            raise PlantConnectionError(f"lost the connection to {self.host}: {exc}") from None
        self.data.qpos[self.robot.qpos_idx] = state.position
        self.data.qvel[self.robot.dof_idx] = state.velocity

    @property
    def measured_qdot_arm(self) -> np.ndarray:
        """The measured arm joint velocities [rad/s]."""
        return self.data.qvel[self.robot.dof_idx].copy()

    def reset(self, q: np.ndarray) -> None:
        """A real arm cannot be teleported: read where it is (the session starts there)."""
        self._read()
        self._q_ref_at_reading = self.data.qpos[self.robot.qpos_idx].copy()
        if self.filter is not None:
            self.filter.reset(self.measured_qdot_arm)

    def apply(self, q: np.ndarray, qdot: np.ndarray, dt: float, gripper_closed: bool) -> None:
        """Send the arm velocity (through the limit filter) and read the measured state."""
        idx = self.robot.qpos_idx
        v_ref = v = np.asarray(qdot, float)[self.robot.dof_idx]
        if self._q_ref_at_reading is not None:
            v = v + self.feedback_gain * (self._q_ref_at_reading - self.data.qpos[idx])
        if self.filter is not None:
            v = self.filter(self.measured_q, v, dt)
        try:
            self.franky_robot.move(
                franky.JointVelocityMotion(v, duration=franky.Duration(int(self.hold * 1000))),
                asynchronous=True,
            )
        except Exception as exc:  # a reflex, a refused waypoint, a lost connection
            raise RobotFault(f"the robot refused the command: {exc}") from None
        self.commands_sent += 1
        if self.gripper is not None and gripper_closed != self._gripper_closed:
            self._gripper_closed = gripper_closed
            gripper = self.robot.spec.gripper
            width = 2 * (gripper.closed if gripper_closed else gripper.open)
            self.gripper.move_async(width, 0.05)
        self._read()
        self._q_ref_at_reading = q[idx] - v_ref * dt
        self.data.qpos[self.robot.gripper_qpos_idx] = self.gripper_qpos

    def clock(self) -> float | None:
        """The robot's time [s] from libfranka's state (franky-sim's simulated time)."""
        if self.franky_robot is None:
            return None
        try:
            return float(self.franky_robot.state.time.to_sec())
        except Exception as exc:
            raise PlantConnectionError(f"lost the connection to {self.host}: {exc}") from None

    def recover(self) -> None:
        """``recover_from_errors`` (the user asked for it)."""
        if self.franky_robot is not None:
            self.franky_robot.recover_from_errors()

    def stop(self) -> None:
        """Bring the arm to rest (a stop motion, joined) and drop the connection."""
        robot, self.franky_robot = self.franky_robot, None
        if robot is None:
            return
        try:
            robot.move(franky.JointVelocityStopMotion(), asynchronous=True)
            robot.join_motion(timeout=5.0)
        except Exception:
            try:
                robot.stop()  # the stop motion itself failed: libfranka's own stop
            except Exception:
                pass  # the connection is gone: the robot's own watchdog stops it
