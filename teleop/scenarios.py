"""Named A/B scenarios: a start configuration and a twist stream at a fixed rate.

Every scenario is deterministic (the random one is seeded). Twists are world-frame
``[v; w]`` in [m/s, rad/s].
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from controller import Robot

from .devices.base import FULL_SPEED
from .keymap import MOTION_KEYS, twist_from_keys
from .scripts import ScriptTick, circle, stretch


@dataclass(frozen=True)
class Scenario:
    """A documented command stream for A/B runs."""

    name: str
    description: str
    ticks: list[ScriptTick]
    q_start_arm: tuple[float, ...] | None = None
    """Arm configuration to start from; None = the robot's home."""

    def q_start(self, robot: Robot) -> np.ndarray:
        """Full start configuration (nq,)."""
        q = robot.q_home.copy()
        if self.q_start_arm is not None:
            q[robot.qpos_idx] = self.q_start_arm
        return q


def _twist(rate: float, seconds: float, twist: list[float]) -> list[ScriptTick]:
    return [ScriptTick(twist=np.array(twist, dtype=float)) for _ in range(round(seconds * rate))]


def random_teleop(rate: float, seconds: float = 180.0, seed: int = 0) -> list[ScriptTick]:
    """Random held keys: every 0.3-2 s, 0-2 motion keys (translation and rotation mixed)."""
    rng = np.random.default_rng(seed)
    keys = sorted(MOTION_KEYS)
    ticks: list[ScriptTick] = []
    n_total = round(seconds * rate)
    while len(ticks) < n_total:
        held = tuple(rng.choice(keys, size=rng.integers(0, 3), replace=False).tolist())
        twist = twist_from_keys(held, *FULL_SPEED)
        n = round(rng.uniform(0.3, 2.0) * rate)
        ticks += [ScriptTick(held=held, twist=twist) for _ in range(n)]
    return ticks[:n_total]


def _keys_to_twists(ticks: list[ScriptTick]) -> list[ScriptTick]:
    """Resolve held keys to world twists (scale 1), so both controllers get identical twists."""
    return [
        t
        if t.twist is not None
        else ScriptTick(held=t.held, twist=twist_from_keys(t.held, *FULL_SPEED))
        for t in ticks
    ]


@dataclass(frozen=True)
class SingularStart:
    """A robot-specific scenario as data: a start configuration and twist segments."""

    description: str
    q_start_arm: tuple[float, ...]
    segments: tuple[tuple[float, tuple[float, ...]], ...]
    """(seconds, world twist [m/s, rad/s]) pairs, played in order."""


SINGULAR_SCENARIOS: dict[str, dict[str, SingularStart]] = {
    "panda": {
        "wrist_flip": SingularStart(
            "From joint 6 = 0.4 rad, pitch (+y, 0.5 rad/s) for 3 s: drives joint 6 "
            "through 0 into its lower limit (-0.0175 rad), then back.",
            (0.0, 0.0, 0.0, -1.8, 0.0, 0.4, 0.785),
            ((3.0, (0, 0, 0, 0, 0.5, 0)), (2.0, (0, 0, 0, 0, -0.5, 0))),
        ),
        "base_axis": SingularStart(
            "Move -x over the base axis (2 s), then up (+z) 5 s with the arm "
            "stretching above its shoulder (shoulder singularity).",
            (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4),
            ((2.0, (-0.15, 0, 0, 0, 0, 0)), (5.0, (0, 0, 0.15, 0, 0, 0))),
        ),
    },
    "ur5e": {
        "wrist": SingularStart(
            "From wrist 2 = -0.3 rad (home otherwise), rotate about world +x (wrist 2's "
            "axis there) at 0.3 rad/s for 3 s: wrist 2 is driven through 0 (wrist 1 and 3 "
            "aligned), then back.",
            (-math.pi / 2, -math.pi / 2, math.pi / 2, -math.pi / 2, -0.3, 0.0),
            ((3.0, (0, 0, 0, 0.3, 0, 0)), (2.0, (0, 0, 0, -0.3, 0, 0))),
        ),
        "elbow": SingularStart(
            "From elbow = 0.25 rad (arm nearly straight up), push up (+z, 0.1 m/s) for "
            "3 s into the stretched elbow, then rotate about x, then back down.",
            (-math.pi / 2, -math.pi / 2, 0.25, -math.pi / 2, -math.pi / 2, 0.0),
            (
                (3.0, (0, 0, 0.1, 0, 0, 0)),
                (2.0, (0, 0, 0, 0.4, 0, 0)),
                (2.0, (0, 0, -0.1, 0, 0, 0)),
            ),
        ),
        "shoulder": SingularStart(
            "From 0.15 rad off the shoulder singularity (wrist centre near the base "
            "axis), move -x at 0.05 m/s for 5 s across the base axis, then back.",
            (-math.pi / 2, -2.70, 2.2555, -math.pi / 2, -math.pi / 2, 0.0),
            ((5.0, (-0.05, 0, 0, 0, 0, 0)), (3.0, (0.05, 0, 0, 0, 0, 0))),
        ),
    },
    "so_arm100": {
        "wrist_pitch": SingularStart(
            "Wrist pitched back with the TCP 6 cm off the base axis (the singularity where "
            "the base rotation only spins it is at 4.5 cm): move toward and across the "
            "axis (+y, 0.04 m/s) for 4 s, rotate, then back.",
            (0.0, -2.70, 1.876, -0.583, -1.5708),
            (
                (4.0, (0, 0.04, 0, 0, 0, 0)),
                (2.0, (0, 0, 0, 0.5, 0, 0)),
                (3.0, (0, -0.04, 0, 0, 0, 0)),
            ),
        ),
    },
}
"""Each arm's own singular scenarios (the common ones are built for every arm)."""


