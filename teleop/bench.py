"""``python -m teleop.bench``: per-step cost of the QP vs the closed-form DLS, in one run.

Scenario (fixed): from home, the A/B "stretch" stream (hold +x 5.5 s to full
extension, where the velocity and position limits become active and the QP's active
set changes, rotate, come back) followed by the "circle" stream: 1,380 steps at 60 Hz,
after a 120-step warm-up on the same stream. Every variant replays the identical
twists. Per-step metrics (cond(J), sigma_min, manipulability, errors, margins) are
computed inside ``Controller.step`` and so are counted on **both** sides of every
ratio. BLAS is pinned to one thread.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import itertools  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import mink  # noqa: E402
import mujoco  # noqa: E402
import mujoco_menagerie as mm  # noqa: E402
import numpy as np  # noqa: E402
import qpsolvers  # noqa: E402
from scipy.linalg import lapack  # noqa: E402

from controller import DLSController, QPController, Robot, load_robot  # noqa: E402
from controller.arm_qp import ArmQPBuilder  # noqa: E402
from controller.kinematics import jacobian_metrics  # noqa: E402
from controller.qp_backends import make_backend  # noqa: E402
from controller.registry import ROBOTS  # noqa: E402
from tasks.rotations import quat_error  # noqa: E402

try:  # optional: the dev extra
    from pyinstrument import Profiler
except ImportError:
    Profiler = None
try:
    from threadpoolctl import threadpool_info
except ImportError:
    threadpool_info = None

from .ab import build_parser as ab_parser  # noqa: E402
from .ab import make_pair, run_ab, run_one, select_scenarios  # noqa: E402
from .ab_workers import job_count  # noqa: E402
from .bench_collision import collision_floor, print_floor  # noqa: E402
from .bench_refs import (  # noqa: E402
    BareDLS,
    DrakeDiffIK,
    FixedWork,
    PlainMink,
    RepeatedStep,
    clock_gaps,
)
from .bench_work import StepWork, count_steps, instruction_tail, print_work  # noqa: E402
from .devices import DeviceCommand  # noqa: E402
from .instruction_counter import open_counter  # noqa: E402
from .scenarios import build_scenarios  # noqa: E402
from .session import Session  # noqa: E402

CORE_PROBLEM = {"acceleration_limits": False, "collision_avoidance": False, "singularity": None}
"""The problem the performance targets are set on: TCP frame task, posture, position
and velocity limits. "Full safety" adds acceleration limits, floor and self-collision
avoidance and the singularity slowdown (the teleop default)."""
RATE = 60.0
DT = 1.0 / RATE
WARMUP = 120
ROUNDS = 3
"""Each variant runs the stream this many times, interleaved with the others."""
CHUNKS = 6
"""Within a round the variants take turns every 1/CHUNKS of the stream (230 steps), so a
burst of machine noise is shared out among them (measured over 10 runs: core daqp x Drake
0.85-0.99 with whole-stream turns, 0.94-0.97 with these)."""


def stream(robot: Robot | None = None) -> list[np.ndarray]:
    """The benchmark's twist stream (stretch then circle), turned toward the robot."""
    sc = build_scenarios(RATE, robot)
    ticks = sc["stretch"]().ticks + sc["circle"]().ticks
    return [t.twist for t in ticks]


def time_controller(ctrl, twists: list[np.ndarray]) -> np.ndarray:
    """Per-step wall times [us] of ``ctrl.step`` over the stream, after a warm-up."""
    return time_controllers({"ctrl": ctrl}, twists, chunks=1)["ctrl"]


