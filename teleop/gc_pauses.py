"""Keeping the control loop clear of the garbage collector's long pauses."""

from __future__ import annotations

import contextlib
import gc


@contextlib.contextmanager
def frozen_setup():
    """Collect once, then keep everything allocated so far (models, ``MjData``,
    controllers, the session) out of the cyclic collector's sweeps until the block ends,
    however it ends (a process that runs several sessions, like the tests, then frees
    each one's cycles).

    Enter it after the setup, around the loop. Measured in a 30-minute soak (Panda,
    DAQP): without it one full collection over the setup's objects took 27 ms, the
    slowest step of 108,000 (two 60 Hz ticks); with it no full collection ran and the
    longest pause was 0.12 ms. What the loop allocates is still collected.
    """
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()
