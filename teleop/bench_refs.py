"""Reference implementations the benchmark measures ours against (no metrics, no safety).

- :class:`BareDLS`: the Day 3 lab's ten lines, ``mj_jacSite`` and a 6x6 solve;
- :class:`PlainMink`: ``mink.solve_ik`` with daqp and ``integrate_inplace``, as mink's
  examples do it (frame and posture task, position and velocity limits);
- :class:`DrakeDiffIK`: Drake's ``DoDifferentialInverseKinematics`` on the same Panda (the
  ``bench`` extra; Drake's MJCF parser rejects .stl meshes, so the model is stripped of
  meshes first, and the TCP is a fixed frame 0.1034 m along the hand's z).

- :class:`FixedWork`: no IK at all, the same forward kinematics and small matrix
  products every step: its p99/median is this machine's timing noise (interrupts, the
  other process on a 2-core VM), the floor under every tail ratio.
- :func:`clock_gaps`: the machine itself, a spinning clock's gaps (preemptions).
- :class:`RepeatedStep`: one of our own steps, from one state on one command, every
  step: identical work at the size of the QP step (its data and code evict from the
  caches as the QP's do, which the small fixed work does not), so its p99/median is
  the machine's noise as the QP step feels it.

Each has ``reset(q)`` and ``step(twist_world, dt)`` like the controllers.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import mink
import mujoco
import mujoco_menagerie as mm
import numpy as np

from controller import QPController, Robot

try:
    from pydrake.math import RigidTransform
    from pydrake.multibody.inverse_kinematics import (
        DifferentialInverseKinematicsParameters,
        DoDifferentialInverseKinematics,
    )
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import FixedOffsetFrame
except ImportError:  # the optional "bench" extra
    MultibodyPlant = None


class BareDLS:
    """``dq = J^T (J J^T + lambda^2 I)^-1 e`` toward a twist-integrated target, nothing else."""

    def __init__(self, robot: Robot, damping: float = 0.05):
        self.robot, self.damping = robot, damping
        self.data = mujoco.MjData(robot.model)
        self.jacp = np.zeros((3, robot.model.nv))
        self.jacr = np.zeros((3, robot.model.nv))

    def reset(self, q: np.ndarray) -> None:
        """Start at ``q``; the target is the TCP there."""
        self.data.qpos[:] = q
        mujoco.mj_kinematics(self.robot.model, self.data)
        self.p = self.data.site_xpos[self.robot.tcp_site_id].copy()
        self.R = self.data.site_xmat[self.robot.tcp_site_id].reshape(3, 3).copy()

    def step(self, twist: np.ndarray, dt: float) -> None:
        """One DLS step."""
        m, d, sid = self.robot.model, self.data, self.robot.tcp_site_id
        self.p = self.p + twist[:3] * dt
        w = twist[3:] * dt
        if w.any():
            quat = np.empty(4)
            mujoco.mju_axisAngle2Quat(quat, w / np.linalg.norm(w), np.linalg.norm(w))
            Rw = np.empty(9)
            mujoco.mju_quat2Mat(Rw, quat)
            self.R = Rw.reshape(3, 3) @ self.R
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacSite(m, d, self.jacp, self.jacr, sid)
        J = np.vstack([self.jacp, self.jacr])[:, self.robot.dof_idx]
        R_err = self.R @ d.site_xmat[sid].reshape(3, 3).T
        q_err = np.empty(4)
        mujoco.mju_mat2Quat(q_err, R_err.ravel())
        w_err = np.empty(3)
        mujoco.mju_quat2Vel(w_err, q_err, 1.0)
        e = np.r_[self.p - d.site_xpos[sid], w_err]
        dq = J.T @ np.linalg.solve(J @ J.T + self.damping**2 * np.eye(6), e)
        d.qpos[self.robot.qpos_idx] += dq


class PlainMink:
    """``mink.solve_ik`` (daqp through qpsolvers) and ``integrate_inplace``, no metrics."""

    def __init__(self, robot: Robot):
        self.ref = QPController(
            robot, acceleration_limits=False, collision_avoidance=False, singularity=None
        )
        self.robot = robot
        self.configuration = mink.Configuration(robot.model)
        self.frame = mink.FrameTask(
            robot.tcp_site, "site", position_cost=1.0, orientation_cost=1.0, lm_damping=1.0
        )
        posture = mink.PostureTask(robot.model, cost=self.ref.posture_task.cost.copy())
        posture.set_target(robot.q_home)
        self.tasks = [self.frame, posture]
        self.limits = [mink.ConfigurationLimit(robot.model, gain=0.95), self.ref.limits[1]]

    def reset(self, q: np.ndarray) -> None:
        """Start at ``q``."""
        self.configuration.update(q)
        self.T = self.configuration.get_transform_frame_to_world(self.robot.tcp_site, "site")

    def step(self, twist: np.ndarray, dt: float) -> None:
        """One step: target, solve, integrate."""
        self.T = mink.SE3.from_rotation_and_translation(
            mink.SO3.exp(twist[3:] * dt) @ self.T.rotation(), self.T.translation() + twist[:3] * dt
        )
        self.frame.set_target(self.T)
        v = mink.solve_ik(
            self.configuration, self.tasks, dt, "daqp", damping=0.0025, limits=self.limits
        )
        self.configuration.integrate_inplace(v, dt)


class DrakeDiffIK:
    """Drake's ``DoDifferentialInverseKinematics`` on the Panda (mesh-free copy)."""

    available = MultibodyPlant is not None

    def __init__(self, robot: Robot):
        self.robot = robot
        logging.getLogger("drake").setLevel(logging.ERROR)  # MJCF tags Drake ignores
        spec = mm.get(robot.spec.menagerie_name).spec()
        for geom in list(spec.geoms):
            if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
                spec.delete(geom)
        for mesh in list(spec.meshes):
            spec.delete(mesh)
        self.plant = MultibodyPlant(0.0)
        Parser(self.plant).AddModelsFromString(spec.to_xml(), "xml")
        body, pos = robot.spec.tcp_add.body, robot.spec.tcp_add.pos
        self.plant.AddFrame(
            FixedOffsetFrame("tcp", self.plant.GetFrameByName(body), RigidTransform(list(pos)))
        )
        self.plant.Finalize()
        self.frame = self.plant.GetFrameByName("tcp")
        self.context = self.plant.CreateDefaultContext()
        n = self.plant.num_positions()
        self.params = DifferentialInverseKinematicsParameters(n, self.plant.num_velocities())
        self.params.set_nominal_joint_position(robot.q_home[:n])
        self.params.set_joint_position_limits(
            (self.plant.GetPositionLowerLimits(), self.plant.GetPositionUpperLimits())
        )
        v = np.r_[robot.v_max, np.full(n - robot.n_arm, 0.2)]
        self.params.set_joint_velocity_limits((-v, v))

    def reset(self, q: np.ndarray) -> None:
        """Start at ``q``."""
        self.plant.SetPositions(self.context, q[: self.plant.num_positions()])

    def step(self, twist: np.ndarray, dt: float) -> None:
        """One step (Drake's spatial velocity is [w; v])."""
        self.params.set_time_step(dt)
        result = DoDifferentialInverseKinematics(
            self.plant, self.context, np.r_[twist[3:], twist[:3]], self.frame, self.params
        )
        if result.joint_velocities is not None:
            q = self.plant.GetPositions(self.context) + result.joint_velocities.ravel() * dt
            self.plant.SetPositions(self.context, q)


