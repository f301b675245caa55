"""Batched contact normal rows against mink's per-pair ``compute_contact_normal_jacobian``."""

import mujoco
import numpy as np
import pytest
from mink.limits.collision_avoidance_limit import compute_contact_normal_jacobian

from controller import QPController
from tasks.collision import BATCH_MIN_PAIRS, CERTIFY_RANGE
from tasks.contact_jacobian import ContactRows
from teleop.bench import stream


def _batch_rows(model, data, bodies, fromto):
    """The batch's rows of pairs of ``bodies`` (k, 2), registered with a fresh batch."""
    rows = ContactRows(model)
    first = rows.add_pairs(bodies)
    return rows.rows(data, list(range(first, first + len(bodies))), fromto)


def _pairs_and_witnesses(limit, data):
    pairs = np.array(limit.geom_id_pairs, dtype=int)
    fromto = np.empty((len(pairs), 6))
    dist = np.array(
        [
            mujoco.mj_geomDistance(limit.model, data, g1, g2, 10.0, fromto[k])
            for k, (g1, g2) in enumerate(pairs)
        ]
    )
    return pairs, fromto, dist


@pytest.mark.parametrize("arm", ["panda", "ur5e", "so_arm100"])
def test_rows_equal_minks_on_random_configurations(arm, request):
    robot = request.getfixturevalue(arm)
    ctrl = QPController(robot)
    model, data = robot.model, ctrl.configuration.data
    rng = np.random.default_rng(0)
    normal, jac1, jac2 = np.empty(3), np.empty((3, model.nv)), np.empty((3, model.nv))
    checked = 0
    for _ in range(20):
        q = robot.q_home.copy()
        q[robot.qpos_idx] = rng.uniform(robot.q_min, robot.q_max)
        ctrl.configuration.update(q)
        for limit in ctrl.collision_limits:
            pairs, fromto, _ = _pairs_and_witnesses(limit, data)
            bodies = model.geom_bodyid[pairs]
            ours = _batch_rows(model, data, bodies, fromto.copy())
            theirs = np.array(
                [
                    compute_contact_normal_jacobian(model, data, g1, g2, ft, normal, jac1, jac2)
                    for (g1, g2), ft in zip(pairs, fromto, strict=True)
                ]
            )
            scale = max(1.0, np.abs(theirs).max())
            np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12 * scale)
            checked += len(pairs)
    assert checked > 100


def test_coincident_witness_points_take_minks_normal(panda):
    """mju_normalize3 turns a zero vector into (1, 0, 0); the batch does the same."""
    ctrl = QPController(panda)
    model, data = panda.model, ctrl.configuration.data
    limit = ctrl.collision_limits[0]
    g1, g2 = limit.geom_id_pairs[0]
    point = data.geom_xpos[g2].copy()
    fromto = np.concatenate([point, point])[None, :]
    bodies = model.geom_bodyid[[[g1, g2]]]
    ours = _batch_rows(model, data, bodies, fromto.copy())
    normal, jac1, jac2 = np.empty(3), np.empty((3, model.nv)), np.empty((3, model.nv))
    theirs = compute_contact_normal_jacobian(model, data, g1, g2, fromto[0], normal, jac1, jac2)
    np.testing.assert_allclose(ours[0], theirs, atol=1e-12)
    assert np.abs(theirs).max() > 0  # a real row: body 2's x-axis motion


def test_a_fast_arm_takes_the_batched_rows_and_they_match_minks(panda):
    """Fast motion widens the detection range to many pairs at once: the step then
    builds the rows of all its limits in one batch, equal to mink's (at the same witness
    points) to rounding."""
    ctrl = QPController(panda)
    captured = []

    def spy(configuration, dt, rows=ctrl.builder.rows):
        G, h = rows(configuration, dt)
        pairs = [(lim, idx) for lim in ctrl.collision_limits for idx in lim.active_pairs]
        if G is not None and len(G) >= BATCH_MIN_PAIRS:
            reach = [lim.collision_detection_distance + CERTIFY_RANGE for lim, _ in pairs]
            captured.append((configuration.data.qpos.copy(), pairs, G, reach))
        return G, h

    ctrl.builder.rows = spy
    for twist in stream(panda)[:700]:
        ctrl.step(twist, 1 / 60)
    assert len(captured) > 5, "the stream never brought many pairs into range"
    assert any(len({id(lim) for lim, _ in pairs}) > 1 for _, pairs, _, _ in captured)
    model = panda.model
    data = mujoco.MjData(model)
    normal, jac1, jac2 = np.empty(3), np.empty((3, model.nv)), np.empty((3, model.nv))
    arm = panda.dof_sel
    for q, pairs, G, reach in captured:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        assert len(G) == len(pairs)
        for row, (limit, idx), r in zip(G, pairs, reach, strict=True):
            g1, g2 = limit.geom_id_pairs[idx]
            fromto = np.empty(6)
            dist = mujoco.mj_geomDistance(model, data, g1, g2, r, fromto)
            ref = compute_contact_normal_jacobian(model, data, g1, g2, fromto, normal, jac1, jac2)
            ref = (-ref if dist >= 0 else ref)[arm]
            np.testing.assert_allclose(row, ref, rtol=0, atol=1e-12)


