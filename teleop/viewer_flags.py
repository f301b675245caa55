"""Keep the viewer's look as the session set it.

The MuJoCo viewer binds W, A, S, D, Q, E (our motion keys) to wireframe, shadows,
auto-connect, static bodies, camera frames and constraints, and other keys to geom
groups, labels and frames. Each tick the session restores every visualisation option
(``viewer.opt``) and scene render flag (``viewer.user_scn.flags``) it captured at start.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

_ARRAY_OPTIONS = (
    "flags",
    "geomgroup",
    "sitegroup",
    "jointgroup",
    "tendongroup",
    "actuatorgroup",
    "flexgroup",
    "skingroup",
)
_SCALAR_OPTIONS = ("frame", "label", "bvh_depth", "flex_layer")


@dataclass
class ViewerFlags:
    """A snapshot of a passive viewer's ``opt`` and ``user_scn`` render flags."""

    options: dict[str, np.ndarray | int]
    rnd_flags: np.ndarray
    restores: int = field(default=0)

    @classmethod
    def capture(cls, viewer) -> ViewerFlags:
        """Snapshot the viewer's current look."""
        opt = viewer.opt
        options: dict[str, np.ndarray | int] = {k: getattr(opt, k).copy() for k in _ARRAY_OPTIONS}
        options.update({k: int(getattr(opt, k)) for k in _SCALAR_OPTIONS})
        return cls(options, viewer.user_scn.flags.copy())

    def as_list(self) -> list[int]:
        """Flat list, for logs."""
        out: list[int] = []
        for key in (*_ARRAY_OPTIONS, *_SCALAR_OPTIONS):
            value = self.options[key]
            out.extend(np.atleast_1d(value).astype(int).tolist())
        return out + self.rnd_flags.astype(int).tolist()

    def restore(self, viewer) -> bool:
        """Undo any change (call under ``viewer.lock()``); return True if one was undone."""
        now = ViewerFlags.capture(viewer)
        if now.as_list() == self.as_list():
            return False
        opt = viewer.opt
        for key in _ARRAY_OPTIONS:
            getattr(opt, key)[:] = self.options[key]
        for key in _SCALAR_OPTIONS:
            setattr(opt, key, self.options[key])
        viewer.user_scn.flags[:] = self.rnd_flags
        self.restores += 1
        return True
