"""The bench's instruction counts: they see the collision work, and change no step."""

import numpy as np
import pytest

from controller import QPController
from teleop.bench import CORE_PROBLEM, DT, WARMUP, stream
from teleop.bench_work import BUSY_ROWS, breakdown, count_steps, instruction_tail, print_work
from teleop.instruction_counter import open_counter

COUNTER = open_counter()
pytestmark = pytest.mark.skipif(
    COUNTER is None, reason="no instruction counter here (perf_event_open refused)"
)
STEPS = 700
"""The stretch, with the busy collision steps (577-590 on the Panda), and some circle."""


def test_busy_collision_steps_count_more_and_a_core_step_is_flat(panda):
    twists = stream(panda)[:STEPS]
    full = count_steps(QPController(panda), twists, DT, WARMUP, COUNTER)
    busy = full.rows >= BUSY_ROWS
    assert busy.sum() >= 5 and not full.evaluated[full.rows == 0].all()
    assert np.all(full.evaluated[full.rows > 0])  # rows only where the pairs were measured
    quiet = np.median(full.counts[~full.evaluated])
    assert np.median(full.counts[busy]) > 1.08 * quiet  # the rows' work, in the count (1.16)
    core = count_steps(QPController(panda, **CORE_PROBLEM), twists, DT, WARMUP, COUNTER)
    assert core.rows is None and instruction_tail(core) < 1.3  # measured 1.07
    kinds = dict((kind, n) for kind, n, _ in breakdown(full))
    assert kinds[f">= {BUSY_ROWS} rows"] == busy.sum()


def test_counting_leaves_the_steps_as_they_were(panda):
    twists = stream(panda)[:200]
    counted = QPController(panda)
    count_steps(counted, twists, DT, WARMUP, COUNTER)
    plain = QPController(panda)
    for tw in twists[:WARMUP]:
        plain.step(tw, DT)
    plain.reset(panda.q_home)
    for tw in twists:
        plain.step(tw, DT)
    assert np.array_equal(counted.q, plain.q)


def test_the_table_prints_each_variant_and_the_breakdown(panda, capsys):
    twists = stream(panda)[:STEPS]
    work = {
        "QP daqp": count_steps(QPController(panda, **CORE_PROBLEM), twists, DT, 10, COUNTER),
        "QP daqp, full safety": count_steps(QPController(panda), twists, DT, 10, COUNTER),
    }
    print_work(work, {"QP daqp": np.full((3, 10), 70.0)})
    out = capsys.readouterr().out
    assert "QP daqp, full safety, median by step: no collision evaluation" in out
    assert f">= {BUSY_ROWS} rows" in out
