"""The physics plant: position servos, and computed torque on an arm with torque motors."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from controller import load_robot
from controller.registry import TorqueServo
from teleop.plants.base import PlantError
from teleop.plants.physics import PhysicsPlant

DT = 1.0 / 60.0


@pytest.fixture(scope="module")
def iiwa():
    return load_robot("iiwa14")


def test_the_iiwa_holds_its_pose_against_gravity(iiwa):
    plant = PhysicsPlant(iiwa)
    q = iiwa.q_home.copy()
    plant.reset(q)
    for _ in range(60):  # one second at rest
        plant.apply(q, np.zeros(iiwa.model.nv), DT, False)
    assert np.abs(plant.measured_q - q).max() < 1e-4
    # The motors alone (no servo) let the arm fall: gravity is what was compensated.
    plant.reset(q)
    plant.data.ctrl[:] = 0.0
    mujoco.mj_step(plant.model, plant.data, nstep=round(0.2 / plant.model.opt.timestep))
    assert np.abs(plant.data.qpos - q).max() > 0.01


def test_the_iiwa_tracks_a_moving_joint_target_within_its_torque_ranges(iiwa):
    plant = PhysicsPlant(iiwa)
    plant.reset(iiwa.q_home)
    acts = plant._arm_actuators
    lo, hi = iiwa.model.actuator_ctrlrange[acts].T
    errors, swing = [], np.zeros(len(acts))
    for k in range(1, 181):  # 3 s of a 0.5 Hz, 0.2 rad swing on every joint
        t = k * DT
        q = iiwa.q_home.copy()
        qdot = np.zeros(iiwa.model.nv)
        q[iiwa.qpos_idx] += 0.2 * np.sin(math.pi * t)
        qdot[iiwa.dof_idx] = 0.2 * math.pi * np.cos(math.pi * t)
        plant.apply(q, qdot, DT, False)
        ctrl = plant.data.ctrl[acts]
        assert np.all(ctrl >= lo) and np.all(ctrl <= hi)
        swing = np.maximum(swing, np.abs(plant.measured_q - iiwa.q_home)[iiwa.qpos_idx])
        if t > 0.5:  # after the start-up transient
            errors.append(np.abs(plant.measured_q - q)[iiwa.qpos_idx].max())
    assert max(errors) < 1e-3
    assert np.all(swing > 0.19)  # every joint really swung its 0.2 rad


def test_the_torque_is_the_computed_torque_law(iiwa):
    plant = PhysicsPlant(iiwa)
    rng = np.random.default_rng(3)
    data = plant.data
    data.qpos[iiwa.qpos_idx] = iiwa.q_home[iiwa.qpos_idx] + rng.uniform(-0.3, 0.3, 7)
    data.qvel[iiwa.dof_idx] = rng.uniform(-0.5, 0.5, 7)
    mujoco.mj_forward(iiwa.model, data)
    q_ref = data.qpos.copy()
    q_ref[iiwa.qpos_idx] += rng.uniform(-0.002, 0.002, 7)  # small: no motor saturates
    qdot_ref = np.zeros(iiwa.model.nv)
    qdot_ref[iiwa.dof_idx] = rng.uniform(-0.5, 0.5, 7)
    plant._computed_torque(q_ref[iiwa.qpos_idx], qdot_ref[iiwa.dof_idx])
    # Independently: the dense mass matrix, the servo's gains from its bandwidth.
    M = np.zeros((iiwa.model.nv, iiwa.model.nv))
    mujoco.mj_fullM(iiwa.model, data, M)
    w = 2.0 * math.pi * iiwa.spec.torque_servo.bandwidth_hz
    zeta = iiwa.spec.torque_servo.damping_ratio
    acc = w * w * (q_ref - data.qpos) + 2.0 * zeta * w * (qdot_ref - data.qvel)
    tau = M @ acc + data.qfrc_bias
    gear = iiwa.model.actuator_gear[plant._arm_actuators, 0]
    np.testing.assert_allclose(data.ctrl[plant._arm_actuators] * gear, tau, rtol=1e-12, atol=1e-9)


def test_a_far_target_saturates_at_the_motor_ranges(iiwa):
    plant = PhysicsPlant(iiwa)
    plant.reset(iiwa.q_home)
    lo, hi = iiwa.model.actuator_ctrlrange[plant._arm_actuators].T
    plant._computed_torque(iiwa.q_home[iiwa.qpos_idx] + 1.0, np.zeros(7))
    ctrl = plant.data.ctrl[plant._arm_actuators]
    assert np.all(ctrl >= lo) and np.all(ctrl <= hi)
    assert ctrl[0] == hi[0] and ctrl[1] == hi[1]  # w^2 x 1 rad on the base joints' inertia


def test_an_arm_without_the_actuators_its_entry_names_is_refused(panda, iiwa):
    no_servo = dataclasses.replace(iiwa, spec=dataclasses.replace(iiwa.spec, torque_servo=None))
    with pytest.raises(PlantError, match="needs a position actuator on joint1 of iiwa14"):
        PhysicsPlant(no_servo)
    servo = dataclasses.replace(
        panda, spec=dataclasses.replace(panda.spec, torque_servo=TorqueServo())
    )
    with pytest.raises(PlantError, match="needs a torque motor on joint1 of panda"):
        PhysicsPlant(servo)
