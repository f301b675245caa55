"""From a session log's ticks to a dataset episode's frames.

Frame k of an episode is the latest tick at or before k / fps after the episode's
start. Its observation is that tick's measured state (logged after the plant stepped)
and its action is the next tick's command, the one computed from that observation, so
a policy trained on (observation, action) pairs does what the operator did.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from controller import Robot

from ..session_log import LoadedLog
from .errors import ExportError

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


@dataclass(frozen=True)
class EpisodeSlice:
    """One episode of one session: its log, its ticks and its task."""

    log: LoadedLog
    path: str
    index: int
    start: int
    end: int
    outcome: str
    task: str
    detected_success: bool = False
    """The scene's own success test held when the episode ended."""


def check_session(log: LoadedLog, path: str) -> None:
    """Raise ExportError unless the session can become dataset episodes."""
    meta = log.meta
    if meta.get("sim") != "physics":
        raise ExportError(
            f"{path} ran on the {meta.get('sim')} plant: record demonstrations with "
            "--scene pick_cube --sim physics"
        )
    if "state" not in log.arrays:
        raise ExportError(f"{path} has no full MuJoCo state per tick: record it again")
    if "episodes" not in meta or "scene" not in meta:
        raise ExportError(f"{path} has no episodes: record with --scene pick_cube")


def select_episodes(log: LoadedLog, path: str, include_failures: bool) -> list[EpisodeSlice]:
    """The session's successful episodes (and failed or unfinished ones if asked)."""
    keep = {"success", "failure", "unfinished"} if include_failures else {"success"}
    return [
        EpisodeSlice(
            log,
            path,
            e["index"],
            e["start"],
            e["end"],
            e["outcome"],
            log.meta["task"],
            bool(e.get("detected_success", False)),
        )
        for e in log.meta["episodes"]
        if e["outcome"] in keep and e["end"] > e["start"]
    ]


def frame_ticks(start: int, end: int, rate: float, fps: int) -> np.ndarray:
    """Tick index of each frame: the latest at or before k / fps, with a next tick."""
    n = int(np.floor((end - start - 1) * fps / rate + 1e-9))
    ticks = start + np.floor(np.arange(n) * rate / fps + 1e-9).astype(int)
    return ticks[ticks + 1 < end]


def episode_columns(
    episode: EpisodeSlice, ticks: np.ndarray, robot: Robot, data: mujoco.MjData
) -> dict[str, np.ndarray]:
    """The numeric features of an episode's frames (see :mod:`.features`)."""
    a = episode.log.arrays
    gripper = robot.spec.gripper
    fingers = robot.gripper_qpos_idx
    opening = a["q_plant"][ticks][:, fingers].sum(axis=1, keepdims=True)
    closed = a["gripper_closed"][ticks + 1][:, None] > 0.5
    width = len(fingers) * np.where(closed, gripper.closed, gripper.open)
    ee_pose = np.empty((len(ticks), 7))
    quat = np.empty(4)
    for row, tick in enumerate(ticks):
        mujoco.mj_setState(robot.model, data, a["state"][tick], STATE_SPEC)
        mujoco.mj_kinematics(robot.model, data)
        mujoco.mju_mat2Quat(quat, data.site_xmat[robot.tcp_site_id])
        ee_pose[row] = np.r_[data.site_xpos[robot.tcp_site_id], quat]
    return {
        "observation.state": np.hstack([a["q_plant"][ticks][:, robot.qpos_idx], opening]),
        "observation.state.ee_pose": ee_pose,
        "action": np.hstack([a["q"][ticks + 1][:, robot.qpos_idx], width]),
        "action.ee_twist": a["twist_cmd"][ticks + 1],
    }
