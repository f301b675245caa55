import mink
import mujoco
import numpy as np
import pytest

from controller import QPController, Status
from tasks.acceleration_limit import braking_speed
from tasks.collision import (
    BATCH_MIN_PAIRS,
    DETECTION_DISTANCE,
    FLOOR_MIN_DISTANCE,
    RECOVERY_SPEED,
    SELF_MIN_DISTANCE,
    SLACK_BAND,
    CollisionLimit,
    collision_rows,
    make_collision_limits,
)
from teleop.scenarios import build_scenarios
from teleop.soak import Clearance

DT = 1 / 60


def _floor_distance(panda, q):
    m = panda.model
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    fromto = np.zeros(6)
    geoms = [
        g
        for g in range(m.ngeom)
        if m.body(m.geom_bodyid[g]).name in ("hand", "left_finger", "right_finger")
    ]
    return min(mujoco.mj_geomDistance(m, d, 0, g, 1.0, fromto) for g in geoms)


def test_pushing_into_the_floor_stops_above_it_and_sliding_still_works(panda):
    ctrl = QPController(panda)
    statuses = set()
    for _ in range(300):  # 5 s down at 0.15 m/s: far past the floor
        statuses.add(ctrl.step(np.array([0, 0, -0.15, 0, 0, 0]), DT).status)
    assert _floor_distance(panda, ctrl.q) >= FLOOR_MIN_DISTANCE - 1e-4
    assert Status.HALTED_FOR_COLLISION in statuses
    y0 = ctrl.T_world_tcp.translation()[1]
    for _ in range(120):  # 2 s tangent to the floor
        ctrl.step(np.array([0, 0.1, 0, 0, 0, 0]), DT)
    assert ctrl.T_world_tcp.translation()[1] - y0 > 0.15  # most of the commanded 0.2 m
    assert _floor_distance(panda, ctrl.q) >= FLOOR_MIN_DISTANCE - 1e-4


def test_plain_qp_without_collision_limits_goes_through_the_floor(panda):
    ctrl = QPController(panda, collision_avoidance=False)
    for _ in range(300):
        ctrl.step(np.array([0, 0, -0.15, 0, 0, 0]), DT)
    assert _floor_distance(panda, ctrl.q) < 0.0  # so the test above can fail


def test_folding_the_wrist_onto_the_base_keeps_the_self_margin(panda):
    ctrl = QPController(panda)
    limits = ctrl.collision_limits
    closest = np.inf
    for _ in range(400):  # pull the hand back and down toward the base
        ctrl.step(np.array([-0.15, 0, -0.1, 0, 0, 0]), DT)
        closest = min(closest, limits[1].min_distance)
    assert closest < 0.05, "the scenario never came near a self-collision"
    assert closest >= SELF_MIN_DISTANCE - 1e-3


def test_limit_works_in_displacement_units(panda):
    """mink's bound is gain (d - d_min) / dt (a velocity); ours bounds the step's
    displacement by gain (d - d_min), capped by the braking curve."""
    import mink

    ctrl = QPController(panda)
    for _ in range(150):  # bring the hand within range of the floor
        ctrl.step(np.array([0, 0, -0.15, 0, 0, 0]), DT)
    floor_limit = ctrl.collision_limits[0]
    assert isinstance(floor_limit, CollisionLimit)
    conf = ctrl.configuration
    G_raw, h_raw = mink.CollisionAvoidanceLimit.compute_qp_inequalities(floor_limit, conf, DT)
    G, h = floor_limit.compute_qp_inequalities(conf, DT)
    finite = np.isfinite(h_raw)
    assert finite.any(), "no pair in range"
    # Our rows are mink's finite rows (the pairs in range), nothing else (from
    # BATCH_MIN_PAIRS pairs on they are built in one batch: equal to rounding).
    pairs = floor_limit.active_pairs
    assert sorted(pairs) == list(np.flatnonzero(finite))
    np.testing.assert_allclose(G, G_raw[pairs], rtol=0, atol=1e-12)
    gap = h_raw[pairs] * DT / floor_limit.gain  # d - d_min [m]
    assert np.all(h <= floor_limit.gain * gap + 1e-12)
    assert np.all(h >= 0.0)
    assert floor_limit.min_distance == pytest.approx(gap.min() + FLOOR_MIN_DISTANCE)


