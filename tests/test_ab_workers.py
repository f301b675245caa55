"""Forked workers for the A/B runner (the runner's use of them: test_ab.py)."""

import os
import subprocess
import sys
import threading
from pathlib import Path

from teleop import ab_workers

ENV = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}


def test_job_count_is_capped_by_the_scenarios(monkeypatch):
    monkeypatch.setattr(ab_workers, "can_fork_workers", lambda: True)
    assert ab_workers.job_count(None, 1) == 1  # one scenario: this process
    assert ab_workers.job_count(4, 2) == 2
    assert 1 <= ab_workers.job_count(None, 20) <= ab_workers.MAX_JOBS
    assert ab_workers.job_count(3, 20) == 3
    monkeypatch.setattr(ab_workers, "can_fork_workers", lambda: False)
    assert ab_workers.job_count(3, 20) == 1


def test_no_workers_are_forked_beside_another_thread():
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    try:
        assert not ab_workers.can_fork_workers()
    finally:
        stop.set()
        thread.join()


SQUARES = """
import os
from teleop.ab_workers import in_workers
parent = os.getpid()
with in_workers(lambda x: (x * x, os.getpid()), [1, 2, 3, 4], [3, 0, 2, 1], 2) as results:
    got = list(results)
assert sorted(i for i, _ in got) == [0, 1, 2, 3], got
assert all(square == (i + 1) ** 2 for i, (square, _) in got), got
assert parent not in {pid for _, (_, pid) in got}, "ran in the parent"
print(len({pid for _, (_, pid) in got}))
"""


def test_every_item_is_run_once_in_a_worker():
    # A function no pickle could carry (a lambda): the forked workers inherit it.
    r = subprocess.run(
        [sys.executable, "-c", SQUARES], capture_output=True, text=True, timeout=60, env=ENV
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() in ("1", "2")  # worker processes used


DIES_IN_A_WORKER = """
import os, pathlib, sys
from controller import TeleopIKError, load_robot
from teleop import ab
real = ab.run_scenario
def dies_on_random(robot, scenario, **settings):
    if scenario.name == "random":
        os._exit(3)  # as the out-of-memory killer would end it
    return real(robot, scenario, **settings)
ab.run_scenario = dies_on_random
robot = load_robot("panda")
args = ab.build_parser().parse_args(["--no-progress", "--jobs", "2"])
try:
    ab.run_ab(robot, ab.select_scenarios("random,up", 60.0, robot), args, pathlib.Path(sys.argv[1]))
except TeleopIKError as exc:
    sys.exit(f"error: {exc}")
"""


def test_a_worker_that_dies_is_an_error_not_a_hang(tmp_path):
    r = subprocess.run(
        [sys.executable, "-c", DIES_IN_A_WORKER, str(tmp_path)],
        capture_output=True, text=True, timeout=60, env=ENV,
    )  # fmt: skip
    assert r.returncode == 1
    assert r.stderr.strip() == (
        "error: an A/B worker process died (exit code 3): run with --jobs 1 to see why"
    )


RAISING_HANDLER = """
import os, signal, time
from teleop.ab_workers import in_workers
class Terminated(BaseException):  # as a teleop session's handler raises
    pass
def on_sigterm(signum, frame):
    raise Terminated
signal.signal(signal.SIGTERM, on_sigterm)
"""


def _run_with_a_raising_handler(script: str) -> subprocess.CompletedProcess:
    """``script`` in a process whose SIGTERM handler raises; it must print "done"."""
    r = subprocess.run(
        [sys.executable, "-c", RAISING_HANDLER + script],
        capture_output=True, text=True, timeout=60, env=ENV,
    )  # fmt: skip
    assert r.returncode == 0 and r.stdout.strip() == "done", r.stderr
    return r


MANY_POOLS = """
for _ in range(40):
    with in_workers(lambda x: x * x, list(range(6)), range(6), 2) as results:
        assert sorted(square for _, square in results) == [0, 1, 4, 9, 16, 25]
print("done")
"""


def test_the_pool_ends_its_workers_whatever_sigterm_handler_they_inherit():
    """A process whose SIGTERM handler raises (a teleop session's, while it runs) hands
    it to the workers it forks. The pool's terminate must still end every worker (it had made
    them raise where the queue's lock was taken, and a full test run hung there)."""
    r = _run_with_a_raising_handler(MANY_POOLS)
    assert "Traceback" not in r.stderr  # no worker raised on its way out


SIGTERM_BEFORE_THE_INITIALIZER = """
forks = []
def slow_second_worker():  # the second worker is still starting when the pool ends
    if len(forks) == 2:
        time.sleep(1.0)
os.register_at_fork(before=lambda: forks.append(1), after_in_child=slow_second_worker)
with in_workers(lambda x: x * x, [1, 2, 3], range(3), 2) as results:
    assert sorted(square for _, square in results) == [1, 4, 9]
print("done")
"""


def test_a_worker_terminated_while_it_starts_still_ends():
    """The pool's SIGTERM can reach a worker before its initializer has installed the
    default handler (on a loaded machine the fork's child starts late). The inherited
    raising handler then raised inside the fork's hooks, the error was swallowed, the
    worker lived on and the pool waited for it forever (seen in a full test run).
    """
    r = _run_with_a_raising_handler(SIGTERM_BEFORE_THE_INITIALIZER)
    assert "Terminated" not in r.stderr  # the handler never ran in a worker
