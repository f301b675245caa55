"""The many-seed singularity sweep: its counts against the A/B runner's trace, and its CLI."""

import csv

import numpy as np
import pytest

from controller import QPController, Status, load_robot
from teleop import singularity_sweep as sweep_module
from teleop.ab import run_one
from teleop.scenarios import build_scenarios, random_session
from teleop.singularity_sweep import REST_SPEED, SPIKE, main, run_seed

RATE = 60.0


@pytest.fixture(scope="module")
def ur5e():
    return load_robot("ur5e")


def test_seed_zero_is_the_ab_tables_random_scenario(ur5e):
    ab = build_scenarios(RATE, ur5e)["random"]().ticks
    ours = random_session(RATE, ur5e, 0).ticks
    assert len(ours) == len(ab) == 180 * 60
    assert all(np.array_equal(a.twist, b.twist) for a, b in zip(ab, ours, strict=True))
    other = random_session(RATE, ur5e, 1).ticks
    assert any(not np.array_equal(a.twist, b.twist) for a, b in zip(other, ab, strict=True))


def _matches_the_ab_runners_trace(robot, seed, seconds, make_controller):
    """run_seed's counts, each checked against the A/B runner's trace of the same run."""
    got = run_seed(robot, seed, seconds, make_controller=make_controller)
    scenario = random_session(RATE, robot, seed, seconds)
    trace = run_one(robot, make_controller(robot), scenario, RATE, "kinematic")
    above = trace["cond"] > SPIKE
    resting = np.abs(trace["qdot"]).max(axis=1) < REST_SPEED
    assert got.above_s == pytest.approx(above.sum() / RATE)
    assert got.entries == int(above[0]) + int(np.sum(above[1:] & ~above[:-1]))
    assert got.at_rest_s == pytest.approx((above & resting).sum() / RATE)
    assert got.max_cond == pytest.approx(trace["cond"].max())
    halted = trace["status"] == Status.HALTED_AT_SINGULARITY.value
    assert got.halted_s == pytest.approx(halted.sum() / RATE)
    assert got.halts == int(halted[0]) + int(np.sum(halted[1:] & ~halted[:-1]))
    home = make_controller(robot)
    home.reset(robot.q_home)
    tcp = np.vstack([home.tcp_pose_arrays()[0], trace["tcp_pos"]])
    commanded = np.linalg.norm(trace["twist_cmd"][:, :3], axis=1).sum() / RATE
    path = np.linalg.norm(np.diff(tcp, axis=0), axis=1).sum()
    assert got.path_ratio == pytest.approx(path / commanded)
    assert got.max_vel_ratio == pytest.approx(trace["vel_ratio"].max())
    assert got.min_limit_margin == pytest.approx(trace["limit_margin"].min())
    assert got.max_vel_ratio <= 1.0 + 1e-9 and got.min_limit_margin >= -1e-9
    return got


def test_entries_match_the_trace_with_the_slowdown_off(ur5e):
    # UR5e seed 7, slowdown off: six entries in its first 20 s (measured).
    got = _matches_the_ab_runners_trace(
        ur5e, 7, 20.0, lambda robot: QPController(robot, singularity=None)
    )
    assert got.entries >= 2 and got.max_cond > 1e4  # the case this test needs


def test_rest_and_halts_match_the_trace_as_shipped():
    # Panda seed 0, as shipped: 100.8 s in it brakes from a halt across cond 500 and rests
    # there 2.35 s (measured).
    got = _matches_the_ab_runners_trace(load_robot("panda"), 0, 105.0, QPController)
    assert got.at_rest_s > 0.0 and got.halted_s > 0.0  # the case this test needs


def test_cli_writes_one_row_per_seed_in_workers(tmp_path, capsys):
    out = tmp_path / "sweep.csv"
    code = main(["--robot", "panda", "--seeds", "2", "--first-seed", "3", "--seconds", "2"])
    assert code == 0
    code = main(
        ["--robot", "panda", "--seeds", "2", "--first-seed", "3", "--seconds", "2", "--jobs", "2"]
        + ["--out", str(out)]
    )
    assert code == 0
    rows = list(csv.DictReader(out.open()))
    assert [int(r["seed"]) for r in rows] == [3, 4]
    printed = capsys.readouterr().out
    assert "panda: 2 random sessions of 2 s (seeds 3-4)" in printed


def test_an_interrupted_sweep_keeps_the_seeds_that_finished(tmp_path, monkeypatch, capsys):
    out = tmp_path / "sweep.csv"
    real = sweep_module.run_seed

    def interrupted_at_the_second(robot, seed, seconds, rate=RATE):
        if seed == 1:
            raise KeyboardInterrupt
        return real(robot, seed, seconds, rate)

    monkeypatch.setattr(sweep_module, "run_seed", interrupted_at_the_second)
    code = main(["--seeds", "3", "--seconds", "1", "--jobs", "1", "--out", str(out)])
    assert code == 130
    assert [int(r["seed"]) for r in csv.DictReader(out.open())] == [0]
    assert "1 of 3 seeds finished" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv",
    [["--seeds", "0"], ["--first-seed", "-1"], ["--robot", "nope"], ["--seconds", "x"]],
)
def test_bad_values_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "Traceback" not in capsys.readouterr().err


def test_unwritable_output_is_one_line_before_any_session(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["--seeds", "1", "--out", str(blocker / "sweep.csv")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: cannot write the sweep table") and "\n" not in err