@pytest.mark.parametrize("detection", [0.02, 0.3])
def test_rows_of_penetrating_pairs_carry_minks_sign(panda, detection):
    """A pair inside its geoms (negative distance) gets mink's opposite row sign, beside
    pairs that do not penetrate, in one limit's rows (a few pairs: mink's own; more:
    batched) and in the rows of all limits at once."""
    ctrl = QPController(panda)
    conf = ctrl.configuration
    for limit in ctrl.collision_limits:
        limit.certify, limit.base_detection_distance = False, detection
    mixed = {True: 0, False: 0}  # by batched or not
    for _ in _at_random_configurations(ctrl, seed=5, count=300):
        ctrl.collision_limits[0].reset_motion()  # no speed: the detection distance set
        stacked = []
        for limit in ctrl.collision_limits:
            measured = limit.measure(conf, DT)
            if measured is None:
                continue
            G_mink, _ = mink.CollisionAvoidanceLimit.compute_qp_inequalities(limit, conf, DT)
            G = limit.compute_qp_inequalities(conf, DT).G
            np.testing.assert_allclose(G, G_mink[limit.active_pairs], rtol=0, atol=1e-12)
            stacked.append(G_mink[limit.active_pairs])
            if min(measured.dist) < 0 <= max(measured.dist):
                mixed[len(measured.dist) >= BATCH_MIN_PAIRS] += 1
        if stacked:
            G_all, _ = collision_rows(ctrl.collision_limits, conf, DT)
            np.testing.assert_allclose(G_all, np.vstack(stacked), rtol=0, atol=1e-12)
    assert mixed[detection > 0.1] > 5, mixed


def test_the_shared_motion_estimate_equals_each_limits_own(panda):
    """One per-geom speed estimate serves every limit: each still takes the largest over
    its own geoms, so its detection distance is the one it would compute alone."""
    groups = panda.spec.collision_groups
    shared = make_collision_limits(panda, groups, True)
    assert len(shared) == 2 and shared[0].motion is shared[1].motion
    alone = make_collision_limits(panda, groups, True)
    for limit in alone:
        limit.motion = None  # each builds its own estimate over its own geoms
    ctrl = QPController(panda)
    conf = mink.Configuration(panda.model)
    twist = np.array([0.1, 0.05, -0.15, 0.3, 0.0, 0.4])
    for _ in range(60):
        ctrl.step(twist, DT)
        conf.update(ctrl.q)
        for a, b in zip(shared, alone, strict=True):
            a._update_detection_distance(conf, DT)
            b._update_detection_distance(conf, DT)
            assert a.collision_detection_distance == b.collision_detection_distance
    assert shared[0].collision_detection_distance > DETECTION_DISTANCE  # it was moving


def test_the_compiled_motion_estimate_is_numpys_bit_for_bit(panda):
    """Each geom's squared change of its (centre, scaled orientation) row, and each set's
    largest, are the numpy formula's floats exactly, over random jumps in configuration
    (from standstill-small to large)."""
    limits = make_collision_limits(panda, panda.spec.collision_groups, True)
    motion = limits[0].motion
    conf = mink.Configuration(panda.model)
    scale = (panda.model.geom_rbound[motion.geoms] / np.sqrt(2.0))[:, None]
    rng = np.random.default_rng(7)
    q, previous = panda.q_home.copy(), None
    for _ in range(40):
        q[panda.qpos_idx] += rng.normal(scale=10.0 ** rng.uniform(-6, -1), size=panda.n_arm)
        conf.update(q)
        speeds = motion.speeds(conf, DT)
        d = conf.data
        state = np.hstack([d.geom_xpos[motion.geoms], d.geom_xmat[motion.geoms] * scale])
        squared = (
            np.zeros(len(state)) if previous is None else ((state - previous) ** 2).sum(axis=1)
        )
        np.testing.assert_array_equal(motion._squared, squared)
        maxima = [squared[np.searchsorted(motion.geoms, np.unique(side))].max()
                  for limit in limits for side in np.reshape(limit.geom_id_pairs, (-1, 2)).T]  # fmt: skip
        assert speeds == [2.0 * np.sqrt(2.0 * m) / DT for m in maxima]
        previous = state
    assert max(speeds) > 0.0 and 0.0 in speeds  # the arm moved, the floor did not


