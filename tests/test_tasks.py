import mink
import numpy as np
import pytest

from controller import load_robot
from tasks import make_joint_limits, make_posture_task
from tasks.posture import _weighted_error


@pytest.mark.parametrize("lm_damping", [0.0, 0.3])
def test_posture_task_residual_equals_minks(panda, lm_damping):
    """Bit for bit (the weighted error is one compiled loop on the arms' plain joints)."""
    ours = make_posture_task(panda, cost=0.05, gain=0.7)
    ours.lm_damping = lm_damping
    ref = mink.PostureTask(panda.model, cost=ours.cost.copy(), gain=0.7, lm_damping=lm_damping)
    ref.set_target(panda.q_home)
    conf = mink.Configuration(panda.model)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = panda.q_home.copy()
        q[panda.qpos_idx] = rng.uniform(panda.q_min, panda.q_max)
        q[7:] = rng.uniform(0.0, 0.04, 2)  # the fingers: no cost, no pull
        conf.update(q)
        for a, b in zip(ours.compute_qp_residual(conf), ref.compute_qp_residual(conf), strict=True):
            np.testing.assert_array_equal(a, b)
        H_ours, c_ours = ours.compute_qp_objective(conf)
        H_ref, c_ref = ref.compute_qp_objective(conf)
        np.testing.assert_allclose(H_ours, H_ref)
        np.testing.assert_allclose(c_ours, c_ref)
    assert np.all(ours.cost[7:] == 0.0)  # the fingers are not pulled home


def test_joint_limits_cover_the_arm_with_datasheet_velocities(panda):
    config, velocity = make_joint_limits(panda)
    assert set(panda.dof_idx) <= set(config.indices)
    np.testing.assert_array_equal(velocity.indices, panda.dof_idx)
    np.testing.assert_allclose(velocity.limit, panda.v_max)


@pytest.mark.parametrize("name", ["panda", "ur5e"])
def test_posture_error_fast_path_equals_minks(name):
    """q - q* equals mink's mj_differentiatePos error on hinge/slide-only arms."""
    robot = load_robot(name)
    task = make_posture_task(robot)
    assert task._vector_space
    conf = mink.Configuration(robot.model)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = robot.q_home + rng.normal(0, 0.3, robot.model.nq)
        conf.update(q)
        reference = mink.PostureTask.compute_error(task, conf)
        np.testing.assert_allclose(task.compute_error(conf), reference, atol=1e-12)


def test_the_compiled_posture_error_refuses_arrays_of_other_sizes():
    """No read past an array's end (compiled code does not check indices itself)."""
    with pytest.raises(ValueError, match="one size"):
        _weighted_error(np.zeros(9), np.zeros(7), np.zeros(9), 1.0)
    with pytest.raises(ValueError, match="one size"):
        _weighted_error(np.zeros(9), np.zeros(9), np.zeros(7), 1.0)
