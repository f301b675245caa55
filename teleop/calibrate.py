"""``python -m teleop.calibrate``: where cond(J) sits in normal use and at the spikes.

Prints percentiles of cond([jacp; jacr]) of an arm's TCP Jacobian over the A/B
command streams run by the QP controller with the singularity slowdown **off**, and
over random configurations of the free workspace, next to the Day 3 lab's spikes (plain
DLS on the stretch stream). The slowdown thresholds in ``controller.singularity``
come from this output: ``lower`` above what normal use reaches, ``hard_stop`` below
the lab's spike threshold of 500 and low enough that the arm, braking within its
acceleration limits, stops before 500 (``--robot NAME``; the registry records each
arm's numbers).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from controller import DLSController, QPController, Robot, load_robot
from controller.kinematics import jacobian_metrics
from controller.registry import ROBOTS

from .ab import run_one
from .scenarios import build_scenarios


def _pct(values: np.ndarray) -> str:
    p = np.percentile(values, [50, 90, 95, 99, 100])
    return "  ".join(f"p{k}={v:,.0f}" for k, v in zip((50, 90, 95, 99, 100), p, strict=True))


def main(argv: list[str] | None = None) -> int:
    """Print the calibration table."""
    parser = argparse.ArgumentParser(prog="python -m teleop.calibrate", description=__doc__)
    parser.add_argument("--robot", choices=sorted(ROBOTS), default="panda")
    args = parser.parse_args(argv)
    try:
        print_calibration(load_robot(args.robot))
    except KeyboardInterrupt:
        print("teleop.calibrate: interrupted (the lines above were measured)", file=sys.stderr)
        return 130
    return 0


def print_calibration(robot: Robot) -> None:
    """The percentiles of cond, one line per stream, as they are measured."""
    scenarios = build_scenarios(60.0, robot)
    params = robot.spec.singularity
    print(
        f"cond([jacp; jacr]) percentiles ({robot.name} TCP); thresholds in the registry: "
        f"lower {params.lower:g}, hard stop {params.hard_stop:g}"
    )
    for name in ("circle", "random", "stretch", "up"):
        ctrl = QPController(robot, singularity=None)
        trace = run_one(robot, ctrl, scenarios[name](), 60.0, "kinematic")
        print(f"  QP, slowdown off, {name:<10} {_pct(trace['cond'])}")
    for name in ("random", "stretch"):
        trace = run_one(robot, QPController(robot), scenarios[name](), 60.0, "kinematic")
        above = float(np.mean(trace["cond"] > 500)) * len(trace["cond"]) / 60.0
        print(f"  QP, slowdown on,  {name:<10} {_pct(trace['cond'])}  s>500: {above:.2f}")
    trace = run_one(robot, DLSController(robot), scenarios["stretch"](), 60.0, "kinematic")
    print(f"  plain DLS,         stretch    {_pct(trace['cond'])}")
    rng = np.random.default_rng(0)
    ctrl = DLSController(robot)
    ctrl.reset(robot.q_home)
    reach = float(np.linalg.norm(ctrl.T_world_tcp.translation()[:2]))
    conds = []
    for _ in range(3000):
        q = robot.q_home.copy()
        q[robot.qpos_idx] = rng.uniform(robot.q_min + 0.1, robot.q_max - 0.1)
        ctrl.reset(q)
        p = ctrl.T_world_tcp.translation()
        if p[2] > 0.1 * reach / 0.5 and 0.6 * reach < np.hypot(p[0], p[1]) < 1.4 * reach:
            conds.append(jacobian_metrics(ctrl.tcp_jacobian()).cond)
    print(
        f"  random configurations, TCP {0.6 * reach:.2f}-{1.4 * reach:.2f} m out "
        f"({len(conds)}): {_pct(np.array(conds))}"
    )


if __name__ == "__main__":
    sys.exit(main())
