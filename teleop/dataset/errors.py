"""Export errors: each says which input is wrong and how to get a usable one."""

from __future__ import annotations

from controller.exceptions import TeleopIKError


class ExportError(TeleopIKError):
    """A session cannot be exported, or the output cannot be written."""
