"""``python -m teleop.singularity_sweep``: singularity episodes of random sessions, over many seeds.

One random session is chaotic: a change of one step anywhere sends the arm elsewhere for
the rest of it, so a change to the singularity handling judged on seed 0 alone (the A/B
table's) can look better or worse by chance. This runs the QP controller as shipped (full
safety, DAQP, the arm's calibrated slowdown) through the random scenario for each seed
(kinematic plant, the A/B runner's rate) and reports, per seed and over all of them:

- ``above``: seconds with cond(J) above ``SPIKE`` (500, the Day 3 lab's spike threshold,
  above every arm's hard stop);
- ``entries``: how often cond crossed ``SPIKE`` upward (each an episode);
- ``at rest``: the share of ``above`` the arm spent at rest (every joint below
  ``REST_SPEED``): an arm that stopped at a singularity stays there until a command leads
  it out (no motion is made up for it), so ``above`` also measures how long the random
  keys took to do that; the entries are what the controller decides;
- the largest cond;
- what the slowdown costs: the time halted at a singularity (and how many halts), and the
  TCP's path over the commanded one.

Seeds run in forked workers (``--jobs``, default one per core).
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from controller import Controller, QPController, Robot, Status, TeleopIKError, load_robot
from controller.registry import ROBOTS

from .ab_workers import in_workers, job_count
from .cli_args import positive_int
from .outputs import check_writable
from .scenarios import random_session

SPIKE = 500.0
"""cond(J) above which a step counts as inside a singularity (the Day 3 lab's threshold)."""
RATE = 60.0
"""Control rate [Hz] (the A/B runner's default)."""
REST_SPEED = 0.01
"""Joint speed [rad/s] below which the arm counts as at rest."""


@dataclass(frozen=True)
class SeedEpisodes:
    """One seed's random session: its time inside singularities."""

    seed: int
    above_s: float
    """Time with cond(J) > SPIKE [s]."""
    entries: int
    """Upward crossings of SPIKE."""
    at_rest_s: float
    """Of ``above_s``, the time the arm was at rest [s]."""
    max_cond: float
    halted_s: float
    """Time halted at a singularity [s] (what the slowdown costs, with the slowed steps)."""
    halts: int
    """Halts at a singularity: how often the status turned to halted (an arm that flickers
    between halted and moving counts each time)."""
    path_ratio: float
    """TCP path length over the commanded path length (how much of the command was flown)."""
    max_vel_ratio: float
    """Largest max_i |qdot_i| / v_max_i over the session (<= 1: limits kept)."""
    min_limit_margin: float
    """Smallest joint distance to a position limit [rad] (>= 0: limits kept)."""


def run_seed(
    robot: Robot,
    seed: int,
    seconds: float,
    rate: float = RATE,
    make_controller: Callable[[Robot], Controller] = QPController,
) -> SeedEpisodes:
    """A controller (default: the QP as shipped) through the random scenario of ``seed``."""
    scenario = random_session(rate, robot, seed, seconds)
    controller = make_controller(robot)
    controller.reset(robot.q_home)
    dt = 1.0 / rate
    above = at_rest = entries = halted = halts = 0
    max_cond = max_vel = path = commanded = 0.0
    data, site = controller.configuration.data, robot.tcp_site_id
    p_prev = data.site_xpos[site].copy()
    min_margin = np.inf
    was_above = was_halted = False
    for tick in scenario.ticks:
        r = controller.step(tick.twist if tick.fresh else None, dt)
        is_above = r.cond > SPIKE
        if is_above:
            above += 1
            at_rest += float(np.abs(r.qdot).max()) < REST_SPEED
            entries += not was_above
        was_above = is_above
        is_halted = r.status is Status.HALTED_AT_SINGULARITY
        halted += is_halted
        halts += is_halted and not was_halted
        was_halted = is_halted
        p = data.site_xpos[site]
        path += float(np.linalg.norm(p - p_prev))
        p_prev[:] = p
        if tick.fresh:
            commanded += float(np.linalg.norm(tick.twist[:3])) * dt
        max_cond = max(max_cond, r.cond)
        max_vel = max(max_vel, r.vel_ratio)
        min_margin = min(min_margin, r.limit_margin)
    return SeedEpisodes(
        seed,
        above * dt,
        entries,
        at_rest * dt,
        max_cond,
        halted * dt,
        halts,
        path / commanded if commanded else 1.0,
        max_vel,
        float(min_margin),
    )


def sweep(
    robot: Robot,
    seeds: list[int],
    seconds: float,
    jobs: int | None = None,
    results: dict[int, SeedEpisodes] | None = None,
) -> list[SeedEpisodes]:
    """``SeedEpisodes`` of every seed (in seed order), printing a line as each finishes
    (and filling ``results`` as they come: what an interrupted sweep had finished).
    """
    results = {} if results is None else results

    def run(seed: int) -> SeedEpisodes:
        return run_seed(robot, seed, seconds)

    n_jobs = job_count(jobs, len(seeds))
    if n_jobs == 1:
        done = ((i, run(seed)) for i, seed in enumerate(seeds))
        _collect(done, seeds, results)
    else:
        with in_workers(run, seeds, range(len(seeds)), n_jobs) as done:
            _collect(done, seeds, results)
    return [results[s] for s in seeds]


def _collect(done, seeds: list[int], results: dict[int, SeedEpisodes]) -> None:
    for _, r in done:
        results[r.seed] = r
        print(
            f"  [{len(results)}/{len(seeds)}] seed {r.seed}: {r.above_s:.2f} s above {SPIKE:g} "
            f"in {r.entries} entries ({r.at_rest_s:.2f} s at rest), max cond {r.max_cond:,.0f}",
            flush=True,
        )


def summary(robot: Robot, results: list[SeedEpisodes], seconds: float) -> str:
    """The sweep over all seeds, a few lines."""
    above = np.array([r.above_s for r in results])
    entries = np.array([r.entries for r in results])
    rest = sum(r.at_rest_s for r in results)
    worst = max(results, key=lambda r: r.above_s)
    share = rest / above.sum() if above.sum() else 0.0
    return "\n".join(
        [
            f"{robot.name}: {len(results)} random sessions of {seconds:g} s (seeds "
            f"{results[0].seed}-{results[-1].seed}), QP as shipped",
            f"  above cond {SPIKE:g}: {above.sum():.1f} s in all ({100 * share:.0f} % of it at "
            f"rest), in {entries.sum()} entries; sessions with any: {int((entries > 0).sum())}, "
            f"> 1 s: {int((above > 1.0).sum())}; worst seed {worst.seed} ({worst.above_s:.1f} s)",
            f"  max cond per session: median {np.median([r.max_cond for r in results]):,.0f}, "
            f"largest {max(r.max_cond for r in results):,.0f}",
            f"  cost: halted at a singularity {sum(r.halted_s for r in results):.1f} s in all, in "
            f"{sum(r.halts for r in results)} halts; TCP path / commanded path: median "
            f"{np.median([r.path_ratio for r in results]):.3f}",
            f"  limits: max |qdot|/v_max {max(r.max_vel_ratio for r in results):.3f}, "
            f"min joint margin {min(r.min_limit_margin for r in results):.4f} rad",
        ]
    )


def write_csv(path, results: list[SeedEpisodes]) -> None:
    """One row per seed."""
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(asdict(results[0])))
        writer.writeheader()
        writer.writerows(asdict(r) for r in results)


