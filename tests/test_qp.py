import copy

import mink
import numpy as np
import pytest
import qpsolvers
from mink import SE3, SO3

from controller import DLSController, InvalidParameterError, QPController, Status
from controller.arm_qp import ArmQP
from controller.qp_backends import DaqpBackend, OsqpBackend, QPBackend, solve_soft_rows
from tasks.acceleration_limit import brake
from tasks.collision import collision_rows
from teleop.bench import stream

DT = 1 / 60


def _offset_target(ctrl, dp, dw):
    T = ctrl.T_world_tcp
    return SE3.from_rotation_and_translation(
        SO3.exp(np.asarray(dw)) @ T.rotation(), T.translation() + np.asarray(dp)
    )


def _random_start(ctrl, panda, rng, margin=0.3):
    q = panda.q_home.copy()
    q[panda.qpos_idx] = rng.uniform(panda.q_min + margin, panda.q_max - margin)
    ctrl.reset(q)
    ctrl.frame_task.set_target(_offset_target(ctrl, rng.normal(0, 0.01, 3), rng.normal(0, 0.02, 3)))


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_unconstrained_qp_equals_closed_form_dls(panda, solver):
    """No limits, no posture, lm_damping 0: QP step == J^T (J J^T + d I)^-1 (-e)."""
    d = 0.05**2
    ctrl = QPController(
        panda, solver=solver, posture_cost=0.0, lm_damping=0.0, damping=d, limits=[]
    )
    rng = np.random.default_rng(3)
    for _ in range(5):
        _random_start(ctrl, panda, rng)
        jac = ctrl.frame_task.compute_jacobian(ctrl.configuration)[:, panda.dof_idx]
        err = ctrl.frame_task.compute_error(ctrl.configuration)
        dq_dls = jac.T @ np.linalg.solve(jac @ jac.T + d * np.eye(6), -err)
        # mink's own formulation, solved through qpsolvers ...
        problem = mink.build_ik(
            ctrl.configuration, ctrl.tasks, DT, damping=d, limits=[], constraints=ctrl.constraints
        )
        kwargs = {"eps_abs": 1e-10, "eps_rel": 1e-10} if solver == "osqp" else {}
        x_mink = qpsolvers.solve_problem(problem, solver=solver, **kwargs).x
        # ... and this project's assembly with its backend.
        x_fast = ctrl.backend.solve(ctrl.builder.build(ctrl.configuration, DT))
        tol = 1e-8 if solver == "daqp" else 1e-6
        np.testing.assert_allclose(x_mink[panda.dof_idx], dq_dls, atol=tol, rtol=0)
        np.testing.assert_allclose(x_mink[7:], 0.0, atol=tol)  # fingers frozen
        np.testing.assert_allclose(x_fast, dq_dls, atol=tol, rtol=0)


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_fast_assembly_matches_mink_build_ik_with_limits_active(panda, solver):
    """Full problem (posture, LM damping, limits) near joint limits: same minimiser."""
    ctrl = QPController(panda, solver=solver)
    rng = np.random.default_rng(7)
    active = 0
    for _ in range(8):
        _random_start(ctrl, panda, rng, margin=0.002)
        ctrl.frame_task.set_target(
            _offset_target(ctrl, rng.normal(0, 0.05, 3), rng.normal(0, 0.3, 3))
        )
        problem = mink.build_ik(
            ctrl.configuration,
            ctrl.tasks,
            DT,
            damping=ctrl.params.damping,
            limits=ctrl.limits,
            constraints=ctrl.constraints,
        )
        x_ref = qpsolvers.solve_problem(problem, solver="daqp").x[panda.dof_idx]
        qp = ctrl.builder.build(ctrl.configuration, DT)
        x_fast = ctrl.backend.solve(qp)
        np.testing.assert_allclose(x_fast, x_ref, atol=1e-8 if solver == "daqp" else 2e-6)
        active += int(np.sum(np.isclose(x_ref, qp.lb) | np.isclose(x_ref, qp.ub)))
    assert active > 0, "no bound was active: the test does not exercise the limits"


