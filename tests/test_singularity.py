"""Direction-aware singularity slowdown (MoveIt Servo's thresholds)."""

import copy
import dataclasses
import itertools

import numpy as np
import pytest

from controller import DLSController, InvalidParameterError, QPController, Status
from controller.singularity import (
    LOOKAHEAD_DAMPING,
    SingularityParams,
    _lookahead_step,
    singularity_scale,
    twist_in_frame,
)
from teleop.scenarios import random_session

DT = 1 / 60


def test_scale_below_between_and_above_thresholds():
    p = SingularityParams(lower=80, hard_stop=400, leaving_multiplier=2)
    jac = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 0.01])
    jac = np.hstack([jac, np.zeros((6, 1))])
    toward = np.array([0, 0, 0, 0, 0, 1.0])  # along the smallest singular direction
    # cond grows along +joint 6 (where J^+ of +toward goes) and falls along -joint 6.
    grows = lambda dq: 400 + 1e4 * dq[5]  # noqa: E731
    assert singularity_scale(jac, 50, toward, p, grows) == (1.0, Status.TRACKING)
    s, st = singularity_scale(jac, 240, toward, p, grows, cond_now=400)
    assert st is Status.DECELERATING_TOWARD_SINGULARITY and s == pytest.approx(0.5)
    assert singularity_scale(jac, 400, toward, p, grows) == (0.0, Status.HALTED_AT_SINGULARITY)
    # The opposite command leaves: the relaxed threshold 800 applies.
    s, st = singularity_scale(jac, 400, -toward, p, grows)
    assert st is Status.LEAVING_SINGULARITY and s == pytest.approx(1 - 320 / 720)
    # No command: nothing moves toward it.
    assert singularity_scale(jac, 240, np.zeros(6), p, grows)[1] is Status.LEAVING_SINGULARITY


def test_where_both_signs_leave_neither_halts():
    """At the UR5e's shoulder singularity moving either way along u_min leaves it; signing
    u_min (MoveIt's rule) would halt one of the two. The look-ahead along the command
    lets both out."""
    p = SingularityParams(lower=80, hard_stop=400)
    jac = np.hstack([np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 0.01]), np.zeros((6, 1))])
    symmetric = lambda dq: 450 - 1e4 * abs(dq[5])  # noqa: E731
    for sign in (1.0, -1.0):
        s, st = singularity_scale(jac, 450, sign * np.eye(6)[5], p, symmetric)
        assert st is Status.LEAVING_SINGULARITY and s > 0.0


def _damped_inverse_step(jac, step, cap):
    """``V diag(s / (s^2 + eps)) U^T step`` by numpy's SVD, capped at ``cap`` [rad]."""
    U, sv, Vt = np.linalg.svd(jac, full_matrices=False)
    dq = Vt.T @ ((sv / (sv**2 + LOOKAHEAD_DAMPING)) * (U.T @ step))
    norm = np.linalg.norm(dq)
    return dq * min(1.0, cap / norm)


@pytest.mark.parametrize("seed", range(6))
def test_the_lookahead_step_is_the_damped_inverse_of_the_command(seed):
    """The compiled step equals the damped inverse computed through an SVD: on a random
    Jacobian, on one a singular value 1e-4 from rank loss (the cap binds) and on a
    rank-deficient one (the damping keeps it finite).
    """
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    V, _ = np.linalg.qr(rng.normal(size=(7, 7)))
    for sv in ([2.0, 1.5, 1.0, 0.8, 0.5, 0.3], [2.0, 1.5, 1.0, 0.8, 0.5, 1e-4], [1.0] * 5 + [0.0]):
        jac = U @ np.diag(sv) @ V[:6]
        twist = rng.normal(size=6)
        for length, cap in ((0.01, 0.05), (0.01, 10.0)):
            dq = np.full(7, np.nan)
            assert _lookahead_step(jac, twist, length, cap, dq)
            step = length * twist / np.linalg.norm(twist)
            expected = _damped_inverse_step(jac, step, cap)
            np.testing.assert_allclose(dq, expected, rtol=1e-9, atol=1e-12)
            assert np.linalg.norm(dq) <= cap * (1 + 1e-12)


