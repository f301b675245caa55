import numpy as np

from controller import DLSController

DT = 1 / 60


def test_closed_form_step_matches_the_formula(panda):
    ctrl = DLSController(panda, damping=0.05)
    twist = np.array([0.05, -0.02, 0.03, 0.1, 0.0, -0.2])
    jac = ctrl.tcp_jacobian().copy()
    r = ctrl.step(twist, DT)
    e = twist * DT  # one step's target offset from the TCP (no backlog at start)
    dq = jac.T @ np.linalg.solve(jac @ jac.T + 0.05**2 * np.eye(6), e)
    np.testing.assert_allclose(r.qdot[panda.dof_idx] * DT, dq, atol=1e-9)


def test_nullspace_posture_moves_toward_home_without_moving_the_tcp(panda):
    q = panda.q_home.copy()
    q[panda.qpos_idx] += np.array([0.3, 0.0, -0.3, 0.2, 0.3, 0.0, 0.0])
    plain = DLSController(panda)
    side_quest = DLSController(panda, nullspace_gain=2.0)
    for ctrl in (plain, side_quest):
        ctrl.reset(q)
    p0 = side_quest.T_world_tcp.translation()
    for _ in range(120):
        plain.step(np.zeros(6), DT)
        side_quest.step(np.zeros(6), DT)
    home = panda.q_home[panda.qpos_idx]
    # One null-space dimension (7 joints, 6 task rows): it goes only part of the way home.
    assert (
        np.linalg.norm(side_quest.q[panda.qpos_idx] - home)
        < np.linalg.norm(plain.q[panda.qpos_idx] - home) - 0.02
    )
    assert np.linalg.norm(side_quest.T_world_tcp.translation() - p0) < 5e-3


def test_post_hoc_clipping_keeps_joint_positions_inside_the_limits(panda):
    q = panda.q_home.copy()
    q[panda.qpos_idx] = [0, 0.3, 0, -0.467, 0, 0.02, 0.785]  # singular, j6 near its limit
    worst = {}
    for clip in (False, True):
        ctrl = DLSController(panda, clip_to_limits=clip)
        ctrl.reset(q)
        worst[clip] = 0.0
        for _ in range(180):
            r = ctrl.step(np.array([0, 0, 0, 0, 0.5, 0]), DT)
            worst[clip] = max(worst[clip], -r.limit_margin)
    assert worst[False] > 1e-3  # plain DLS leaves the range here ...
    assert worst[True] <= 1e-12  # ... clipping puts it back on the limit