def time_controllers(variants: dict, twists: list[np.ndarray], chunks: int) -> dict:
    """Per-step wall times [us] of each variant's ``step`` over the stream, after a
    warm-up, the variants taking turns every ``len(twists) / chunks`` steps (each keeps
    its own state: the same steps as one run each, with the machine's noise of the whole
    round shared out among them).
    """
    for ctrl in variants.values():
        ctrl.reset(ctrl.robot.q_home)
        for tw in twists[:WARMUP]:
            ctrl.step(tw, DT)
        ctrl.reset(ctrl.robot.q_home)
    times = {label: np.empty(len(twists)) for label in variants}
    edges = turn_edges(len(twists), chunks).tolist()
    clock = time.perf_counter
    for start, stop in itertools.pairwise(edges):
        for label, ctrl in variants.items():
            out = times[label]
            times_itself = getattr(ctrl, "times_itself", False)
            for i in range(start, stop):
                t0 = clock()
                ctrl.step(twists[i], DT)
                out[i] = ctrl.step_time if times_itself else clock() - t0
    return {label: t * 1e6 for label, t in times.items()}


def turn_edges(n_steps: int, chunks: int) -> np.ndarray:
    """Where the variants' turns start (and the last one ends): ``chunks + 1`` step indices."""
    return np.linspace(0, n_steps, chunks + 1).round().astype(int)


def turn_starts(n_steps: int, chunks: int) -> np.ndarray:
    """The first step of each turn: it runs on caches full of the other variants' data
    (measured on the Panda: 3x the median step, 18 of the 42 samples above a core QP's
    p99 over 3 rounds), a cost of the interleave, not of the step in a loop.
    """
    return turn_edges(n_steps, chunks)[:-1]


class MinkSolveIK:
    """Reference: plain ``mink.solve_ik`` through qpsolvers (what mink's examples do)."""

    def __init__(self, robot: Robot, solver: str):
        self.inner = QPController(robot, solver="daqp", **CORE_PROBLEM)
        self.robot, self.solver = robot, solver
        # mink's own PostureTask, not this project's cached subclass.
        posture = mink.PostureTask(robot.model, cost=self.inner.tasks[1].cost.copy())
        posture.set_target(robot.q_home)
        self.tasks = [self.inner.frame_task, posture]

    def reset(self, q):
        """Reset the configuration and target."""
        self.inner.reset(q)

    def step(self, twist, dt):
        """One step the way mink's examples do it (build + qpsolvers + integrate)."""
        c = self.inner
        p, quat = c.tcp_pose_arrays()
        c.target.advance_to(twist, dt, p, quat)
        c.frame_task.set_target(c.target.T_world_target)
        c.configuration.update()  # plain mink: no Jacobian cache
        kw = {"eps_abs": 1e-7, "eps_rel": 1e-7} if self.solver == "osqp" else {}
        v = mink.solve_ik(
            c.configuration,
            self.tasks,
            dt,
            self.solver,
            damping=c.params.damping,
            limits=c.limits,
            constraints=c.constraints,
            **kw,
        )
        jacobian_metrics(c.tcp_jacobian())
        c.configuration.integrate_inplace(v, dt)


def stats(times: np.ndarray) -> tuple[float, float]:
    """(median, p99) [us] over every timed step of every round."""
    return float(np.median(times)), float(np.percentile(times, 99))


def fastest_round(times: np.ndarray) -> np.ndarray:
    """Each step's fastest round (``times``: rounds x steps) [us]: the work itself, the
    machine's noise (which rarely hits one step in every round) removed.
    """
    return np.min(times, axis=0)


def work_tail(times: np.ndarray) -> float:
    """p99/median of each step's fastest round: the spread of the work itself."""
    fastest = fastest_round(times)
    return float(np.percentile(fastest, 99) / np.median(fastest))


def bench_controllers(
    robot: Robot,
    twists,
    include_reference: bool,
    cold: dict | None = None,
    work: dict | None = None,
) -> dict[str, np.ndarray]:
    """Step times [us] (rounds x steps) of every controller variant on one robot, the
    first step of each turn left out (:func:`turn_starts`; into ``cold`` if given, per
    variant). With ``work`` given and the CPU's instruction counter available, each
    variant's instructions per step into it too (:mod:`teleop.bench_work`).
    """
    variants = make_variants(robot, twists, include_reference)
    out: dict[str, list[np.ndarray]] = {label: [] for label in variants}
    for _ in range(ROUNDS):  # interleaved: machine drift hits every variant alike
        for label, t in time_controllers(variants, twists, CHUNKS).items():
            out[label].append(t)
    starts = turn_starts(len(twists), CHUNKS)
    if cold is not None:
        cold.update({label: np.array(t)[:, starts] for label, t in out.items()})
    if work is not None:
        work.update(count_work(variants, twists))
    return {label: np.delete(np.array(t), starts, axis=1) for label, t in out.items()}


