"""Session logs: every tick of a teleop or scripted run, replayable.

Format (``.npz``, read with ``allow_pickle=False``, so a crafted file cannot run
code): one array per field below, each with N rows (one per tick), and ``meta``, a
JSON string with ``format`` = "safe-teleop-session", ``version``, ``robot``,
``rate`` [Hz], ``dt`` [s], ``sim``, the controller settings and how the session ended.

Fields: ``t`` [s] (control time, tick * dt); ``wall`` [s] (wall-clock since start); ``held`` (held key tokens joined by "+"); ``actions`` (actions
this tick joined by "+"); ``twist_cmd`` (N,6) the commanded twist in world axes
before clipping [m/s, rad/s]; ``fresh`` (1 if a fresh command arrived this tick, 0 if
the input had stalled); ``twist_applied`` (N,6); ``q`` (N,nq); ``qdot`` (N,nv);
``q_plant`` (N,nq) the simulated robot (equal to ``q`` in kinematic mode);
``tcp_pos`` (N,3) [m]; ``tcp_quat`` (N,4) wxyz; ``target_pos``; ``target_quat``;
``cond``; ``sigma_min``; ``manipulability``; ``pos_error`` [m]; ``rot_error`` [rad];
``limit_margin`` [rad]; ``vel_ratio``; ``solve_time`` [s]; ``controller``;
``status``; ``speed_scale``; ``frame`` ("world" or "tool"); since version 2 also
``raw`` (N,k) the command source's own axes and buttons, named by ``meta["raw_names"]``
(``meta["device"]`` names the device), and ``device_status`` ("ok", "device lost").
Version 1 logs (no device fields) still load and replay. Optional fields (present
when the session had them): ``gripper_closed`` (1 while the gripper is commanded
closed); ``state`` (N, k) the full MuJoCo physics state (``mj_getState`` with
``mjSTATE_FULLPHYSICS``: time, qpos, qvel, act, ...) of a simulated plant, enough to
re-render any tick exactly; ``episode`` (index of the episode the tick belongs to,
with ``meta["episodes"]`` giving each one's ticks and outcome) and ``success`` (1 while
the scene's success test holds).
"""

from __future__ import annotations

import json
import pathlib
import zipfile
from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.exceptions import SessionLogError

FORMAT = "safe-teleop-session"
VERSION = 2
READABLE_VERSIONS = (1, 2)
SUFFIX = ".npz"

STRING_FIELDS = ("held", "actions", "controller", "status", "frame")
DEVICE_FIELDS = ("raw", "device_status")
"""Fields added in version 2."""
FLOAT_FIELDS = {
    "t": (),
    "wall": (),
    "twist_cmd": (6,),
    "fresh": (),
    "twist_applied": (6,),
    "tcp_pos": (3,),
    "tcp_quat": (4,),
    "target_pos": (3,),
    "target_quat": (4,),
    "cond": (),
    "sigma_min": (),
    "manipulability": (),
    "pos_error": (),
    "rot_error": (),
    "limit_margin": (),
    "vel_ratio": (),
    "solve_time": (),
    "speed_scale": (),
}
JOINT_FIELDS = ("q", "qdot", "q_plant")
OPTIONAL_FIELDS = ("gripper_closed", "state", "episode", "success")
"""Numeric fields logged only by sessions that have them (see the module docstring)."""


def with_suffix(path: str | pathlib.Path) -> pathlib.Path:
    """The log path, with ``.npz`` added if it has no extension."""
    path = pathlib.Path(path)
    return path if path.suffix else path.with_suffix(SUFFIX)


