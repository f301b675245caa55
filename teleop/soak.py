"""``python -m teleop.soak``: hours of random teleop through the QP, with faults.

Random held-key sessions from a seed, at 60 Hz, through the QP controller (all
limits on). The stream mixes: ordinary keys (0-2 at a time, 0.3-2 s), long pushes
(4-10 s, often at 2-4x speed) into every singular direction, the joint limits and the
floor, NaN/inf and absurd (100 m/s) commands, input stalls (no fresh command for
0.05-0.5 s), and returns home. Counts what must never happen: joint position
violations beyond 1e-6 rad, velocity and acceleration violations beyond solver
tolerance, NaN, unhandled exceptions, contacts (every collision pair measured after
every step, independently of the controller), a step that does not end within
STEP_DEADLINE (the soak stops there and names the step); and what is handled (QP
failures -> safe hold).
Memory: peak RSS at the end of minute 1 vs the end.
"""

from __future__ import annotations

import argparse
import contextlib
import resource
import signal
import sys
import threading
import time
from dataclasses import asdict, dataclass

import mujoco
import numpy as np
import qpsolvers

from controller import QPController, Robot, Status, load_robot
from controller.registry import ROBOTS

from .devices.base import FULL_SPEED
from .gc_pauses import frozen_setup
from .keymap import MOTION_KEYS, twist_from_keys

POS_TOL = 1e-6
"""[rad] beyond a position limit counts as a violation."""
REL_TOL = 1e-6
"""Relative tolerance on the velocity and acceleration limits (solver tolerance)."""
CLEARANCE_REACH = 0.1
"""Pairs farther apart than this [m] are not measured exactly by the clearance check."""
RATE = 60.0
"""Control rate of the soak's loop [Hz]."""
STEP_DEADLINE = 2.0
"""[s] a step may take before the soak calls it hung (steps take 0.1-1 ms; a hang is a
loop that never ends: a hold's margin-slack search once looped forever)."""


class StepHung(BaseException):
    """A step did not end within ``STEP_DEADLINE`` (a BaseException, like
    KeyboardInterrupt: the controller's own ``except Exception`` guards must not take it
    for a failed solve).
    """


@contextlib.contextmanager
def _step_deadlines():
    """Within it, ``signal.setitimer(ITIMER_REAL, t)`` interrupts a step after t seconds
    with :class:`StepHung` (main thread only: elsewhere there are no deadlines).
    """
    if threading.current_thread() is not threading.main_thread():
        yield False
        return

    def on_alarm(signum, frame):
        raise StepHung

    previous = signal.signal(signal.SIGALRM, on_alarm)
    try:
        yield True
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


class Clearance:
    """The smallest distance [m] over the controller's collision pairs at a configuration,
    measured on its own ``MjData`` with ``mj_geomDistance``: independent of the limits'
    bookkeeping (a safe hold builds no QP; their last distance may be steps old).
    """

    def __init__(self, ctrl: QPController):
        self.model = ctrl.robot.model
        self.data = mujoco.MjData(self.model)
        self.pairs = [tuple(p) for lim in ctrl.collision_limits for p in lim.geom_id_pairs]
        self._fromto = np.empty(6)

    def __call__(self, q: np.ndarray) -> float:
        """Smallest pair distance at ``q`` [m] (CLEARANCE_REACH if none is nearer)."""
        if not self.pairs:
            return float("inf")
        model, data = self.model, self.data
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        return min(
            mujoco.mj_geomDistance(model, data, g1, g2, CLEARANCE_REACH, self._fromto)
            for g1, g2 in self.pairs
        )


@dataclass
class SoakCounts:
    """What the soak counted."""

    solver: str
    steps: int = 0
    position_violations: int = 0
    velocity_violations: int = 0
    acceleration_violations: int = 0
    nan_steps: int = 0
    exceptions: int = 0
    hung_step: int | None = None
    """The step (0-based) that did not end within STEP_DEADLINE, or None."""
    interrupted_step: int | None = None
    """The step (0-based) a Ctrl-C stopped the soak in (the counts are of the steps before
    it), or None."""
    slowest_step_ms: float = 0.0
    """The longest step [ms] (wall time, this machine)."""
    qp_failures_handled: int = 0
    invalid_commands_held: int = 0
    timeouts: int = 0
    fallback_solves: int = 0
    """Steps the chosen solver failed and DAQP solved instead."""
    margin_relaxations: int = 0
    """Steps an approach used part of a collision margin to keep the acceleration limit."""
    acceleration_relaxations: int = 0
    soft_row_solves: int = 0
    """Steps braked at the acceleration limits with the collision rows soft."""
    recovery_drops: int = 0
    """Steps that could not move apart inside a margin within the acceleration limits."""
    collision_bends: int = 0
    """Brakes and moves home bent to keep clear of a collision."""
    min_collision_distance_m: float = float("inf")
    """Smallest distance of a monitored pair after any step (margins: 0.02 floor, 0.015
    self), measured independently of the controller (:class:`Clearance`)."""
    contacts: int = 0
    """Steps ending with a monitored pair at distance <= 0 (must be 0)."""
    worst_position_violation_rad: float = 0.0
    worst_velocity_ratio: float = 0.0
    worst_acceleration_ratio: float = 0.0
    rss_minute1_mib: float = 0.0
    rss_end_mib: float = 0.0
    wall_s: float = 0.0