def count_work(variants: dict, twists) -> dict[str, StepWork]:
    """Instructions per step of each variant (none where the counter is unavailable; the
    repeated reference left out: its ``step`` also restores its state).
    """
    counter = open_counter()
    if counter is None:
        return {}
    with counter:
        return {
            label: count_steps(ctrl, twists, DT, WARMUP, counter)
            for label, ctrl in variants.items()
            if not getattr(ctrl, "times_itself", False)
        }


def make_variants(robot: Robot, twists, include_reference: bool) -> dict[str, object]:
    """The bench's controllers by label: ours, and with ``include_reference`` the
    reference rows.
    """
    variants: dict[str, object] = {"DLS (closed form)": DLSController(robot)}
    for solver in ("daqp", "osqp", "quadprog", "proxqp"):
        if solver in qpsolvers.available_solvers:
            label = "QP osqp (persistent, warm)" if solver == "osqp" else f"QP {solver}"
            variants[label] = QPController(robot, solver=solver, **CORE_PROBLEM)
    for solver in ("daqp", "osqp"):
        variants[f"QP {solver}, full safety"] = QPController(robot, solver=solver)
    if include_reference:
        variants[BARE] = BareDLS(robot)
        variants[MINK] = PlainMink(robot)
        if DrakeDiffIK.available and robot.spec.tcp_add is not None:
            variants[DRAKE] = DrakeDiffIK(robot)
        variants["ref: mink.solve_ik daqp + metrics"] = MinkSolveIK(robot, "daqp")
        variants["ref: mink.solve_ik osqp (qpsolvers)"] = MinkSolveIK(robot, "osqp")
        variants[NOISE] = FixedWork(robot)
        core = QPController(robot, solver="daqp", **CORE_PROBLEM)
        variants[REPEATED] = RepeatedStep(core, twists, DT, REPEATED_AT)
    return variants


BARE = "ref: bare closed-form DLS (the lab)"
MINK = "ref: plain mink.solve_ik daqp"
DRAKE = "ref: Drake DoDifferentialInverseKinematics"
NOISE = "ref: fixed work, no IK (machine noise)"
REPEATED = "ref: QP daqp, one step repeated (noise)"
REPEATED_AT = 600
"""The stream step the repeated reference takes every time (the stretch, arm moving)."""


def print_table(
    title: str, results: dict[str, np.ndarray], base: str, cold: dict | None = None
) -> None:
    """Median, p99 and ratios to ``base``, the bare DLS and Drake (measured in this run);
    with ``cold`` (the turns' first steps), how much those cost.
    """
    b = np.median(results[base])
    refs = [(name, np.median(results[name])) for name in (BARE, DRAKE) if name in results]
    print(f"\n{title}")
    head = "".join(f"{'x ' + ('bare' if n == BARE else 'Drake'):>9}" for n, _ in refs)
    print(
        f"  {'variant':<44}{'median us':>10}{'p99 us':>10}{'p99/med':>8}{'work':>6}{'x DLS':>8}{head}"
    )
    for label, t in results.items():
        med, p99 = stats(t)
        cols = "".join(f"{med / r:>9.2f}" for _, r in refs)
        print(
            f"  {label:<44}{med:>10.1f}{p99:>10.1f}{p99 / med:>8.2f}{work_tail(t):>6.2f}"
            f"{med / b:>8.2f}{cols}"
        )
    print(
        f"  work: p99/median of each step's fastest of the {ROUNDS} rounds (the spread of the "
        "work itself, machine noise removed)"
    )
    if cold:
        label = "QP daqp" if "QP daqp" in cold else base
        n = cold[label].size
        print(
            f"  Not counted: the first step of each variant's turn ({n} of "
            f"{n + results[label].size} samples), on caches the other variants' turns filled: "
            f"{label} {np.median(cold[label]):.0f} us median there, "
            f"{np.median(cold[label]) / np.median(results[label]):.1f} x its other steps."
        )


