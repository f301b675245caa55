"""The arm QP's presolve: rows the bounds imply are dropped, nothing else."""

import copy
import itertools

import numpy as np
import pytest

from controller import QPController
from controller import qp as qp_module
from controller.arm_qp import IMPLIED_TOLERANCE, ArmQP, without_implied_rows
from controller.qp_backends import DaqpBackend
from teleop.bench import stream

DT = 1 / 60


def _random_qp(rng, n=5, m=12) -> ArmQP:
    """A convex QP with a box around 0 and rows, some binding inside the box, some not."""
    A = rng.normal(size=(n, n))
    lb = -rng.uniform(0.1, 1.0, n)
    ub = rng.uniform(0.1, 1.0, n)
    G = rng.normal(size=(m, n))
    reach = np.abs(G) @ np.maximum(-lb, ub)  # at least the row's largest value on the box
    h = reach * rng.uniform(0.2, 2.0, m)
    return ArmQP(A @ A.T + np.eye(n), rng.normal(size=n), lb, ub, G, h)


def _box_maximum(qp: ArmQP) -> np.ndarray:
    """Largest ``G_i x`` over the box, by brute force over its corners (a linear function
    takes its maximum on a box at a corner).
    """
    corners = np.array(list(itertools.product(*zip(qp.lb, qp.ub, strict=True))))
    return (qp.G @ corners.T).max(axis=1)


@pytest.mark.parametrize("seed", range(20))
def test_exactly_the_rows_no_corner_of_the_box_reaches_are_dropped(seed):
    rng = np.random.default_rng(seed)
    qp = _random_qp(rng)
    before = copy.deepcopy(qp)
    kept = without_implied_rows(qp)
    implied = _box_maximum(qp) <= qp.h - IMPLIED_TOLERANCE
    assert 0 < implied.sum() < len(qp.h)  # the case is not trivial
    np.testing.assert_array_equal(kept.G, qp.G[~implied])
    np.testing.assert_array_equal(kept.h, qp.h[~implied])
    for name in ("H", "c", "lb", "ub", "G", "h"):  # the QP given is left as it was
        np.testing.assert_array_equal(getattr(qp, name), getattr(before, name))
    # The same minimiser, and it keeps the dropped rows too.
    daqp = DaqpBackend()
    x_all, x_kept = daqp.solve(qp), daqp.solve(kept)
    np.testing.assert_allclose(x_kept, x_all, atol=1e-9)
    assert np.all(qp.G @ x_kept <= qp.h + 1e-9)


def test_a_row_touching_the_box_corner_is_kept():
    """``x0 + x1 <= 2`` on the unit box binds only at the corner (1, 1): it stays."""
    qp = ArmQP(
        np.eye(2), -np.ones(2) * 3, -np.ones(2), np.ones(2), np.array([[1.0, 1.0]]), np.array([2.0])
    )
    assert without_implied_rows(qp) is qp
    qp.h = np.array([2.0 + 2 * IMPLIED_TOLERANCE])  # just beyond the corner: implied
    assert without_implied_rows(qp).G is None


def test_no_rows_and_all_rows_binding_pass_through():
    rng = np.random.default_rng(0)
    qp = _random_qp(rng)
    qp.h = -np.abs(qp.h)  # every row cuts the box
    assert without_implied_rows(qp) is qp
    box_only = ArmQP(qp.H, qp.c, qp.lb, qp.ub)
    assert without_implied_rows(box_only) is box_only


def test_the_controller_drops_collision_rows_without_changing_the_step(panda, monkeypatch):
    """On the bench stream (full safety: floor and self-collision rows in range on the
    stretch) the QPs the controller solves: the presolved one has the same minimiser as
    the whole one, and each dropped row holds there with room to spare.
    """
    seen = []

    def record(qp):
        seen.append(copy.deepcopy(qp))
        return without_implied_rows(qp)

    monkeypatch.setattr(qp_module, "without_implied_rows", record)
    ctrl = QPController(panda)
    for twist in stream(panda):
        ctrl.step(twist, DT)
    with_rows = [qp for qp in seen if qp.G is not None]
    assert len(with_rows) >= 20
    daqp = DaqpBackend()
    dropped = 0
    for qp in with_rows:
        kept = without_implied_rows(qp)
        n_kept = 0 if kept.G is None else len(kept.h)
        dropped += len(qp.h) - n_kept
        x_all, x_kept = daqp.solve(qp), daqp.solve(kept)
        np.testing.assert_allclose(x_kept, x_all, atol=1e-9)
        assert np.all(qp.G @ x_kept <= qp.h + 1e-12)
    assert dropped >= 100


def test_the_objective_is_the_stacked_residuals_one_built_each_step(panda):
    """The builder's ``H`` and ``c`` equal the formula on the tasks' residuals stacked
    afresh, bit for bit, on every step of the bench stream: the posture task's constant
    block, written once, is still right after a change of its cost (``set_cost``).
    """
    ctrl = QPController(panda)
    builder, arm = ctrl.builder, panda.dof_sel
    for k, twist in enumerate(stream(panda)[:300]):
        if k == 150:
            ctrl.posture_task.set_cost(ctrl.posture_task.cost * 3.0)
        ctrl.step(twist, DT)
        qp = builder.build(ctrl.configuration, DT)
        parts = [task.compute_qp_residual(ctrl.configuration) for task in builder.tasks]
        W = np.vstack([wj[:, arm] for wj, _, _ in parts])
        e = np.concatenate([we for _, we, _ in parts])
        H = W.T @ W
        H[np.diag_indices_from(H)] += builder.damping + sum(mu for _, _, mu in parts)
        np.testing.assert_array_equal(qp.H, H)
        np.testing.assert_array_equal(qp.c, -(e @ W))
