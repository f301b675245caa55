"""The loop's clock: a real arm's own clock when the plant has one, else the wall clock.

A session plans ``dt`` of motion per tick. On a real arm the ticks must follow the
arm's time: libfranka's robot state carries it (``franky.Robot.state.time``). On a
robot that is the wall clock; on franky-sim, which runs slower than real time on a
loaded machine (about 88 % here), pacing on the wall clock would run the reference
ahead of the simulated arm until the tracking check stops it.
"""

from __future__ import annotations

import time

from loop_rate_limiters import RateLimiter

from .plants import Plant

STALL_TICKS = 3.0
"""Longest wait for the plant's clock, in ticks (then the loop goes on: a stopped clock
means a lost connection, which the plant reports on its next read)."""


class PlantClock:
    """Sleep until the plant's clock has advanced one tick since the last one."""

    def __init__(self, plant: Plant, rate: float):
        self.plant = plant
        self.dt = 1.0 / rate
        self._next: float | None = None

    def sleep(self) -> None:
        """Wait for the next tick on the plant's clock (at most STALL_TICKS of wall time)."""
        now = self.plant.clock()
        if self._next is None or now > self._next + self.dt:
            self._next = now  # first tick, or the loop fell behind: do not catch up
        self._next += self.dt
        deadline = time.monotonic() + STALL_TICKS * self.dt
        while now < self._next and time.monotonic() < deadline:
            time.sleep(min(0.001, self._next - now))
            now = self.plant.clock()


def pacer(plant: Plant, rate: float) -> RateLimiter | PlantClock:
    """The plant's clock if it has one, else a wall-clock rate limiter at ``rate`` Hz."""
    if plant.clock() is None:
        return RateLimiter(frequency=rate, warn=False)
    return PlantClock(plant, rate)