def target_rows(
    results: dict[str, np.ndarray], ab_full_safety: float
) -> list[tuple[str, float, float]]:
    """The lean-step targets as (label, ratio measured in this run, bound): met if <=."""
    med = {k: stats(v)[0] for k, v in results.items()}
    p99 = {k: stats(v)[1] for k, v in results.items()}
    rows = [("DLSController.step <= 2.0 x bare DLS", med["DLS (closed form)"] / med[BARE], 2.0)]
    if DRAKE in med:
        drake = med[DRAKE]
        rows += [
            ("QP core daqp <= 1.0 x Drake", med["QP daqp"] / drake, 1.0),
            ("QP full safety daqp <= 1.6 x Drake", med["QP daqp, full safety"] / drake, 1.6),
            ("QP full safety osqp <= 2.0 x Drake", med["QP osqp, full safety"] / drake, 2.0),
        ]
    rows.append(("QP core daqp < plain mink", med["QP daqp"] / med[MINK], 1.0))
    for label in [k for k in med if k.startswith("QP")]:
        rows.append((f"p99 <= 2 x median: {label}", p99[label] / med[label], 2.0))
        rows.append((f"p99 < 300 us: {label}", p99[label] / 300.0, 1.0))
    rows.append(
        ("A/B runner >= 300 simulated s per wall s (full safety)", 300.0 / ab_full_safety, 1.0)
    )
    return rows


def work_vs_drake(results: dict[str, np.ndarray]) -> dict[str, float]:
    """Median of each step's fastest round, x Drake's, for the QP variants the targets name."""
    drake = np.median(fastest_round(results[DRAKE]))
    return {
        label.removeprefix("QP "): float(np.median(fastest_round(results[label])) / drake)
        for label in ("QP daqp", "QP daqp, full safety", "QP osqp, full safety")
    }


def print_targets(
    results: dict[str, np.ndarray], ab_full_safety: float, work: dict[str, StepWork] | None = None
) -> None:
    """The lean-step targets, each a ratio measured in this run: met or not (with
    ``work``, the tails in instructions beside the timed ones).
    """
    med = {k: stats(v)[0] for k, v in results.items()}
    p99 = {k: stats(v)[1] for k, v in results.items()}
    print("\nTargets (ratio measured in this run; met if <= the bound):")
    for label, ratio, bound in target_rows(results, ab_full_safety):
        print(f"  {'met ' if ratio <= bound else 'MISS'}  {label:<62}{ratio:>7.2f} (<= {bound:g})")
    if REPEATED in med:
        print(
            f"  Tail floor here: the core QP's step repeated on identical input every time "
            f"({med[REPEATED]:.0f} us; its work's own spread {work_tail(results[REPEATED]):.2f}) "
            f"has p99/median {p99[REPEATED] / med[REPEATED]:.2f}, small fixed work "
            f"({med[NOISE]:.0f} us) {p99[NOISE] / med[NOISE]:.2f}: the machine's own noise, "
            "under every tail ratio."
        )
    gaps = clock_gaps()
    print(
        f"  The machine meanwhile: a spinning clock lost {gaps.lost_ms_per_s:.0f} ms a second, "
        f"in {gaps.over_10us:.0f} gaps over 10 us a second, {gaps.over_60us:.0f} over 60 us "
        "(each a preemption: a step it hits runs that much longer, and on emptied caches)."
    )
    tails = ", ".join(
        f"{k.removeprefix('QP ')} {work_tail(results[k]):.2f}" for k in med if k.startswith("QP")
    )
    print(f"  Tail of the work alone (p99/median of each step's fastest round): {tails}.")
    if work:
        counted = ", ".join(
            f"{k.removeprefix('QP ')} {instruction_tail(w):.2f}"
            for k, w in work.items()
            if k.startswith("QP")
        )
        print(
            f"  The same in instructions (counted: no machine in it): {counted}. Where this is "
            "under 2 and the timed one is not, the machine made the difference."
        )
    if DRAKE in med:
        drake_work = float(np.median(fastest_round(results[DRAKE])))
        vs_drake = ", ".join(f"{k} {r:.2f}" for k, r in work_vs_drake(results).items())
        print(
            f"  Medians of the work alone, x Drake's ({drake_work:.0f} us): {vs_drake}. A full-safety "
            "step's cost is bimodal (steps that evaluate a collision limit or look ahead at a "
            "singularity cost 10-50 us more than the rest), so its raw median, near the edge of "
            "the cheaper mode, moves with the machine's noise more than the others."
        )
    budget = 1e6 / (300.0 * RATE)
    drake = f", Drake's {med[DRAKE]:.0f} us" if DRAKE in med else ""
    print(
        f"  A/B floor: 300 simulated s per wall s at {RATE:g} Hz leaves {budget:.1f} us per step "
        f"with the plant; the core QP alone took {med['QP daqp']:.0f} us here{drake}."
    )


