"""One teleop session: the per-tick logic shared by every device, script and replay.

The session consumes a :class:`~teleop.devices.CommandSource` and nothing else: each
tick it polls the source, applies the actions, the speed scale and the command frame,
steps the active controller, drives the plant and logs the row.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import mujoco
import numpy as np

from controller import Controller, Robot, Status, StepResult

from .devices.base import CommandSource, DeviceCommand
from .devices.script import ScriptSource
from .episodes import OUTCOMES, Episodes
from .keymap import Action, Speeds
from .plants import KinematicPlant, Plant, TrackingFault
from .session_log import SessionLog

MIN_CLOCK_STEP = 0.001
"""Shortest step on a plant's clock [s] (libfranka's cycle): a clock that did not move
still gets a valid step."""


@dataclass
class SessionState:
    """Operator-facing state changed by actions (read by the HUD)."""

    active: str
    speed_scale: float = 1.0
    frame: str = "world"
    paused: bool = False
    homing: bool = False
    gripper_closed: bool = False
    device_status: str = "ok"
    """The command source's status ("ok", "device lost")."""
    quit_requested: bool = False
    task_status: str = ""
    """The episode row of the HUD (empty without a scene)."""
    switches: list[tuple[float, str]] = field(default_factory=list)
    """(time [s], controller switched to)."""


