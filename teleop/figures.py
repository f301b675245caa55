"""``python -m teleop.figures``: regenerate every committed figure and table in figures/.

- ``ab_<scenario>.png``, ``ab_overview.png``, ``ab_summary.md`` / ``.csv``: the A/B
  runner on every scenario (``python -m teleop.ab --scenario all --out figures``);
- the same for the UR5e and the SO-ARM100 in ``figures/ur5e/`` and ``figures/so_arm100/``
  (``python -m teleop.ab --robot ur5e --scenario all --out figures/ur5e``);
- ``day3_dls_condition.png`` / ``day3_qp_condition.png``: the Day 3 lab's figure from
  the scripted ``day3`` session, plain DLS (the lab) and the QP;
- ``switch_condition.png``: one session, the stretch under the QP, then switched live
  to DLS (key C) and the stretch again;
- ``dataset_frames.png`` and ``dataset_info.json``: three scripted pick-and-place
  episodes (``--scene pick_cube --script pick``) exported as a LeRobot v3.0 dataset,
  frames of both cameras decoded from its videos, and its ``meta/info.json``;
- ``web_page.png``: the browser page (``python -m teleop.web.screenshot``; needs
  chromium and Playwright, skipped with a message without them).
"""

from __future__ import annotations

import argparse
import importlib.util
import shutil
import subprocess
import sys
import tempfile

from . import ab, app, export
from .dataset import preview


def dataset_figure(out: str, tmp: str) -> int:
    """Record three scripted picks, export them, draw the frames, keep info.json."""
    demo = ["--scene", "pick_cube", "--sim", "physics", "--script", "pick", "--episodes", "3"]
    print(f"\n$ python -m teleop {' '.join(demo)}")
    code = app.main([*demo, "--log", f"{tmp}/pick", "--plot", f"{tmp}/pick.png"])
    print("\n$ python -m teleop.export ... --out pick_demo")
    code |= export.main([f"{tmp}/pick.npz", "--out", f"{tmp}/pick_demo"])
    code |= preview.main([f"{tmp}/pick_demo", "--out", f"{out}/dataset_frames.png"])
    shutil.copy(f"{tmp}/pick_demo/meta/info.json", f"{out}/dataset_info.json")
    return code


def main(argv: list[str] | None = None) -> int:
    """Regenerate the figures; return non-zero if any step failed."""
    parser = argparse.ArgumentParser(
        prog="python -m teleop.figures",
        description="Regenerate every committed figure and table in figures/ (a few minutes).",
    )
    parser.parse_args(argv)  # no options: anything else is a one-line error
    out = "figures"
    code = ab.main(["--scenario", "all", "--out", out])
    for robot in ("ur5e", "so_arm100"):
        code |= ab.main(["--robot", robot, "--scenario", "all", "--out", f"{out}/{robot}"])
    with tempfile.TemporaryDirectory() as tmp:
        for args in (
            ["--script", "day3", "--controller", "dls", "--plot", f"{out}/day3_dls_condition.png"],
            ["--script", "day3", "--controller", "qp", "--plot", f"{out}/day3_qp_condition.png"],
            ["--script", "switch", "--controller", "qp", "--plot", f"{out}/switch_condition.png"],
        ):
            print(f"\n$ python -m teleop {' '.join(args)}")
            code |= app.main([*args, "--log", f"{tmp}/session"])
        code |= dataset_figure(out, tmp)
    if shutil.which("chromium") and importlib.util.find_spec("playwright"):
        print("\n$ python -m teleop.web.screenshot")
        code |= subprocess.call([sys.executable, "-m", "teleop.web.screenshot"])
    else:
        print("\nskipped figures/web_page.png: needs chromium and playwright (see README)")
    return code


if __name__ == "__main__":
    sys.exit(main())
