"""The A/B runner's scenarios side by side in forked worker processes.

Workers are forked copies of this process (they inherit the robot, the settings and the
function to run; only the scenarios and their results travel), so only on Linux and
while this process runs one thread: a fork copies other threads' locks, not the threads,
and spawned workers would re-run the caller's main script (the pool restarts a worker
that cannot start, forever). Elsewhere the runner keeps to its own process.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.pool
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from controller import TeleopIKError

MAX_JOBS = 8
"""Default cap on worker processes (each holds its own MuJoCo, models and matplotlib)."""

POLL = 0.5
"""How often [s] the parent checks that its workers are alive while it waits."""

_WORKER_SIGNALS = {signal.SIGINT, signal.SIGTERM}
"""Blocked from the fork to the worker's initializer (``_forked_pool``)."""

_RUN: list[Callable[[Any], Any]] = []
"""The function the forked workers run (inherited, never pickled; set while a pool lives)."""


def can_fork_workers() -> bool:
    """Whether workers can be forked: on Linux, with this process running one thread."""
    return sys.platform.startswith("linux") and threading.active_count() == 1


def job_count(requested: int | None, n_items: int) -> int:
    """Worker processes for ``n_items``: ``requested``, or one per usable core (at most
    ``MAX_JOBS``); never more than there are items; 1 where workers cannot be forked.
    """
    if not can_fork_workers():
        return 1
    if requested is None:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        requested = min(cores or 1, MAX_JOBS)
    return max(1, min(requested, n_items))


@contextlib.contextmanager
def in_workers(
    run: Callable[[Any], Any], items: Sequence, order: Sequence[int], jobs: int
) -> Iterator[Iterator[tuple[int, Any]]]:
    """``(i, run(items[i]))`` for every ``i`` of ``order`` (dealt in that order), as each
    finishes in one of ``jobs`` forked workers. On exit (an interrupt, an error too) the
    workers are terminated; a worker that dies is a TeleopIKError, not a wait forever.
    """
    _RUN.append(run)
    others = set(multiprocessing.active_children())
    try:
        with _forked_pool(jobs) as pool:
            workers = [p for p in multiprocessing.active_children() if p not in others]
            results = pool.imap_unordered(_run_one, ((i, items[i]) for i in order))
            yield _as_they_come(results, workers)
    finally:
        _RUN.clear()


def _forked_pool(jobs: int) -> multiprocessing.pool.Pool:
    """A pool of ``jobs`` forked workers that start with SIGINT and SIGTERM blocked.

    The pool forks its workers here and, to replace one that died, from its own threads
    (made here too: a thread inherits its creator's mask, and so does a fork). Blocked,
    a signal waits until the worker's initializer has set its handler; before, a SIGTERM
    reached a worker that started late (on a loaded machine) while the parent's handler
    was still its own (``_start_worker``).
    """
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, _WORKER_SIGNALS)
    try:
        return multiprocessing.get_context("fork").Pool(jobs, _start_worker)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


def _start_worker() -> None:
    """Each worker's start: Ctrl-C is the parent's to handle, and SIGTERM ends a worker;
    then the two signals, blocked since the fork (``_forked_pool``), are let in.

    The pool's ``terminate`` stops its workers with SIGTERM. A fork inherits the parent's
    Python handlers, and a handler that raises (the teleop session's, while a session
    runs in this process; before ``teleop.main`` gave the caller's back, after it too)
    made a worker raise where the pool's queue lock was taken, so another never ended: a
    full test run hung in ``Pool.terminate``. One that reached a worker before this ran
    raised inside the fork's hooks, where the error is swallowed: the worker lived on and
    the pool waited for it.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _WORKER_SIGNALS)


def _run_one(item: tuple[int, Any]) -> tuple[int, Any]:
    i, value = item
    return i, _RUN[0](value)


def _as_they_come(results, workers: list) -> Iterator[tuple[int, Any]]:
    """The pool's results; a worker that died (killed, out of memory) is an error: the
    pool restarts it but never returns the result it took with it.
    """
    while True:
        try:
            yield results.next(timeout=POLL)
        except StopIteration:
            return
        except multiprocessing.TimeoutError:
            dead = [p.exitcode for p in workers if p.exitcode is not None]
            if dead:
                raise TeleopIKError(
                    f"an A/B worker process died (exit code {dead[0]}): run with --jobs 1 "
                    "to see why"
                ) from None
