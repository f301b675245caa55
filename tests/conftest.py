"""Shared fixtures: the real Panda model from the local Menagerie copy when present."""

from __future__ import annotations

import os
import pathlib
import warnings

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
_LOCAL_MENAGERIE = ROOT.parent / "shared" / "menagerie"
if "MENAGERIE_ROOT" not in os.environ and _LOCAL_MENAGERIE.is_dir():
    os.environ["MENAGERIE_ROOT"] = str(_LOCAL_MENAGERIE)

warnings.filterwarnings("ignore", message="Converted matrix")
warnings.filterwarnings("ignore", message="The default value of raise_error")


@pytest.fixture(autouse=True)
def _no_realtime_scheduling_left_behind():
    """Fail a test that leaves the test process's thread real-time (libfranka makes the
    thread running a motion SCHED_FIFO 99 where it may): every process started after it
    would inherit that, and a busy one then starves the machine. Put back for the rest."""
    yield
    if hasattr(os, "sched_getscheduler") and os.sched_getscheduler(0) != os.SCHED_OTHER:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        pytest.fail("this test left the test process on a real-time scheduler")


@pytest.fixture(scope="session")
def panda():
    from controller import load_robot

    return load_robot("panda")


@pytest.fixture(scope="session")
def ur5e():
    from controller import load_robot

    return load_robot("ur5e")


@pytest.fixture(scope="session")
def so_arm100():
    from controller import load_robot

    return load_robot("so_arm100")


def _start_xvfb():
    import shutil
    import subprocess
    import time

    if not (shutil.which("Xvfb") and shutil.which("xdotool")):
        return None, "Xvfb or xdotool is not installed (apt-get install xvfb xdotool)"
    for number in range(90, 110):
        if pathlib.Path(f"/tmp/.X{number}-lock").exists():
            continue
        # -noreset: by default Xvfb resets when its last client leaves, and a client
        # connecting meanwhile (the next test's pynput listener) is dropped.
        proc = subprocess.Popen(
            [
                "Xvfb",
                f":{number}",
                "-screen",
                "0",
                "1280x800x24",
                "+extension",
                "RECORD",
                "-noreset",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        for _ in range(50):
            if pathlib.Path(f"/tmp/.X11-unix/X{number}").exists():
                return (proc, f":{number}"), None
            if proc.poll() is not None:
                break
            time.sleep(0.1)
        proc.kill()
    return None, "Xvfb could not be started"


@pytest.fixture(scope="session")
def xdisplay():
    """A fresh Xvfb display (with RECORD for pynput); skips with a reason if none starts."""
    started, reason = _start_xvfb()
    if started is None:
        pytest.skip(reason)
    proc, display = started
    yield display
    proc.terminate()
    proc.wait(timeout=5)
