import mujoco
import numpy as np
import pytest

from controller import ModelNotFoundError, UnknownRobotError, UnknownSiteError, load_robot


def test_panda_has_tcp_between_fingertips(panda):
    data = mujoco.MjData(panda.model)
    data.qpos[:] = panda.q_home
    mujoco.mj_kinematics(panda.model, data)
    hand = panda.model.body("hand").id
    R_world_hand = data.xmat[hand].reshape(3, 3)
    expected = data.xpos[hand] + R_world_hand @ np.array([0.0, 0.0, 0.1034])
    np.testing.assert_allclose(data.site_xpos[panda.tcp_site_id], expected, atol=1e-12)
    # Between the fingertips: equidistant from both finger bodies.
    left = data.xpos[panda.model.body("left_finger").id]
    right = data.xpos[panda.model.body("right_finger").id]
    tcp = data.site_xpos[panda.tcp_site_id]
    assert abs(np.linalg.norm(tcp - left) - np.linalg.norm(tcp - right)) < 1e-9


def test_panda_home_limits_and_datasheet_values(panda):
    assert panda.arm_joints == tuple(f"joint{i}" for i in range(1, 8))
    np.testing.assert_allclose(
        panda.q_home[panda.qpos_idx], [0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4]
    )
    np.testing.assert_allclose(panda.v_max, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_allclose(panda.q_max[3], -0.0698)
    np.testing.assert_allclose(panda.q_min[5], -0.0175)
    assert panda.q_home.shape == (panda.model.nq,) == (9,)
    assert np.all(panda.arm_limit_margin(panda.q_home) > 0.1)
    with pytest.raises(ValueError):
        panda.q_home[0] = 1.0  # arrays are read-only


def test_iiwa_loads_with_attachment_site():
    robot = load_robot("iiwa14")
    assert robot.tcp_site == "attachment_site"
    np.testing.assert_allclose(np.rad2deg(robot.v_max), [85, 85, 100, 75, 130, 135, 135])
    assert robot.model.nq == 7


def test_unknown_robot_lists_choices():
    with pytest.raises(UnknownRobotError, match="iiwa14, panda, so_arm100, ur5e"):
        load_robot("kr6")


def test_day3_attachment_site_is_a_clear_error_not_a_segfault():
    with pytest.raises(UnknownSiteError, match="no site 'attachment_site'.*tcp"):
        load_robot("panda", site="attachment_site")


def test_missing_model_says_to_set_menagerie_root(monkeypatch, tmp_path):
    monkeypatch.setenv("MENAGERIE_ROOT", str(tmp_path))
    with pytest.raises(ModelNotFoundError, match="MENAGERIE_ROOT"):
        load_robot("panda")