def test_a_zero_command_has_no_lookahead_step():
    dq = np.full(7, 7.0)
    assert not _lookahead_step(np.ones((6, 7)), np.zeros(6), 0.01, 0.05, dq)
    assert np.all(dq == 7.0)  # not written


def test_a_jacobian_with_nan_gives_a_nan_step_not_an_error():
    jac = np.ones((6, 7))
    jac[2, 3] = np.nan
    dq = np.zeros(7)
    assert _lookahead_step(jac, np.ones(6), 0.01, 0.05, dq)
    assert np.isnan(dq).all()


def test_the_twist_in_a_frame_is_r_transpose_on_both_parts():
    rng = np.random.default_rng(1)
    R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    twist = rng.normal(size=6)
    out = np.empty(6)
    twist_in_frame(twist, R, out)
    np.testing.assert_allclose(out, np.concatenate([R.T @ twist[:3], R.T @ twist[3:]]), atol=1e-15)
    twist_in_frame(twist, np.asfortranarray(R), out)  # any layout (a view of a matrix)
    np.testing.assert_allclose(out[:3], R.T @ twist[:3], atol=1e-15)


def test_thresholds_are_validated():
    with pytest.raises(InvalidParameterError):
        SingularityParams(lower=500, hard_stop=400)


def test_free_workspace_is_never_slowed(panda):
    ctrl = QPController(panda)
    for k in range(600):  # the Day 3 circle, 10 s
        w = 2 * np.pi / 5
        v = 0.08 * w * np.array([0, -np.sin(w * k * DT), np.cos(w * k * DT)])
        r = ctrl.step(np.r_[v, 0, 0, 0], DT)
        assert r.cond < ctrl.singularity.lower
        assert r.status is Status.TRACKING


def test_pushing_into_the_stretch_slows_then_halts_and_leaving_is_allowed(panda):
    ctrl = QPController(panda)
    seen = []
    cond = []
    for _ in range(600):  # hold +x up: into the fully stretched arm
        r = ctrl.step(np.array([0.15, 0, 0.15, 0, 0, 0]), DT)
        seen.append(r.status)
        cond.append(r.cond)
    assert Status.DECELERATING_TOWARD_SINGULARITY in seen
    assert max(cond) < ctrl.singularity.hard_stop * 1.05  # never goes deep in
    assert max(cond) >= ctrl.singularity.lower  # and it did get close: cond asserted
    p_stuck = ctrl.T_world_tcp.translation()
    for _ in range(60):  # back out
        r = ctrl.step(np.array([-0.15, 0, -0.15, 0, 0, 0]), DT)
    moved = np.linalg.norm(ctrl.T_world_tcp.translation() - p_stuck)
    assert moved > 0.05, "could not leave the singularity"
    assert r.cond < max(cond)


def test_dls_baseline_has_it_off_by_default_but_can_turn_it_on(panda):
    plain = DLSController(panda)
    guarded = DLSController(panda, singularity=SingularityParams())
    assert plain.singularity is None
    c_plain, c_guarded = [], []
    for _ in range(420):
        c_plain.append(plain.step(np.array([0.15, 0, 0, 0, 0, 0]), DT).cond)
        c_guarded.append(guarded.step(np.array([0.15, 0, 0, 0, 0, 0]), DT).cond)
    assert max(c_plain) > 500
    assert max(c_guarded) < 500


def test_leaving_is_never_halted_however_deep():
    p = SingularityParams(lower=80, hard_stop=400, leaving_multiplier=2, min_leaving_scale=0.1)
    jac = np.hstack([np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 0.01]), np.zeros((6, 1))])
    falls = lambda dq: 900 - 1e4 * dq[5]  # noqa: E731 - cond falls along +joint 6
    s, st = singularity_scale(jac, 900, np.eye(6)[5], p, falls)  # deeper than 2 x 400
    assert st is Status.LEAVING_SINGULARITY and s == pytest.approx(0.1)
    s, st = singularity_scale(jac, 900, -np.eye(6)[5], p, falls)  # toward: halted
    assert st is Status.HALTED_AT_SINGULARITY and s == 0.0


