"""The Day 3 lab's deliverable: cond(J) over the session, and its summary lines."""

from __future__ import annotations

import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

THRESHOLD = 500.0


def spans_above(
    t: np.ndarray, cond: np.ndarray, threshold: float = THRESHOLD
) -> list[tuple[float, float]]:
    """Time intervals [s] where cond > threshold."""
    above = cond > threshold
    spans = []
    start = None
    for i, flag in enumerate(above):
        if flag and start is None:
            start = t[i]
        if not flag and start is not None:
            spans.append((start, t[i]))
            start = None
    if start is not None:
        spans.append((start, t[-1]))
    return spans


def summary_lines(cond: np.ndarray, dt: float, threshold: float = THRESHOLD) -> list[str]:
    """The lab's two summary lines."""
    c = np.where(np.isfinite(cond), cond, np.nan)
    max_c = float(np.nanmax(c)) if np.any(np.isfinite(c)) else float("nan")
    return [
        f"Max condition number reached: {max_c:.1f}",
        f"Time spent above threshold (cond > {threshold:.0f}): {np.sum(c > threshold) * dt:.1f} s",
    ]


def plot_condition(
    t: np.ndarray,
    cond: np.ndarray,
    controller: np.ndarray,
    path: str | pathlib.Path,
    title: str = "Jacobian condition number during teleop",
    threshold: float = THRESHOLD,
) -> pathlib.Path:
    """cond(J) on a log axis, the threshold line, spikes above it shaded, switches marked."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(10, 4))
    c = np.clip(np.where(np.isfinite(cond), cond, 1e12), 1.0, 1e12)
    ax.plot(t, c, lw=1.2, color="tab:blue", label="cond(J)")
    ax.axhline(threshold, color="r", ls="--", label=f"singularity threshold ({threshold:.0f})")
    for i, (a, b) in enumerate(spans_above(t, c, threshold)):
        ax.axvspan(a, b, color="r", alpha=0.15, label="cond > threshold" if i == 0 else None)
    ctrl = np.asarray(controller)
    if len(ctrl):
        ax.text(t[0], 1.05, f" {ctrl[0]}", transform=ax.get_xaxis_transform(), fontsize=9)
    for i in np.flatnonzero(ctrl[1:] != ctrl[:-1]) + 1:
        ax.axvline(t[i], color="k", lw=1, ls=":")
        ax.text(t[i], 1.05, f" -> {ctrl[i]}", transform=ax.get_xaxis_transform(), fontsize=9)
    ax.set_yscale("log")
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("cond(J) of [jacp; jacr]")
    ax.set_title(title, pad=18)
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
