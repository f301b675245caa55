"""Output paths are checked before a session starts, so nothing is lost at its end."""

from __future__ import annotations

import pathlib
import tempfile
from collections.abc import Collection

from matplotlib.backend_bases import FigureCanvasBase

from controller.exceptions import TeleopIKError

FIGURE_FORMATS = frozenset(FigureCanvasBase.get_supported_filetypes())
"""File suffixes (no dot) matplotlib writes figures as (png, pdf, svg, ...)."""
SCREENSHOT_FORMATS = frozenset({"png", "jpg", "jpeg"})
"""File suffixes a browser screenshot is written as."""


class OutputError(TeleopIKError):
    """An output path cannot be written."""


def _probe_folder(path: pathlib.Path) -> None:
    """Raise OSError (or OutputError) unless a file can be created where ``path`` (a
    folder, existing or not) is or will be: in its nearest existing ancestor, which must
    be a folder.
    """
    parent = path
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{parent} is not a folder")
    with tempfile.NamedTemporaryFile(dir=parent, prefix=".write-check-"):
        pass


def check_writable(
    path: str | pathlib.Path, what: str = "output", formats: Collection[str] | None = None
) -> pathlib.Path:
    """Raise OutputError unless ``path`` can be created or overwritten (and, if
    ``formats`` are given, its suffix names one of them; none: the writer's default).

    The nearest existing ancestor must be a directory a file can be created in (a probe
    file is made and removed; missing folders are created when the file is written);
    an existing path must open for appending. The probe, not permission bits, decides:
    it holds for root and for read-only file systems alike.
    """
    path = pathlib.Path(path)
    if path.is_dir():
        raise OutputError(f"the {what} path {path} is a directory: give a file name")
    kind = path.suffix.removeprefix(".").lower()
    if formats is not None and kind and kind not in formats:
        raise OutputError(
            f"cannot write the {what} as .{kind} ({path}): use .{', .'.join(sorted(formats))}"
        )
    try:
        if path.exists():
            with open(path, "ab"):
                pass  # opened for appending: writable, content untouched
            return path
        _probe_folder(path.parent)
    except OutputError as exc:
        raise OutputError(f"cannot write the {what} to {path}: {exc}") from None
    except OSError as exc:
        raise OutputError(f"cannot write the {what} to {path}: {exc.strerror or exc}") from None
    return path


def check_writable_folder(path: str | pathlib.Path, what: str = "output folder") -> pathlib.Path:
    """Raise OutputError unless files can be written into the folder ``path`` (missing
    folders are created when the first file is written).
    """
    path = pathlib.Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"the {what} {path} is a file: give a folder")
    try:
        _probe_folder(path)
    except OutputError as exc:
        raise OutputError(f"cannot write into the {what} {path}: {exc}") from None
    except OSError as exc:
        raise OutputError(f"cannot write into the {what} {path}: {exc.strerror or exc}") from None
    return path