def test_a_halt_brakes_the_joints_to_rest(ur5e):
    """Pushing into the UR5e's stretched elbow: once halted, the joints decelerate at the
    acceleration limit instead of coasting along the singular direction."""
    ctrl = QPController(ur5e)
    q = ur5e.q_home.copy()
    q[2] = 0.25  # elbow nearly straight, arm up
    ctrl.reset(q)
    halted_speeds = []
    for _ in range(240):
        r = ctrl.step(np.array([0, 0, 0.1, 0, 0.5, 0]), DT)
        if r.status is Status.HALTED_AT_SINGULARITY:
            halted_speeds.append(float(np.abs(r.qdot).max()))
    assert halted_speeds, "never halted"
    assert halted_speeds[-1] < 1e-6  # at rest
    assert abs(ctrl.q[2]) > 1e-3 and r.cond < 1e4  # never through the elbow singularity


def test_motion_the_arm_carries_in_counts_as_toward_whatever_the_command():
    """Braking from its joint velocity, the arm goes deeper (``carried_in``): a command
    the look-ahead counts as leaving gets the toward threshold and scale."""
    p = SingularityParams(lower=80, hard_stop=400, leaving_multiplier=2)
    jac = np.hstack([np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 0.01]), np.zeros((6, 1))])
    falls = lambda dq: 400 - 1e4 * dq[5]  # noqa: E731 - the command leaves
    leaving = np.eye(6)[5]
    assert singularity_scale(jac, 400, leaving, p, falls)[1] is Status.LEAVING_SINGULARITY
    s, st = singularity_scale(jac, 400, leaving, p, falls, carried_in=True)
    assert (s, st) == (0.0, Status.HALTED_AT_SINGULARITY)
    s, st = singularity_scale(jac, 240, np.zeros(6), p, falls, carried_in=True)
    assert st is Status.DECELERATING_TOWARD_SINGULARITY and s == pytest.approx(0.5)


def test_an_arm_coasting_in_without_a_command_is_halted(ur5e):
    """UR5e, random session seed 7: 6.8 s in, the keys released, the arm's own motion (its
    braking and the leash's backlog) carried it from cond 367 to 538 and on to 6,643 while
    the slowdown counted a step without a command as leaving (measured before the rule)."""
    ctrl = QPController(ur5e)
    ctrl.reset(ur5e.q_home)
    coasting_in_band, max_cond = 0, 0.0
    for tick in random_session(60.0, ur5e, 7, 8.0).ticks:
        r = ctrl.step(tick.twist, DT)
        max_cond = max(max_cond, r.cond)
        released = not np.any(tick.twist)
        coasting_in_band += (
            released and r.cond > ur5e.spec.singularity.lower and (np.abs(r.qdot).max() > 0.1)
        )
    assert coasting_in_band > 10  # the case this test is about happens
    assert max_cond < 2 * ur5e.spec.singularity.hard_stop  # 500: never past the leaving limit


PLAIN_DAMPING = 0.05**2
"""The QP's default damping: as ``leaving_damping``, the step is the plain rule's."""


UR5E_AT_THE_HARD_STOP = np.array(
    [-2.0990772725775364, -0.9146846184955174, 0.5591325425300465, -5.402843751147828,
     -0.01668407468726968, 0.0]
)  # fmt: skip
"""Where random session seed 0 brings the UR5e to rest under the plain rule (149.3 s in,
wrist_2 near 0: cond at the hard stop; wrist_3 turned off its limit, which plays no part).
A configuration, not a replay of the session: 9,000 steps near a singularity diverge
with the last bits of BLAS's sums, which differ between CPUs (on an AMD EPYC the replay
came to rest elsewhere, at wrist_3's limit). Perturbed by up to 1e-6 rad, the three tests
below give the same outcome, with the same margins to a few thousandths of cond."""