def test_box_bounds_equal_mink_limit_inequalities(panda):
    ctrl = QPController(panda)
    rng = np.random.default_rng(11)
    arm = panda.dof_idx
    for _ in range(5):
        _random_start(ctrl, panda, rng, margin=0.01)
        lb, ub = ctrl.builder.bounds(ctrl.configuration, DT)
        ub_ref, lb_ref = np.full(7, np.inf), np.full(7, -np.inf)
        for limit in ctrl.limits:
            if limit in ctrl.collision_limits:
                continue  # general rows, not a box
            G, h = limit.compute_qp_inequalities(ctrl.configuration, DT)
            for row, bound in zip(G, h, strict=True):
                (nz,) = np.flatnonzero(row)
                if nz in arm:
                    i = int(np.flatnonzero(arm == nz)[0])
                    if row[nz] > 0:
                        ub_ref[i] = min(ub_ref[i], bound / row[nz])
                    else:
                        lb_ref[i] = max(lb_ref[i], bound / row[nz])
        np.testing.assert_allclose(lb, lb_ref, atol=1e-12)
        np.testing.assert_allclose(ub, ub_ref, atol=1e-12)


def test_world_frame_dls_controller_agrees_with_qp_for_small_errors(panda):
    """World-aligned DLS (mj_jacSite) and mink's body-frame QP give the same step."""
    d = 0.05**2
    qp = QPController(panda, posture_cost=0.0, lm_damping=0.0, damping=d, limits=[])
    dls = DLSController(panda, damping=0.05)
    twist = np.array([0.05, -0.03, 0.02, 0.1, -0.2, 0.15])
    r_qp = qp.step(twist, DT)
    r_dls = dls.step(twist, DT)
    # Differences are second order in the (one-step, ~1 mm) error: jlog vs identity.
    np.testing.assert_allclose(r_qp.qdot, r_dls.qdot, atol=2e-3 * np.abs(r_dls.qdot).max())


def test_qp_failure_is_a_safe_hold(panda):
    class Broken(QPBackend):
        name = "broken"

        def _solve(self, qp):
            raise RuntimeError("solver crashed")

    ctrl = QPController(panda)
    ctrl.backend = Broken()
    q0 = ctrl.q
    r = ctrl.step(np.array([0.1, 0, 0, 0, 0, 0]), DT)
    assert r.status is Status.QP_FAILED
    np.testing.assert_array_equal(r.qdot, 0.0)
    np.testing.assert_array_equal(r.q, q0)
    assert np.isfinite(r.cond)


def test_unknown_solver_lists_available(panda):
    with pytest.raises(InvalidParameterError, match="available"):
        QPController(panda, solver="no_such_solver")


@pytest.mark.parametrize("bad", [{"damping": -1.0}, {"lm_damping": -0.1}, {"posture_cost": np.nan}])
def test_negative_or_nan_parameters_rejected(panda, bad):
    with pytest.raises(InvalidParameterError):
        QPController(panda, **bad)


def test_negative_dls_damping_rejected(panda):
    with pytest.raises(InvalidParameterError, match="lambda"):
        DLSController(panda, damping=-0.05)


def test_osqp_solver_is_set_up_once_and_reused(panda):
    """Persistent OSQP: one setup, then only values and bounds are updated."""
    ctrl = QPController(panda, solver="osqp", collision_avoidance=False)
    for k in range(120):
        ctrl.step(np.array([0.1 if k < 60 else -0.1, 0, 0, 0, 0, 0.2]), DT)
    assert ctrl.backend.setups == 1
    assert ctrl.fallback_solves == 0


