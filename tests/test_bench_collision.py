"""The bench's collision floor: it finds the busy steps and times the three variants."""

import numpy as np

from controller import QPController, load_robot
from teleop.bench import DT, stream
from teleop.bench_collision import BUSY_ROWS, collision_floor


def test_the_bench_stream_has_busy_steps_and_each_variant_is_timed(panda):
    floor = collision_floor(panda, stream(panda)[:700], DT)
    assert floor is not None and floor.busy_steps > 5
    assert floor.rows >= BUSY_ROWS
    assert all(np.isfinite(t) and t > 0 for t in (floor.ours, floor.mink, floor.mujoco_calls))


def test_an_arm_without_collision_limits_has_no_floor():
    iiwa14 = load_robot("iiwa14")
    assert not QPController(iiwa14).collision_limits
    assert collision_floor(iiwa14, stream(iiwa14)[:60], DT) is None