def _stuck_at_the_hard_stop(ur5e):
    """The UR5e at rest on the hard stop with the keys commanding -z, which the look-ahead
    finds leads out, under the plain rule: the damped QP's step goes a hair deeper, the
    next step is carried in and halted, and so on (ten steps from rest into that cycle,
    ending halted, at rest again)."""
    plain = QPController(ur5e, leaving_damping=PLAIN_DAMPING)
    plain.reset(UR5E_AT_THE_HARD_STOP)
    leave = np.array([0.0, 0.0, -0.15, 0.0, 0.0, 0.0])
    statuses = [plain.step(leave, DT).status for _ in range(10)]
    assert statuses[-2:] == [Status.LEAVING_SINGULARITY, Status.HALTED_AT_SINGULARITY]
    hard = ur5e.spec.singularity.hard_stop
    assert np.linalg.cond(plain.tcp_jacobian()) >= hard  # on the hard stop
    assert np.abs(plain.qdot_arm).max() < 1e-9  # at rest
    return plain, leave


def _with_the_registry_rule(plain, ur5e):
    """A copy of ``plain`` (its state too) with the registry's ``leaving_damping``."""
    ctrl = copy.deepcopy(plain)
    ctrl.params = dataclasses.replace(plain.params, leaving_damping=ur5e.spec.leaving_damping)
    assert ctrl.params.leaving_damping < PLAIN_DAMPING  # the rule, as shipped
    return ctrl


def test_a_command_that_leads_out_from_rest_leaves_the_hard_stop(ur5e):
    plain, leave = _stuck_at_the_hard_stop(ur5e)
    hard = ur5e.spec.singularity.hard_stop
    shipped = _with_the_registry_rule(plain, ur5e)
    results = {}
    for name, ctrl in (("plain", plain), ("shipped", shipped)):
        halts, was_halted, conds = 0, False, []
        for _ in range(60):  # 1 s
            r = ctrl.step(leave, DT)
            halted = r.status is Status.HALTED_AT_SINGULARITY
            halts += halted and not was_halted
            was_halted = halted
            conds.append(r.cond)
            assert r.limit_margin >= -1e-9 and r.vel_ratio <= 1.0 + 1e-9  # limits hold
        results[name] = halts, conds
    halts, conds = results["plain"]
    assert halts >= 20 and min(conds) >= hard  # stuck: halted every other step or so
    halts, conds = results["shipped"]
    assert halts == 0 and max(conds) <= conds[0] + 1e-6 and min(conds) < 0.97 * hard  # out


def test_each_low_damped_leaving_step_lowers_cond(ur5e):
    """A step solved with the low damping is kept only if it lowers cond (else the plain
    step is taken and the leave ends)."""
    plain, leave = _stuck_at_the_hard_stop(ur5e)
    ctrl = _with_the_registry_rule(plain, ur5e)
    conds, low = [], []
    for _ in range(90):
        conds.append(ctrl.step(leave, DT).cond)  # cond where the step started
        low.append(ctrl.builder.damping == ctrl.params.leaving_damping)  # the step it kept
    kept_low = [i for i in range(len(conds) - 1) if low[i]]
    assert len(kept_low) >= 10 and not all(low)  # the case this test is about
    assert all(conds[i + 1] <= conds[i] * (1 + 1e-9) for i in kept_low)


def test_a_discarded_low_damped_attempt_counts_no_fallback(ur5e, monkeypatch):
    """The low-damped attempt that would go deeper is thrown away: a fallback it took
    (here made to take one) is not counted; the plain step's own are."""
    plain, leave = _stuck_at_the_hard_stop(ur5e)
    ctrl = _with_the_registry_rule(plain, ur5e)
    solve_step = ctrl._solve_step

    def each_attempt_drops_recovery(dt, damping):
        ctrl.recovery_drops += 1  # as if it had fallen back
        if damping == ctrl.params.leaving_damping:
            ctrl._cond_now = 0.0  # cond now read as 0: the attempt counts as going deeper
        return solve_step(dt, damping)

    monkeypatch.setattr(ctrl, "_solve_step", each_attempt_drops_recovery)
    before = ctrl.recovery_drops
    r = ctrl.step(leave, DT)
    assert r.status is Status.LEAVING_SINGULARITY  # the leave from rest, attempted low
    assert ctrl.builder.damping == PLAIN_DAMPING  # and discarded for the plain step
    assert ctrl.recovery_drops == before + 1  # the plain step's, not the discarded one's


