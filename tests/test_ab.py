import csv
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from teleop import ab
from teleop.ab import build_parser, make_pair, run_ab, run_one, select_scenarios
from teleop.ab import main as ab_main
from teleop.ab_metrics import summarize

TIMING = {"step_median_us", "step_p99_us"}


@pytest.fixture(scope="module")
def stretch_runs(panda):
    args = build_parser().parse_args([])
    (scenario,) = select_scenarios("stretch", 60.0)
    return {
        k: run_one(panda, c, scenario, 60.0, "kinematic") for k, c in make_pair(panda, args).items()
    }


def test_runner_writes_figures_and_tables(panda, tmp_path):
    args = build_parser().parse_args(["--no-progress"])
    rows = run_ab(panda, select_scenarios("circle", 60.0), args, tmp_path)
    assert (tmp_path / "ab_circle.png").stat().st_size > 20_000
    assert (tmp_path / "ab_overview.png").stat().st_size > 20_000
    md = (tmp_path / "ab_summary.md").read_text()
    assert "| circle | qp |" in md and "| circle | dls |" in md
    with (tmp_path / "ab_summary.csv").open() as f:
        table = list(csv.DictReader(f))
    assert [r["controller"] for r in table] == ["qp", "dls"]
    assert float(table[0]["max_cond"]) == pytest.approx(rows[0].max_cond)


def test_rows_agree_with_direct_computation(stretch_runs):
    dls = stretch_runs["dls"]
    row = summarize("stretch", "dls", dls, 1 / 60)
    assert row.max_cond == pytest.approx(max(dls["cond"]))
    assert row.seconds_above_500 == pytest.approx(sum(c > 500 for c in dls["cond"]) / 60)
    assert row.max_vel_ratio == pytest.approx(max(dls["vel_ratio"]))
    assert row.rms_pos_error_mm == pytest.approx(1e3 * np.sqrt(np.mean(dls["pos_error"] ** 2)))
    steps = sum(m < -1e-6 for m in dls["limit_margin"])
    assert row.steps_violating == steps
    path = sum(
        np.linalg.norm(b - a) for a, b in zip(dls["tcp_pos"][:-1], dls["tcp_pos"][1:], strict=True)
    )
    assert row.path_achieved_m == pytest.approx(path)
    assert row.path_commanded_m == pytest.approx(0.15 * 8.0, rel=1e-6)  # W 5.5 s + S 2.5 s


def test_identical_inputs_give_identical_numbers(panda, stretch_runs):
    args = build_parser().parse_args([])
    (scenario,) = select_scenarios("stretch", 60.0)
    again = run_one(panda, make_pair(panda, args)["qp"], scenario, 60.0, "kinematic")
    a = summarize("stretch", "qp", stretch_runs["qp"], 1 / 60).as_dict()
    b = summarize("stretch", "qp", again, 1 / 60).as_dict()
    assert {k: v for k, v in a.items() if k not in TIMING} == {
        k: v for k, v in b.items() if k not in TIMING
    }
    np.testing.assert_array_equal(stretch_runs["qp"]["q"], again["q"])


def test_both_controllers_received_the_same_twist_every_tick(stretch_runs):
    qp, dls = stretch_runs["qp"], stretch_runs["dls"]
    assert len(qp["t"]) == len(dls["t"]) == 12 * 60
    np.testing.assert_array_equal(qp["twist_cmd"], dls["twist_cmd"])


def test_day3_expectation_dls_spikes_qp_keeps_limits(stretch_runs):
    dls = summarize("stretch", "dls", stretch_runs["dls"], 1 / 60)
    qp = summarize("stretch", "qp", stretch_runs["qp"], 1 / 60)
    assert dls.seconds_above_500 > 1.0
    assert qp.max_violation_rad == 0.0 and qp.steps_violating == 0
    assert qp.max_vel_ratio <= 1.0 + 1e-9


def test_replaying_a_teleop_log(panda, tmp_path):
    from teleop.app import main as teleop_main

    log = tmp_path / "session"
    assert (
        teleop_main(
            [
                "--script",
                "circle",
                "--duration",
                "2",
                "--log",
                str(log),
                "--plot",
                str(tmp_path / "c.png"),
            ]
        )
        == 0
    )
    assert ab_main(["--log", str(log) + ".npz", "--out", str(tmp_path), "--no-progress"]) == 0
    assert (tmp_path / "ab_session.png").exists()


def test_unknown_scenario_is_an_error(capsys):
    assert ab_main(["--scenario", "circle,moon"]) == 1
    assert "unknown scenario 'moon'" in capsys.readouterr().err


