"""Collision avoidance for the Panda: hand and fingers vs the floor, and self-collision.

Pairs (collision meshes of these bodies):

- floor vs link4, link5, link6, link7, hand, fingers: kept ``FLOOR_MIN_DISTANCE``
  (2 cm) above the floor;
- link6, link7, hand, fingers vs link0, link1, link2, link3 (the wrist folding back
  onto the base and shoulder), and hand, fingers vs link4: kept ``SELF_MIN_DISTANCE``
  (1.5 cm) apart.

Adjacent links (parent-child) are skipped by mink. Constraints become active within
``DETECTION_DISTANCE`` (8 cm).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mink
import mujoco
import numpy as np

if TYPE_CHECKING:
    from controller.robot import Robot

FLOOR_MIN_DISTANCE = 0.02
SELF_MIN_DISTANCE = 0.015
DETECTION_DISTANCE = 0.08
GAIN = 0.1
"""Fraction of the remaining gap a pair may close per step: the approach slows
smoothly (about 10 % per step), so braking stays within the acceleration limits."""
NEAR_DISTANCE = 0.04
"""Closer than this [m] the step status says "near collision"."""


class CollisionLimit(mink.CollisionAvoidanceLimit):
    """``mink.CollisionAvoidanceLimit`` in mink's displacement units, with distances.

    mink's limit returns ``h = gain (d - d_min) / dt``, a normal *velocity* bound,
    while ``build_ik``'s variable is the displacement ``dq = v dt`` (as in
    ``ConfigurationLimit``); this subclass multiplies ``h`` by ``dt`` so each step
    closes at most ``gain`` of the remaining gap. It also records the smallest
    distance among the pairs within detection range (``min_distance`` [m], inf if none).
    """

    min_distance: float = float("inf")

    def compute_qp_inequalities(
        self, configuration: mink.Configuration, dt: float
    ) -> mink.Constraint:
        """Rows ``G dq <= h`` with ``h`` in [m] of normal displacement (inactive if no
        pair is within detection range: mink's own broadphase decides).
        """
        if len(self._broadphase_survivors(configuration.data)) == 0:
            self.min_distance = float("inf")
            return mink.Constraint()
        G, h = super().compute_qp_inequalities(configuration, dt)
        finite = np.isfinite(h)
        h = np.where(finite, (h - self.bound_relaxation) * dt + self.bound_relaxation, h)
        if finite.any():
            gap = (h[finite] - self.bound_relaxation) / self.gain
            self.min_distance = float(gap.min()) + self.minimum_distance_from_collisions
        else:
            self.min_distance = float("inf")
        return mink.Constraint(G=G, h=h)


def _collision_geoms(model, bodies: list[str]) -> list[int]:
    """Collision meshes of the bodies (the fingertip pad boxes, inside the finger
    meshes, are left out: they matter for grasping, not for avoidance).
    """
    ids = []
    for b in bodies:
        for g in mink.get_body_geom_ids(model, model.body(b).id):
            collides = model.geom_contype[g] or model.geom_conaffinity[g]
            if collides and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
                ids.append(int(g))
    return ids


def make_collision_limits(robot: Robot) -> list[CollisionLimit]:
    """Floor and self-collision limits for the Panda (empty for other robots)."""
    if robot.name != "panda":
        return []
    m = robot.model
    fingers = ["left_finger", "right_finger"]
    floor = [m.geom("floor").id]
    near_floor = _collision_geoms(m, ["link4", "link5", "link6", "link7", "hand", *fingers])
    wrist = _collision_geoms(m, ["link6", "link7", "hand", *fingers])
    base = _collision_geoms(m, ["link0", "link1", "link2", "link3"])
    hand = _collision_geoms(m, ["hand", *fingers])
    link4 = _collision_geoms(m, ["link4"])
    return [
        CollisionLimit(
            m,
            [(near_floor, floor)],
            gain=GAIN,
            minimum_distance_from_collisions=FLOOR_MIN_DISTANCE,
            collision_detection_distance=DETECTION_DISTANCE,
        ),
        CollisionLimit(
            m,
            [(wrist, base), (hand, link4)],
            gain=GAIN,
            minimum_distance_from_collisions=SELF_MIN_DISTANCE,
            collision_detection_distance=DETECTION_DISTANCE,
        ),
    ]
