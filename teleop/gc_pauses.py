"""Keeping the control loop clear of the garbage collector's long pauses."""

from __future__ import annotations

import contextlib
import gc


def freeze_setup() -> None:
    """Collect once, then keep everything allocated so far (models, ``MjData``,
    controllers, the session) out of the cyclic collector's sweeps until
    :func:`release_setup`.

    Call it after the setup, before the loop. Measured in a 30-minute soak (Panda, DAQP):
    without it one full collection over the setup's objects took 27 ms, the slowest step
    of 108,000 (two 60 Hz ticks); with it no full collection ran and the longest pause
    was 0.12 ms. What the loop allocates is still collected.
    """
    gc.collect()
    gc.freeze()


def release_setup() -> None:
    """After the loop: the setup's objects are the collector's again (a process that
    runs several sessions, like the tests, frees each one's cycles).
    """
    gc.unfreeze()


@contextlib.contextmanager
def frozen_setup():
    """:func:`freeze_setup` on entry, :func:`release_setup` on exit however it ends."""
    freeze_setup()
    try:
        yield
    finally:
        release_setup()