class SessionLog:
    """Rows appended tick by tick; saved as one ``.npz``."""

    def __init__(self, meta: dict[str, Any]):
        self.meta = dict(meta, format=FORMAT, version=VERSION)
        self.rows: list[dict[str, Any]] = []

    def __len__(self) -> int:
        return len(self.rows)

    def append(self, row: dict[str, Any]) -> None:
        """Add one tick (a dict with every field)."""
        self.rows.append(row)

    def arrays(self) -> dict[str, np.ndarray]:
        """The fields as stacked arrays."""
        out: dict[str, np.ndarray] = {}
        for name in STRING_FIELDS:
            out[name] = np.array([r[name] for r in self.rows], dtype=str)
        for name, shape in FLOAT_FIELDS.items():
            out[name] = np.array([r[name] for r in self.rows], dtype=float).reshape(-1, *shape)
        for name in JOINT_FIELDS:
            out[name] = np.array([r[name] for r in self.rows], dtype=float)
        width = len(self.meta.get("raw_names", ()))
        raw = np.array([r["raw"] for r in self.rows], dtype=float)
        out["raw"] = raw.reshape(-1, width) if width else np.zeros((len(self), 0))
        out["device_status"] = np.array([r["device_status"] for r in self.rows], dtype=str)
        for name in OPTIONAL_FIELDS:
            if self.rows and name in self.rows[0]:
                out[name] = np.array([r[name] for r in self.rows], dtype=float)
        return out

    def save(self, path: str | pathlib.Path) -> pathlib.Path:
        """Write the log; return the path written (``.npz`` added if no extension)."""
        path = with_suffix(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, meta=np.array(json.dumps(self.meta)), **self.arrays())
        tmp.replace(path)
        return path


@dataclass(frozen=True)
class LoadedLog:
    """A validated session log."""

    meta: dict[str, Any]
    arrays: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.arrays["t"])


def load_log(path: str | pathlib.Path, robot: str | None = None) -> LoadedLog:
    """Read and validate a session log.

    Raises:
        SessionLogError: missing, truncated, malformed, of another format version,
            or (if ``robot`` is given) recorded on another robot.

    """
    path = pathlib.Path(path)
    if path.is_dir():
        raise SessionLogError(
            f"{str(path)!r} is a folder, not a session log: pass its logs ({path / '*.npz'})"
        )
    if not path.is_file():
        raise SessionLogError(f"session log {str(path)!r} does not exist")
    with path.open("rb") as f:
        is_zip = f.read(4) == b"PK\x03\x04"
    if not is_zip:  # numpy would try it as a pickle and say so
        raise SessionLogError(
            f"{path} is not a session log: not an .npz archive (write one with --log PATH)"
        )
    try:
        with np.load(path, allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
        raise SessionLogError(f"{path} is not a readable session log (truncated: {exc})") from None
    try:
        meta = json.loads(str(data.pop("meta")))
    except (KeyError, json.JSONDecodeError):
        raise SessionLogError(f"{path} has no valid 'meta' record: not a session log") from None
    if meta.get("format") != FORMAT:
        raise SessionLogError(f"{path} is not a {FORMAT} log (format {meta.get('format')!r})")
    if meta.get("version") not in READABLE_VERSIONS:
        raise SessionLogError(
            f"{path} is format version {meta.get('version')!r}; this program reads versions "
            f"{', '.join(map(str, READABLE_VERSIONS))}"
        )
    if robot is not None and meta.get("robot") != robot:
        raise SessionLogError(
            f"{path} was recorded on robot {meta.get('robot')!r}, not {robot!r}: "
            f"pass --robot {meta.get('robot')}"
        )
    required = (*STRING_FIELDS, *FLOAT_FIELDS, *JOINT_FIELDS)
    if meta["version"] >= 2:
        required = (*required, *DEVICE_FIELDS)
    missing = [f for f in required if f not in data]
    if missing:
        raise SessionLogError(f"{path} lacks fields {', '.join(missing)}")
    n = len(data["t"])
    if n == 0:
        raise SessionLogError(f"{path} holds no ticks")
    for name in (*required, *(f for f in OPTIONAL_FIELDS if f in data)):
        arr = data[name]
        if len(arr) != n:
            raise SessionLogError(f"{path}: field {name!r} has {len(arr)} rows, expected {n}")
        if name in FLOAT_FIELDS and arr.shape[1:] != FLOAT_FIELDS[name]:
            raise SessionLogError(f"{path}: field {name!r} has shape {arr.shape}")
        if name in FLOAT_FIELDS and not np.issubdtype(arr.dtype, np.floating):
            raise SessionLogError(f"{path}: field {name!r} is not numeric")
    if "raw" in required:
        width = len(meta.get("raw_names", ()))
        raw = data["raw"]
        if raw.ndim != 2 or raw.shape[1] != width or not np.issubdtype(raw.dtype, np.floating):
            raise SessionLogError(
                f"{path}: field 'raw' has shape {raw.shape}, expected ({n}, {width}) numbers"
            )
    return LoadedLog(meta, data)
