"""Output paths are checked before a session starts, so nothing is lost at its end."""

from __future__ import annotations

import pathlib
import tempfile

from controller.exceptions import TeleopIKError


class OutputError(TeleopIKError):
    """An output path cannot be written."""


def check_writable(path: str | pathlib.Path, what: str = "output") -> pathlib.Path:
    """Raise OutputError unless ``path`` can be created or overwritten.

    The nearest existing ancestor must be a directory a file can be created in (a probe
    file is made and removed; missing folders are created when the file is written);
    an existing path must open for appending. The probe, not permission bits, decides:
    it holds for root and for read-only file systems alike.
    """
    path = pathlib.Path(path)
    if path.is_dir():
        raise OutputError(f"the {what} path {path} is a directory: give a file name")
    try:
        if path.exists():
            with open(path, "ab"):
                pass  # opened for appending: writable, content untouched
            return path
        parent = path.parent
        while not parent.exists():
            parent = parent.parent
        if not parent.is_dir():
            raise OutputError(f"cannot write the {what} to {path}: {parent} is not a folder")
        with tempfile.NamedTemporaryFile(dir=parent, prefix=".write-check-"):
            pass
    except OSError as exc:
        raise OutputError(f"cannot write the {what} to {path}: {exc.strerror or exc}") from None
    return path
