"""One teleop session: the per-tick logic shared by the keyboard app, scripts and replays."""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from controller import Controller, Robot, Status, StepResult

from .keymap import Action, Speeds, twist_from_keys
from .plant import Plant
from .session_log import SessionLog


@dataclass
class SessionState:
    """Operator-facing state changed by actions (read by the HUD)."""

    active: str
    speed_scale: float = 1.0
    frame: str = "world"
    paused: bool = False
    homing: bool = False
    gripper_closed: bool = False
    switches: list[tuple[float, str]] = field(default_factory=list)
    """(time [s], controller switched to)."""


class Session:
    """Per-tick teleop logic: inputs -> twist -> controller step -> plant -> log row."""

    def __init__(
        self,
        robot: Robot,
        controllers: dict[str, Controller],
        active: str,
        rate: float = 60.0,
        plant: Plant | None = None,
        speeds: Speeds | None = None,
        meta: dict | None = None,
        q_start: np.ndarray | None = None,
    ):
        self.robot = robot
        self.controllers = controllers
        self.state = SessionState(active=active)
        self.dt = 1.0 / rate
        self.plant = plant or Plant(robot)
        self.speeds = speeds or Speeds()
        self.t = 0.0
        self.last: StepResult | None = None
        self._wall0 = time.monotonic()
        self.log = SessionLog(
            dict(meta or {}, robot=robot.name, rate=rate, dt=self.dt, sim=self.plant.mode)
        )
        q_start = robot.q_home if q_start is None else np.asarray(q_start, float)
        for ctrl in controllers.values():
            ctrl.reset(q_start)
        self.plant.reset(q_start)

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

    def command_twist(self, held: Iterable[str]) -> np.ndarray:
        """World twist for the held keys at the current speed scale and command frame."""
        s = self.state
        twist = twist_from_keys(
            held, self.speeds.linear * s.speed_scale, self.speeds.angular * s.speed_scale
        )
        if s.frame == "tool":
            R_world_tcp = self.controller.T_world_tcp.rotation().as_matrix()
            twist = np.r_[R_world_tcp @ twist[:3], R_world_tcp @ twist[3:]]
        return twist

    def tick(
        self,
        held: Iterable[str] = (),
        actions: Iterable[Action] = (),
        twist_world: np.ndarray | None = None,
        fresh: bool = True,
    ) -> StepResult:
        """Run one control tick and log it.

        Args:
            held: Held key tokens (mapped to a twist unless ``twist_world`` is given).
            actions: Actions fired this tick.
            twist_world: World twist [m/s, rad/s] overriding the keys (scripts, replays).
            fresh: False if no fresh command arrived this tick (input stalled or its
                thread died): the controller repeats the last command, then times out.

        """
        held = tuple(sorted(held))
        actions = tuple(actions)
        for action in actions:
            self._apply_action(action)
        s = self.state
        twist = self.command_twist(held) if twist_world is None else np.asarray(twist_world, float)
        if s.paused:
            twist = np.zeros(6)
        if s.homing and np.any(twist != 0.0):
            s.homing = False  # any motion command takes over
        ctrl = self.controller
        finger = self.plant.move_gripper(s.gripper_closed, self.dt)
        if (
            len(self.robot.gripper_qpos_idx)
            and abs(ctrl.q[self.robot.gripper_qpos_idx[0]] - finger) > 1e-12
        ):
            ctrl.set_gripper(finger)
        if s.homing:
            r = ctrl.move_toward(self.robot.q_home, self.dt)
            s.homing = r.status is Status.HOMING
        else:
            r = ctrl.step(twist if fresh else None, self.dt)
        self.plant.apply(r.q, self.dt, s.gripper_closed)
        self._log(r, held, actions, twist, fresh)
        self.t += self.dt
        self.last = r
        return r

    def _log(self, r: StepResult, held, actions, twist, fresh: bool) -> None:
        p_tcp, quat_tcp = self.controller.tcp_pose_arrays()
        target = r.target_wxyz_xyz
        s = self.state
        self.log.append(
            {
                "t": self.t,
                "wall": time.monotonic() - self._wall0,
                "held": "+".join(held),
                "actions": "+".join(a.value for a in actions),
                "twist_cmd": twist,
                "fresh": float(fresh),
                "twist_applied": r.twist_applied,
                "q": r.q,
                "qdot": r.qdot,
                "q_plant": self.plant.data.qpos.copy(),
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
            }
        )
