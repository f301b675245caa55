"""Project error hierarchy: every message says how to fix the problem."""

from __future__ import annotations

from tasks.exceptions import InvalidParameterError, TeleopIKError

__all__ = [
    "InvalidCommandError",
    "InvalidParameterError",
    "ModelNotFoundError",
    "SessionLogError",
    "TeleopIKError",
    "UnknownRobotError",
    "UnknownSiteError",
]


class UnknownRobotError(TeleopIKError):
    """The robot name is not one of the supported robots."""

    def __init__(self, name: str, valid: list[str]):
        super().__init__(f"unknown robot {name!r}; choose one of: {', '.join(valid)}")


class ModelNotFoundError(TeleopIKError):
    """The robot's MJCF model could not be found or downloaded."""


class UnknownSiteError(TeleopIKError):
    """The requested end-effector site does not exist in the model."""

    def __init__(self, site: str, robot: str, valid: list[str]):
        choices = ", ".join(valid) if valid else "(the model has no named sites)"
        super().__init__(f"robot {robot!r} has no site {site!r}; sites in the model: {choices}")


class InvalidCommandError(TeleopIKError):
    """A twist command has the wrong shape (NaN/inf are held safely, not raised)."""


class SessionLogError(TeleopIKError):
    """A session log file is missing, truncated, malformed or of another robot/version."""
