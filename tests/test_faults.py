"""Injected faults and their defined safe outcomes."""

import numpy as np
import pytest

from controller import DLSController, QPController, Status
from controller.qp_backends import QPBackend

DT = 1 / 60


class _Failing(QPBackend):
    name = "failing"

    def __init__(self, mode):
        self.mode = mode

    def _solve(self, qp):
        if self.mode == "raise":
            raise RuntimeError("solver exploded")
        return None


def _fail_solver(mode):
    def inject(ctrl, monkeypatch):
        ctrl.backend = _Failing(mode)
        ctrl.fallback_backend = _Failing(mode)

    return inject


def _explode_distance_queries(ctrl, monkeypatch):
    """The QP build and the hold's collision check both fail."""

    def explode(configuration, dt):
        raise RuntimeError("distance query exploded")

    monkeypatch.setattr(ctrl.collision_limits[0], "measure", explode)


@pytest.mark.parametrize(
    "inject",
    [_fail_solver("raise"), _fail_solver("none"), _explode_distance_queries],
    ids=["solver-raises", "solver-fails", "distance-query-raises"],
)
def test_a_failing_step_brakes_within_the_acceleration_limits(panda, inject, monkeypatch):
    ctrl = QPController(panda)
    for _ in range(60):
        ctrl.step(np.array([0, 0.15, 0, 0, 0, 0.3]), DT)
    moving = ctrl.qdot_arm
    assert np.abs(moving).max() > 0.05
    inject(ctrl, monkeypatch)
    prev = moving
    for _ in range(60):
        r = ctrl.step(np.array([0, 0.15, 0, 0, 0, 0.3]), DT)
        assert r.status is Status.QP_FAILED
        qdot = r.qdot[panda.dof_idx]
        assert np.all(np.abs(qdot - prev) <= panda.a_max * DT * (1 + 1e-9))
        assert np.all(np.abs(qdot) <= np.abs(prev) + 1e-12)  # only slows down
        assert np.isfinite(r.q).all()
        prev = qdot
    assert np.abs(prev).max() < 1e-12  # at rest


def test_a_failing_primary_solver_falls_back_to_daqp(panda):
    ctrl = QPController(panda, solver="osqp")
    ctrl.backend = _Failing("none")
    r = ctrl.step(np.array([0.1, 0, 0, 0, 0, 0]), DT)
    assert r.status is Status.TRACKING and ctrl.fallback_solves == 1


@pytest.mark.parametrize("cls", [QPController, DLSController])
def test_exactly_singular_jacobian(panda, cls, monkeypatch):
    kwargs = (
        {"damping": 0.0}
        if cls is DLSController
        else {"damping": 0.0, "lm_damping": 0.0, "posture_cost": 0.0}
    )
    ctrl = cls(panda, **kwargs)

    def deficient(jac):
        jac = jac.copy()
        jac[5] = jac[4]  # two identical rows: exactly singular
        jac[:, 6] = 0.0
        return jac

    if cls is DLSController:  # its step uses tcp_jacobian()
        real_tcp = ctrl.tcp_jacobian
        monkeypatch.setattr(ctrl, "tcp_jacobian", lambda: deficient(real_tcp()))
    else:  # the QP's metrics and slowdown use _step_jacobian()
        real_step = ctrl._step_jacobian
        monkeypatch.setattr(
            ctrl, "_step_jacobian", lambda: (deficient(real_step()[0]), real_step()[1])
        )
    for _ in range(30):
        r = ctrl.step(np.array([0.1, 0, 0, 0, 0.2, 0]), DT)
        assert np.isfinite(r.q).all() and np.isfinite(r.qdot).all()
        assert r.cond == np.inf or r.cond > 1e12
        assert r.vel_ratio < np.inf


def test_qp_with_no_damping_at_an_exact_singularity_is_handled(panda):
    """H singular (no damping, no posture) at a singular configuration: a result, no NaN."""
    ctrl = QPController(panda, damping=0.0, lm_damping=0.0, posture_cost=0.0, singularity=None)
    q = panda.q_home.copy()
    q[panda.qpos_idx] = [0, 0.6, 0, -0.467, 0, 2.95, 0.785]
    ctrl.reset(q)
    for _ in range(30):
        r = ctrl.step(np.array([0.15, 0, 0, 0, 0, 0]), DT)
        assert np.isfinite(r.qdot).all()
        assert r.status in (
            Status.TRACKING,
            Status.QP_FAILED,
            Status.AT_JOINT_LIMIT,
            Status.NEAR_COLLISION,
        )