def test_broadphase_keeps_exactly_minks_survivors(panda):
    """Our leaner broadphase against mink's own, on random configurations and detection
    ranges: the same pairs survive (floor planes and bounding spheres)."""
    ctrl = QPController(panda)
    rng = np.random.default_rng(3)
    data = ctrl.configuration.data
    kept = 0
    for _ in range(200):
        q = panda.q_home.copy()
        q[panda.qpos_idx] = rng.uniform(panda.q_min, panda.q_max)
        ctrl.configuration.update(q)
        for limit in ctrl.collision_limits:
            limit.collision_detection_distance = rng.uniform(0.0, 0.3)
            ours = np.sort(limit._broadphase_survivors(data))
            theirs = np.sort(mink.CollisionAvoidanceLimit._broadphase_survivors(limit, data))
            np.testing.assert_array_equal(ours, theirs)
            kept += len(ours)
    assert kept > 0


@pytest.mark.parametrize("arm", ["panda", "ur5e"])
def test_the_batch_over_limits_equals_each_limits_own_rows(arm, request):
    """``collision_rows`` (what a step uses: one batch over the robot's limits) against
    each limit's ``compute_qp_inequalities`` stacked, on random configurations with
    detection ranges wide enough that several limits have pairs in range."""
    robot = request.getfixturevalue(arm)
    ctrl = QPController(robot)
    limits = ctrl.collision_limits
    both = 0
    for rng in _at_random_configurations(ctrl, seed=4, count=60):
        for limit in limits:
            limit.base_detection_distance = rng.uniform(0.05, 0.5)
            limit.reset_motion()
        G, h = collision_rows(limits, ctrl.configuration, DT)
        own = [limit.compute_qp_inequalities(ctrl.configuration, DT) for limit in limits]
        own = [c for c in own if not c.inactive]
        if not own:
            assert G is None and h is None
            continue
        both += len(own) > 1
        np.testing.assert_allclose(G, np.vstack([c.G for c in own]), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(h, np.concatenate([c.h for c in own]))
    assert both > 10


@pytest.mark.parametrize("scenario", ["stretch", "floor", "random"])
def test_certified_skips_change_nothing(panda, monkeypatch, scenario):
    """Steps certified out of range skip the broadphase and distance queries, and while a
    limit's pairs stay in range a step measures only the pairs whose own bound (the last
    distance, lowered by the motion since) is within range, with no broadphase: the same
    steps, bit for bit, as evaluating every pair every step, through approaches to the
    floor and the self-collision pairs (rows do occur), and most evaluations skipped in
    free space.
    """
    twists = [t.twist for t in build_scenarios(60.0, panda)[scenario]().ticks][:3000]
    certified, reference = QPController(panda), QPController(panda)
    for limit in reference.collision_limits:
        limit.certify = False
    broadphases = dict.fromkeys(certified.collision_limits, 0)
    broadphase = CollisionLimit._broadphase_survivors

    def counted(limit, *args):
        if limit in broadphases:
            broadphases[limit] += 1
        return broadphase(limit, *args)

    monkeypatch.setattr(CollisionLimit, "_broadphase_survivors", counted)
    rows = stayed = 0
    for twist in twists:
        before = {limit: limit.active_pairs.size for limit in broadphases}
        counts = dict(broadphases)
        a, b = certified.step(twist, DT), reference.step(twist, DT)
        assert np.array_equal(a.q, b.q) and a.status == b.status
        rows += sum(len(limit.active_pairs) for limit in certified.collision_limits)
        for limit in broadphases:
            if before[limit] and limit.active_pairs.size:
                stayed += 1
                assert broadphases[limit] == counts[limit]  # no broadphase while in range
    assert rows > 0 and stayed > 20, stayed
    skipped = sum(limit.skipped for limit in certified.collision_limits)
    assert skipped > (0.1 if scenario == "floor" else 0.3) * 2 * len(twists)
    assert all(limit.skipped == 0 for limit in reference.collision_limits)


@pytest.mark.parametrize("scenario", ["floor", "random"])
def test_every_pairs_own_bound_is_below_its_distance(panda, scenario):
    """Each pair's own bound, brought forward to the configuration a step starts from, is
    at most the pair's distance there (measured for every pair), once known."""
    twists = [t.twist for t in build_scenarios(60.0, panda)[scenario]().ticks][:1500]
    ctrl = QPController(panda)
    model, data = panda.model, ctrl.configuration.data
    checked, tight = 0, 0
    for twist in twists:
        for limit in ctrl.collision_limits:
            # What the step's evaluation does first (once per configuration).
            limit._update_detection_distance(ctrl.configuration, DT)
            limit._bring_bound_forward(DT)
            if not limit._keys_known:
                continue
            for key, (g1, g2) in zip(limit._pair_keys, limit.geom_id_pairs, strict=True):
                distance = mujoco.mj_geomDistance(model, data, g1, g2, 10.0, None)
                bound = key - limit._travel
                assert bound <= distance + 1e-9, (bound, distance)
                checked += 1
                tight += bound > distance - 0.01
        ctrl.step(twist, DT)
    assert checked > 1000 and tight > 100


def test_a_reset_voids_the_certificate(panda):
    """After skipping in free space, a jump to just above the floor is evaluated at once
    (the certificate does not survive a reset of the configuration)."""
    ctrl = QPController(panda)
    for _ in range(30):
        ctrl.step(np.zeros(6), 1 / 60)
    assert all(limit.skipped > 0 for limit in ctrl.collision_limits)
    low = QPController(panda)
    for _ in range(300):  # down until the floor stops it
        low.step(np.array([0.0, 0.0, -0.15, 0.0, 0.0, 0.0]), DT)
    ctrl.reset(low.q)
    ctrl.step(np.array([0.0, 0.0, -0.1, 0.0, 0.0, 0.0]), 1 / 60)
    floor = [lim for lim in ctrl.collision_limits if lim.min_distance < 0.1]
    assert floor, [lim.min_distance for lim in ctrl.collision_limits]


# Recorded in a 30-minute soak (seed 0, DAQP, at the session start's code): the hand
# 18 mm above the floor, joints near 2 rad/s, a 0.5 rad/s rotation about z held; the
# look-ahead halts at the singularity ahead and the hold brakes each joint at its a_max.
_HALT_Q = [-0.47759832977058037, -1.761579309531335, -1.1794072878842814,
           -0.16841121173816637, 1.6844775281354505, 3.746491624720611,
           -2.6828265619564533, 0.04, 0.04]  # fmt: skip
_HALT_QDOT = [-0.5354448508154755, -0.11477955926690935, -2.1749999999999994,
              -1.4583333333333313, 1.3409069283148598, 0.0, 0.8184706278593341]  # fmt: skip
_HALT_TARGET = [-0.43850590250188753, 0.1309163469481798, 0.8844370360660145,
                -0.09134885225066053, -0.7713077735698047, 0.2199721624026847,
                0.044336715350844214]  # fmt: skip


def test_a_halt_brakes_clear_of_the_floor(panda):
    """Braking each joint at its own rate bends the path (the slow joints stop first):
    here the plain joint brake carried the hand 11 mm into the floor. The hold keeps the
    collision rows, within the acceleration limits, and still comes to rest."""
    ctrl = QPController(panda)
    ctrl.reset(np.array(_HALT_Q), mink.SE3(wxyz_xyz=np.array(_HALT_TARGET)), np.array(_HALT_QDOT))
    measure = Clearance(ctrl)
    qdot_prev, statuses, clearance = np.array(_HALT_QDOT), [], []
    for _ in range(40):
        r = ctrl.step(np.array([0, 0, 0, 0, 0, 0.5]), DT)
        statuses.append(r.status)
        clearance.append(measure(r.q))
        qdot = r.qdot[panda.dof_idx]
        assert np.all(np.abs(qdot - qdot_prev) <= panda.a_max * DT * (1 + 1e-9))
        qdot_prev = qdot
    assert Status.HALTED_AT_SINGULARITY in statuses
    # Inside the floor margin (2 cm) at most by the 90 % the approach may use.
    assert min(clearance) >= 0.1 * FLOOR_MIN_DISTANCE, min(clearance)
    assert np.all(qdot_prev == 0.0)  # at rest
    assert ctrl.collision_bends > 0


def test_margin_slack_reaches_only_the_pairs_at_their_margin(panda):
    """Slack loosens the rows of the pairs at (or inside) their margin, not the braking
    curve of pairs still on their way (measured in a UR5e soak: slack for every pair let
    a pair 2 cm off its margin arrive faster than the arm could brake)."""
    ctrl = QPController(panda)
    ctrl.reset(np.array(_HALT_Q))  # the hand 18 mm above the floor
    floor = next(
        lim
        for lim in ctrl.collision_limits
        if lim.minimum_distance_from_collisions == FLOOR_MIN_DISTANCE
    )
    floor.base_detection_distance, floor.certify = 0.6, False
    plain = floor.measure(ctrl.configuration, DT)
    h_plain, gap = np.array(plain.h), np.array(plain.dist) - FLOOR_MIN_DISTANCE
    floor.margin_slack = 0.01
    h_slack = np.array(floor.measure(ctrl.configuration, DT).h)
    floor.margin_slack = 0.0
    far, at = gap >= SLACK_BAND, gap <= 0.0
    assert far.any() and at.any(), gap
    np.testing.assert_array_equal(h_slack[far], h_plain[far])
    assert np.all(h_slack[at] > h_plain[at])


def test_the_move_home_keeps_clear_of_collisions(panda):
    """From here the straight joint path home passes 6 cm through the arm itself; the
    move home bends its steps around the collision rows and still arrives."""
    ctrl = QPController(panda)
    q0 = np.array(
        [-1.448444, 1.55291, 0.881577, -3.046015, 0.790158, 2.895149, 0.010451, 0.04, 0.04]
    )
    clearance = Clearance(ctrl)

    straight = [clearance(q0 + s * (panda.q_home - q0)) for s in np.linspace(0, 1, 200)]
    assert clearance(q0) > 0.015 and min(straight) < -0.03
    ctrl.reset(q0)
    qdot_prev, seen = np.zeros(panda.n_arm), []
    for _ in range(3000):
        r = ctrl.move_toward(panda.q_home, DT)
        seen.append(clearance(r.q))
        qdot = r.qdot[panda.dof_idx]
        assert np.all(np.abs(qdot - qdot_prev) <= panda.a_max * DT * (1 + 1e-9))
        qdot_prev = qdot
        if r.status is not Status.HOMING:
            break
    assert r.status is Status.TRACKING  # arrived
    np.testing.assert_allclose(ctrl.q, panda.q_home, atol=1e-9)
    assert min(seen) >= 0.1 * SELF_MIN_DISTANCE, min(seen)
    assert ctrl.collision_bends > 0


def test_collision_rules_nest_and_restore_what_they_found(panda):
    """A hold's rows are built under mink's rule inside the margin-slack search: the inner
    rule keeps the outer slack, and each restores what it found (resetting to defaults
    zeroed the slack the search read to know when to stop)."""
    ctrl = QPController(panda)
    limits = ctrl.collision_limits
    with ctrl._collision_rule(recover=False, slack_fraction=0.5):
        with ctrl._collision_rule(recover=False):
            assert all(
                lim.margin_slack == 0.5 * lim.minimum_distance_from_collisions for lim in limits
            )
        assert all(lim.margin_slack > 0 and not lim.recover for lim in limits)
    assert all(lim.margin_slack == 0.0 and lim.recover for lim in limits)


def test_a_hold_whose_slack_search_finds_nothing_ends(panda):
    """Where no margin slack lets the bend keep the rows (here the solver fails every
    time), the search stops at 90 % of the margins and the hold takes the soft rows: it
    used to search forever (a UR5e soak hung in a move home)."""
    ctrl = QPController(panda)
    q0 = np.array(
        [-1.448444, 1.55291, 0.881577, -3.046015, 0.790158, 2.895149, 0.010451, 0.04, 0.04]
    )
    ctrl.reset(q0)
    for _ in range(30):  # under way toward the collision on the straight path
        ctrl.move_toward(panda.q_home, DT)
    solves = []

    def failing_solve(qp):
        solves.append(len(solves))
        assert len(solves) < 50, "the slack search never ended"
        return None

    ctrl.backend.solve = failing_solve
    bends = ctrl.collision_bends
    for _ in range(20):
        r = ctrl.move_toward(panda.q_home, DT)
        assert np.all(np.isfinite(r.q))
        solves.clear()
    assert ctrl.collision_bends > bends  # the soft rows bent the steps
    assert all(lim.margin_slack == 0.0 and lim.recover for lim in ctrl.collision_limits)


# Recorded in the same soak: link 6 2 mm above the floor (the margin used up earlier), at
# rest, a 0.5 rad/s rotation about x held. Each row holds to first order, but the mesh's
# nearest vertex changes as it turns: without the recovery rule link 6 crept 4.5 mm in.
_CREEP_Q = [2.122281857831243, 1.6881942684290403, -0.4376038582212972, -2.7714648147428806,
            -2.162424670968129, 0.06330685966903875, 2.1912065710117807, 0.04, 0.04]  # fmt: skip
_CREEP_QDOT = [1.6298666414060901e-03, -2.5528241647392139e-04, -1.1195059958728721e-04,
               8.8430344484371549e-06, 2.0721107605521991e-04, 1.6579136666818816e-03,
               -1.7822013513550967e-06]  # fmt: skip
_CREEP_TARGET = [0.3488515781184963, -0.5636742170906374, 0.27933294017671406,
                 0.6946560745892337, 0.07449255876184498, 0.24800958981098822,
                 0.08340495301830864]  # fmt: skip


def test_a_rotation_held_inside_the_floor_margin_moves_out_not_in(panda):
    ctrl = QPController(panda)
    ctrl.reset(
        np.array(_CREEP_Q), mink.SE3(wxyz_xyz=np.array(_CREEP_TARGET)), np.array(_CREEP_QDOT)
    )
    clearance = Clearance(ctrl)

    start = clearance(ctrl.q)
    assert start < 0.15 * FLOOR_MIN_DISTANCE  # deep inside the 2 cm margin
    seen = [clearance(ctrl.step(np.array([0, 0, 0, 0.5, 0, 0]), DT).q) for _ in range(120)]
    assert min(seen) > 0.0, min(seen)
    assert seen[-1] >= 0.95 * FLOOR_MIN_DISTANCE  # back out to the margin


def test_inside_a_margin_rows_demand_separation_unless_dropped(panda):
    """Recovery rows (h < 0) inside the margin; with ``recover`` off, mink's h = 0."""
    ctrl = QPController(panda)
    ctrl.reset(
        np.array(_CREEP_Q), mink.SE3(wxyz_xyz=np.array(_CREEP_TARGET)), np.array(_CREEP_QDOT)
    )
    floor = ctrl.collision_limits[0]
    floor.certify = False
    _, h = floor.compute_qp_inequalities(ctrl.configuration, DT)
    assert h.min() < 0.0 and h.min() >= -RECOVERY_SPEED * DT - 1e-15
    floor.recover = False
    _, h = floor.compute_qp_inequalities(ctrl.configuration, DT)
    assert h.min() == 0.0


def test_a_step_that_cannot_move_apart_falls_back_to_no_approach(panda):
    """If the separation demanded inside a margin has no solution, the step is solved
    with mink's rule (no margin used, no acceleration widened)."""
    from controller.qp_backends import DaqpBackend

    class NoSeparation(DaqpBackend):  # stands in for an acceleration box that forbids it
        def _solve(self, qp):
            return None if qp.h is not None and qp.h.min() < 0 else super()._solve(qp)

    ctrl = QPController(panda)
    ctrl.reset(
        np.array(_CREEP_Q), mink.SE3(wxyz_xyz=np.array(_CREEP_TARGET)), np.array(_CREEP_QDOT)
    )
    ctrl.backend = NoSeparation()
    ctrl.fallback_backend = None
    r = ctrl.step(np.array([0, 0, 0, 0.5, 0, 0]), DT)
    assert r.status is not Status.QP_FAILED
    assert ctrl.recovery_drops == 1
    assert ctrl.margin_relaxations == 0 and ctrl.acceleration_relaxations == 0


@pytest.mark.parametrize(
    ("slack", "recover", "relaxation"), [(0.0, True, 0.0), (0.004, False, 0.0), (0.001, True, 1e-3)]
)
def test_row_bounds_are_the_braking_formula_bit_for_bit(panda, slack, recover, relaxation):
    """The bounds ``h``, a loop over floats, equal the formula in numpy with
    ``braking_speed`` (the acceleration limit's), to the last bit: inside the margin,
    at it, near it (the slack's band) and far out."""
    limit = QPController(panda).collision_limits[0]
    limit.margin_slack, limit.recover, limit.bound_relaxation = slack, recover, relaxation
    d_min = limit.minimum_distance_from_collisions
    rng = np.random.default_rng(0)
    distances = [*rng.uniform(-0.01, 0.6, 300).tolist(), d_min, d_min + SLACK_BAND, 0.0, -0.0]
    gap = np.array(distances) - d_min
    if slack:
        gap += slack * np.clip(1.0 - gap / SLACK_BAND, 0.0, 1.0)
    braking = braking_speed(gap, limit.braking_deceleration, DT) * DT
    recovery = -RECOVERY_SPEED * DT if recover else 0.0
    expected = np.maximum(np.minimum(limit.gain * gap, braking), recovery) + relaxation
    bounds = np.array(limit.bounds(distances, DT))
    np.testing.assert_array_equal(bounds, expected)
    assert (gap < 0).any() and (bounds - relaxation > 0.005).any()  # both ends of the curve


@pytest.mark.parametrize("arm", ["panda", "ur5e", "so_arm100"])
def test_a_floor_fixed_to_the_world_gives_the_same_survivors(arm, request):
    """The floor's position and normal, read once, give the broadphase the survivors the
    configuration's own numbers give, at random configurations and detection ranges."""
    robot = request.getfixturevalue(arm)
    ctrl = QPController(robot)
    limits = [lim for lim in ctrl.collision_limits if lim._pg_idx.size]
    assert limits and all(lim._pg_fixed is not None for lim in limits)
    kept = 0
    for rng in _at_random_configurations(ctrl, seed=3, count=50):
        for lim in limits:
            margin = rng.uniform(0.0, 0.8)
            fixed = lim._broadphase_survivors(ctrl.configuration.data, margin)
            lim._pg_fixed, saved = None, lim._pg_fixed
            general = lim._broadphase_survivors(ctrl.configuration.data, margin)
            lim._pg_fixed = saved
            np.testing.assert_array_equal(fixed, general)
            kept += len(fixed)
    assert kept > 0


def _at_random_configurations(ctrl: QPController, seed: int, count: int):
    """Put ``ctrl`` at ``count`` random arm configurations within the joint limits in
    turn, yielding the generator (the draws after each configuration are the test's)."""
    robot = ctrl.robot
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = robot.q_home.copy()
        q[robot.qpos_idx] = rng.uniform(robot.q_min, robot.q_max)
        ctrl.configuration.update(q)
        yield rng
