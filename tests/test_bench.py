"""The benchmark's target report over repeated runs (the timings: ``python -m teleop.bench``)."""

import numpy as np
import pytest

from teleop import bench


def fake_run(full_safety_us: float) -> dict[str, np.ndarray]:
    """Step times (3 rounds x 100 steps) [us], constant per variant."""
    medians = {
        "DLS (closed form)": 30.0,
        bench.BARE: 20.0,
        bench.DRAKE: 70.0,
        bench.MINK: 90.0,
        "QP daqp": 65.0,
        "QP daqp, full safety": full_safety_us,
        "QP osqp, full safety": 120.0,
    }
    return {label: np.full((3, 100), us) for label, us in medians.items()}


def test_the_spread_counts_the_runs_that_met_each_target(capsys):
    bench.print_target_spread([fake_run(100.0), fake_run(120.0)], ab_full_safety=100.0)
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if "QP full safety daqp <= 1.6 x Drake" in x)
    assert line.split()[:5] == ["met", "in", "1", "of", "2"]
    assert "1.43-1.71" in line  # 100/70 and 120/70
    line = next(x for x in out.splitlines() if "QP core daqp <= 1.0 x Drake" in x)
    assert line.split()[:5] == ["met", "in", "2", "of", "2"] and "0.93-0.93" in line
    assert "daqp, full safety 1.43-1.71" in out  # the work medians, x Drake's


@pytest.mark.parametrize("flags", [["--repeat", "0"], ["--quick", "--repeat", "2"]])
def test_bad_repeat_is_a_one_line_error(flags, capsys):
    with pytest.raises(SystemExit) as exit_:
        bench.main(flags)
    assert exit_.value.code == 2
    assert "--repeat takes a count >= 1" in capsys.readouterr().err.splitlines()[-1]


def test_ctrl_c_in_a_repeat_prints_the_spread_of_the_runs_that_finished(monkeypatch, capsys):
    runs = iter([fake_run(100.0), fake_run(120.0), fake_run(110.0)])

    def timed(robot, twists, include_reference, cold=None, work=None):
        run = next(runs, None)
        if run is None:  # the fourth run: Ctrl-C
            raise KeyboardInterrupt
        return run

    monkeypatch.setattr(bench, "bench_controllers", timed)
    monkeypatch.setattr(bench, "bench_teleop_tick", lambda robot, twists: np.full(100, 130.0))
    monkeypatch.setattr(bench, "bench_ab_throughput", lambda robot: {"QP daqp, full safety": 80.0})
    monkeypatch.setattr(bench, "bench_ab_runner", lambda robot: {1: 10.0, 2: 6.0})
    monkeypatch.setattr(bench, "collision_floor", lambda *args: None)
    monkeypatch.setattr(bench, "print_floor", lambda *args: None)
    assert bench.main(["--repeat", "5"]) == 130
    out = capsys.readouterr().out
    assert "Interrupted: the spread of the 3 runs that finished." in out
    line = next(
        x for x in out.splitlines() if "QP full safety daqp <= 1.6 x Drake" in x and "of" in x
    )
    assert line.split()[:5] == ["met", "in", "2", "of", "3"]
    assert "iiwa 14" not in out  # nothing after the interrupted repeat


def test_the_runner_line_gives_scenario_seconds_per_wall_second(panda, capsys):
    bench.print_ab_runner(panda, {1: 11.5, 2: 5.75})
    line = capsys.readouterr().out.strip()
    assert "230 simulated s" in line  # the Panda's seven scenarios, both controllers each
    assert "1 job: 11.5 s (20 scenario s per wall s)" in line
    assert "2 jobs: 5.8 s (40 scenario s per wall s)" in line and "2.00 x faster" in line


def test_variants_taking_turns_step_exactly_as_they_would_alone(panda):
    twists = bench.stream(panda)[:300]
    alone = {name: bench.QPController(panda, **kw) for name, kw in _KINDS.items()}
    for ctrl in alone.values():
        bench.time_controller(ctrl, twists)
    turns = {name: bench.QPController(panda, **kw) for name, kw in _KINDS.items()}
    times = bench.time_controllers(turns, twists, chunks=7)
    for name in _KINDS:
        np.testing.assert_array_equal(turns[name].q, alone[name].q)  # every step, once, in order
        assert times[name].shape == (300,) and (times[name] > 0).all()
    assert not np.array_equal(turns["core"].q, turns["full"].q)  # two different controllers


_KINDS = {"core": bench.CORE_PROBLEM, "full": {}}


def test_the_first_step_of_each_turn_is_kept_out_of_the_timings(panda, monkeypatch):
    def numbered(variants, twists, chunks):  # each sample its step's index
        return {label: np.arange(len(twists), dtype=float) for label in variants}

    monkeypatch.setattr(bench, "time_controllers", numbered)
    cold = {}
    times = bench.bench_controllers(panda, [np.zeros(6)] * 60, include_reference=False, cold=cold)
    starts = [0, 10, 20, 30, 40, 50]  # CHUNKS = 6 turns of 10 steps
    assert bench.CHUNKS == 6
    for label, t in times.items():
        assert t.shape == (bench.ROUNDS, 54) and not set(starts) & set(t[0].tolist())
        np.testing.assert_array_equal(cold[label], np.tile(starts, (bench.ROUNDS, 1)))


def test_the_repeated_reference_takes_one_identical_step_and_times_it_alone(panda):
    twists = bench.stream(panda)[:40]
    ref = bench.RepeatedStep(bench.QPController(panda), twists, bench.DT, at=30)
    ref.reset(panda.q_home)
    after = []
    for _ in range(3):
        ref.step(None, bench.DT)
        after.append(ref.ctrl.q.copy())
        assert 0.0 < ref.step_time < 1.0
    np.testing.assert_array_equal(after[0], after[1])
    np.testing.assert_array_equal(after[1], after[2])
    # the state it repeats from is the stream's 30th
    alone = bench.QPController(panda)
    alone.reset(panda.q_home)
    for twist in twists[:30]:
        alone.step(twist, bench.DT)
    np.testing.assert_array_equal(ref.q_at, alone.q)
    assert np.abs(after[0] - ref.q_at).max() > 1e-4  # a step from rest there moves the arm


def test_a_variant_that_times_itself_reports_its_own_time(panda):
    class Timed:
        times_itself, robot, step_time = True, panda, 0.0

        def reset(self, q):
            self.step_time = 0.0

        def step(self, twist, dt):
            self.step_time += 1e-6

    times = bench.time_controllers({"timed": Timed()}, [np.zeros(6)] * (bench.WARMUP + 5), 2)
    np.testing.assert_allclose(times["timed"][:3], [1.0, 2.0, 3.0])


def test_the_spinning_clock_counts_the_gaps_it_was_preempted_for():
    # readings 1 us apart, with a 20 us and a 100 us gap: over 10 us twice, over 60 us once
    steps = [1e-6] * 500 + [20e-6] + [1e-6] * 300 + [100e-6] + [1e-6] * 400
    times = iter(np.cumsum([0.0, *steps]).tolist())
    gaps = bench.clock_gaps(seconds=1e-3, clock=lambda: next(times))
    assert gaps.seconds == pytest.approx(1e-3, abs=2e-6)
    assert gaps.over_10us * gaps.seconds == pytest.approx(2.0)
    assert gaps.over_60us * gaps.seconds == pytest.approx(1.0)
    assert gaps.lost_ms_per_s * gaps.seconds == pytest.approx(0.12)  # 120 us lost
