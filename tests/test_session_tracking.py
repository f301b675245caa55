"""The session's closed loop on a plant's measured state: lag allowed, divergence not."""

from __future__ import annotations

import time
from collections import deque

import numpy as np
import pytest

from controller import DLSController, QPController
from teleop.devices import DeviceCommand
from teleop.pacing import PlantClock, pacer
from teleop.plants import KinematicPlant, TrackingFault
from teleop.session import Session


class LatePlant(KinematicPlant):
    """Reaches each reference ``delay`` ticks late; ``stuck`` stops it where it is."""

    tracking_threshold = 0.02

    def __init__(self, robot, delay: int, lag: float):
        super().__init__(robot)
        self.tracking_lag = lag
        self.queue: deque = deque(maxlen=delay + 1)
        self.stuck = False

    def reset(self, q):
        super().reset(q)
        self.queue.clear()

    def apply(self, q, qdot, dt, gripper_closed):
        self.queue.append(np.asarray(q, float).copy())
        if not self.stuck and len(self.queue) == self.queue.maxlen:
            self.data.qpos[:] = self.queue[0]


def session(robot, plant):
    ctrls = {"qp": QPController(robot), "dls": DLSController(robot)}
    return Session(robot, ctrls, "qp", plant=plant)


FAST = DeviceCommand(twist=np.array([0.15, 0, 0, 0, 0, 0.5]), in_world=True)


def test_an_arm_following_late_within_the_allowed_lag_passes(panda):
    s = session(panda, LatePlant(panda, delay=4, lag=0.1))  # 4 ticks = 67 ms late
    for _ in range(90):
        s.step(FAST)
    assert s.max_deviation < 1e-12  # it is exactly at a reference of 4 ticks ago


def test_the_same_lag_without_allowance_is_a_tracking_fault(panda):
    s = session(panda, LatePlant(panda, delay=4, lag=0.0))
    with pytest.raises(TrackingFault, match="tracking fault: joint"):
        for _ in range(90):
            s.step(FAST)


def test_an_arm_that_leaves_the_path_trips_despite_the_allowance(panda):
    plant = LatePlant(panda, delay=1, lag=0.1)
    s = session(panda, plant)
    for _ in range(30):
        s.step(FAST)
    plant.stuck = True  # blocked: it stops while the reference goes on
    with pytest.raises(TrackingFault, match="allowed lag 0.1 s"):
        for _ in range(60):
            s.step(FAST)


class ClockPlant(KinematicPlant):
    """A plant whose own clock runs at ``speed`` x the wall clock."""

    def __init__(self, robot, speed):
        super().__init__(robot)
        self._t0, self.speed = time.monotonic(), speed

    def clock(self):
        return (time.monotonic() - self._t0) * self.speed


def test_the_loop_ticks_on_the_plant_clock_when_it_has_one(panda):
    slow = ClockPlant(panda, speed=0.5)  # like franky-sim below real time
    pace = pacer(slow, 100.0)
    assert isinstance(pace, PlantClock)
    t0 = time.monotonic()
    for _ in range(20):
        pace.sleep()
    wall = time.monotonic() - t0
    assert 0.36 < wall < 0.5  # 20 ticks of 10 ms plant time at half speed: 0.4 s
    assert not isinstance(pacer(KinematicPlant(panda), 100.0), PlantClock)
