"""Instructions this process executes in user space, from the CPU's own counter.

A step's wall time on a shared 2-core machine moves with everything else on it
(preemptions, caches, a neighbour's load: the bench's spinning clock loses 10-20 ms a
second here), so a timed p99 mixes the work's own tail with the machine's. The count of
instructions retired is the work alone: the same inputs execute the same instructions,
run after run, on a quiet machine or a busy one (measured here: 827.5 and 828.3 k
instructions per full-safety step, the mean over the bench stream, in two runs). It is not time: a
Python-heavy step retires few instructions per cycle and compiled code many (Drake's
differential IK executes more instructions per step than this project's full-safety QP,
and takes less time), so counts compare a step with itself, never with another
implementation.

Linux ``perf_event_open`` (hardware event ``instructions``, user space only, this
thread); :func:`open_counter` returns None where the kernel, the virtual machine or the
permissions (``/proc/sys/kernel/perf_event_paranoid`` above 2 without privileges)
refuse it.
"""

from __future__ import annotations

import ctypes
import os
import platform
import struct

_SYSCALL = {"x86_64": 298, "aarch64": 241}
"""``perf_event_open``'s syscall number by machine."""
_PERF_TYPE_HARDWARE = 0
_PERF_COUNT_HW_INSTRUCTIONS = 1
_EXCLUDE_KERNEL = 1 << 5
_EXCLUDE_HV = 1 << 6


class _PerfEventAttr(ctypes.Structure):
    """The leading fields of the kernel's ``struct perf_event_attr`` (size 112, version 5+)."""

    _fields_ = [
        ("type", ctypes.c_uint32),
        ("size", ctypes.c_uint32),
        ("config", ctypes.c_uint64),
        ("sample_period", ctypes.c_uint64),
        ("sample_type", ctypes.c_uint64),
        ("read_format", ctypes.c_uint64),
        ("flags", ctypes.c_uint64),
        ("wakeup_events", ctypes.c_uint32),
        ("bp_type", ctypes.c_uint32),
        ("config1", ctypes.c_uint64),
        ("config2", ctypes.c_uint64),
        ("branch_sample_type", ctypes.c_uint64),
        ("sample_regs_user", ctypes.c_uint64),
        ("sample_stack_user", ctypes.c_uint32),
        ("clockid", ctypes.c_int32),
        ("sample_regs_intr", ctypes.c_uint64),
        ("aux_watermark", ctypes.c_uint32),
        ("sample_max_stack", ctypes.c_uint16),
        ("reserved", ctypes.c_uint16),
    ]


class InstructionCounter:
    """An open counter of this thread's user-space instructions (close it when done)."""

    def __init__(self, fd: int):
        self._fd = fd

    def read(self) -> int:
        """Instructions retired since the counter opened (one ``read`` syscall, about 5,700
        instructions of its own, the same every time).
        """
        return struct.unpack("Q", os.read(self._fd, 8))[0]

    def close(self) -> None:
        """Release the counter."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> InstructionCounter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_counter() -> InstructionCounter | None:
    """A counter of this thread's user-space instructions, or None where unavailable."""
    number = _SYSCALL.get(platform.machine())
    if number is None or platform.system() != "Linux":
        return None
    attr = _PerfEventAttr(
        type=_PERF_TYPE_HARDWARE,
        size=ctypes.sizeof(_PerfEventAttr),
        config=_PERF_COUNT_HW_INSTRUCTIONS,
        flags=_EXCLUDE_KERNEL | _EXCLUDE_HV,
    )
    libc = ctypes.CDLL(None, use_errno=True)
    libc.syscall.restype = ctypes.c_long
    # pid 0, cpu -1: this thread on any CPU; no group, no flags (as longs: a variadic call).
    args = (ctypes.c_long(0), ctypes.c_long(-1), ctypes.c_long(-1), ctypes.c_ulong(0))
    fd = libc.syscall(ctypes.c_long(number), ctypes.byref(attr), *args)
    if fd < 0:
        return None
    counter = InstructionCounter(int(fd))
    try:
        counter.read()
    except OSError:  # opened but not readable (seen on some virtual machines)
        counter.close()
        return None
    return counter