def _yaw(robot: Robot) -> np.ndarray:
    """Rotation about z taking the robot's +x-facing scenarios to where its home TCP is."""
    data = mujoco.MjData(robot.model)
    data.qpos[:] = robot.q_home
    mujoco.mj_kinematics(robot.model, data)
    x, y = data.site_xpos[robot.tcp_site_id][:2]
    theta = math.atan2(y, x) if math.hypot(x, y) > 1e-6 else 0.0
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rotated(ticks: list[ScriptTick], R: np.ndarray) -> list[ScriptTick]:
    if np.allclose(R, np.eye(3)):
        return ticks
    return [
        ScriptTick(held=t.held, twist=np.r_[R @ t.twist[:3], R @ t.twist[3:]], fresh=t.fresh)
        for t in ticks
    ]


def build_scenarios(rate: float, robot: Robot | None = None) -> dict[str, Callable[[], Scenario]]:
    """Scenario factories by name: the common ones, then the robot's singular ones.

    The common scenarios are written for an arm reaching along +x; they are turned about
    z toward the robot's home TCP (the Panda's is on +x: unchanged).
    """
    R = np.eye(3) if robot is None else _yaw(robot)
    factories = {
        name: (lambda make=make: _turned(make(), R)) for name, make in _common(rate).items()
    }
    for name, start in SINGULAR_SCENARIOS.get("panda" if robot is None else robot.name, {}).items():
        factories[name] = lambda name=name, start=start: Scenario(
            name,
            start.description,
            [
                tick
                for seconds, twist in start.segments
                for tick in _twist(rate, seconds, list(twist))
            ],
            q_start_arm=start.q_start_arm,
        )
    return factories


def random_session(rate: float, robot: Robot, seed: int, seconds: float = 180.0) -> Scenario:
    """The random scenario with another seed, turned toward the robot as the others are."""
    return _turned(_random(rate, f"random seed {seed}", seconds, seed), _yaw(robot))


def _turned(scenario: Scenario, R: np.ndarray) -> Scenario:
    return Scenario(scenario.name, scenario.description, _rotated(scenario.ticks, R))


def scenario_names(robot_name: str = "panda") -> tuple[str, ...]:
    """Every scenario name for a robot, in the summary table's order."""
    return (*COMMON_NAMES, *SINGULAR_SCENARIOS.get(robot_name, {}))


COMMON_NAMES = ("circle", "stretch", "up", "floor", "random")


def _common(rate: float) -> dict[str, Callable[[], Scenario]]:
    """Scenarios for every arm, written for an arm reaching along +x."""
    return {
        "circle": lambda: Scenario(
            "circle",
            "A 0.10 m/s circle of radius 8 cm in the vertical plane in front of the robot.",
            _keys_to_twists(circle(rate)),
        ),
        "stretch": lambda: Scenario(
            "stretch",
            "Hold the outward push (W on the Panda) 5.5 s to full extension, then rotate "
            "about the two horizontal axes, then back: the Day 3 lab's recipe for a cond(J) "
            "spike.",
            _keys_to_twists(stretch(rate)),
        ),
        "up": lambda: Scenario(
            "up",
            "Straight up (+z, 0.15 m/s) for 6 s into the workspace edge, then down.",
            _twist(rate, 6.0, [0, 0, 0.15, 0, 0, 0]) + _twist(rate, 2.0, [0, 0, -0.15, 0, 0, 0]),
        ),
        "floor": lambda: Scenario(
            "floor",
            "Push down (-z, 0.15 m/s) for 5 s, into the floor, then slide sideways.",
            _twist(rate, 5.0, [0, 0, -0.15, 0, 0, 0]) + _twist(rate, 2.0, [0, 0.1, 0, 0, 0, 0]),
        ),
        "random": lambda: _random(rate, "random"),
    }


def _random(rate: float, name: str, seconds: float = 180.0, seed: int = 0) -> Scenario:
    """Random held keys for an arm reaching along +x."""
    length = "3 minutes" if seconds == 180.0 else f"{seconds:g} s"
    return Scenario(
        name,
        f"{length} of random held keys (0-2 at a time, 0.3-2 s each), seed {seed}.",
        random_teleop(rate, seconds, seed),
    )
