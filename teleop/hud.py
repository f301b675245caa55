"""What the viewer and the video show: the text HUD and 3-D markers.

Markers: the target pose as a ghost frame, and the manipulability ellipsoid at the
TCP (axes = singular values and left singular vectors of the translational
Jacobian ``jacp``), coloured from green (cond < 50) to red (cond >= 500).
"""

from __future__ import annotations

import threading

import mujoco
import numpy as np
from mink import SE3

from controller import StepResult

from .session import SessionState

ELLIPSOID_SCALE = 0.15
"""Ellipsoid semi-axis per unit singular value [m / (m/rad)]."""
FRAME_LENGTH = 0.08
"""Ghost-frame axis length [m]."""


def hud_lines(state: SessionState, r: StepResult, solver: str) -> tuple[str, str]:
    """(labels, values) columns of the HUD."""
    ctrl = state.active.upper() + (f" ({solver})" if state.active == "qp" else "")
    status = "paused" if state.paused else r.status.value
    if state.device_status != "ok":
        status = f"{state.device_status}: {status}"
    if r.limited_joints:
        status += " [" + ",".join(j.replace("joint", "j") for j in r.limited_joints) + "]"
    rows = [
        ("controller", ctrl),
        ("cond(J)", f"{r.cond:,.0f}"),
        ("sigma_min", f"{r.sigma_min:.4f}"),
        ("manipulability", f"{r.manipulability:.5f}"),
        ("limit margin", f"{r.limit_margin:.3f} rad"),
        ("max |qdot|/vmax", f"{r.vel_ratio:.2f}"),
        ("speed scale", f"x{state.speed_scale:.2f}"),
        ("frame", state.frame),
        ("gripper", "closed" if state.gripper_closed else "open"),
        ("status", status),
    ]
    if state.task_status:
        rows.append(("episode", state.task_status))
    for axis in r.unavailable_axes:
        rows.append(("unavailable", "rotation about " + " ".join(f"{c:+.2f}" for c in axis)))
    return "\n".join(k for k, _ in rows), "\n".join(v for _, v in rows)


def cond_color(cond: float, alpha: float = 0.35) -> np.ndarray:
    """Green at cond <= 50, through yellow, to red at cond >= 500 (log scale)."""
    x = float(
        np.clip((np.log10(max(cond, 1.0)) - np.log10(50)) / (np.log10(500) - np.log10(50)), 0, 1)
    )
    return np.array([min(1.0, 2 * x), min(1.0, 2 * (1 - x)), 0.1, alpha], dtype=np.float32)


def _add(scn: mujoco.MjvScene) -> mujoco.MjvGeom | None:
    if scn.ngeom >= scn.maxgeom:
        return None
    geom = scn.geoms[scn.ngeom]
    scn.ngeom += 1
    return geom


def draw_markers(
    scn: mujoco.MjvScene, target: SE3, p_world_tcp: np.ndarray, jacp: np.ndarray, cond: float
) -> None:
    """Append the ghost target frame and the manipulability ellipsoid to ``scn``."""
    R = target.rotation().as_matrix()
    p = target.translation()
    colors = np.array([[1, 0, 0, 0.5], [0, 1, 0, 0.5], [0, 0, 1, 0.5]], dtype=np.float32)
    for axis in range(3):
        geom = _add(scn)
        if geom is None:
            return
        mujoco.mjv_initGeom(
            geom,
            mujoco.mjtGeom.mjGEOM_CAPSULE,
            np.zeros(3),
            np.zeros(3),
            np.eye(3).ravel(),
            colors[axis],
        )
        mujoco.mjv_connector(
            geom, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.004, p, p + FRAME_LENGTH * R[:, axis]
        )
    U, sigma, _ = np.linalg.svd(jacp)
    if np.linalg.det(U) < 0:
        U[:, 2] *= -1
    geom = _add(scn)
    if geom is None:
        return
    size = np.maximum(ELLIPSOID_SCALE * sigma, 1e-3)
    mujoco.mjv_initGeom(
        geom, mujoco.mjtGeom.mjGEOM_ELLIPSOID, size, p_world_tcp, U.ravel(), cond_color(cond)
    )


class TextOverlay:
    """Posts HUD text to a passive viewer from a background thread.

    ``Handle.set_texts`` blocks until the viewer renders (~230 ms per call under
    software GL here), so the control loop only stores the latest text and this
    thread hands it to the viewer.
    """

    def __init__(self, viewer, period: float = 0.1):
        self._viewer = viewer
        self._period = period
        self._latest: list | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="hud-text", daemon=True)
        self._thread.start()

    def post(self, texts: list) -> None:
        """Replace the text to show (non-blocking)."""
        with self._lock:
            self._latest = texts

    def _run(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                texts, self._latest = self._latest, None
            if texts is not None and self._viewer.is_running():
                self._viewer.set_texts(texts)
            self._stop.wait(self._period)

    def close(self) -> None:
        """Stop the thread (waits for a pending set_texts)."""
        self._stop.set()
        self._thread.join(timeout=2.0)