def test_osqp_keeps_one_solver_per_row_count_and_matches_daqp(panda):
    """Collision rows come and go: one OSQP setup per distinct row count, none again
    after a reset, and every QP solved as DAQP (an exact active-set solver) solves it.
    """
    ctrl = QPController(panda, solver="daqp")
    osqp_backend, daqp_backend = OsqpBackend(), DaqpBackend()
    push = [np.array([0.0, 0.0, -0.25, 0.0, 0.0, 0.0])] * 150  # down toward the floor
    push += [np.array([0.25, 0.0, 0.0, 0.0, 0.0, 0.6])] * 150
    row_counts, worst = [], 0.0
    for twist in push:
        ctrl.step(twist, DT)
        qp = ctrl.builder.build(ctrl.configuration, DT)
        row_counts.append(0 if qp.G is None else len(qp.h))
        x_daqp = daqp_backend.solve(qp)
        worst = max(worst, float(np.abs(osqp_backend.solve(qp) - x_daqp).max()))
    assert len(set(row_counts)) >= 3 and max(row_counts) > 0  # rows did come and go
    assert osqp_backend.setups == len(set(row_counts))
    # [rad] of steps up to 0.036 rad: OSQP's own accuracy at eps 1e-7 (a solver set up
    # afresh for each QP differs from DAQP by as much: 4.1e-5 measured, warm 3.7e-5).
    assert worst < 1e-4
    osqp_backend.reset()
    qp = ctrl.builder.build(ctrl.configuration, DT)
    assert osqp_backend.solve(qp) is not None
    assert osqp_backend.setups == len(set(row_counts))  # cold again, without a new setup


def test_osqp_is_set_up_for_every_row_count_before_the_first_step(panda):
    """A count of collision rows first seen mid-stream costs no setup (0.6-0.8 ms, the
    osqp variant's worst steps), and the solvers set up ahead solve as DAQP does."""
    ctrl = QPController(panda, solver="osqp")
    pairs = sum(len(limit.geom_id_pairs) for limit in ctrl.collision_limits)
    assert ctrl.backend.setups == pairs + 1  # 0 to all pairs in range
    probe, daqp_backend = QPController(panda, solver="daqp"), DaqpBackend()
    counts, worst = set(), 0.0
    for twist in stream(panda)[:700]:
        ctrl.step(twist, DT)
        counts.add(sum(len(limit.active_pairs) for limit in ctrl.collision_limits))
        probe.reset(ctrl.q)
        probe.frame_task.set_target(probe.T_world_tcp)
        qp = probe.builder.build(probe.configuration, DT)
        worst = max(worst, float(np.abs(ctrl.backend.solve(qp) - daqp_backend.solve(qp)).max()))
    assert len(counts) >= 5
    assert ctrl.backend.setups == pairs + 1
    assert worst < 1e-4  # OSQP's accuracy at eps 1e-7 (see the test above)


def test_soft_rows_keep_the_box_and_break_the_rows_least():
    """Bounds hard, rows soft: x0 >= 2 cannot hold inside |x| <= 1, so x0 = 1."""
    qp = ArmQP(
        H=np.eye(2), c=np.zeros(2), lb=-np.ones(2), ub=np.ones(2),
        G=np.array([[-1.0, 0.0], [0.0, 1.0]]), h=np.array([-2.0, 0.5]),
    )  # fmt: skip
    x = solve_soft_rows(qp)
    np.testing.assert_allclose(x, [1.0, 0.0], atol=1e-9)
    qp.h = np.array([-0.5, 0.5])  # feasible: the rows hold (to DAQP's soft weight, 1e-6)
    np.testing.assert_allclose(solve_soft_rows(qp), [0.5, 0.0], atol=1e-6)


class _FailsTheFirstSolves(DaqpBackend):
    """Stands in for collision rows that conflict with the acceleration box until a margin
    is slackened: the step's first ``n`` QPs with rows fail (its own, then the one
    without recovery), the next (the first margin slack) is solved.
    """

    def __init__(self, n: int):
        self.remaining = n

    def _solve(self, qp):
        if qp.G is not None and self.remaining > 0:
            self.remaining -= 1
            return None
        return super()._solve(qp)


