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
  frames of both cameras decoded from its videos, and its ``meta/info.json``; the same
  on the SO-ARM100 (the LeRobot arm) in ``figures/so_arm100/``;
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
from collections.abc import Callable
from dataclasses import dataclass

from . import ab, app, export
from .dataset import preview

INTERRUPTED = (130, 143)
"""Exit codes of a step stopped by Ctrl-C or SIGTERM: nothing after it runs."""


@dataclass(frozen=True)
class Step:
    """One command of the regeneration: what it writes, and the call (its exit code)."""

    writes: str
    run: Callable[[], int]


def run_steps(steps: list[Step]) -> int:
    """Run every step; an interrupted one stops the rest. Exit 0, 1 (a step failed,
    named on stderr) or the interrupt's code.
    """
    failed = []
    for step in steps:
        code = step.run()
        if code in INTERRUPTED:
            print(
                f"teleop.figures: interrupted while writing {step.writes}; the steps before it "
                "were written, the rest not",
                file=sys.stderr,
            )
            return code
        if code:
            failed.append(step.writes)
    if failed:
        print(
            f"teleop.figures: error: {len(failed)} of {len(steps)} steps failed (see above): "
            + "; ".join(failed),
            file=sys.stderr,
        )
        return 1
    return 0


def dataset_figure(out: str, tmp: str, robot: str = "panda") -> int:
    """Record three scripted picks on ``robot``, export them, draw the frames, keep
    info.json; stops at the first command that fails (each needs the one before it).
    """
    demo = ["--robot", robot, "--scene", "pick_cube", "--sim", "physics", "--script", "pick"]
    demo += ["--episodes", "3"]
    log, dataset = f"{tmp}/{robot}_pick", f"{tmp}/{robot}_pick_demo"
    print(f"\n$ python -m teleop {' '.join(demo)}")
    code = app.main([*demo, "--log", log, "--plot", f"{log}.png"])
    if code:
        return code
    print(f"\n$ python -m teleop.export ... --out {robot}_pick_demo")
    code = export.main([f"{log}.npz", "--out", dataset])
    if code:
        return code
    code = preview.main([dataset, "--out", f"{out}/dataset_frames.png"])
    if code:
        return code
    shutil.copy(f"{dataset}/meta/info.json", f"{out}/dataset_info.json")
    return 0


def web_screenshot(path: str) -> int:
    """``python -m teleop.web.screenshot`` in its own process (0 with a note if it cannot run)."""
    if not (shutil.which("chromium") and importlib.util.find_spec("playwright")):
        print(f"\nskipped {path}: needs chromium and playwright (see README)")
        return 0
    print(f"\n$ python -m teleop.web.screenshot --out {path}")
    return subprocess.call([sys.executable, "-m", "teleop.web.screenshot", "--out", path])


def figure_steps(out: str, tmp: str) -> list[Step]:
    """Every committed figure and table, as the commands that write them."""
    steps = [Step(f"{out}/ab_*", lambda: ab.main(["--scenario", "all", "--out", out]))]
    for robot in ("ur5e", "so_arm100"):
        steps.append(
            Step(
                f"{out}/{robot}/ab_*",
                lambda r=robot: ab.main(["--robot", r, "--scenario", "all", "--out", f"{out}/{r}"]),
            )
        )
    for script, controller, figure in (
        ("day3", "dls", "day3_dls_condition.png"),
        ("day3", "qp", "day3_qp_condition.png"),
        ("switch", "qp", "switch_condition.png"),
    ):
        args = ["--script", script, "--controller", controller, "--plot", f"{out}/{figure}"]
        steps.append(Step(f"{out}/{figure}", lambda a=args: _session(a, tmp)))
    steps.append(Step(f"{out}/dataset_frames.png", lambda: dataset_figure(out, tmp)))
    steps.append(
        Step(
            f"{out}/so_arm100/dataset_frames.png",
            lambda: dataset_figure(f"{out}/so_arm100", tmp, "so_arm100"),
        )
    )
    steps.append(Step(f"{out}/web_page.png", lambda: web_screenshot(f"{out}/web_page.png")))
    return steps


def _session(args: list[str], tmp: str) -> int:
    print(f"\n$ python -m teleop {' '.join(args)}")
    return app.main([*args, "--log", f"{tmp}/session"])


def main(argv: list[str] | None = None) -> int:
    """Regenerate the figures; return non-zero if any step failed."""
    parser = argparse.ArgumentParser(
        prog="python -m teleop.figures",
        description="Regenerate every committed figure and table in figures/ (a few minutes).",
    )
    parser.parse_args(argv)  # no options: anything else is a one-line error
    try:
        with tempfile.TemporaryDirectory() as tmp:
            return run_steps(figure_steps("figures", tmp))
    except KeyboardInterrupt:  # between two steps (each step handles its own)
        print("teleop.figures: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
