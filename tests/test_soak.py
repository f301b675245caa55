"""A few simulated minutes of the soak (the hour is ``python -m teleop.soak``)."""

import gc

import pytest

from controller import QPController
from teleop import soak as soak_module
from teleop.soak import soak


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_random_teleop_with_faults_keeps_every_limit(panda, solver):
    c = soak(panda, solver, minutes=3.0, seed=1)
    assert c.steps == 3 * 60 * 60
    assert c.exceptions == 0 and c.nan_steps == 0
    assert c.position_violations == 0, c.worst_position_violation_rad
    assert c.velocity_violations == 0, c.worst_velocity_ratio
    assert c.acceleration_violations == 0, c.worst_acceleration_ratio
    assert c.contacts == 0
    assert c.invalid_commands_held > 0 and c.timeouts > 0  # the faults were exercised
    assert c.rss_end_mib - c.rss_minute1_mib < 5.0


@pytest.mark.parametrize("name", ["ur5e", "so_arm100"])
def test_new_arms_soak_without_violations(name, request):
    robot = request.getfixturevalue(name)
    c = soak(robot, "daqp", minutes=2.0, seed=2)
    assert c.exceptions == 0 and c.nan_steps == 0
    assert c.position_violations == 0, c.worst_position_violation_rad
    assert c.velocity_violations == 0, c.worst_velocity_ratio
    assert c.acceleration_violations == 0, c.worst_acceleration_ratio
    assert c.contacts == 0
    assert c.invalid_commands_held > 0 and c.timeouts > 0


def test_a_step_that_never_ends_stops_the_soak_and_is_named(panda, monkeypatch):
    """A hang (a loop that never ends: a hold's slack search once did) fails the soak at
    that step instead of stalling it, even inside the controller's own exception guards."""
    real_step = QPController.step

    def step(self, twist, dt):
        if self._calls == 150:
            try:
                while True:  # what a never-ending search looks like from outside
                    pass
            except Exception:  # the controller's guards: a hang is not a failed solve
                pass
        self._calls += 1
        return real_step(self, twist, dt)

    monkeypatch.setattr(QPController, "_calls", 0, raising=False)
    monkeypatch.setattr(QPController, "step", step)
    monkeypatch.setattr(soak_module, "STEP_DEADLINE", 0.2)
    c = soak(panda, "daqp", minutes=1.0, seed=0)
    assert c.hung_step is not None and c.steps < 200
    assert 0 < c.slowest_step_ms < 200


@pytest.mark.parametrize(
    "flags, says",
    [
        (["--solvers", "daqp,qpoases9"], "'qpoases9' not installed"),
        (["--seed", "-1"], "--seed must be >= 0"),
        (["--minutes", "nan"], "--minutes must be > 0"),
    ],
)
def test_bad_values_are_one_line_errors_before_any_step(flags, says, capsys):
    with pytest.raises(SystemExit) as exit_:
        soak_module.main(["--minutes", "0.01", *flags])
    assert exit_.value.code == 2
    assert says in capsys.readouterr().err.strip().splitlines()[-1]


def test_ctrl_c_prints_the_counts_so_far_and_no_verdict(panda, monkeypatch, capsys):
    calls = {"n": 0}
    real = QPController.step

    def interrupted_at_500(self, *args):
        calls["n"] += 1
        if calls["n"] == 500:
            raise KeyboardInterrupt
        return real(self, *args)

    monkeypatch.setattr(QPController, "step", interrupted_at_500)
    assert soak_module.main(["--minutes", "1", "--solvers", "daqp,osqp"]) == 130
    out = capsys.readouterr().out
    assert "interrupted at step" in out and "INTERRUPTED" in out and "PASS" not in out
    assert "Soak panda daqp" in out and "Soak panda osqp" not in out  # stops there
    steps = int(out.split("Soak panda daqp: ")[1].split(" steps")[0])
    assert 400 < steps < 500  # the steps before the interrupt (some are homing moves)
    assert f"{steps} steps ({steps / 3600:.1f} of 1 simulated min," in out  # not the full minute


def test_the_setup_is_the_collectors_again_however_the_soak_ends(panda, monkeypatch):
    def broken_count(*args):
        raise RuntimeError("a bug in the counting")

    monkeypatch.setattr(soak_module, "_count_step", broken_count)
    with pytest.raises(RuntimeError, match="counting"):
        soak(panda, "daqp", minutes=0.01)
    assert gc.get_freeze_count() == 0
    monkeypatch.undo()
    frozen = []
    monkeypatch.setattr(soak_module, "_count_step", lambda *a: frozen.append(gc.get_freeze_count()))
    soak(panda, "daqp", minutes=0.01)
    assert frozen and min(frozen) > 0 and gc.get_freeze_count() == 0  # frozen in the loop only