def command_stream(seed: int, rate: float):
    """Yield (twist or None, home) per tick forever: the soak's random session."""
    rng = np.random.default_rng(seed)
    keys = sorted(MOTION_KEYS)
    pushes = [
        ("w",),
        ("q",),
        ("e",),
        ("s",),
        ("a",),
        ("d",),
        ("w", "q"),
        ("w", "e"),
        ("up",),
        ("left",),
        ("z",),
        ("w", "up"),
        ("e", "left"),
    ]
    while True:
        kind = rng.random()
        if kind < 0.55:  # ordinary teleop
            held = tuple(rng.choice(keys, size=rng.integers(0, 3), replace=False).tolist())
            scale, n = 1.0, round(rng.uniform(0.3, 2.0) * rate)
        elif kind < 0.85:  # long push into a limit, a singular direction or the floor
            held = pushes[rng.integers(len(pushes))]
            scale, n = float(rng.choice([1.0, 2.0, 4.0])), round(rng.uniform(4.0, 10.0) * rate)
        elif kind < 0.90:  # bad commands
            bad = np.full(6, rng.choice([np.nan, np.inf, -np.inf, 100.0, -1e6]))
            for _ in range(round(rng.uniform(0.05, 0.5) * rate)):
                yield bad, False
            continue
        elif kind < 0.96:  # input stall: no fresh command
            for _ in range(round(rng.uniform(0.05, 0.5) * rate)):
                yield None, False
            continue
        else:  # return home
            yield np.zeros(6), True
            continue
        twist = twist_from_keys(held, FULL_SPEED[0] * scale, FULL_SPEED[1] * scale)
        for _ in range(n):
            yield twist, False


def _count_step(
    counts: SoakCounts, r, robot: Robot, qdot_prev: np.ndarray, dt: float, clearance: Clearance
) -> bool:
    """Count one step's result; False if it was not finite (nothing else counted)."""
    counts.steps += 1
    qdot = r.qdot[robot.dof_idx]
    if not (np.isfinite(r.q).all() and np.isfinite(qdot).all()):
        counts.nan_steps += 1
        return False
    violation = max(0.0, -r.limit_margin)
    vel = float(np.max(np.abs(qdot) / robot.v_max))
    acc = float(np.max(np.abs(qdot - qdot_prev) / (robot.a_max * dt)))
    counts.position_violations += violation > POS_TOL
    counts.velocity_violations += vel > 1.0 + REL_TOL
    counts.acceleration_violations += acc > 1.0 + REL_TOL
    counts.worst_position_violation_rad = max(counts.worst_position_violation_rad, violation)
    counts.worst_velocity_ratio = max(counts.worst_velocity_ratio, vel)
    counts.worst_acceleration_ratio = max(counts.worst_acceleration_ratio, acc)
    counts.qp_failures_handled += r.status is Status.QP_FAILED
    counts.invalid_commands_held += r.status is Status.INVALID_COMMAND
    counts.timeouts += r.status is Status.COMMAND_TIMEOUT
    distance = clearance(r.q)
    counts.min_collision_distance_m = min(counts.min_collision_distance_m, distance)
    counts.contacts += distance <= 0.0
    return True


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def soak(
    robot: Robot,
    solver: str,
    minutes: float,
    seed: int = 0,
    rate: float = RATE,
    progress: bool = False,
) -> SoakCounts:
    """Run the soak for ``minutes`` of simulated time; return the counts."""
    dt = 1.0 / rate
    ctrl = QPController(robot, solver=solver)
    counts = SoakCounts(solver=solver)
    n_steps = round(minutes * 60.0 * rate)
    minute = round(60.0 * rate)
    qdot_prev = np.zeros(robot.n_arm)
    homing = False
    stream = command_stream(seed, rate)
    clearance = Clearance(ctrl)
    t0 = time.perf_counter()
    with frozen_setup(), _step_deadlines() as deadlines:  # no full collection in the loop
        k = 0
        try:
            for k in range(n_steps):
                twist, home = next(stream)
                homing = (homing or home) and (twist is None or not np.any(twist))
                if deadlines:
                    signal.setitimer(signal.ITIMER_REAL, STEP_DEADLINE)
                start = time.perf_counter()
                try:
                    r = ctrl.move_toward(robot.q_home, dt) if homing else ctrl.step(twist, dt)
                except StepHung:
                    counts.hung_step = k  # the controller's state is half-updated: stop here
                    break
                except Exception:
                    counts.exceptions += 1
                    continue
                finally:
                    if deadlines:
                        signal.setitimer(signal.ITIMER_REAL, 0.0)
                counts.slowest_step_ms = max(
                    counts.slowest_step_ms, 1000.0 * (time.perf_counter() - start)
                )
                homing = homing and r.status is Status.HOMING
                if not _count_step(counts, r, robot, qdot_prev, dt, clearance):
                    continue
                qdot_prev = r.qdot[robot.dof_idx]
                if k + 1 == minute:
                    counts.rss_minute1_mib = _rss_mib()
                if progress and (k + 1) % (10 * minute) == 0:
                    print(
                        f"  {solver}: {(k + 1) / minute:.0f} of {minutes:g} simulated minutes",
                        file=sys.stderr,
                    )
        except KeyboardInterrupt:  # the counts so far are the result
            counts.interrupted_step = k
    counts.rss_end_mib = _rss_mib()
    counts.fallback_solves = ctrl.fallback_solves
    counts.margin_relaxations = ctrl.margin_relaxations
    counts.collision_bends = ctrl.collision_bends
    counts.recovery_drops = ctrl.recovery_drops
    counts.soft_row_solves = ctrl.soft_row_solves
    counts.acceleration_relaxations = ctrl.acceleration_relaxations
    if not counts.rss_minute1_mib:
        counts.rss_minute1_mib = counts.rss_end_mib
    counts.wall_s = time.perf_counter() - t0
    return counts