def test_leaving_damping_comes_from_the_registry_and_is_validated(ur5e, panda):
    assert QPController(ur5e).params.leaving_damping == ur5e.spec.leaving_damping
    assert QPController(panda).params.leaving_damping is None  # the plain rule
    with pytest.raises(InvalidParameterError):
        QPController(ur5e, leaving_damping=-1.0)


def _iiwa_ratcheting_in(iiwa14, hold: bool):
    """The iiwa 14 in random session seed 4 at 81.6 s, under the rule before it held
    deepening leaves: no key held, and the posture task's pull took it deeper in alternate
    leaving and halted steps (cond 466, 481, 497, 514: it entered cond > 500 at tick 4909).
    """
    rule = dataclasses.replace(iiwa14.spec.singularity, hold_deepening_leaves=False)
    ctrl = QPController(iiwa14, singularity=rule)
    ticks = random_session(60.0, iiwa14, 4).ticks
    for tick in ticks[:4895]:
        ctrl.step(tick.twist if tick.fresh else None, DT)
    ctrl.singularity = dataclasses.replace(rule, hold_deepening_leaves=hold)
    return ctrl, ticks[4895:4955]


@pytest.fixture(scope="module")
def iiwa14():
    from controller import load_robot

    return load_robot("iiwa14")


def test_a_leave_that_goes_deeper_holds_instead(iiwa14):
    assert iiwa14.spec.singularity.hold_deepening_leaves  # as shipped
    lower = iiwa14.spec.singularity.lower
    results = {}
    for hold in (False, True):
        ctrl, ticks = _iiwa_ratcheting_in(iiwa14, hold)
        results[hold] = [ctrl.step(t.twist if t.fresh else None, DT) for t in ticks]
        for r in results[hold]:
            assert r.limit_margin >= -1e-9 and r.vel_ratio <= 1.0 + 1e-9  # limits hold
    before, after = results[False], results[True]
    assert max(r.cond for r in before) > 500.0  # the rule before: it ratchets in
    # With the rule, no step taken as leaving inside the band ends deeper than it began
    # (each result's cond is where its step began: the next one's, where it ended).
    leaving = [
        (r.cond, nxt.cond)
        for r, nxt in itertools.pairwise(after)
        if r.status is Status.LEAVING_SINGULARITY and r.cond > lower
    ]
    assert all(end <= begin * (1 + 1e-9) for begin, end in leaving)
    assert max(r.cond for r in after) < 500.0


def test_only_the_attempt_a_step_takes_counts_its_fallbacks(iiwa14, monkeypatch):
    """A leave that goes deeper is solved again (or held): the attempts thrown away count
    no fallback (here every attempt is made to count one)."""
    ctrl, ticks = _iiwa_ratcheting_in(iiwa14, hold=True)
    solve_step = ctrl._solve_step

    def each_attempt_drops_recovery(dt, damping):
        ctrl.recovery_drops += 1
        return solve_step(dt, damping)

    monkeypatch.setattr(ctrl, "_solve_step", each_attempt_drops_recovery)
    held = 0
    for tick in ticks:
        before = ctrl.recovery_drops
        r = ctrl.step(tick.twist if tick.fresh else None, DT)
        counted = ctrl.recovery_drops - before
        assert counted <= 1  # the step's own attempt at most
        if r.status is Status.HALTED_AT_SINGULARITY:
            assert counted == 0  # a held step took none of its attempts
            held += 1
    assert held >= 1