_TWO_ROOTS = """
<mujoco>
  <worldbody>
    <body name="a" pos="0 0 0.5">
      <joint type="hinge" axis="0 1 0"/>
      <geom type="capsule" size="0.05" fromto="0 0 0 0.3 0 0"/>
      <body name="a2" pos="0.3 0 0">
        <joint type="ball"/>
        <geom type="box" size="0.05 0.04 0.03" pos="0.1 0 0"/>
        <body name="a3" pos="0.2 0 0">
          <geom type="sphere" size="0.04"/>
        </body>
      </body>
    </body>
    <body name="b" pos="0.4 0.3 0.2">
      <freejoint/>
      <geom type="ellipsoid" size="0.06 0.05 0.04"/>
      <body name="b2" pos="0 0 0.15">
        <joint type="slide" axis="0 0 1"/>
        <geom type="cylinder" size="0.03 0.05"/>
      </body>
    </body>
    <geom name="floor" type="plane" size="1 1 0.1"/>
  </worldbody>
</mujoco>
"""


def test_rows_match_mj_jac_across_joint_types_and_separate_roots():
    """Hinge, ball, slide and free joints, a body with no joint of its own, two kinematic
    trees (each with its own root centre of mass) and the world: the rows built from the
    dof motions equal n^T (J(p2) - J(p1)) from mj_jac, for pairs registered in two sets
    (as two limits do); a few asked for in any order take the same rows."""
    model = mujoco.MjModel.from_xml_string(_TWO_ROOTS)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    geoms = list(range(model.ngeom))
    pairs = np.array([(g1, g2) for g1 in geoms for g2 in geoms if g1 < g2])
    rows = ContactRows(model)
    half = len(pairs) // 2
    assert rows.add_pairs(model.geom_bodyid[pairs[:half]]) == 0
    assert rows.add_pairs(model.geom_bodyid[pairs[half:]]) == half
    for _ in range(5):
        data.qpos[:] = rng.normal(size=model.nq)
        mujoco.mj_normalizeQuat(model, data.qpos)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        fromto = rng.normal(size=(len(pairs), 6))
        bodies = model.geom_bodyid[pairs]
        ours = rows.rows(data, list(range(len(pairs))), fromto.copy())
        pick = rng.permutation(len(pairs))[:7]
        np.testing.assert_array_equal(rows.rows(data, pick.tolist(), fromto[pick]), ours[pick])
        jac1, jac2 = np.empty((3, model.nv)), np.empty((3, model.nv))
        for k, ((b1, b2), ft) in enumerate(zip(bodies, fromto, strict=True)):
            mujoco.mj_jac(model, data, jac1, None, ft[:3], b1)
            mujoco.mj_jac(model, data, jac2, None, ft[3:], b2)
            normal = (ft[3:] - ft[:3]) / np.linalg.norm(ft[3:] - ft[:3])
            np.testing.assert_allclose(ours[k], normal @ (jac2 - jac1), rtol=0, atol=1e-12)
    assert len({int(model.body_rootid[b]) for b in range(1, model.nbody)}) == 2


def test_one_arm_takes_one_centre_and_two_trees_each_their_own(panda):
    """The Panda's moving bodies hang from one root: its rows take the one centre of
    mass (the rows as mink's: above); the two trees above keep each their own."""
    assert ContactRows(panda.model)._single_root is not None
    assert ContactRows(mujoco.MjModel.from_xml_string(_TWO_ROOTS))._single_root is None
