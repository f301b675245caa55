"""The joint acceleration limit, tested like mink tests its own limits."""

import mink
import numpy as np
import pytest

from controller import QPController, load_robot
from tasks.acceleration_limit import (
    AccelerationLimit,
    brake,
    braking_displacement,
    braking_speed,
    profile_velocity_bounds,
)

DT = 1 / 60


@pytest.fixture
def limit(panda):
    return AccelerationLimit(panda)


def test_dimensions_and_rows_match_the_box(panda, limit):
    conf = mink.Configuration(panda.model, panda.q_home)
    limit.set_previous_velocity(np.linspace(-1, 1, 7))
    G, h = limit.compute_qp_inequalities(conf, DT)
    assert G.shape == (14, panda.model.nv) and h.shape == (14,)
    lo, hi = limit.box_bounds(conf, DT)
    np.testing.assert_allclose(h[:7], hi)
    np.testing.assert_allclose(h[7:], -lo)
    np.testing.assert_array_equal(G[:7, panda.dof_idx], np.eye(7))
    np.testing.assert_array_equal(G[:, 7:], 0.0)  # fingers free


def test_from_rest_and_from_motion(panda, limit):
    conf = mink.Configuration(panda.model, panda.q_home)  # far from every limit
    lo, hi = limit.box_bounds(conf, DT)
    np.testing.assert_allclose(hi, panda.a_max * DT * DT)
    np.testing.assert_allclose(lo, -panda.a_max * DT * DT)
    v = np.array([0.5, -0.5, 1.0, 0.0, 0.2, -0.2, 1.5])
    limit.set_previous_velocity(v)
    lo, hi = limit.box_bounds(conf, DT)
    np.testing.assert_allclose(hi / DT, v + panda.a_max * DT)
    np.testing.assert_allclose(lo / DT, v - panda.a_max * DT)


def test_braking_speed_stops_within_the_distance():
    a, dt = np.array([7.5]), DT
    for d in [0.0, 1e-4, 0.003, 0.05, 0.4]:
        v = float(braking_speed(np.array([d]), a, dt)[0])
        travelled = 0.0
        while v > 1e-12:  # brake at a_max every step
            travelled += v * dt
            v = float(brake(np.array([v]), a, dt)[0])
        assert travelled <= d + 1e-12
        v_more = float(braking_speed(np.array([d]), a, dt)[0]) + a[0] * dt
        assert v_more * (v_more / (a[0] * dt) + 1) * dt / 2 > d  # the bound is tight to a step


def test_near_a_limit_the_speed_toward_it_is_capped(panda, limit):
    q = panda.q_home.copy()
    q[3] = panda.q_max[3] - 0.01  # joint 4, 1 cm from its upper limit
    conf = mink.Configuration(panda.model, q)
    limit.set_previous_velocity(np.zeros(7))
    _, hi = limit.box_bounds(conf, DT)
    assert hi[3] / DT <= braking_speed(np.array([0.9 * 0.01]), panda.a_max[3:4], DT)[0] + 1e-12


def test_never_infeasible_from_feasible_states(panda):
    """Random states (q inside the limits, |qdot| <= v_max): the bounds are never empty
    and the QP with position, velocity and acceleration limits always has a step."""
    ctrl = QPController(panda, collision_avoidance=False)
    rng = np.random.default_rng(0)
    for _ in range(300):
        q = panda.q_home.copy()
        q[panda.qpos_idx] = rng.uniform(panda.q_min, panda.q_max)
        qdot = rng.uniform(-1, 1, 7) * panda.v_max
        ctrl.reset(q, qdot_arm=qdot)
        ctrl.frame_task.set_target(ctrl.T_world_tcp)
        lb, ub = ctrl.builder.bounds(ctrl.configuration, DT)
        assert np.all(lb <= ub)
        assert ctrl.backend.solve(ctrl.builder.build(ctrl.configuration, DT)) is not None


