"""Differential-IK controllers: the mink QP and the closed-form DLS baseline."""

from .base import Controller
from .dls import DLSController, DLSParams
from .exceptions import (
    InvalidCommandError,
    InvalidParameterError,
    ModelNotFoundError,
    SessionLogError,
    TeleopIKError,
    UnknownRobotError,
    UnknownSiteError,
)
from .qp import QPController, QPParams
from .result import StepResult
from .robot import Robot, load_robot
from .status import Status

__all__ = [
    "Controller",
    "DLSController",
    "DLSParams",
    "InvalidCommandError",
    "InvalidParameterError",
    "ModelNotFoundError",
    "QPController",
    "QPParams",
    "Robot",
    "SessionLogError",
    "Status",
    "StepResult",
    "TeleopIKError",
    "UnknownRobotError",
    "UnknownSiteError",
    "load_robot",
]
