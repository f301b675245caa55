"""A/B figures and tables."""

from __future__ import annotations

import csv
import pathlib
import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from controller import Status

from .ab_metrics import COND_THRESHOLD, RunSummary

COLORS = {"qp": "tab:blue", "dls": "tab:orange"}
STATUS_ROWS = [s.value for s in Status]
STATUS_LABELS = {
    Status.DECELERATING_TOWARD_SINGULARITY.value: "slowing (toward sing.)",
    Status.LEAVING_SINGULARITY.value: "slowing (leaving sing.)",
    Status.QP_FAILED.value: "QP failed (hold)",
    Status.INVALID_COMMAND.value: "invalid cmd (hold)",
}


def plot_scenario(
    name: str,
    description: str,
    runs: dict[str, dict[str, np.ndarray]],
    labels: dict[str, str],
    path: pathlib.Path,
) -> pathlib.Path:
    """Four time-aligned panels, QP and DLS overlaid."""
    fig, axes = plt.subplots(
        5, 1, figsize=(10, 11), sharex=True, gridspec_kw={"height_ratios": [3, 3, 3, 3, 2]}
    )
    for key, a in runs.items():
        t, c = a["t"], COLORS.get(key, None)
        lab = labels[key]
        axes[0].plot(t, np.clip(np.nan_to_num(a["cond"], posinf=1e12), 1, 1e12), color=c, label=lab)
        axes[1].plot(t, a["pos_error"] * 1e3, color=c, label=lab)
        margin = a["limit_margin"]
        axes[2].plot(t, margin, color=c, label=lab)
        bad = margin < 0
        if bad.any():
            axes[2].scatter(t[bad], margin[bad], color="red", s=4, zorder=3)
        axes[3].plot(t, a["vel_ratio"], color=c, label=lab)
        codes = np.array([STATUS_ROWS.index(s) if s in STATUS_ROWS else 0 for s in a["status"]])
        offset = 0.15 if key == "qp" else -0.15
        axes[4].scatter(t, codes + offset, color=c, s=2, label=lab)
    axes[0].axhline(COND_THRESHOLD, color="r", ls="--", lw=1, label="cond = 500")
    axes[0].set_yscale("log")
    axes[0].set_ylabel("cond(J)")
    axes[1].set_ylabel("TCP to target (mm)")
    axes[2].axhline(0.0, color="r", lw=1)
    axes[2].axhspan(
        min(axes[2].get_ylim()[0], -0.01), 0.0, color="red", alpha=0.12, label="limit violated"
    )
    axes[2].set_ylabel("min joint-limit\nmargin (rad)")
    axes[3].axhline(1.0, color="r", ls="--", lw=1, label="v_max")
    axes[3].set_ylabel("max |qdot| / v_max")
    axes[4].set_yticks(
        range(len(STATUS_ROWS)), [STATUS_LABELS.get(s, s) for s in STATUS_ROWS], fontsize=7
    )
    axes[4].set_ylabel("status")
    axes[4].set_xlabel("Time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(f"A/B: {name}\n" + "\n".join(textwrap.wrap(description, 110)), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


COLUMNS = [
    ("scenario", "scenario", "{}"),
    ("controller", "controller", "{}"),
    ("max_cond", "max cond(J)", "{:,.0f}"),
    ("seconds_above_500", "s cond>500", "{:.2f}"),
    ("max_violation_rad", "max limit violation (rad)", "{:.3g}"),
    ("steps_violating", "steps violating", "{}"),
    ("max_vel_ratio", "max qdot/vmax", "{:.2f}"),
    ("rms_pos_error_mm", "RMS err (mm)", "{:.2f}"),
    ("max_pos_error_mm", "max err (mm)", "{:.1f}"),
    ("rms_rot_error_deg", "RMS err (deg)", "{:.2f}"),
    ("max_rot_error_deg", "max err (deg)", "{:.1f}"),
    ("path_commanded_m", "path cmd (m)", "{:.3f}"),
    ("path_achieved_m", "path achieved (m)", "{:.3f}"),
    ("step_median_us", "step median (us)", "{:.0f}"),
    ("step_p99_us", "step p99 (us)", "{:.0f}"),
    ("pct_slowed", "% slowed (sing.)", "{:.1f}"),
    ("pct_halted", "% halted", "{:.1f}"),
    ("safe_holds", "safe holds", "{}"),
]


def write_tables(
    rows: list[RunSummary], out: pathlib.Path, header: str
) -> tuple[pathlib.Path, pathlib.Path]:
    """``ab_summary.md`` and ``ab_summary.csv`` in ``out``."""
    csv_path, md_path = out / "ab_summary.csv", out / "ab_summary.md"
    with csv_path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=[c[0] for c in COLUMNS])
        w.writeheader()
        for r in rows:
            w.writerow(r.as_dict())
    lines = [
        header,
        "",
        "| " + " | ".join(c[1] for c in COLUMNS) + " |",
        "|" + "---|" * len(COLUMNS),
    ]
    for r in rows:
        d = r.as_dict()
        lines.append("| " + " | ".join(fmt.format(d[k]) for k, _, fmt in COLUMNS) + " |")
    md_path.write_text("\n".join(lines) + "\n")
    return md_path, csv_path


def plot_overview(
    rows: list[RunSummary], labels: dict[str, str], path: pathlib.Path
) -> pathlib.Path:
    """Per scenario and controller: violation, velocity ratio, time above 500, RMS error."""
    scenarios = list(dict.fromkeys(r.scenario for r in rows))
    controllers = list(dict.fromkeys(r.controller for r in rows))
    panels = [
        ("max_violation_rad", "max joint-limit violation (rad)", False),
        ("max_vel_ratio", "max |qdot| / v_max", False),
        ("seconds_above_500", "seconds with cond(J) > 500", False),
        ("rms_pos_error_mm", "RMS TCP tracking error (mm)", True),
    ]
    fig, axes = plt.subplots(2, 2, figsize=(12, 7))
    x = np.arange(len(scenarios))
    width = 0.8 / max(len(controllers), 1)
    for ax, (field, title, logy) in zip(axes.flat, panels, strict=True):
        for i, ctrl in enumerate(controllers):
            vals = [
                next(getattr(r, field) for r in rows if r.scenario == s and r.controller == ctrl)
                for s in scenarios
            ]
            ax.bar(
                x + (i - (len(controllers) - 1) / 2) * width,
                vals,
                width,
                color=COLORS.get(ctrl),
                label=labels.get(ctrl, ctrl),
            )
        if field == "max_vel_ratio":
            ax.axhline(1.0, color="r", ls="--", lw=1)
        if logy:
            ax.set_yscale("log")
        ax.set_title(title, fontsize=10)
        ax.set_xticks(x, scenarios, rotation=20, fontsize=8)
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    fig.suptitle("QP (mink) vs closed-form DLS on identical twist streams", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