class FixedWork:
    """Identical work every step (kinematics and ``rounds`` 7x7 products): machine noise."""

    def __init__(self, robot: Robot, rounds: int = 100):
        self.robot = robot
        self.data = mujoco.MjData(robot.model)
        self.rounds = rounds
        self._m = np.full((7, 7), 0.1)

    def reset(self, q: np.ndarray) -> None:
        """Set the configuration (the work does not depend on it)."""
        self.data.qpos[:] = q

    def step(self, twist: np.ndarray, dt: float) -> None:
        """The same computation as every other step."""
        mujoco.mj_kinematics(self.robot.model, self.data)
        m = self._m
        for _ in range(self.rounds):
            m @ m


class RepeatedStep:
    """One controller step from one state on one command, every time: identical work.

    ``reset(q)`` drives ``ctrl`` from ``q`` through the stream's first ``at`` commands
    and keeps the configuration it reached; each ``step`` restores it, at rest
    (``ctrl.reset``, untimed), and takes the stream's next command from there. It times itself
    (``times_itself``: the step alone, not the restore) in ``step_time`` [s].
    """

    times_itself = True

    def __init__(self, ctrl, twists: list[np.ndarray], dt: float, at: int):
        self.ctrl, self.robot = ctrl, ctrl.robot
        self.twists, self.dt, self.at = twists, dt, at
        self.step_time = 0.0

    def reset(self, q: np.ndarray) -> None:
        """Reach the state every step starts from."""
        self.ctrl.reset(q)
        for twist in self.twists[: self.at]:
            self.ctrl.step(twist, self.dt)
        self.q_at = self.ctrl.q.copy()

    def step(self, twist: np.ndarray, dt: float) -> None:
        """The same step as every time (``twist``, ``dt``: ignored)."""
        self.ctrl.reset(self.q_at)
        t0 = time.perf_counter()
        self.ctrl.step(self.twists[self.at], self.dt)
        self.step_time = time.perf_counter() - t0


@dataclass(frozen=True)
class ClockGaps:
    """What a spinning clock saw of the machine: time taken from this process."""

    seconds: float
    """How long it spun [s]."""
    over_10us: float
    """Gaps between two readings longer than 10 us, per second."""
    over_60us: float
    """Gaps longer than 60 us (one such on a 68 us step nearly doubles it), per second."""
    lost_ms_per_s: float
    """Time in gaps over 10 us [ms per s]."""


def clock_gaps(seconds: float = 1.0, clock: Callable[[], float] = time.perf_counter) -> ClockGaps:
    """Spin on ``clock`` for ``seconds`` [s] and count the gaps between its readings (the
    process preempted: interrupts, the other tenants of a VM).
    """
    gaps = []
    start = last = clock()
    while last - start < seconds:
        now = clock()
        if now - last > 10e-6:
            gaps.append(now - last)
        last = now
    elapsed = last - start
    gaps_s = np.array(gaps)
    return ClockGaps(
        seconds=elapsed,
        over_10us=len(gaps) / elapsed,
        over_60us=float((gaps_s > 60e-6).sum()) / elapsed,
        lost_ms_per_s=1e3 * float(gaps_s.sum()) / elapsed,
    )
