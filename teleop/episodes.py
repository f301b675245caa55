"""Demonstration episodes in a task scene: seeded resets, outcomes, success on the HUD.

An episode runs from a reset (arm home, gripper open, the scene's objects drawn from
the seeded generator) until the operator ends it: success (Enter), failure
(Backspace) or discard (Delete); the scene then resets for the next one. A session
that stops mid-episode records it as "unfinished". The session logs which episode
each tick belongs to; :attr:`Episodes.records` goes into the log's meta.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from .keymap import Action
from .scenes import Scene

OUTCOMES = {
    Action.EPISODE_SUCCESS: "success",
    Action.EPISODE_FAILURE: "failure",
    Action.EPISODE_DISCARD: "discarded",
}


@dataclass
class EpisodeRecord:
    """One episode: its ticks ``[start, end)``, outcome and the scene's draw."""

    index: int
    start: int
    end: int = -1
    outcome: str = "unfinished"
    detected_success: bool = False
    """The scene's success test held when the episode ended."""
    reset: dict = field(default_factory=dict)


class Episodes:
    """Episode bookkeeping for one session in a scene."""

    def __init__(self, scene: Scene, task: str, seed: int = 0):
        self.scene = scene
        self.task = task
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.records: list[EpisodeRecord] = []
        self.success_now = False

    @property
    def current(self) -> EpisodeRecord:
        """The episode in progress."""
        return self.records[-1]

    def begin(self, tick: int, reset: dict) -> None:
        """Start the next episode at ``tick`` (after the scene was reset with ``reset``)."""
        self.records.append(EpisodeRecord(index=len(self.records), start=tick, reset=reset))
        self.success_now = False

    def end(self, tick: int, action: Action) -> EpisodeRecord:
        """End the current episode at ``tick`` (exclusive) with the action's outcome."""
        record = self.current
        record.end = tick
        record.outcome = OUTCOMES[action]
        record.detected_success = self.success_now
        return record

    def close(self, tick: int) -> None:
        """The session stopped: an episode still running is "unfinished"."""
        if self.records and self.current.end < 0:
            self.current.end = tick
            self.current.detected_success = self.success_now

    def status_text(self) -> str:
        """The HUD row: episode number, counts, and whether the task is done now."""
        done = [r.outcome for r in self.records[:-1]]
        now = "SUCCESS: release and press Enter" if self.success_now else "in progress"
        return (
            f"#{self.current.index} {now} "
            f"({done.count('success')} ok, {done.count('failure')} failed, "
            f"{done.count('discarded')} discarded)"
        )

    def meta(self) -> dict:
        """What goes into the session log's meta."""
        return {
            "scene": self.scene.name,
            "task": self.task,
            "seed": self.seed,
            "cameras": list(self.scene.cameras),
            "episodes": [asdict(r) for r in self.records],
        }
