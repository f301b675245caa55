"""Command-line value types and the options the teleop app and the A/B runner share."""

from __future__ import annotations

import argparse
import math

import qpsolvers

from controller.registry import ROBOTS

from .web.access import BindAddressError, parse_bind


def positive(text: str) -> float:
    """A finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def non_negative(text: str) -> float:
    """A finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return value


def fraction(text: str) -> float:
    """A finite number in (0, 1]."""
    value = positive(text)
    if value > 1.0:
        raise argparse.ArgumentTypeError(f"must be a fraction in (0, 1], got {text!r}")
    return value


def rate(text: str) -> float:
    """A control rate in [Hz], 1 to 2000."""
    value = positive(text)
    if not 1.0 <= value <= 2000.0:
        raise argparse.ArgumentTypeError(f"rate must be within 1..2000 Hz, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return value


def frame_side(text: str) -> int:
    """An image side [px]: even (H.264's 4:2:0 needs it) and at least 16."""
    value = positive_int(text)
    if value < 16 or value % 2:
        raise argparse.ArgumentTypeError(f"must be an even number of pixels >= 16, got {text!r}")
    return value


def bind_address(text: str) -> str:
    """An IP address to listen on (see :func:`teleop.web.access.parse_bind`)."""
    try:
        return parse_bind(text)
    except BindAddressError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def port_number(text: str) -> int:
    """A TCP port, 1 to 65535 (0: any free port)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port must be within 0..65535, got {text!r}")
    return value


def mp4_path(text: str) -> str:
    """A path ending in .mp4."""
    if not text.lower().endswith(".mp4"):
        raise argparse.ArgumentTypeError(f"--record takes a .mp4 path, got {text!r}")
    return text


def add_controller_options(p: argparse.ArgumentParser) -> None:
    """--solver, --robot, --damping, --lm-damping, --rate, --sim (stable flag names)."""
    p.add_argument(
        "--solver",
        choices=sorted(qpsolvers.available_solvers),
        default="daqp",
        help="QP backend (default daqp)",
    )
    p.add_argument("--robot", choices=sorted(ROBOTS), default="panda", help="arm (default panda)")
    p.add_argument(
        "--damping",
        type=non_negative,
        default=0.05,
        help="DLS lambda; the QP uses lambda^2 as mink damping (default 0.05)",
    )
    p.add_argument(
        "--lm-damping",
        type=non_negative,
        default=1.0,
        help="QP FrameTask Levenberg-Marquardt damping (default 1.0)",
    )
    p.add_argument("--rate", type=rate, default=60.0, help="control rate in Hz (default 60)")
    p.add_argument(
        "--sim",
        choices=["kinematic", "physics"],
        default="kinematic",
        help=(
            "kinematic: write qpos; physics: the model's actuators (position servos, or "
            "computed torque on torque motors) and mj_step"
        ),
    )