def test_an_unwritable_output_folder_is_a_one_line_error_before_any_run(tmp_path, capsys):
    not_a_folder = tmp_path / "summary.md"
    not_a_folder.write_text("keep me")
    assert ab_main(["--scenario", "circle", "--out", str(not_a_folder / "figures")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("teleop.ab: error: cannot write into the output folder")
    assert f"{not_a_folder} is not a folder" in err and err.count("\n") == 1
    assert ab_main(["--scenario", "circle", "--out", str(not_a_folder)]) == 1
    assert "is a file: give a folder" in capsys.readouterr().err
    assert not_a_folder.read_text() == "keep me"


def test_an_interrupt_keeps_the_scenarios_that_finished(tmp_path, capsys, monkeypatch):
    calls = {"n": 0}
    real = ab.run_one

    def interrupted_in_the_second_scenario(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(ab, "run_one", interrupted_in_the_second_scenario)
    argv = ["--scenario", "circle,stretch", "--out", str(tmp_path), "--no-progress", "--jobs", "1"]
    code = ab_main(argv)
    assert code == 130
    assert "the 1 of 2 scenarios that finished are in" in capsys.readouterr().err
    summary = (tmp_path / "ab_summary.md").read_text()
    assert "Interrupted after 1 of 2 scenarios." in summary
    assert "| circle | qp |" in summary and "stretch" not in summary.split("\n", 1)[1]
    assert (tmp_path / "ab_circle.png").exists() and (tmp_path / "ab_overview.png").exists()
    with open(tmp_path / "ab_summary.csv") as f:
        assert [row["scenario"] for row in csv.DictReader(f)] == ["circle", "circle"]


def test_an_interrupt_before_any_scenario_writes_nothing(tmp_path, capsys, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(ab, "run_one", interrupted)
    assert ab_main(["--scenario", "circle", "--out", str(tmp_path), "--no-progress"]) == 130
    assert "nothing written" in capsys.readouterr().err
    assert not (tmp_path / "ab_summary.md").exists()


def test_workers_give_the_numbers_of_one_process(panda, tmp_path):
    args = build_parser().parse_args(["--no-progress", "--jobs", "1"])
    alone = run_ab(panda, select_scenarios("up,circle", 60.0), args, tmp_path / "one")
    # Workers in a process of its own (this one may run other tests' threads: no fork).
    r = subprocess.run(
        [sys.executable, "-m", "teleop.ab", "--scenario", "up,circle", "--jobs", "2",
         "--out", str(tmp_path / "two"), "--no-progress"],
        capture_output=True, text=True, timeout=120, env=_env(),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    with (tmp_path / "two" / "ab_summary.csv").open() as f:
        workers = list(csv.DictReader(f))
    assert [(w["scenario"], w["controller"]) for w in workers] == [
        ("up", "qp"), ("up", "dls"), ("circle", "qp"), ("circle", "dls"),
    ]  # fmt: skip
    for a, w in zip(alone, workers, strict=True):
        for key, value in a.as_dict().items():
            if key not in TIMING and isinstance(value, int | float):
                assert float(w[key]) == pytest.approx(value, rel=1e-12, abs=1e-15), key
    assert (tmp_path / "two" / "ab_up.png").stat().st_size > 20_000


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}


def test_ctrl_c_with_workers_stops_them_and_keeps_what_finished(tmp_path):
    out = tmp_path / "ab"
    # The random scenario (180 s) is dealt first and outlasts the three short ones.
    cmd = [sys.executable, "-m", "teleop.ab", "--scenario", "random,circle,up,stretch",
           "--jobs", "2", "--out", str(out), "--no-progress"]  # fmt: skip
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env()
    )
    try:
        deadline = time.monotonic() + 120
        while not list(out.glob("ab_[csu]*.png")) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not (out / "ab_random.png").exists(), "the machine ran random before the rest"
        time.sleep(0.3)  # the finished scenario's rows reach the parent
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)  # the random run is not waited for
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert not (out / "ab_random.png").exists()
    if (out / "ab_summary.md").exists():  # the finished scenarios' rows had arrived
        summary = (out / "ab_summary.md").read_text()
        assert "Interrupted after" in summary and "| random |" not in summary
    time.sleep(0.5)
    left = subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True).stdout
    assert left == "", "worker processes outlived the run"


@pytest.mark.parametrize("flags", [["--no-progress"], []])
def test_a_run_leaves_no_thread_behind(panda, tmp_path, flags):
    # A progress bar's monitor thread outlived its bar and kept the next run in one process.
    before = threading.active_count()
    args = build_parser().parse_args([*flags, "--jobs", "1"])
    run_ab(panda, select_scenarios("up", 60.0), args, tmp_path)
    assert threading.active_count() == before