def main(argv: list[str] | None = None) -> int:
    """Run the soak for each solver and print the counts; exit 1 if anything failed."""
    p = argparse.ArgumentParser(
        prog="python -m teleop.soak",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--minutes", type=float, default=60.0, help="simulated minutes per solver")
    p.add_argument("--solvers", default="daqp,osqp")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--robot", choices=sorted(ROBOTS), default="panda")
    args = p.parse_args(argv)
    if not (np.isfinite(args.minutes) and args.minutes > 0):
        p.error("--minutes must be > 0")
    if args.seed < 0:
        p.error(f"--seed must be >= 0, got {args.seed}")
    unknown = [s for s in args.solvers.split(",") if s not in qpsolvers.available_solvers]
    if unknown:
        p.error(
            f"--solvers: {', '.join(map(repr, unknown))} not installed; "
            f"available: {', '.join(sorted(qpsolvers.available_solvers))}"
        )
    robot = load_robot(args.robot)
    ok = True
    for solver in args.solvers.split(","):
        c = soak(robot, solver, args.minutes, args.seed, progress=True)
        growth = c.rss_end_mib - c.rss_minute1_mib
        bad = (
            c.position_violations
            + c.velocity_violations
            + c.acceleration_violations
            + c.nan_steps
            + c.exceptions
            + c.contacts
            + (c.hung_step is not None)
        )
        ok &= bad == 0 and growth < 5.0
        done = f"{args.minutes:g}"
        if c.interrupted_step is not None or c.hung_step is not None:
            done = f"{c.steps / (60.0 * RATE):.1f} of {args.minutes:g}"
        print(
            f"\nSoak {robot.name} {solver}: {c.steps} steps ({done} simulated min, "
            f"{c.wall_s:.0f} s wall)"
        )
        if c.hung_step is not None:
            print(
                f"  step {c.hung_step} did not end within {STEP_DEADLINE:g} s: the soak stopped "
                f"there (reproduce: --robot {robot.name} --seed {args.seed} --solvers {solver})"
            )
        if c.interrupted_step is not None:
            print(f"  interrupted at step {c.interrupted_step}: the counts are of the steps before")
        for key, value in asdict(c).items():
            if key not in ("solver", "steps", "wall_s", "hung_step", "interrupted_step"):
                print(
                    f"  {key:<32} {value:.6g}"
                    if isinstance(value, float)
                    else f"  {key:<32} {value}"
                )
        print(f"  {'rss_growth_minute1_to_end_mib':<32} {growth:.2f}")
        if c.interrupted_step is not None:
            print("\nINTERRUPTED (no verdict on a partial soak)")
            return 130
    print("\nPASS" if ok else "\nFAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