def print_target_spread(runs: list[dict[str, np.ndarray]], ab_full_safety: float) -> None:
    """How often each target was met over repeated runs, with the range of its ratio."""
    rows = [target_rows(results, ab_full_safety) for results in runs]
    print(
        f"\nTargets over {len(runs)} runs (each its own interleaved rounds; the A/B runner "
        "measured once):"
    )
    for i, (label, _, bound) in enumerate(rows[0]):
        ratios = [run[i][1] for run in rows]
        met = sum(ratio <= bound for ratio in ratios)
        spread = f"{min(ratios):.2f}-{max(ratios):.2f}"
        print(f"  met in {met:>2} of {len(runs):<2} {label:<62}{spread:>11} (<= {bound:g})")
    if all(DRAKE in results for results in runs):
        work = [work_vs_drake(results) for results in runs]
        spans = ", ".join(
            f"{k} {min(w[k] for w in work):.2f}-{max(w[k] for w in work):.2f}" for k in work[0]
        )
        print(f"  Medians of the work alone, x Drake's, over the runs: {spans}.")
    if all(REPEATED in results for results in runs):
        floors = [stats(r[REPEATED])[1] / stats(r[REPEATED])[0] for r in runs]
        above = sum(f > 2.0 for f in floors)
        print(
            f"  Tail floor (the core QP's step repeated on identical input), p99/median over "
            f"the runs: {min(floors):.2f}-{max(floors):.2f}, above 2 in {above} of {len(runs)}."
        )


# -- scaling: one Panda vs two Pandas side by side (MjSpec) -----------------------------
def dual_panda_model(n_arms: int) -> tuple[mujoco.MjModel, list[str], list[str]]:
    """``n_arms`` Pandas (1 or 2) 0.8 m apart, each with a ``tcp`` site; (model, sites, joints)."""
    spec = mm.get("franka_emika_panda").spec()
    spec.body("hand").add_site(name="tcp", pos=[0, 0, 0.1034])
    sites, joints = ["tcp"], [f"joint{i}" for i in range(1, 8)]
    if n_arms == 2:
        other = mm.get("franka_emika_panda").spec("panda")
        other.body("hand").add_site(name="tcp", pos=[0, 0, 0.1034])
        spec.worldbody.add_frame(pos=[0, 0.8, 0]).attach_body(other.body("link0"), "b_", "")
        sites.append("b_tcp")
        joints += [f"b_joint{i}" for i in range(1, 8)]
    return spec.compile(), sites, joints


