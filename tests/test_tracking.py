"""Free-workspace tracking of the QP controller (the Day 3 lab's 'responsive' feel)."""

import numpy as np
import pytest

from controller import DLSController, QPController

DT = 1 / 60


def _free(r, robot):
    return r.cond < 50 and r.limit_margin > 0.1


@pytest.mark.parametrize("cls", [QPController, DLSController])
@pytest.mark.parametrize("direction", [[0, 1, 0], [0, 0, 1], [-1, 0, 0]])
def test_commanded_linear_speed_achieved(panda, cls, direction):
    ctrl = cls(panda)
    speed = 0.15
    twist = np.r_[speed * np.array(direction, float), 0, 0, 0]
    for _ in range(30):  # settle
        assert _free(ctrl.step(twist, DT), panda)
    p0 = ctrl.T_world_tcp.translation()
    n = 60
    for _ in range(n):
        assert _free(ctrl.step(twist, DT), panda)
    achieved = np.linalg.norm(ctrl.T_world_tcp.translation() - p0) / (n * DT)
    assert abs(achieved - speed) / speed < 0.02, f"achieved {achieved:.4f} m/s"


def test_position_held_while_rotating(panda):
    ctrl = QPController(panda)
    p0 = ctrl.T_world_tcp.translation()
    drift = 0.0
    for k in range(300):  # 5 s
        w = 0.3 * np.array([np.cos(k / 60), np.sin(k / 60), 0.5])
        r = ctrl.step(np.r_[0, 0, 0, w], DT)
        assert _free(r, panda)
        drift = max(drift, np.linalg.norm(ctrl.T_world_tcp.translation() - p0))
    assert drift < 2e-3, f"position drift {drift * 1e3:.2f} mm"


def test_orientation_held_while_translating(panda):
    ctrl = QPController(panda)
    R0 = ctrl.T_world_tcp.rotation()
    drift = 0.0
    for k in range(300):  # 5 s: a 0.1 m/s circle in the y-z plane
        v = 0.1 * np.array([0.0, np.cos(k * DT * 2), np.sin(k * DT * 2)])
        r = ctrl.step(np.r_[v, 0, 0, 0], DT)
        assert _free(r, panda)
        drift = max(drift, np.linalg.norm((ctrl.T_world_tcp.rotation() @ R0.inverse()).log()))
    assert np.rad2deg(drift) < 0.5, f"orientation drift {np.rad2deg(drift):.3f} deg"
