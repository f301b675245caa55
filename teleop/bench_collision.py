"""The floor under the full-safety tail: what the collision rows of a busy step cost.

The full-safety step's p99 sits on the few steps where a fast arm has most collision
pairs inside its speed-widened detection range (Panda, bench stream: up to 32 rows).
This module replays the bench stream, and at each such step times, at that
configuration and with the same detection ranges:

- ours: the step's collision rows (:func:`tasks.collision.collision_rows`, the
  certificate off so every pair is measured);
- mink's own ``CollisionAvoidanceLimit.compute_qp_inequalities`` on each limit (a mink
  QP with collision avoidance pays at least this);
- the MuJoCo calls alone: one ``mj_geomDistance`` per pair the broadphase keeps, in a
  compiled loop (what any implementation must call, with no Python per call; the rows
  need no further call: see :mod:`tasks.contact_jacobian`).
"""

from __future__ import annotations

import timeit
from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from controller import QPController, Robot
from tasks.collision import CollisionLimit, collision_rows
from tasks.jit import mj_geomDistance, njit

BUSY_ROWS = 10
"""A step with at least this many collision rows counts as busy."""
REPEATS = 50
"""Timed calls per busy step and variant (the fastest of three batches counts)."""


@dataclass
class CollisionFloor:
    """Median cost [us] of the collision rows over the busy steps, three ways."""

    busy_steps: int
    rows: float
    """Median collision rows per busy step."""
    ours: float
    mink: float
    mujoco_calls: float


def _time(fn) -> float:
    """The fastest of three batches of ``REPEATS`` calls [us per call]."""
    return min(timeit.repeat(fn, number=REPEATS, repeat=3)) / REPEATS * 1e6


def _force_evaluation(limits: list[CollisionLimit]) -> None:
    for limit in limits:
        limit._bound = -np.inf  # no certificate: measure the pairs as the step does


def _mujoco_queries(limits: list[CollisionLimit], data: mujoco.MjData):
    """The distance queries the rows need (after the broadphase), as one callable making
    just those MuJoCo calls (compiled before it returns).
    """
    geoms, reach = [], []
    for limit in limits:
        survivors = limit._broadphase_survivors(data, limit.collision_detection_distance)
        geoms += [limit.geom_id_pairs[idx] for idx in survivors.tolist()]
        reach += [limit.collision_detection_distance] * len(survivors)
    geoms = np.array(geoms, dtype=np.int32).reshape(-1, 2)
    reach = np.array(reach)
    fromto = np.empty(6)
    model_address, data_address = limits[0].model._address, data._address

    def calls() -> None:
        _query_loop(model_address, data_address, geoms, reach, fromto.ctypes.data)

    calls()
    return calls


@njit
def _query_loop(model, data, geoms, reach, fromto):
    for k in range(geoms.shape[0]):
        mj_geomDistance(model, data, geoms[k, 0], geoms[k, 1], reach[k], fromto)


def collision_floor(robot: Robot, twists: list[np.ndarray], dt: float) -> CollisionFloor | None:
    """Time the three variants at every busy step of the stream (None: no busy step)."""
    ctrl = QPController(robot, solver="daqp")
    limits = ctrl.collision_limits
    if not limits:
        return None
    conf = ctrl.configuration
    ctrl.reset(robot.q_home)
    rows, ours, theirs, calls = [], [], [], []
    for twist in twists:
        # The rows this step's build will make (its motion estimate and ranges), timed.
        G, _ = collision_rows(limits, conf, dt)
        if G is not None and len(G) >= BUSY_ROWS:
            rows.append(len(G))

            def ours_once():
                _force_evaluation(limits)
                collision_rows(limits, conf, dt)

            ours.append(_time(ours_once))
            theirs.append(
                _time(
                    lambda: [
                        mink.CollisionAvoidanceLimit.compute_qp_inequalities(lim, conf, dt)
                        for lim in limits
                    ]
                )
            )
            calls.append(_time(_mujoco_queries(limits, conf.data)))
        ctrl.step(twist, dt)
    if not rows:
        return None
    return CollisionFloor(
        len(rows),
        float(np.median(rows)),
        float(np.median(ours)),
        float(np.median(theirs)),
        float(np.median(calls)),
    )


def print_floor(floor: CollisionFloor | None, full_median: float, n_steps: int) -> None:
    """The floor line of the bench, against the full-safety step's median [us]."""
    if floor is None:
        print("  Collision floor: no step of the stream has many collision rows.")
        return
    share = 100.0 * floor.busy_steps / n_steps
    print(
        f"  Collision floor: {floor.busy_steps} steps ({share:.1f} % of the stream) carry "
        f">= {BUSY_ROWS} collision rows (median {floor.rows:.0f}); their rows cost "
        f"{floor.ours:.0f} us here, {floor.mink:.0f} us through mink's own "
        f"CollisionAvoidanceLimit, {floor.mujoco_calls:.0f} us in MuJoCo's calls alone.\n"
        f"  A full-safety step costs {full_median:.0f} us (median): with mink's limit a "
        f"busy step costs at least {(full_median + floor.mink) / full_median:.2f}x that, "
        f"with MuJoCo's calls alone {(full_median + floor.mujoco_calls) / full_median:.2f}x "
        "(isolated timings: in a step, with cold caches, more)."
    )
