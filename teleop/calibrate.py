"""``python -m teleop.calibrate``: where cond(J) sits in normal use and at the spikes.

Prints percentiles of cond([jacp; jacr]) of the Panda's TCP Jacobian over the A/B
command streams run by the QP controller with the singularity slowdown **off**, and
over random configurations of the free workspace, next to the Day 3 lab's spikes (plain
DLS on the stretch stream). The slowdown thresholds in ``controller.singularity``
come from this output: ``lower`` above what normal use reaches, ``hard_stop`` below
the lab's spike threshold of 500.
"""

from __future__ import annotations

import sys

import numpy as np

from controller import DLSController, QPController, load_robot
from controller.kinematics import jacobian_metrics

from .ab import run_one
from .scenarios import build_scenarios


def _pct(values: np.ndarray) -> str:
    p = np.percentile(values, [50, 90, 95, 99, 100])
    return "  ".join(f"p{k}={v:,.0f}" for k, v in zip((50, 90, 95, 99, 100), p, strict=True))


def main(argv: list[str] | None = None) -> int:
    """Print the calibration table."""
    robot = load_robot("panda")
    scenarios = build_scenarios(60.0)
    print("cond([jacp; jacr]) percentiles (Panda TCP)")
    for name in ("circle", "random", "stretch", "up", "base_axis"):
        ctrl = QPController(robot, singularity=None)
        trace = run_one(robot, ctrl, scenarios[name](), 60.0, "kinematic")
        print(f"  QP, slowdown off, {name:<10} {_pct(trace['cond'])}")
    trace = run_one(robot, DLSController(robot), scenarios["stretch"](), 60.0, "kinematic")
    print(f"  plain DLS,         stretch    {_pct(trace['cond'])}")
    rng = np.random.default_rng(0)
    ctrl = DLSController(robot)
    conds = []
    for _ in range(3000):
        q = robot.q_home.copy()
        q[robot.qpos_idx] = rng.uniform(robot.q_min + 0.1, robot.q_max - 0.1)
        ctrl.reset(q)
        p = ctrl.T_world_tcp.translation()
        if p[2] > 0.1 and 0.3 < np.hypot(p[0], p[1]) < 0.7:  # a typical working volume
            conds.append(jacobian_metrics(ctrl.tcp_jacobian()).cond)
    print(
        f"  random configurations, TCP 0.3-0.7 m out, z > 0.1 m ({len(conds)}): {_pct(np.array(conds))}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
