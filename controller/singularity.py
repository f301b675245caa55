"""Direction-aware singularity slowdown, after MoveIt Servo.

MoveIt Servo's ``lower_singularity_threshold``, ``hard_stop_singularity_threshold`` and
``leaving_singularity_threshold_multiplier``: above the lower threshold the command is
scaled by ``1 - (cond - lower) / (upper - lower)``, reaching zero (halt) at ``upper``.
``upper`` is the hard threshold for motion *toward* the singularity and the hard
threshold times the multiplier for motion leaving it. "Toward" is decided by a small
look-ahead step along the command itself (``J^+`` of the command's direction, capped):
the command moves toward the singularity if cond grows along it. So does any step where
the arm's own motion carries it in (braking to rest from its joint velocity raises cond),
whatever the command: without a command, or with one that leaves, the QP still moves the
arm by its momentum, the leash's backlog and the posture task, and counting such steps as
leaving let them run to twice the hard stop unhalted (measured over 50 random sessions of
3 minutes each: the UR5e entered cond > 500 111 times, 3 with this rule; see README).
(MoveIt Servo signs
the least-singular output direction instead; that fails where both signs leave the
singularity, as at the UR5e's shoulder singularity, and halts motions that would
leave it.)

Thresholds are for cond([jacp; jacr]) of this project's TCP Jacobian (mixed m and rad
units, not MoveIt's). Calibrated on the Panda with ``python -m teleop.calibrate``:
normal use sits low (home 8, the circle <= 9, 3 minutes of random teleop p50 14 and
p90 64, the free-workspace tests < 50); the Day 3 lab's spikes are > 500 (plain DLS on
the stretch: p50 1,954). Defaults: lower 80, hard 400, multiplier 2.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import types

from tasks.jit import MATRIX_IN, VECTOR, VECTOR_IN, compiled

from .exceptions import InvalidParameterError
from .status import Status

LOOKAHEAD_DAMPING = 1e-6
"""eps of the look-ahead's damped inverse."""


@dataclass(frozen=True)
class SingularityParams:
    """Thresholds on cond([jacp; jacr])."""

    lower: float = 80.0
    hard_stop: float = 400.0
    leaving_multiplier: float = 2.0
    lookahead: float = 0.01
    """Size of the look-ahead step along the least-singular direction [m or rad]."""
    recovery_rate: float = 1.0
    """How fast the scale may rise again [1/s] (it drops at once): no hunting."""
    max_lookahead_joint_step: float = 0.05
    """Cap on the look-ahead joint step [rad] (J^+ is huge at the singularity)."""
    min_leaving_scale: float = 0.1
    """A command that leaves the singularity keeps at least this fraction of its speed,
    however deep in the arm is: a halt is only ever for motion toward it (MoveIt's rule
    also halts leaving motion past the relaxed threshold, and an arm that coasted there
    could never get out; here a halted arm comes to rest, and at rest nothing carries it
    in, so the leaving command moves it out)."""
    hold_deepening_leaves: bool = False
    """Above ``lower``, a step whose command leads out (the look-ahead) but whose solved
    displacement raises cond is not taken: the QP first solves it again with the posture
    task's pull toward home off, and takes that if it lowers cond; otherwise the arm holds
    (halted). Without it such steps let a redundant arm ratchet in (measured on the
    iiwa 14 over 50 random sessions: cond 448, 471, 496, 524 in alternate leaving and
    halted steps, 40 entries above 500, one to cond 11 million). Off where it costs more
    than it saves (see README, the arms section)."""

    def __post_init__(self) -> None:
        if not (1.0 <= self.lower < self.hard_stop and self.leaving_multiplier >= 1.0):
            raise InvalidParameterError(
                "singularity thresholds need 1 <= lower < hard_stop and leaving_multiplier >= 1"
            )


