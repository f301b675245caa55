"""Keep the viewer's look as the session set it.

The MuJoCo viewer binds W, A, S, D, Q, E (our motion keys) to wireframe, shadows,
auto-connect, static bodies, camera frames and constraints. Each tick the session
restores the visualisation options and scene flags it captured at start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ViewerFlags:
    """A snapshot of a passive viewer's ``opt`` flags and ``user_scn`` render flags."""

    vis_flags: np.ndarray
    rnd_flags: np.ndarray
    frame: int
    label: int
    restores: int = 0

    @classmethod
    def capture(cls, viewer) -> ViewerFlags:
        """Snapshot the viewer's current look."""
        return cls(
            viewer.opt.flags.copy(),
            viewer.user_scn.flags.copy(),
            int(viewer.opt.frame),
            int(viewer.opt.label),
        )

    def as_list(self) -> list[int]:
        """Flat list, for logs."""
        return [*self.vis_flags.tolist(), *self.rnd_flags.tolist(), self.frame, self.label]

    def restore(self, viewer) -> bool:
        """Undo any change (call under ``viewer.lock()``); return True if one was undone."""
        now = ViewerFlags.capture(viewer)
        if now.as_list() == self.as_list():
            return False
        viewer.opt.flags[:] = self.vis_flags
        viewer.user_scn.flags[:] = self.rnd_flags
        viewer.opt.frame = self.frame
        viewer.opt.label = self.label
        self.restores += 1
        return True
