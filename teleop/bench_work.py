"""The bench's work per step in instructions: the tails with no machine noise in them.

Each variant steps the bench stream once more (after its warm-up, from home) with the
CPU's instruction counter read around every step (:mod:`teleop.instruction_counter`).
The counts repeat (to within half a percent), so a tail here is the work's own: where the timed p99 is far
above two medians and the count's is not, the machine made the difference; where the
count's is too, some steps do more work (for the full-safety step: the collision rows,
broken down by how many a step builds). The setup is frozen out of the cyclic collector
first, as the teleop loop does (:func:`teleop.gc_pauses.frozen_setup`): a full collection
over the models and controllers otherwise lands in some step (measured: one step of the
stream at 7.6 times the median).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .gc_pauses import frozen_setup
from .instruction_counter import InstructionCounter

BUSY_ROWS = 10
"""A step with at least this many collision rows counts as busy (as the collision floor's)."""


@dataclass
class StepWork:
    """Instructions per step of one variant over the stream, and what each step did."""

    counts: np.ndarray
    """(steps,) user-space instructions of each ``step`` call."""
    evaluated: np.ndarray | None = None
    """(steps,) True where a collision limit measured its pairs (no certified skip)."""
    rows: np.ndarray | None = None
    """(steps,) collision rows the step's QP was built with."""
    lookahead: np.ndarray | None = None
    """(steps,) True where the singularity look-ahead ran (cond above half the band)."""


def count_steps(ctrl, twists: list[np.ndarray], dt: float, warmup: int, counter) -> StepWork:
    """One pass of ``ctrl`` over ``twists`` (after ``warmup`` steps and a reset to home),
    counting each step's instructions; for a controller with collision limits, what each
    step measured and built.
    """
    home = ctrl.robot.q_home
    ctrl.reset(home)
    for tw in twists[:warmup]:
        ctrl.step(tw, dt)
    ctrl.reset(home)
    n = len(twists)
    counts = np.empty(n)
    limits = getattr(ctrl, "collision_limits", [])
    evaluated, rows = np.zeros(n, bool), np.zeros(n, int)
    conds = np.zeros(n)
    read = counter.read
    with frozen_setup():
        for i, tw in enumerate(twists):
            skipped = [lim.skipped for lim in limits]
            start = read()
            r = ctrl.step(tw, dt)
            counts[i] = read() - start
            evaluated[i] = any(lim.skipped == k for lim, k in zip(limits, skipped, strict=True))
            rows[i] = sum(len(lim.active_pairs) for lim in limits)
            conds[i] = getattr(r, "cond", 0.0)
    counts -= _read_cost(counter)
    if not limits:
        return StepWork(counts)
    sing = getattr(ctrl, "singularity", None)
    lookahead = conds > 0.5 * sing.lower if sing is not None else np.zeros(n, bool)
    return StepWork(counts, evaluated, rows, lookahead)


def _read_cost(counter: InstructionCounter) -> int:
    """Instructions of one read itself (the same every time), taken off each count."""
    first = counter.read()
    return counter.read() - first


def instruction_tail(work: StepWork) -> float:
    """p99/median of the step's instructions."""
    return float(np.percentile(work.counts, 99) / np.median(work.counts))


def breakdown(work: StepWork) -> list[tuple[str, int, float]]:
    """(kind of step, how many, median k instructions) for a controller with collision
    limits: by the collision work each step did, and where the look-ahead ran.
    """
    if work.rows is None:
        return []
    kinds = [
        ("no collision evaluation", ~work.evaluated),
        ("an evaluation finding no pair in range", work.evaluated & (work.rows == 0)),
        (f"1-{BUSY_ROWS - 1} rows", (work.rows > 0) & (work.rows < BUSY_ROWS)),
        (f">= {BUSY_ROWS} rows", work.rows >= BUSY_ROWS),
        ("the singularity look-ahead ran", work.lookahead),
    ]
    return [
        (label, int(mask.sum()), float(np.median(work.counts[mask])) / 1e3)
        for label, mask in kinds
        if mask.any()
    ]


def print_work(work: dict[str, StepWork], timed: dict[str, np.ndarray]) -> None:
    """The instruction table (median, p99, their ratio; the median step's time per
    thousand instructions, from the timed rounds) and the full-safety breakdown.
    """
    print(
        "\nWork per step in instructions (the CPU's counter, user space; one pass per "
        "variant, the setup frozen out of the collector as in the teleop loop; the counts "
        "repeat, so these tails are the work's own):"
    )
    print(f"  {'variant':<44}{'median k':>10}{'p99 k':>10}{'p99/med':>8}{'ns per k':>10}")
    for label, w in work.items():
        med = float(np.median(w.counts))
        ns = 1e3 * float(np.median(timed[label])) / (med / 1e3) if label in timed else np.nan
        print(
            f"  {label:<44}{med / 1e3:>10.0f}{np.percentile(w.counts, 99) / 1e3:>10.0f}"
            f"{instruction_tail(w):>8.2f}{ns:>10.0f}"
        )
    print(
        "  ns per k: the timed median over the counted one (compiled code retires more "
        "instructions per ns than a Python-driven step: counts compare a step with itself)."
    )
    for label, w in work.items():
        parts = breakdown(w)
        if parts:
            kinds = "; ".join(f"{kind} ({n} steps) {k:.0f} k" for kind, n, k in parts)
            print(f"  {label}, median by step: {kinds}.")
