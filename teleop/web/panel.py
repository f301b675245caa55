"""The HUD in viser's control panel: the desktop HUD's numbers and a live cond(J) plot.

The numbers are the rows of :func:`teleop.hud.hud_lines` (one source for the desktop
overlay and the page) in a Markdown table; the plot shows the last ``window`` seconds
of cond(J) on a log scale with the 500 line the Day 3 lab marks as "near singular".
"""

from __future__ import annotations

from collections import deque

import numpy as np
import viser
import viser.uplot

from controller import StepResult

from ..hud import hud_lines
from ..session import SessionState

ESCAPED_PIPE = "\\|"
"""A literal ``|`` inside a Markdown table cell."""
COND_LINE = 500.0
"""The near-singular line drawn on the plot."""


def hud_markdown(state: SessionState, r: StepResult, solver: str) -> str:
    """The HUD rows as a two-column Markdown table."""
    labels, values = hud_lines(state, r, solver)
    rows = [
        f"| {k.replace('|', ESCAPED_PIPE)} | {v} |"
        for k, v in zip(labels.split("\n"), values.split("\n"), strict=True)
    ]
    return "| | |\n|---|---|\n" + "\n".join(rows)


class HudPanel:
    """HUD numbers and the cond(J) plot in the viser GUI (updated at a few Hz)."""

    def __init__(self, server: viser.ViserServer, window: float = 20.0, max_points: int = 400):
        self.window = window
        self._t: deque[float] = deque(maxlen=max_points)
        self._cond: deque[float] = deque(maxlen=max_points)
        gui = server.gui
        self.text = gui.add_markdown("waiting for the first tick")
        self.plot = gui.add_uplot(
            data=(np.zeros(2), np.ones(2), np.full(2, COND_LINE)),
            series=(
                viser.uplot.Series(label="t [s]"),
                viser.uplot.Series(label="cond(J)", stroke="#1f5eea", width=2),
                viser.uplot.Series(label="500", stroke="#ec1c24", width=1, dash=[6, 4]),
            ),
            scales={"x": viser.uplot.Scale(time=False), "y": viser.uplot.Scale(distr=3, log=10)},
            title="cond(J) of the TCP Jacobian [v; w]",
            aspect=1.6,
        )

    def update(self, t: float, state: SessionState, r: StepResult, solver: str) -> None:
        """Show this tick's HUD and append its cond(J) to the plot."""
        self.text.content = hud_markdown(state, r, solver)
        self._t.append(t)
        self._cond.append(max(float(r.cond), 1.0))
        t_arr = np.asarray(self._t)
        keep = t_arr >= t - self.window
        t_arr = t_arr[keep]
        cond = np.asarray(self._cond)[keep]
        self.plot.data = (t_arr, cond, np.full(len(t_arr), COND_LINE))
