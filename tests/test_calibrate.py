"""The calibration's command line (its numbers: ``python -m teleop.calibrate``)."""

import pytest

from teleop import calibrate


def test_ctrl_c_keeps_the_lines_measured_and_exits_130(monkeypatch, capsys):
    real = calibrate.run_one
    calls = {"n": 0}

    def interrupted_second(*args):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(calibrate, "run_one", interrupted_second)
    assert calibrate.main(["--robot", "so_arm100"]) == 130
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert lines[0].startswith("cond([jacp; jacr]) percentiles (so_arm100 TCP)")
    assert lines[1].split()[:4] == ["QP,", "slowdown", "off,", "circle"] and "p100=" in lines[1]
    assert len(lines) == 2  # the stream that was interrupted printed nothing
    assert captured.err.strip() == "teleop.calibrate: interrupted (the lines above were measured)"


def test_unknown_robot_is_a_one_line_error(capsys):
    with pytest.raises(SystemExit) as exit_:
        calibrate.main(["--robot", "nope"])
    assert exit_.value.code == 2
    assert "invalid choice: 'nope'" in capsys.readouterr().err.splitlines()[-1]
