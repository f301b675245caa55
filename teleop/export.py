"""``python -m teleop.export SESSION... --out datasets/NAME``: sessions to a LeRobot v3.0 dataset.

Each session must come from ``--scene pick_cube --sim physics`` (episodes and the full
MuJoCo state every tick). Successful episodes are kept (``--include-failures`` keeps
failed and unfinished ones too; discarded ones never), resampled to ``--fps``, and the
cameras rendered offscreen from the logged states on every core. The dataset is
written into a temporary folder beside ``--out`` and moved there only when complete:
an error leaves nothing behind.
"""

from __future__ import annotations

import argparse
import functools
import multiprocessing
import os
import pathlib
import shutil
import sys
import tempfile

import mujoco
import numpy as np
from tqdm import tqdm

from controller import TeleopIKError
from controller.exceptions import SessionLogError

from .cli_args import frame_side, positive_int
from .dataset.errors import ExportError
from .dataset.features import dataset_features
from .dataset.frames import (
    STATE_SPEC,
    EpisodeSlice,
    check_session,
    episode_columns,
    frame_ticks,
    select_episodes,
)
from .dataset.render import init_worker, render_states
from .dataset.writer import DatasetWriter
from .scenes import SCENES, scene_robot
from .session_log import load_log

RENDER_CHUNK = 120
"""Frames per rendering job (jobs of one episode spread over the workers)."""


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    p = argparse.ArgumentParser(prog="python -m teleop.export", description=__doc__)
    p.add_argument("sessions", nargs="+", help="session logs (.npz) recorded with --scene")
    p.add_argument("--out", required=True, help="the new dataset's folder (must not exist)")
    p.add_argument("--fps", type=positive_int, default=30, help="frames per second (30)")
    p.add_argument(
        "--cameras", default=None, help="comma-separated cameras (default: the scene's all)"
    )
    p.add_argument("--size", type=frame_side, default=256, help="image side [px], even (256)")
    p.add_argument(
        "--include-failures",
        action="store_true",
        help="keep failed and unfinished episodes too (discarded ones never)",
    )
    p.add_argument("--shadows", action="store_true", help="render shadows (slow without a GPU)")
    p.add_argument(
        "--jobs", type=positive_int, default=os.cpu_count() or 1, help="render processes"
    )
    return p


def load_sessions(paths: list[str]) -> list:
    """Load and check every session; they must share the robot and the scene."""
    seen: dict[pathlib.Path, str] = {}
    for path in paths:
        resolved = pathlib.Path(path).resolve()
        if resolved in seen:
            raise ExportError(f"{path} is given twice (as {seen[resolved]}): its episodes once")
        seen[resolved] = path
    logs = []
    for path in paths:
        log = load_log(path)
        check_session(log, path)
        logs.append(log)
    kinds = {(log.meta["robot"], log.meta["scene"]) for log in logs}
    if len(kinds) > 1:
        raise ExportError(f"the sessions mix robots or scenes {sorted(kinds)}: export them apart")
    return logs


def render_jobs(episodes, ticks_per_episode):
    """Chunks of at most RENDER_CHUNK logged states, episode after episode."""
    for episode, ticks in zip(episodes, ticks_per_episode, strict=True):
        states = episode.log.arrays["state"][ticks]
        for lo in range(0, len(ticks), RENDER_CHUNK):
            yield states[lo : lo + RENDER_CHUNK]


