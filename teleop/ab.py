"""``python -m teleop.ab``: QP vs closed-form DLS on identical command streams.

Both controllers start from the same configuration and receive the identical twist
at every tick (asserted from the traces); kinematic simulation by default. Writes
``ab_<scenario>.png`` per scenario, ``ab_summary.md`` / ``.csv`` and ``ab_overview.png``
to ``--out`` (default ``figures/``).
"""

from __future__ import annotations

import argparse
import pathlib
import sys
from functools import partial

import numpy as np
from tqdm import tqdm

from controller import DLSController, QPController, Robot, TeleopIKError, load_robot

from .ab_metrics import RunSummary, summarize
from .ab_report import plot_overview, plot_scenario, write_tables
from .ab_workers import in_workers, job_count
from .cli_args import add_controller_options, non_negative, positive_int
from .outputs import check_writable_folder
from .plants import PhysicsPlant
from .scenarios import Scenario, build_scenarios, scenario_names
from .scripts import from_log
from .session_log import load_log


def build_parser() -> argparse.ArgumentParser:
    """The A/B command line (these flag names are a stable interface)."""
    p = argparse.ArgumentParser(
        prog="python -m teleop.ab",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    src = p.add_mutually_exclusive_group()
    src.add_argument(
        "--scenario",
        default="all",
        help="NAME[,NAME...] or all; common: "
        + ", ".join(scenario_names(""))
        + "; per arm: "
        + "; ".join(
            f"{r}: {', '.join(scenario_names(r)[5:])}" for r in ("panda", "ur5e", "so_arm100")
        ),
    )
    src.add_argument("--log", default=None, help="replay a teleop session log instead")
    p.add_argument("--out", default="figures", help="output folder (default figures/)")
    add_controller_options(p)
    p.add_argument(
        "--posture-cost",
        type=non_negative,
        default=None,
        help="QP posture cost (default: the robot's, 1e-2 if redundant, else 0)",
    )
    p.add_argument(
        "--dls-nullspace",
        type=non_negative,
        default=0.0,
        metavar="K",
        help="DLS null-space posture gain k [1/s] (default 0: off)",
    )
    p.add_argument("--dls-clip", action="store_true", help="clip DLS joints to their limits")
    p.add_argument(
        "--jobs",
        type=positive_int,
        default=None,
        help="scenarios run side by side in worker processes (default: one per core, at "
        "most one per scenario and 8; 1: all in this process)",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return p


def make_pair(robot: Robot, args: argparse.Namespace) -> dict:
    """The two controllers to compare, with the same lambda equivalent."""
    return {
        "qp": QPController(
            robot,
            solver=args.solver,
            damping=args.damping**2,
            lm_damping=args.lm_damping,
            posture_cost=args.posture_cost,
        ),
        "dls": DLSController(
            robot,
            damping=args.damping,
            nullspace_gain=args.dls_nullspace,
            clip_to_limits=args.dls_clip,
        ),
    }


def labels_for(args: argparse.Namespace) -> dict[str, str]:
    """Legend labels stating each controller's settings."""
    dls = f"DLS (lambda={args.damping:g}"
    if args.dls_nullspace:
        dls += f", null-space k={args.dls_nullspace:g}"
    if args.dls_clip:
        dls += ", clipped"
    return {
        "qp": f"QP {args.solver} (damping={args.damping**2:g}, lm={args.lm_damping:g})",
        "dls": dls + ")",
    }


STEP_SCALARS = (
    "cond",
    "sigma_min",
    "manipulability",
    "pos_error",
    "rot_error",
    "limit_margin",
    "vel_ratio",
    "solve_time",
)
"""StepResult fields recorded per tick in an A/B trace."""


def run_one(robot: Robot, controller, scenario: Scenario, rate: float, sim: str) -> dict:
    """Run one controller through a scenario; return its trace arrays.

    The trace has the session-log fields the A/B metrics and figures use, filled into
    preallocated arrays (no per-tick dicts), so long sweeps run fast.
    """
    n, dt = len(scenario.ticks), 1.0 / rate
    nq, nv = robot.model.nq, robot.model.nv
    trace = {name: np.empty(n) for name in ("t", *STEP_SCALARS)}
    trace.update(
        twist_cmd=np.empty((n, 6)),
        q=np.empty((n, nq)),
        qdot=np.empty((n, nv)),
        q_plant=np.empty((n, nq)),
        tcp_pos=np.empty((n, 3)),
    )
    status = []
    plant = PhysicsPlant(robot) if sim == "physics" else None
    q0 = scenario.q_start(robot)
    controller.reset(q0)
    if plant is not None:
        plant.reset(q0)
    for i, tick in enumerate(scenario.ticks):
        r = controller.step(tick.twist if tick.fresh else None, dt)
        trace["t"][i] = i * dt
        trace["twist_cmd"][i] = tick.twist
        trace["q"][i] = r.q
        trace["qdot"][i] = r.qdot
        trace["tcp_pos"][i] = controller.configuration.data.site_xpos[robot.tcp_site_id]
        for name in STEP_SCALARS:
            trace[name][i] = getattr(r, name)
        status.append(r.status.value)
        if plant is not None:
            plant.apply(r.q, r.qdot, dt, gripper_closed=False)
            trace["q_plant"][i] = plant.data.qpos
        else:
            trace["q_plant"][i] = r.q
    trace["status"] = np.array(status)
    trace["controller"] = np.full(n, controller.name)
    return trace


class Progress(tqdm):
    """tqdm without its monitor thread: the thread outlives its bar (even a disabled one)
    and then keeps the next run's workers from being forked (``can_fork_workers``).
    """

    monitor_interval = 0


class PartialRun(KeyboardInterrupt):
    """Interrupted: the summary of the scenarios that finished was written."""

    def __init__(self, finished: int, planned: int):
        super().__init__(f"{finished} of {planned} scenarios")
        self.finished, self.planned = finished, planned


def run_ab(
    robot: Robot, scenarios: list[Scenario], args: argparse.Namespace, out: pathlib.Path
) -> list[RunSummary]:
    """Every scenario through both controllers; figures and tables into ``out``.

    With more than one job the scenarios run in worker processes (each its own robot
    and controllers, as here): the same numbers, rows in the scenarios' order; Ctrl-C
    terminates the workers and keeps the scenarios that finished.
    """
    out.mkdir(parents=True, exist_ok=True)
    labels = labels_for(args)
    done: dict[int, list[RunSummary]] = {}
    jobs = job_count(args.jobs, len(scenarios))
    progress = {"total": len(scenarios), "desc": "A/B", "unit": "scenario"}
    try:
        if jobs == 1:
            with Progress(**progress, disable=args.no_progress) as bar:
                for i, scenario in enumerate(scenarios):
                    bar.set_postfix_str(scenario.name)
                    done[i] = run_scenario(robot, scenario, args, out, labels)
                    bar.update()
        else:
            order = sorted(range(len(scenarios)), key=lambda i: -len(scenarios[i].ticks))
            run = partial(run_scenario, robot, args=args, out=out, labels=labels)
            with in_workers(run, scenarios, order, jobs) as results:
                with Progress(**progress, disable=args.no_progress) as bar:
                    for i, rows in results:  # longest first, as they finish
                        done[i] = rows
                        bar.set_postfix_str(scenarios[i].name)
                        bar.update()
    except KeyboardInterrupt:
        if not done:
            raise
        note = f" Interrupted after {len(done)} of {len(scenarios)} scenarios."
        _write_summary(robot, args, out, labels, _in_order(done), note)
        raise PartialRun(len(done), len(scenarios)) from None
    rows = _in_order(done)
    _write_summary(robot, args, out, labels, rows)
    return rows


def _in_order(done: dict[int, list[RunSummary]]) -> list[RunSummary]:
    """The finished scenarios' rows in the scenarios' order."""
    return [row for i in sorted(done) for row in done[i]]


def run_scenario(
    robot: Robot, scenario: Scenario, args: argparse.Namespace, out: pathlib.Path, labels: dict
) -> list[RunSummary]:
    """Both controllers on one scenario, its figure written; its two summary rows."""
    runs = {
        key: run_one(robot, ctrl, scenario, args.rate, args.sim)
        for key, ctrl in make_pair(robot, args).items()
    }
    if not np.array_equal(runs["qp"]["twist_cmd"], runs["dls"]["twist_cmd"], equal_nan=True):
        raise TeleopIKError(f"unfair run: {scenario.name} streams differ")
    dt = 1.0 / args.rate
    rows = [summarize(scenario.name, k, a, dt) for k, a in runs.items()]
    plot_scenario(
        scenario.name, scenario.description, runs, labels, out / f"ab_{scenario.name}.png"
    )
    return rows


def _write_summary(robot, args, out, labels, rows, note: str = "") -> None:
    header = (
        f"A/B on {robot.name}, {args.sim} simulation at {args.rate:g} Hz. "
        f"{labels['qp']} vs {labels['dls']}; the same twist stream for both.{note}"
    )
    write_tables(rows, out, header)
    plot_overview(rows, labels, out / "ab_overview.png")


def select_scenarios(spec: str, rate: float, robot: Robot | None = None) -> list[Scenario]:
    """Parse NAME[,NAME...] or all (the robot's scenarios; default the Panda's)."""
    factories = build_scenarios(rate, robot)
    valid = scenario_names(robot.name if robot is not None else "panda")
    names = list(valid) if spec == "all" else [s.strip() for s in spec.split(",") if s]
    unknown = [n for n in names if n not in factories]
    if unknown or not names:
        raise TeleopIKError(
            f"unknown scenario {', '.join(unknown) or spec!r}; choose from {', '.join(valid)} or all"
        )
    return [factories[n]() for n in names]


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    args = build_parser().parse_args(argv)
    try:
        robot = load_robot(args.robot)
        if args.log:
            log = load_log(args.log, robot=robot.name)
            if abs(float(log.meta["rate"]) - args.rate) > 1e-9:
                raise TeleopIKError(
                    f"{args.log} was recorded at {log.meta['rate']} Hz: pass --rate"
                )
            name = pathlib.Path(args.log).stem
            scenarios = [Scenario(name, f"replay of {args.log}", from_log(log))]
        else:
            scenarios = select_scenarios(args.scenario, args.rate, robot)
        out = check_writable_folder(args.out)
        rows = run_ab(robot, scenarios, args, out)
    except TeleopIKError as exc:
        print(f"teleop.ab: error: {exc}", file=sys.stderr)
        return 1
    except PartialRun as partial:
        print(
            f"teleop.ab: interrupted; the {partial.finished} of {partial.planned} scenarios "
            f"that finished are in {args.out}/ab_summary.md, .csv and ab_overview.png",
            file=sys.stderr,
        )
        return 130
    except KeyboardInterrupt:
        print("teleop.ab: interrupted before a scenario finished; nothing written", file=sys.stderr)
        return 130
    print((out / "ab_summary.md").read_text())
    print(
        f"Wrote {len(scenarios)} scenario figure(s), ab_overview.png, ab_summary.md/.csv to {out}/"
    )
    del rows
    return 0


if __name__ == "__main__":
    sys.exit(main())