def test_qp_respects_acceleration_limits_through_hard_commands(panda):
    ctrl = QPController(panda)
    prev = np.zeros(7)
    worst = 0.0
    for k in range(600):  # sudden reversals at the Cartesian speed limit
        twist = np.array([1.7, 0, 0, 0, 0, 2.5]) * (1 if (k // 40) % 2 else -1)
        r = ctrl.step(twist, DT)
        qdot = r.qdot[panda.dof_idx]
        worst = max(worst, float(np.max(np.abs(qdot - prev) / (panda.a_max * DT))))
        prev = qdot
    assert worst <= 1.0 + 1e-6
    assert ctrl.acceleration_relaxations == 0


def test_conflicts_with_collision_rows_have_a_defined_fallback(panda):
    """Random fast states, some near or in collision: the step never fails and stays
    finite; conflicts are resolved by margin slack, then a wider acceleration box."""
    ctrl = QPController(panda)
    rng = np.random.default_rng(1)
    for _ in range(200):
        q = panda.q_home.copy()
        q[panda.qpos_idx] = rng.uniform(panda.q_min, panda.q_max)
        ctrl.reset(q, qdot_arm=rng.uniform(-1, 1, 7) * panda.v_max)
        r = ctrl.step(rng.normal(0, 0.3, 6), DT)
        assert np.isfinite(r.q).all() and np.isfinite(r.qdot).all()
        assert r.limit_margin >= -1e-6
        assert r.vel_ratio <= 1.0 + 1e-6


def numpy_box(limit, q, dt):
    """The box by numpy's elementwise calls (the formulas of the docstrings, before they
    were one compiled loop): the independent computation the loop must equal.
    """
    n = len(q)
    dv = limit.a_max * dt
    v_hi, v_lo = limit.qdot_prev + dv, limit.qdot_prev - dv
    gaps = limit.braking_margin * (np.concatenate([limit.q_max, -limit.q_min]) - np.r_[q, -q])
    v = limit.v_max
    braking_range = float(np.max(v**2 / (2 * limit.a_max) + 2 * v * dt)) / limit.braking_margin
    if min(gaps.tolist()) < braking_range:
        v_brake = braking_speed(gaps, np.tile(limit.a_max, 2), dt)
        v_hi, v_lo = np.minimum(v_hi, v_brake[:n]), np.maximum(v_lo, -v_brake[n:])
    if limit.max_stopping_distance is not None:
        v_stop = braking_speed(np.full(n, limit.max_stopping_distance), limit.a_max, dt)
        v_hi = np.maximum(np.minimum(v_hi, v_stop), limit.qdot_prev - dv)
        v_lo = np.minimum(np.maximum(v_lo, -v_stop), limit.qdot_prev + dv)
    if limit.velocity_profile is not None:
        lo, hi = profile_velocity_bounds(q, v, *limit.velocity_profile)
        hi = profile_velocity_bounds(q + hi * dt, v, *limit.velocity_profile)[1]
        lo = profile_velocity_bounds(q + lo * dt, v, *limit.velocity_profile)[0]
        v_hi = np.maximum(np.minimum(v_hi, limit.profile_margin * hi), limit.qdot_prev - dv)
        v_lo = np.minimum(np.maximum(v_lo, limit.profile_margin * lo), limit.qdot_prev + dv)
    if limit.j_max is not None:
        dj = limit.j_max * dt
        j_lo = limit.qdot_prev + (limit.qddot_prev - dj) * dt
        j_hi = limit.qdot_prev + (limit.qddot_prev + dj) * dt
        v_lo, v_hi = (
            np.maximum(v_lo, np.minimum(j_lo, v_hi)),
            np.minimum(v_hi, np.maximum(j_hi, v_lo)),
        )
    return v_lo * dt, v_hi * dt


@pytest.mark.parametrize("arm", ["panda", "fr3", "ur5e"])
def test_the_compiled_box_equals_the_numpy_formulas_to_the_last_bit(arm):
    """The box over random states (near the limits and far, at rest and at speed, with a
    previous acceleration) and three steps, with every optional bound the arms use (the
    FR3: velocity profile and jerk; a stopping distance added), is numpy's to the bit.
    """
    robot = load_robot(arm)
    rng = np.random.default_rng(3)
    ctrl = QPController(robot, collision_avoidance=False)
    limits = [ctrl.acceleration_limit, AccelerationLimit(robot, max_stopping_distance=0.2)]
    assert (ctrl.acceleration_limit.velocity_profile is not None) == (arm == "fr3")
    conf = mink.Configuration(robot.model, robot.q_home)
    braked = 0
    for _ in range(400):
        q = robot.q_home.copy()
        span, n = robot.q_max - robot.q_min, robot.n_arm
        where = rng.choice([0.0, 0.001, 0.02, 0.5, 0.98, 0.999, 1.0], n) + rng.normal(0, 1e-3, n)
        q[robot.qpos_idx] = np.clip(robot.q_min + span * where, robot.q_min, robot.q_max)
        conf.update(q)
        qdot = rng.uniform(-1.0, 1.0, robot.n_arm) * robot.v_max
        dt = rng.choice([1 / 60, 1 / 500, 1 / 30])
        for limit in limits:
            limit.set_previous_velocity(qdot * 0.5, dt)
            limit.set_previous_velocity(qdot, dt)  # a previous acceleration too
            got = limit.box_bounds(conf, dt)
            want = numpy_box(limit, q[robot.qpos_idx], dt)
            np.testing.assert_array_equal(got[0], want[0])
            np.testing.assert_array_equal(got[1], want[1])
            braked += bool(np.any(got[1] < (qdot + limit.a_max * dt) * dt))
    assert braked > 100  # the bounds beyond |dv| <= a_max dt were exercised


def test_a_qpos_too_short_for_the_arm_is_refused_not_read_past(panda, limit):
    """The compiled box reads qpos unchecked: a shorter vector is a ValueError first; a
    list (the limit filter's joints from a real arm's state) is read as an array.
    """
    with pytest.raises(ValueError, match="pass the model's whole qpos"):
        limit.box_bounds(Joints(panda.q_home[:5]), DT)
    from_list = limit.box_bounds(Joints(list(panda.q_home)), DT)
    from_model = limit.box_bounds(mink.Configuration(panda.model, panda.q_home), DT)
    np.testing.assert_array_equal(from_list, from_model)


class Joints:
    """Stands for a configuration: the box reads only ``data.qpos``."""

    def __init__(self, qpos):
        self.data = self
        self.qpos = qpos


def test_the_braking_displacement_is_numpys_formula_bit_for_bit():
    """``v |v| / (2 a_max) + v dt`` compiled: the same floats as numpy's expression on
    random speeds (both signs, tiny and large), True exactly when one joint moves.
    """
    rng = np.random.default_rng(0)
    two_a_max = 2.0 * rng.uniform(1.0, 20.0, 7)
    for scale in (1e-9, 1e-3, 1.0, 10.0):
        v = scale * rng.normal(size=7)
        out = np.full(7, np.nan)
        assert braking_displacement(v, two_a_max, 1 / 60, out)
        np.testing.assert_array_equal(out, v * np.abs(v) / two_a_max + v * (1 / 60))
    out = np.full(7, np.nan)
    assert not braking_displacement(np.zeros(7), two_a_max, 1 / 60, out)
    assert np.all(out == 0.0)
    v = np.zeros(7)
    v[3] = np.nan  # a NaN moves (numpy's any() counts it too)
    assert braking_displacement(v, two_a_max, 1 / 60, out)
