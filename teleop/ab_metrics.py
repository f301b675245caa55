"""Per-run A/B metrics computed from a session's arrays."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from controller import Status

COND_THRESHOLD = 500.0
VIOLATION_TOL = 1e-6
"""A joint more than this past a limit counts as violating [rad]."""
SLOWED = [Status.DECELERATING_TOWARD_SINGULARITY.value, Status.LEAVING_SINGULARITY.value]
HALTED = [Status.HALTED_AT_SINGULARITY.value, Status.HALTED_FOR_COLLISION.value]
HOLDS = [Status.QP_FAILED.value, Status.INVALID_COMMAND.value]


@dataclass(frozen=True)
class RunSummary:
    """One row of the A/B table."""

    scenario: str
    controller: str
    max_cond: float
    seconds_above_500: float
    max_violation_rad: float
    """Largest joint-limit violation (0 if none) [rad]."""
    steps_violating: int
    max_vel_ratio: float
    rms_pos_error_mm: float
    max_pos_error_mm: float
    rms_rot_error_deg: float
    max_rot_error_deg: float
    path_commanded_m: float
    path_achieved_m: float
    step_median_us: float
    step_p99_us: float
    pct_slowed: float
    """Percent of steps slowed near a singularity (toward or leaving)."""
    pct_halted: float
    """Percent of steps halted (singularity or collision)."""
    safe_holds: int
    """Steps that were safe holds (QP failed, invalid command)."""

    def as_dict(self) -> dict:
        """Row as a dict."""
        return asdict(self)


def summarize(scenario: str, controller: str, a: dict[str, np.ndarray], dt: float) -> RunSummary:
    """Compute a table row from a run's arrays (see ``teleop.session_log``)."""
    cond = np.where(np.isfinite(a["cond"]), a["cond"], np.inf)
    violation = np.maximum(-a["limit_margin"], 0.0)
    step_us = a["solve_time"] * 1e6
    linear = np.linalg.norm(a["twist_cmd"][:, :3], axis=1)
    achieved = np.linalg.norm(np.diff(a["tcp_pos"], axis=0), axis=1)
    return RunSummary(
        scenario=scenario,
        controller=controller,
        max_cond=float(cond.max()),
        seconds_above_500=float(np.sum(cond > COND_THRESHOLD) * dt),
        max_violation_rad=float(violation.max()),
        steps_violating=int(np.sum(violation > VIOLATION_TOL)),
        max_vel_ratio=float(a["vel_ratio"].max()),
        rms_pos_error_mm=float(np.sqrt(np.mean(a["pos_error"] ** 2)) * 1e3),
        max_pos_error_mm=float(a["pos_error"].max() * 1e3),
        rms_rot_error_deg=float(np.rad2deg(np.sqrt(np.mean(a["rot_error"] ** 2)))),
        max_rot_error_deg=float(np.rad2deg(a["rot_error"].max())),
        path_commanded_m=float(np.sum(np.where(np.isfinite(linear), linear, 0.0)) * dt),
        path_achieved_m=float(achieved.sum()),
        step_median_us=float(np.median(step_us)),
        step_p99_us=float(np.percentile(step_us, 99)),
        pct_slowed=float(100 * np.isin(a["status"], SLOWED).mean()),
        pct_halted=float(100 * np.isin(a["status"], HALTED).mean()),
        safe_holds=int(np.isin(a["status"], HOLDS).sum()),
    )
