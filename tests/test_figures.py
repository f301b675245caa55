"""The figure regenerator's command line (the figures themselves: ``python -m teleop.figures``)."""

import os
import subprocess
import sys
from pathlib import Path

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
