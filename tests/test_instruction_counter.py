"""The CPU's instruction counter: exact, proportional to the work, absent where refused."""

import numpy as np
import pytest

import teleop.instruction_counter as ic

COUNTER = ic.open_counter()
needs_counter = pytest.mark.skipif(
    COUNTER is None, reason="no instruction counter here (perf_event_open refused)"
)


def _loop(n: int) -> int:
    total = 0
    for i in range(n):
        total += i * i
    return total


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