class Session:
    """Per-tick teleop logic: command source -> twist -> controller step -> plant -> log row."""

    def __init__(
        self,
        robot: Robot,
        controllers: dict[str, Controller],
        active: str,
        source: CommandSource | None = None,
        rate: float = 60.0,
        plant: Plant | None = None,
        speeds: Speeds | None = None,
        meta: dict | None = None,
        q_start: np.ndarray | None = None,
        episodes: Episodes | None = None,
    ):
        self.robot = robot
        self.controllers = controllers
        self.state = SessionState(active=active)
        self.dt = 1.0 / rate
        self.plant = plant or KinematicPlant(robot)
        self.speeds = speeds or Speeds()
        self.source = source or ScriptSource([])
        self.t = 0.0
        self.last: StepResult | None = None
        self._wall0 = time.monotonic()
        self.log = SessionLog(
            dict(
                meta or {},
                robot=robot.name,
                rate=rate,
                dt=self.dt,
                sim=self.plant.mode,
                wall0_monotonic=self._wall0,
                device=getattr(self.source, "device", self.source.name),
                raw_names=list(self.source.raw_names),
            )
        )
        q_start = robot.q_home if q_start is None else np.asarray(q_start, float)
        self.plant.reset(q_start)
        if self.plant.is_real:  # a real arm starts where it is, and keeps that posture
            q_start = self.plant.measured_q
        for ctrl in controllers.values():
            ctrl.reset(q_start)
            if self.plant.is_real and hasattr(ctrl, "set_posture_target"):
                ctrl.set_posture_target(q_start)
        self._clock_last: float | None = None
        """The plant's clock at the last tick [s] (None: none yet, or no clock)."""
        self.max_deviation = 0.0
        """Largest measured-vs-reference arm joint deviation so far [rad]."""
        lag_ticks = 1 + int(np.ceil(self.plant.tracking_lag / self.dt - 1e-9))
        self._recent: deque[np.ndarray] = deque([q_start[robot.qpos_idx].copy()], lag_ticks)
        """The references the plant may be at by now: the previous tick's (the command
        sent this tick moves the arm during the next interval) and those of the plant's
        allowed lag before it."""
        self.episodes = episodes
        self._state_size = (
            mujoco.mj_stateSize(self.plant.model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
            if self.plant.mode == "physics"
            else 0
        )
        """Length of the full physics state logged each tick (0: a plant without one)."""
        if episodes is not None:
            self._new_episode()

    def _new_episode(self) -> None:
        """Arm home at rest, gripper open, the scene's objects drawn anew."""
        robot, s = self.robot, self.state
        q = robot.q_home.copy()
        self.plant.reset(q)
        self.plant.gripper_qpos = robot.gripper_open
        draw = self.episodes.scene.reset(self.plant.model, self.plant.data, self.episodes.rng)
        for ctrl in self.controllers.values():
            ctrl.reset(q)
        self._recent.clear()
        self._recent.append(q[robot.qpos_idx].copy())
        s.gripper_closed = s.homing = False
        self.episodes.begin(len(self.log), draw)
        s.task_status = self.episodes.status_text()

    def close(self) -> None:
        """The session ends: record any running episode and put the episodes in the meta."""
        if self.episodes is not None:
            self.episodes.close(len(self.log))
            self.log.meta.update(self.episodes.meta())

    @property
    def controller(self) -> Controller:
        """The active controller."""
        return self.controllers[self.state.active]

    def _apply_action(self, action: Action) -> None:
        s = self.state
        if action is Action.GRIPPER:
            s.gripper_closed = not s.gripper_closed
        elif action is Action.HOME:
            s.homing = True
        elif action is Action.SWITCH_CONTROLLER:
            names = list(self.controllers)
            new = names[(names.index(s.active) + 1) % len(names)]
            old = self.controller
            self.controllers[new].reset(
                old.q, target=old.target.T_world_target, qdot_arm=old.qdot_arm
            )
            s.active = new
            s.switches.append((self.t, new))
        elif action is Action.SWITCH_FRAME:
            s.frame = "tool" if s.frame == "world" else "world"
        elif action is Action.PAUSE:
            s.paused = not s.paused
        elif action is Action.FASTER:
            s.speed_scale = min(s.speed_scale * self.speeds.scale_step, self.speeds.scale_max)
        elif action is Action.SLOWER:
            s.speed_scale = max(s.speed_scale / self.speeds.scale_step, self.speeds.scale_min)
        elif action is Action.QUIT:
            s.quit_requested = True
        elif action is Action.RECOVER:
            self.plant.recover()
        elif action in OUTCOMES and self.episodes is not None:
            self.episodes.end(len(self.log), action)
            self._new_episode()

    def command_twist(self, cmd: DeviceCommand) -> np.ndarray:
        """World twist [m/s, rad/s] for a device command at the current scale and frame."""
        if cmd.in_world:
            return np.asarray(cmd.twist, float)
        s = self.state
        twist = np.asarray(cmd.twist, float) * s.speed_scale
        if s.frame == "tool":
            R_world_tcp = self.controller.T_world_tcp.rotation().as_matrix()
            twist = np.r_[R_world_tcp @ twist[:3], R_world_tcp @ twist[3:]]
        return twist

    def tick(self) -> StepResult:
        """Poll the command source once and run one control tick on its command."""
        return self.step(self.source.poll(self.t))

    def step(self, cmd: DeviceCommand) -> StepResult:
        """Run one control tick on a device command and log it.

        A command that is not ``fresh`` (input stalled, device lost) makes the controller
        repeat the last command for its timeout, then brake.
        """
        actions = tuple(cmd.actions)
        for action in actions:
            self._apply_action(action)
        s = self.state
        s.device_status = cmd.status
        twist = self.command_twist(cmd)
        if s.paused:
            twist = np.zeros(6)
        if s.homing and np.any(twist != 0.0):
            s.homing = False  # any motion command takes over
        ctrl = self.controller
        dt = self._step_dt()
        finger = self.plant.move_gripper(s.gripper_closed, dt)
        if (
            len(self.robot.gripper_qpos_idx)
            and abs(ctrl.q[self.robot.gripper_qpos_idx[0]] - finger) > 1e-12
        ):
            ctrl.set_gripper(finger)
        if s.homing:
            r = ctrl.move_toward(self.robot.q_home, dt)
            s.homing = r.status is Status.HOMING
        else:
            r = ctrl.step(twist if cmd.fresh else None, dt)
        self.plant.apply(r.q, r.qdot, dt, s.gripper_closed)
        if self.episodes is not None:
            self.episodes.success_now = self.episodes.scene.success(
                self.plant.model, self.plant.data, s.gripper_closed
            )
            s.task_status = self.episodes.status_text()
        self._log(r, cmd, twist)
        self._check_tracking(r)
        self.t += dt
        self.last = r
        return r

    def _step_dt(self) -> float:
        """The step of this tick [s]: ``dt``, or on a plant with its own clock the time
        that passed on it since the last tick (at least one 1 kHz cycle, at most the
        plant's ``max_step``).

        A loop slower than its rate (the viewer in software GL: 15-17 Hz under Xvfb)
        would otherwise plan dt of motion per tick while the arm moved for the whole
        tick, and a simulator starved of CPU (franky-sim beside that viewer on 2 cores:
        17 ms of its time in 65 ms) would fall behind a reference planned on the wall
        clock: both ended in a tracking fault on franky-sim.
        """
        now = self.plant.clock()
        if now is None:
            return self.dt
        last, self._clock_last = self._clock_last, now
        if last is None:
            return self.dt
        dt = max(now - last, MIN_CLOCK_STEP)
        return dt if self.plant.max_step is None else min(dt, self.plant.max_step)

    def _check_tracking(self, r: StepResult) -> None:
        """Closed loop on the measured state: a TrackingFault past the plant's threshold.

        The measured joints are compared with the recent references (the previous tick's
        and those within the plant's ``tracking_lag``), and the nearest counts: an arm
        that follows the reference path late passes, one that leaves it does not.
        """
        threshold = self.plant.tracking_threshold
        if threshold is None:
            return
        measured = self.plant.measured_q[self.robot.qpos_idx]
        deviations = np.abs(np.asarray(self._recent) - measured)
        nearest = int(deviations.max(axis=1).argmin())
        deviation = deviations[nearest]
        self._recent.append(r.q[self.robot.qpos_idx].copy())
        worst = float(deviation.max())
        self.max_deviation = max(self.max_deviation, worst)
        if worst > threshold:
            joint = self.robot.arm_joints[int(deviation.argmax())]
            lag = self.plant.tracking_lag
            raise TrackingFault(
                f"tracking fault: {joint} is {worst:.3f} rad from the commanded reference "
                f"(threshold {threshold:g} rad"
                + (f", allowed lag {lag:g} s" if lag else "")
                + "); the arm was stopped"
            )

    def _log(self, r: StepResult, cmd: DeviceCommand, twist: np.ndarray) -> None:
        p_tcp, quat_tcp = self.controller.tcp_pose_arrays()
        target = r.target_wxyz_xyz
        s = self.state
        self.log.append(
            {
                "t": self.t,
                "wall": time.monotonic() - self._wall0,
                "held": "+".join(cmd.keys),
                "actions": "+".join(a.value for a in cmd.actions),
                "twist_cmd": twist,
                "fresh": float(cmd.fresh),
                "raw": np.asarray(cmd.raw, float),
                "device_status": cmd.status,
                "twist_applied": r.twist_applied,
                "q": r.q,
                "qdot": r.qdot,
                "q_plant": self.plant.measured_q,
                "tcp_pos": p_tcp,
                "tcp_quat": quat_tcp,
                "target_pos": target[4:],
                "target_quat": target[:4],
                "cond": r.cond,
                "sigma_min": r.sigma_min,
                "manipulability": r.manipulability,
                "pos_error": r.pos_error,
                "rot_error": r.rot_error,
                "limit_margin": r.limit_margin,
                "vel_ratio": r.vel_ratio,
                "solve_time": r.solve_time,
                "controller": s.active,
                "status": r.status.value,
                "speed_scale": s.speed_scale,
                "frame": s.frame,
                "gripper_closed": float(s.gripper_closed),
                **self._scene_fields(),
            }
        )

    def _scene_fields(self) -> dict:
        """The full physics state of a simulated plant, and the episode columns."""
        fields = {}
        if self._state_size:
            state = np.empty(self._state_size)  # a new row each tick: the log keeps it
            mujoco.mj_getState(
                self.plant.model, self.plant.data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS
            )
            fields["state"] = state
        if self.episodes is not None:
            fields["episode"] = float(self.episodes.current.index)
            fields["success"] = float(self.episodes.success_now)
        return fields
