"""An independent check of a sampled joint trajectory against an arm's published limits.

Written from Franka's tables (pylibfranka does not expose libfranka's ``limitRate``):
position limits, the position-dependent velocity limits, acceleration and jerk. franky-sim
checks none of them (it only clips torques), so passing on franky-sim says nothing about
whether a robot would accept a stream: this is what does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller import Robot
from tasks.acceleration_limit import profile_velocity_bounds


@dataclass(frozen=True)
class LimitReport:
    """Worst margins over a trajectory; a negative margin is a violation."""

    samples: int
    rate_hz: float
    position_margin: float
    """Smallest distance to a position limit [rad]."""
    velocity_margin: float
    """Smallest distance of a velocity to its position-dependent limit [rad/s]."""
    acceleration_ratio: float
    """Largest |qddot| / a_max."""
    jerk_ratio: float
    """Largest |qdddot| / j_max (nan without jerk limits)."""

    @property
    def ok(self) -> bool:
        """True if no limit is violated."""
        jerk_ok = not np.isfinite(self.jerk_ratio) or self.jerk_ratio <= 1.0
        return (
            self.position_margin >= 0.0
            and self.velocity_margin >= 0.0
            and self.acceleration_ratio <= 1.0
            and jerk_ok
        )

    def lines(self) -> list[str]:
        """Human-readable report lines."""
        return [
            f"samples {self.samples} at {self.rate_hz:.0f} Hz",
            f"position margin {self.position_margin:+.4f} rad",
            f"velocity margin (position-dependent) {self.velocity_margin:+.4f} rad/s",
            f"max |qddot| / a_max {self.acceleration_ratio:.3f}",
            f"max |qdddot| / j_max {self.jerk_ratio:.3f}",
        ]


def _smooth_derivative(t: np.ndarray, x: np.ndarray, window: float) -> np.ndarray:
    """Central difference over about ``window`` seconds (sampling noise averaged out)."""
    k = max(1, round(float(window / np.median(np.diff(t)))))
    out = np.zeros_like(x)
    out[k:-k] = (x[2 * k :] - x[: -2 * k]) / (t[2 * k :] - t[: -2 * k])[:, None]
    return out


def check_trajectory(
    robot: Robot, t: np.ndarray, q_arm: np.ndarray, qdot_arm: np.ndarray, window: float = 0.004
) -> LimitReport:
    """Margins of a sampled trajectory (t [s] (N,), q and qdot (N, n_arm)).

    Accelerations and jerks are differentiated from the sampled velocities over
    ``window`` seconds. NaN velocities mark samples without a command (between motions):
    no derivative is taken across them.
    """
    t = np.asarray(t, float)
    q_arm, qdot_arm = np.asarray(q_arm, float), np.asarray(qdot_arm, float)
    pos_margin = float(np.min(np.minimum(q_arm - robot.q_min, robot.q_max - q_arm)))
    spec = robot.spec
    if spec.velocity_profile is not None:
        p = spec.velocity_profile
        lo, hi = profile_velocity_bounds(
            q_arm,
            np.array(spec.v_max),
            *(np.array(x) for x in (p.dq_offset, p.ddq_dec, p.q_low, p.q_up)),
        )
    else:
        lo, hi = -robot.v_max, robot.v_max
    vel_margin = float(np.nanmin(np.minimum(qdot_arm - lo, hi - qdot_arm)))
    qddot = _smooth_derivative(t, qdot_arm, window)
    acc = float(np.nanmax(np.abs(qddot) / np.array(spec.a_max)))
    jerk = float("nan")
    if spec.j_max is not None:
        qdddot = _smooth_derivative(t, qddot, window)
        jerk = float(np.nanmax(np.abs(qdddot) / np.array(spec.j_max)))
    rate = (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 else 0.0
    return LimitReport(len(t), rate, pos_margin, vel_margin, acc, jerk)