def singularity_scale(
    jac: np.ndarray,
    cond: float,
    twist: np.ndarray,
    params: SingularityParams,
    cond_after: Callable[[np.ndarray], float],
    cond_now: float | None = None,
    carried_in: bool = False,
) -> tuple[float, Status]:
    """Velocity scale in [0, 1] and status for a command near a singularity.

    Args:
        jac: The 6xN Jacobian, in the same frame as ``twist``.
        cond: The cond the thresholds apply to (cond(jac), or larger: the cond where
            the arm would come to rest if it braked now).
        twist: The command [v; w].
        params: Thresholds.
        cond_after: cond of the Jacobian after the arm displacement ``dq_arm`` (N,).
        cond_now: cond(jac) at the current configuration (default ``cond``), which the
            look-ahead along the command is compared with.
        carried_in: The arm's own motion (braking to rest from its current joint
            velocity) raises cond: the step counts as moving toward the singularity
            whatever the command's direction.

    """
    if cond <= params.lower:
        return 1.0, Status.TRACKING
    moving_toward = carried_in
    if not moving_toward:
        dq = np.empty(jac.shape[1])
        if _lookahead_step(jac, twist, params.lookahead, params.max_lookahead_joint_step, dq):
            moving_toward = cond_after(dq) > (cond if cond_now is None else cond_now)
    upper = params.hard_stop if moving_toward else params.hard_stop * params.leaving_multiplier
    if cond >= upper and moving_toward:
        return 0.0, Status.HALTED_AT_SINGULARITY
    scale = 1.0 - (cond - params.lower) / (upper - params.lower)
    if not moving_toward:
        scale = max(scale, params.min_leaving_scale)
    status = Status.DECELERATING_TOWARD_SINGULARITY if moving_toward else Status.LEAVING_SINGULARITY
    return scale, status


@compiled(types.boolean(MATRIX_IN, VECTOR_IN, types.float64, types.float64, VECTOR))
def _lookahead_step(jac, twist, length, max_joint_step, dq):
    """The look-ahead's joint step into ``dq`` [rad], for a command ``twist``: the damped
    inverse ``J^T (J J^T + eps I)^-1`` (``eps = LOOKAHEAD_DAMPING``; ``V diag(s / (s^2 +
    eps)) U^T``, finite at the singularity) of the step of ``length`` [m or rad] along
    it, by a Cholesky solve of the 6x6 system instead of an SVD, capped at
    ``max_joint_step`` [rad]. False (``dq`` not written) for a zero command. Through
    numpy and LAPACK's bindings the same arithmetic cost about 60 k instructions a step.
    """
    m, n = jac.shape
    squared = 0.0
    for i in range(m):
        squared += twist[i] * twist[i]
    if not squared > 0.0:
        return False
    scale = length / math.sqrt(squared)
    a = np.empty((m, m))  # J J^T + eps I, then its Cholesky factor (lower)
    for i in range(m):
        for j in range(i + 1):
            total = 0.0
            for k in range(n):
                total += jac[i, k] * jac[j, k]
            a[i, j] = total
            a[j, i] = total
        a[i, i] += LOOKAHEAD_DAMPING
    y = np.empty(m)
    for i in range(m):
        y[i] = scale * twist[i]
    for j in range(m):
        pivot = a[j, j]
        for k in range(j):
            pivot -= a[j, k] * a[j, k]
        if not pivot > 0.0:
            # Only a NaN or inf in the Jacobian does this (J J^T is positive semidefinite
            # and eps I is added): the step is NaN, as numpy's solve gave it, and cond
            # along it is not above cond now.
            for k in range(n):
                dq[k] = math.nan
            return True
        a[j, j] = math.sqrt(pivot)
        for i in range(j + 1, m):
            total = a[i, j]
            for k in range(j):
                total -= a[i, k] * a[j, k]
            a[i, j] = total / a[j, j]
    for i in range(m):  # L z = step, then L^T y = z
        total = y[i]
        for k in range(i):
            total -= a[i, k] * y[k]
        y[i] = total / a[i, i]
    for i in range(m - 1, -1, -1):
        total = y[i]
        for k in range(i + 1, m):
            total -= a[k, i] * y[k]
        y[i] = total / a[i, i]
    squared = 0.0
    for k in range(n):
        total = 0.0
        for i in range(m):
            total += jac[i, k] * y[i]
        dq[k] = total
        squared += total * total
    norm = math.sqrt(squared)
    if norm > max_joint_step:
        for k in range(n):
            dq[k] *= max_joint_step / norm
    return True


@compiled(types.void(VECTOR_IN, MATRIX_IN, VECTOR))
def twist_in_frame(twist, R, out):
    """``twist`` [v; w] (world axes) in the frame whose axes are ``R``'s columns, ``R^T v``
    and ``R^T w``, into ``out`` (for the look-ahead's direction; numpy's product cost
    12 k instructions a step).
    """
    for k in range(2):
        for j in range(3):
            total = 0.0
            for i in range(3):
                total += twist[3 * k + i] * R[i, j]
            out[3 * k + j] = total