def test_a_conflict_brakes_instead_of_tracking_the_command(panda):
    """Where the rows and the acceleration box conflict, the braking plan has failed: the
    step that eats into the margins is the one nearest to braking every joint at a_max,
    whatever the command asks (tracking a push into a pinch between the UR5e's floor
    and its own upper arm used up both margins and ended in contact in a soak).
    """
    ctrl = QPController(panda)
    for _ in range(100):  # toward the floor, the floor's rows in range
        ctrl.step(np.array([0, 0, -0.25, 0, 0, 0]), DT)
    assert any(lim.active_pairs.size for lim in ctrl.collision_limits)
    prev = ctrl.qdot_arm.copy()
    assert np.linalg.norm(prev) > 0.1  # still moving
    ctrl.backend = _FailsTheFirstSolves(2)
    ctrl.fallback_backend = None
    r = ctrl.step(np.array([0.3, 0.2, 0, 0, 0, 0.5]), DT)  # a new command, sideways
    assert ctrl.margin_relaxations == 1
    qdot = r.qdot[panda.dof_idx]
    # The nearest step to the brake that keeps the rows: 0.09 rad/s from it at most
    # (tracking the new command, as before: 0.38 rad/s off), and slower than before.
    assert np.abs(qdot - brake(prev, panda.a_max, DT)).max() < 0.2
    assert np.linalg.norm(qdot) < np.linalg.norm(prev)


def test_a_conflict_no_margin_resolves_brakes_within_a_max(panda):
    """When no margin slack makes the rows fit the acceleration box, the step brakes at
    the acceleration limits with the rows soft, instead of widening the box."""

    class RowsNeverFit(DaqpBackend):  # stands in for rows that no slack can reconcile
        def _solve(self, qp):
            return None if qp.G is not None else super()._solve(qp)

    ctrl = QPController(panda)
    for _ in range(150):  # into the floor's range
        ctrl.step(np.array([0, 0, -0.15, 0, 0, 0]), DT)
    ctrl.backend = RowsNeverFit()
    ctrl.fallback_backend = None
    prev = ctrl.qdot_arm
    for _ in range(20):
        r = ctrl.step(np.array([0, 0, -0.15, 0, 0, 0.4]), DT)
        assert r.status is not Status.QP_FAILED
        qdot = r.qdot[panda.dof_idx]
        assert np.all(np.abs(qdot - prev) <= panda.a_max * DT * (1 + 1e-9))
        prev = qdot
    assert ctrl.soft_row_solves > 0
    assert ctrl.acceleration_relaxations == 0


def test_a_deep_copy_steps_as_the_original(panda):
    """``copy.deepcopy`` of a controller mid-stream (the singularity tests compare rules
    that way) steps exactly as the original: the same joints, statuses and collision
    pairs in range, through the stretch's collision rows and look-ahead. Cached views of
    a buffer (numpy copies a view as a fresh array) and the addresses the compiled
    distance queries take must be made again: without that the copy's geom motion stood
    still and its certificate skipped pairs in range (or it measured the original's
    configuration, or its step read a frozen copy of the TCP pose)."""
    ctrl = QPController(panda)
    twists = stream(panda)
    for twist in twists[:540]:
        ctrl.step(twist, 1 / 60)
    twin = copy.deepcopy(ctrl)
    rows = 0
    for twist in twists[540:620]:
        a, b = ctrl.step(twist, 1 / 60), twin.step(twist, 1 / 60)
        assert np.array_equal(ctrl.q, twin.q) and a.status is b.status
        assert np.array_equal(a.q, b.q) and (a.pos_error, a.rot_error, a.limit_margin) == (
            b.pos_error,
            b.rot_error,
            b.limit_margin,
        )  # each measured on its own state
        pairs = [lim.active_pairs.tolist() for lim in ctrl.collision_limits]
        assert pairs == [lim.active_pairs.tolist() for lim in twin.collision_limits]
        G, h = collision_rows(ctrl.collision_limits, ctrl.configuration, 1 / 60)
        G_twin, h_twin = collision_rows(twin.collision_limits, twin.configuration, 1 / 60)
        if G is None:
            assert G_twin is None
            continue
        assert np.array_equal(G, G_twin) and np.array_equal(h, h_twin)
        rows += len(G)
    assert rows > 100  # the rows were there to lose
