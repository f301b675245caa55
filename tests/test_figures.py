"""The figure regenerator's command line (the figures themselves: ``python -m teleop.figures``)."""

import os
import subprocess
import sys
from pathlib import Path

from teleop import figures
from teleop.figures import Step, figure_steps, run_steps

ROOT = Path(__file__).resolve().parents[1]


def test_unknown_option_is_a_one_line_error_before_any_figure_is_touched(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "teleop.figures", "--only", "ab"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,  # a run would write tmp_path/figures
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].endswith("unrecognized arguments: --only ab")
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "figures").exists()


def _recording(log, name, code):
    def run():
        log.append(name)
        return code

    return run


def _steps(log, **codes):
    """Steps named by the keywords, each logging its name and returning its code."""
    return [Step(name, _recording(log, name, code)) for name, code in codes.items()]


def test_an_interrupted_step_stops_the_rest_with_its_code(capsys):
    log = []
    assert run_steps(_steps(log, a=0, b=130, c=0)) == 130
    assert log == ["a", "b"]
    assert "interrupted while writing b" in capsys.readouterr().err


def test_a_failed_step_is_named_and_the_independent_ones_still_run(capsys):
    log = []
    assert run_steps(_steps(log, a=2, b=0, c=1)) == 1
    assert log == ["a", "b", "c"]
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["teleop.figures: error: 2 of 3 steps failed (see above): a; c"]


def test_the_dataset_figure_stops_where_its_recording_fails(tmp_path, monkeypatch):
    # The export and preview need the recording: they must not run on a missing log (the
    # copy of info.json was a FileNotFoundError traceback after them).
    calls = []
    monkeypatch.setattr(figures.app, "main", lambda argv: calls.append("record") or 1)
    monkeypatch.setattr(figures.export, "main", lambda argv: calls.append("export") or 0)
    monkeypatch.setattr(figures.preview, "main", lambda argv: calls.append("preview") or 0)
    assert figures.dataset_figure(str(tmp_path / "out"), str(tmp_path)) == 1
    assert calls == ["record"]
    assert not (tmp_path / "out").exists()


def test_every_committed_figure_has_a_step(tmp_path):
    writes = [step.writes for step in figure_steps("figures", str(tmp_path))]
    assert writes[:3] == ["figures/ab_*", "figures/ur5e/ab_*", "figures/so_arm100/ab_*"]
    tracked = subprocess.run(
        ["git", "ls-files", "figures/*.png"], capture_output=True, text=True, cwd=ROOT, check=True
    ).stdout.split()  # what is committed (a working copy may hold a session's own figure)
    committed = {Path(p).name for p in tracked if not Path(p).name.startswith("ab_")}
    assert "web_page.png" in committed
    assert committed <= {w.removeprefix("figures/") for w in writes}
