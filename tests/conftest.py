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


@pytest.fixture(scope="session")
def panda():
    from controller import load_robot

    return load_robot("panda")