def chain_robot(model: mujoco.MjModel, joints: list[str]) -> Robot:
    """A Robot record for a multi-arm model (only what the QP assembly needs)."""
    ids = [model.joint(j).id for j in joints]
    panda = ROBOTS["panda"]
    q_home = model.qpos0.copy()
    qpos_idx = model.jnt_qposadr[ids]
    q_home[qpos_idx] = np.tile(panda.q_home_arm, len(joints) // 7)
    return Robot(
        name="chain",
        model=model,
        tcp_site="tcp",
        tcp_site_id=0,
        arm_joints=tuple(joints),
        qpos_idx=qpos_idx,
        dof_idx=model.jnt_dofadr[ids],
        q_home=q_home,
        q_min=model.jnt_range[ids, 0],
        q_max=model.jnt_range[ids, 1],
        v_max=np.tile(panda.v_max, len(joints) // 7),
        a_max=np.tile(panda.a_max, len(joints) // 7),
        v_cartesian_max=panda.v_cartesian_max,
        spec=panda,
    )


def bench_chain(n_arms: int, twists, solvers=("daqp", "osqp")) -> dict[str, np.ndarray]:
    """Step cost with ``n_arms`` TCP tasks (each commanded the same twist).

    Both sides: Jacobians, the step, SVD metrics of the stacked Jacobian, integration.
    """
    model, sites, joints = dual_panda_model(n_arms)
    robot = chain_robot(model, joints)
    conf = mink.Configuration(model, robot.q_home)
    arm = robot.dof_idx
    out: dict[str, np.ndarray] = {}
    # DLS on the stacked (6k x 7k) Jacobian.
    jac = np.empty((6, model.nv))
    site_ids = [model.site(s).id for s in sites]
    lam2 = 0.05**2 * np.eye(6 * n_arms)

    def dls_step(targets):
        J = np.empty((6 * n_arms, len(arm)))
        e = np.empty(6 * n_arms)
        for k, sid in enumerate(site_ids):
            mujoco.mj_jacSite(model, conf.data, jac[:3], jac[3:], sid)
            J[6 * k : 6 * k + 6] = jac[:, arm]
            e[6 * k : 6 * k + 3] = targets[k][4:] - conf.data.site_xpos[sid]
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, conf.data.site_xmat[sid])
            e[6 * k + 3 : 6 * k + 6] = quat_error(targets[k][:4], quat)
        _, y, _ = lapack.dposv(J @ J.T + lam2, e)
        jacobian_metrics(J)
        dq = np.zeros(model.nv)
        dq[arm] = J.T @ y
        conf.integrate_inplace(dq / DT, DT)

    tasks = [
        mink.FrameTask(s, "site", position_cost=1.0, orientation_cost=1.0, lm_damping=1.0)
        for s in sites
    ]
    cost = np.zeros(model.nv)
    cost[arm] = 1e-2
    posture = mink.PostureTask(model, cost=cost)
    posture.set_target(robot.q_home)
    limits = [
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(model, dict(zip(joints, robot.v_max, strict=True))),
    ]
    builder = ArmQPBuilder(robot, [*tasks, posture], limits, 0.05**2)

    def make_qp_step(backend):
        def qp_step(targets):
            for task, t in zip(tasks, targets, strict=True):
                task.set_target(mink.SE3(wxyz_xyz=t))
            qp = builder.build(conf, DT)
            x = backend.solve(qp)
            J = np.vstack([conf.get_frame_jacobian(s, "site")[:, arm] for s in sites])
            jacobian_metrics(J)
            dq = np.zeros(model.nv)
            if x is not None:
                dq[arm] = x
            conf.integrate_inplace(dq / DT, DT)

        return qp_step

    variants = {"DLS": dls_step}
    for s in solvers:
        variants[f"QP {s}"] = make_qp_step(make_backend(s))
    for label, fn in variants.items():
        conf.update(robot.q_home)
        targets = [conf.get_transform_frame_to_world(s, "site").wxyz_xyz.copy() for s in sites]
        times = np.empty(len(twists))
        for i, tw in enumerate(twists):
            for t in targets:
                t[4:] += tw[:3] * DT
            t0 = time.perf_counter()
            fn(targets)
            times[i] = time.perf_counter() - t0
        out[label] = times[WARMUP:] * 1e6
    return out


def bench_teleop_tick(robot: Robot, twists) -> np.ndarray:
    """Full teleop tick without rendering: session logic, QP step, plant, log row."""
    args = ab_parser().parse_args([])
    session = Session(robot, make_pair(robot, args), "qp")
    times = np.empty(len(twists))
    for i, tw in enumerate(twists):
        t0 = time.perf_counter()
        session.step(DeviceCommand(twist=tw, in_world=True))
        times[i] = time.perf_counter() - t0
    return times[WARMUP:] * 1e6


def bench_ab_throughput(robot: Robot) -> dict[str, float]:
    """Simulated seconds per wall second, one controller, kinematic mode."""
    scenario = build_scenarios(RATE, robot)["random"]()
    controllers = {
        "DLS": DLSController(robot),
        "QP daqp (core problem)": QPController(robot, **CORE_PROBLEM),
        "QP daqp, full safety": QPController(robot),
    }
    out = {}
    for key, ctrl in controllers.items():
        t0 = time.perf_counter()
        run_one(robot, ctrl, scenario, RATE, "kinematic")
        out[key] = len(scenario.ticks) * DT / (time.perf_counter() - t0)
    return out


def bench_ab_runner(robot: Robot) -> dict[int, float]:
    """Wall seconds of ``python -m teleop.ab --scenario all``'s work (both controllers,
    figures and tables) in one process and with one worker per core (jobs -> seconds).
    """
    scenarios = select_scenarios("all", RATE, robot)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for jobs in sorted({1, job_count(None, len(scenarios))}):
            args = ab_parser().parse_args(["--no-progress", "--jobs", str(jobs)])
            t0 = time.perf_counter()
            run_ab(robot, scenarios, args, Path(tmp) / str(jobs))
            out[jobs] = time.perf_counter() - t0
    return out


def print_ab_runner(robot: Robot, seconds: dict[int, float]) -> None:
    """One line: the runner's wall time and simulated seconds per wall second, per job count."""
    simulated = sum(len(s.ticks) for s in select_scenarios("all", RATE, robot)) / RATE
    parts = [
        f"{jobs} job{'s' if jobs > 1 else ''}: {wall:.1f} s ({simulated / wall:.0f} scenario s "
        "per wall s)"
        for jobs, wall in seconds.items()
    ]
    if len(seconds) > 1:
        parts.append(f"{seconds[1] / seconds[max(seconds)]:.2f} x faster with workers")
    print(
        f"A/B runner end to end (--scenario all, {simulated:.0f} simulated s through both "
        "controllers, figures and tables): " + ", ".join(parts)
    )


def profile_qp(robot: Robot, twists) -> None:
    """Where a QP step's time goes (pyinstrument)."""
    if Profiler is None:
        print("  (pyinstrument not installed: pip install pyinstrument)")
        return
    ctrl = QPController(robot, solver="daqp")
    profiler = Profiler(interval=0.0001)
    profiler.start()
    for _ in range(5):
        ctrl.reset(robot.q_home)
        for tw in twists:
            ctrl.step(tw, DT)
    profiler.stop()
    print(profiler.output_text(unicode=False, color=False))


def main(argv: list[str] | None = None) -> int:
    """Run every benchmark and print the numbers and ratios."""
    p = argparse.ArgumentParser(
        prog="python -m teleop.bench",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--quick", action="store_true", help="skip the reference and scaling runs")
    p.add_argument("--profile", action="store_true", help="also profile the QP step")
    p.add_argument("--robot", choices=sorted(ROBOTS), default="panda", help="the arm measured")
    p.add_argument(
        "--repeat",
        type=int,
        default=1,
        metavar="N",
        help="run the step timings N times and say how often each target was met (not --quick)",
    )
    args = p.parse_args(argv)
    if args.repeat < 1 or (args.quick and args.repeat > 1):
        p.error("--repeat takes a count >= 1, and needs the reference runs (drop --quick)")
    warnings.filterwarnings("ignore")
    try:
        return run_bench(args)
    except KeyboardInterrupt:
        print("teleop.bench: interrupted (the lines above were measured)", file=sys.stderr)
        return 130


def run_bench(args: argparse.Namespace) -> int:
    """Every benchmark of ``main``'s options; 130 if ``--repeat`` was cut short by Ctrl-C
    (its spread then over the runs that finished).
    """
    if threadpool_info is not None:
        blas = ", ".join(
            f"{i['internal_api']} {i['num_threads']} thread(s)" for i in threadpool_info()
        )
    else:
        blas = f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}"
    robot = load_robot(args.robot)
    twists = stream(robot)
    print(
        f"Benchmark: {len(twists)} steps at {RATE:g} Hz (stretch + circle), warm-up {WARMUP}; "
        f"BLAS: {blas}. Metrics counted on both sides of every ratio."
    )
    cold: dict[str, np.ndarray] = {}
    work: dict[str, StepWork] = {}
    panda = bench_controllers(robot, twists, include_reference=not args.quick, cold=cold, work=work)
    print_table(
        f"{robot.spec.description} ({robot.n_arm} arm joints, nv {robot.model.nv}): per step "
        "incl. kinematics and metrics; QP rows without a suffix solve the core problem (frame "
        "+ posture + position and velocity limits)",
        panda,
        "DLS (closed form)",
        cold,
    )
    if work:
        print_work(work, panda)
    else:
        print("\n(Instructions per step: the CPU's counter is not available here.)")
    base = np.median(panda["DLS (closed form)"])
    tick = bench_teleop_tick(robot, twists)
    med, p99 = stats(tick)
    print(
        f"\nTeleop tick without rendering (QP daqp full safety + session + plant + log): median {med:.1f} us, "
        f"p99 {p99:.1f} us, {med / base:.2f} x DLS step; at 60 Hz that is "
        f"{100 * med * 1e-6 * RATE:.2f} % of one core"
    )
    thr = bench_ab_throughput(robot)
    print(
        "A/B runner throughput (random scenario, kinematic): "
        + ", ".join(f"{k}: {v:.0f} simulated s per wall s" for k, v in thr.items())
    )
    if not args.quick:
        print_ab_runner(robot, bench_ab_runner(robot))
        print_targets(panda, thr["QP daqp, full safety"], work)
        full = float(np.median(panda["QP daqp, full safety"]))
        print_floor(collision_floor(robot, twists, DT), full, len(twists))
    if args.repeat > 1:
        runs = [panda]
        try:
            for k in range(2, args.repeat + 1):
                print(f"  (run {k} of {args.repeat})", file=sys.stderr, flush=True)
                runs.append(bench_controllers(robot, twists, include_reference=True))
        except KeyboardInterrupt:  # the runs that finished still say something
            print(f"\nInterrupted: the spread of the {len(runs)} runs that finished.")
            print_target_spread(runs, thr["QP daqp, full safety"])
            return 130
        print_target_spread(runs, thr["QP daqp, full safety"])
    if not args.quick and robot.name == "panda":
        iiwa = bench_controllers(load_robot("iiwa14"), twists, include_reference=False)
        print_table("iiwa 14 (7 joints, no fingers)", iiwa, "DLS (closed form)")
        one = bench_chain(1, twists)
        two = bench_chain(2, twists)
        print(
            "\nScaling, same harness (Jacobians + step + SVD metrics + integration on both sides):"
        )
        print(
            f"  {'variant':<10}{'1 Panda, 7 j, 1 TCP':>22}{'2 Pandas, 14 j, 2 TCP':>24}{'us per added joint':>20}"
        )
        for label in one:
            m1, m2 = np.median(one[label]), np.median(two[label])
            print(f"  {label:<10}{m1:>19.1f} us{m2:>21.1f} us{(m2 - m1) / 7:>20.2f}")
        print(
            f"  ratio QP daqp / DLS: {np.median(one['QP daqp']) / np.median(one['DLS']):.2f} (7 j), "
            f"{np.median(two['QP daqp']) / np.median(two['DLS']):.2f} (14 j)"
        )
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(f"\nPeak memory (max RSS of this process): {rss / 1024:.0f} MiB")
    if args.profile:
        print("\nProfile of the QP (daqp) step:")
        profile_qp(robot, twists)
    return 0


if __name__ == "__main__":
    sys.exit(main())
