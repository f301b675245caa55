"""Named A/B scenarios: a start configuration and a twist stream at a fixed rate.

Every scenario is deterministic (the random one is seeded). Twists are world-frame
``[v; w]`` in [m/s, rad/s].
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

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


def build_scenarios(rate: float) -> dict[str, Callable[[], Scenario]]:
    """Scenario factories by name."""
    return {
        "circle": lambda: Scenario(
            "circle",
            "A 0.10 m/s circle of radius 8 cm in the y-z plane in front of the robot.",
            _keys_to_twists(circle(rate)),
        ),
        "stretch": lambda: Scenario(
            "stretch",
            "Hold +x (W) 5.5 s to full extension, then rotate about x and y, "
            "then back: the Day 3 lab's recipe for a cond(J) spike.",
            _keys_to_twists(stretch(rate)),
        ),
        "up": lambda: Scenario(
            "up",
            "Straight up (+z, 0.15 m/s) for 6 s into the workspace edge, then down.",
            _twist(rate, 6.0, [0, 0, 0.15, 0, 0, 0]) + _twist(rate, 2.0, [0, 0, -0.15, 0, 0, 0]),
        ),
        "wrist_flip": lambda: Scenario(
            "wrist_flip",
            "From joint 6 = 0.4 rad, pitch (+y, 0.5 rad/s) for 3 s: drives joint 6 "
            "through 0 into its lower limit (-0.0175 rad), then back.",
            _twist(rate, 3.0, [0, 0, 0, 0, 0.5, 0]) + _twist(rate, 2.0, [0, 0, 0, 0, -0.5, 0]),
            q_start_arm=(0.0, 0.0, 0.0, -1.8, 0.0, 0.4, 0.785),
        ),
        "base_axis": lambda: Scenario(
            "base_axis",
            "Move -x over the base axis (2 s), then up (+z) 5 s with the arm "
            "stretching above its shoulder (shoulder singularity).",
            _twist(rate, 2.0, [-0.15, 0, 0, 0, 0, 0]) + _twist(rate, 5.0, [0, 0, 0.15, 0, 0, 0]),
        ),
        "floor": lambda: Scenario(
            "floor",
            "Push down (-z, 0.15 m/s) for 5 s, into the floor, then slide along +y.",
            _twist(rate, 5.0, [0, 0, -0.15, 0, 0, 0]) + _twist(rate, 2.0, [0, 0.1, 0, 0, 0, 0]),
        ),
        "random": lambda: Scenario(
            "random",
            "3 minutes of random held keys (0-2 at a time, 0.3-2 s each), seed 0.",
            random_teleop(rate),
        ),
    }


SCENARIO_NAMES = ("circle", "stretch", "up", "wrist_flip", "base_axis", "floor", "random")