def export(args: argparse.Namespace) -> pathlib.Path:
    """Write the dataset; return its folder."""
    out = pathlib.Path(args.out)
    if out.exists():
        raise ExportError(f"{out} exists: choose a new --out (nothing was written)")
    logs = load_sessions(args.sessions)
    robot_name, scene_name = logs[0].meta["robot"], logs[0].meta["scene"]
    scene = SCENES[scene_name].for_robot(robot_name)
    cameras = list(scene.cameras) if args.cameras is None else args.cameras.split(",")
    unknown = [c for c in cameras if c not in scene.cameras]
    if unknown or not cameras:
        raise ExportError(f"unknown camera {unknown}; {scene_name} has {', '.join(scene.cameras)}")
    slowest = min(float(log.meta["rate"]) for log in logs)
    if args.fps > slowest:
        raise ExportError(
            f"--fps {args.fps} is above the sessions' control rate ({slowest:g} Hz): frames "
            f"would repeat ticks; give at most {int(slowest)}"
        )
    episodes: list[EpisodeSlice] = []
    for log, path in zip(logs, args.sessions, strict=True):
        episodes += select_episodes(log, path, args.include_failures)
    ticks = [frame_ticks(e.start, e.end, float(e.log.meta["rate"]), args.fps) for e in episodes]
    kept = [(e, t) for e, t in zip(episodes, ticks, strict=True) if len(t) >= 2]
    if not kept:
        raise ExportError(
            "no episode to export: none succeeded (or all are too short); "
            "--include-failures keeps failed ones"
        )
    episodes, ticks = [e for e, _ in kept], [t for _, t in kept]
    for e in episodes:
        if e.outcome == "success" and not e.detected_success:
            print(
                f"export: note: {e.path} episode {e.index} was ended as a success but the "
                "scene's success test did not hold then; kept (the operator's call)",
                file=sys.stderr,
            )
    robot = scene_robot(robot_name, scene_name)
    largest = min(robot.model.vis.global_.offwidth, robot.model.vis.global_.offheight)
    if args.size > largest:
        raise ExportError(
            f"--size {args.size}: the {scene_name} model renders at most {largest} px "
            "(its offscreen framebuffer)"
        )
    state_width = mujoco.mj_stateSize(robot.model, STATE_SPEC)
    for e in episodes:
        if e.log.arrays["state"].shape[1] != state_width:
            raise ExportError(
                f"{e.path}: its states do not fit the {robot_name} {scene_name} model"
            )
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        tmp = pathlib.Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.partial-"))
    except OSError as exc:
        raise ExportError(f"cannot write into {out.parent}: {exc.strerror or exc}") from None
    try:
        _write(tmp, args, robot, episodes, ticks, cameras, robot_name, scene_name)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _write(tmp, args, robot, episodes, ticks, cameras, robot_name, scene_name) -> None:
    writer = DatasetWriter(
        tmp,
        args.fps,
        dataset_features(robot, cameras, args.size),
        robot_type=robot_name,
        cameras=cameras,
        size=args.size,
    )
    data = mujoco.MjData(robot.model)
    ctx = multiprocessing.get_context("spawn")
    try:
        with (
            ctx.Pool(
                args.jobs, init_worker, (robot_name, scene_name, args.size, args.shadows)
            ) as pool,
            tqdm(
                total=sum(map(len, ticks)), unit="frame", desc="rendering", file=sys.stderr
            ) as bar,
        ):
            # imap returns the chunks in order: an episode is complete once it has its frames.
            chunks = pool.imap(functools.partial(render_states, cameras=cameras),
                               render_jobs(episodes, ticks))  # fmt: skip
            for episode, episode_ticks in zip(episodes, ticks, strict=True):
                parts = []
                while sum(len(p[cameras[0]]) for p in parts) < len(episode_ticks):
                    parts.append(next(chunks))
                    bar.update(len(parts[-1][cameras[0]]))
                writer.add_episode(
                    episode_columns(episode, episode_ticks, robot, data),
                    {c: np.concatenate([p[c] for p in parts]) for c in cameras},
                    episode.task,
                )
        writer.finish()
    finally:
        writer.close()


def main(argv: list[str] | None = None) -> int:
    """Entry point: 0 on success, 2 with one line on stderr for bad input."""
    args = build_parser().parse_args(argv)
    try:
        out = export(args)
    except (ExportError, SessionLogError, TeleopIKError) as exc:
        print(f"export: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("export: interrupted; nothing was written", file=sys.stderr)
        return 130
    print(f"Wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
