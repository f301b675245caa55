"""The CPU's instruction counter: exact, proportional to the work, absent where refused."""

import itertools

import numpy as np
import pytest

import teleop.instruction_counter as ic

COUNTER = ic.open_counter()
needs_counter = pytest.mark.skipif(
    COUNTER is None, reason="no instruction counter here (perf_event_open refused)"
)


def _loop(n: int) -> int:
    """``n`` rounds of work that allocate nothing (small ints are cached): a loop that
    made new ints counted up to 14 % apart in a process holding a controller, with the
    allocator's state, not the counter's."""
    x = 0
    for _ in itertools.repeat(None, n):
        x = 1 - x
    return x


def _count(n: int) -> int:
    start = COUNTER.read()
    _loop(n)
    return COUNTER.read() - start


@needs_counter
def test_the_count_grows_with_the_work():
    _count(20_000)  # warm
    small, large = _count(20_000), _count(200_000)
    assert 8.0 < large / small < 12.0  # ten times the loop: about ten times the count


@needs_counter
def test_the_same_work_counts_the_same():
    counts = np.array([_count(50_000) for _ in range(7)][1:])
    assert counts.max() / counts.min() < 1.01  # timing this loop here spreads by 10-40 %


def test_an_unsupported_machine_has_no_counter(monkeypatch):
    monkeypatch.setattr(ic.platform, "machine", lambda: "sparc64")
    assert ic.open_counter() is None


def test_a_refused_syscall_has_no_counter(monkeypatch):
    monkeypatch.setitem(ic._SYSCALL, ic.platform.machine(), -1)  # no such syscall: ENOSYS
    assert ic.open_counter() is None