def main(argv: list[str] | None = None) -> int:
    """Run the sweep and print the summary (exit 2 on bad input)."""
    p = argparse.ArgumentParser(
        prog="python -m teleop.singularity_sweep",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--robot", choices=sorted(ROBOTS), default="panda")
    p.add_argument("--seeds", type=positive_int, default=20, help="how many seeds (default 20)")
    p.add_argument("--first-seed", type=int, default=0, help="the first seed (default 0)")
    p.add_argument(
        "--seconds", type=positive_int, default=180, help="session length [s] (default 180)"
    )
    p.add_argument("--jobs", type=positive_int, default=None, help="worker processes")
    p.add_argument("--out", default=None, help="also write one CSV row per seed here")
    args = p.parse_args(argv)
    if args.first_seed < 0:
        p.error(f"--first-seed must be >= 0, got {args.first_seed}")
    finished: dict[int, SeedEpisodes] = {}
    try:
        if args.out is not None:
            check_writable(args.out, "sweep table", formats=("csv",))
        robot = load_robot(args.robot)
        seeds = list(range(args.first_seed, args.first_seed + args.seeds))
        sweep(robot, seeds, float(args.seconds), args.jobs, finished)
        code = 0
    except TeleopIKError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"interrupted: {len(finished)} of {args.seeds} seeds finished", file=sys.stderr)
        code = 130
    results = [finished[s] for s in sorted(finished)]
    if results:
        print(summary(robot, results, float(args.seconds)))
        if args.out is not None:
            write_csv(args.out, results)
    return code


if __name__ == "__main__":
    sys.exit(main())
