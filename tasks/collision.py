"""Collision avoidance: the floor and self-collision, from groups of bodies given as data.

Each robot's registry entry lists :class:`CollisionGroup` s (e.g. on the Panda: links
4-7, hand and fingers vs the floor, kept ``FLOOR_MIN_DISTANCE`` (2 cm) above it; wrist,
hand and fingers vs links 0-3 and hand vs link 4, kept ``SELF_MIN_DISTANCE`` (1.5 cm)
apart). A group's pairs are the colliding geoms of its bodies (meshes only where the
entry says so: the Panda's fingertip pads matter for grasping, not avoidance).

Adjacent links (parent-child) are skipped by mink. Constraints become active within
``DETECTION_DISTANCE`` (12 cm), widened by the stopping distance at the current speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mink
import mujoco
import numpy as np
from mink.limits.collision_avoidance_limit import compute_contact_normal_jacobian

from .arm import Arm
from .contact_jacobian import ContactRows
from .jit import compiled, mj_geomDistance


@dataclass(frozen=True)
class CollisionGroup:
    """Pairs between the colliding geoms of two sets of bodies (or named geoms)."""

    bodies: tuple[str, ...]
    """Bodies on one side (their colliding geoms)."""
    against_bodies: tuple[str, ...] = ()
    """Bodies on the other side."""
    against_geoms: tuple[str, ...] = ()
    """Named geoms on the other side (e.g. "floor")."""
    min_distance: float = 0.015
    """Distance kept between the two sides [m]."""


FLOOR_MIN_DISTANCE = 0.02
SELF_MIN_DISTANCE = 0.015
DETECTION_DISTANCE = 0.12
BRAKING_DECELERATION = 1.0
"""Deceleration [m/s^2] the approach to a collision is planned with."""
GAIN = 0.1
"""Fraction of the remaining gap a pair may close per step: the approach slows
smoothly (about 10 % per step), so braking stays within the acceleration limits."""
NEAR_DISTANCE = 0.04
NEAR_COLLISION_SPEEDS = (0.25, 0.6)
"""Cartesian speed caps [m/s, rad/s] within SPEED_CAP_DISTANCE of a collision."""
SPEED_CAP_DISTANCE = 0.10
"""Closer than this [m] the command is capped to NEAR_COLLISION_SPEEDS."""
"""Closer than this [m] the step status says "near collision"."""
CERTIFY_RANGE = 0.15
"""How far beyond the detection distance [m] a full evaluation measures, so that the
next steps can be certified out of range without one (see :class:`CollisionLimit`).
Wider: fewer evaluations, each with more distance queries (bench stream, Panda: 5 cm
skips 84 % of evaluations, 15 cm 89 %, 25 cm 89 %)."""
DISTANCE_TOLERANCE = 1e-6
"""Allowance for mj_geomDistance's numerical error in a certificate [m]."""
RECOVERY_SPEED = 0.05
"""Fastest separation [m/s] demanded of a pair inside its margin (it moves apart by GAIN
of the deficit per step, up to this). Measured in a 30-minute soak without it: a 0.5
rad/s rotation held with link 6 at the floor, each row satisfied to first order, carried
the link 6 mm into the floor (the mesh's nearest vertex kept changing)."""
SLACK_BAND = 0.005
"""Margin slack [m] reaches the pairs within this distance of their margin (all of it
at the margin or inside, none from this far out). Measured in a 30-minute UR5e soak
with the slack given to every pair: a conflict at the floor margin let a self-collision
pair 2 cm off its margin approach at 80 mm/s, faster than the arm could brake (0.4 mm
contact)."""
BATCH_MIN_PAIRS = 4
"""From this many pairs in range on (over a robot's limits), their rows are built in one
batch (:class:`~tasks.contact_jacobian.ContactRows`: from ``mj_comPos``'s dof motions,
no Jacobian call) instead of mink's two ``mj_jac`` per pair (measured on the Panda with
the numpy batch: 5 us per pair against 16 us plus 0.5 per pair batched). The compiled
batch costs less from one pair on (counted: about 45 k instructions a pair through mink,
12 k plus a little per pair batched); below 4 the rows stay mink's own, which every
trajectory and soak was validated with (the two differ by rounding)."""


_NO_PAIRS = np.zeros(0, dtype=int)
_NO_PAIRS.setflags(write=False)
_NO_ROWS = mink.Constraint()
"""What a limit with no pair in range returns (inactive; shared, never modified)."""


class GeomMotion:
    """Upper bounds on how fast geoms moved over the last step [m/s].

    Per geom: its centre's displacement plus its bounding radius times the angle it
    turned, with a 2x margin; a limit takes the largest over its own geoms. Computed once
    per configuration for the union of the limits' geoms (a second limit, or a re-solve
    within the step, reuses it).
    """

    def __init__(self, model: mujoco.MjModel, geoms: np.ndarray):
        self.geoms = np.asarray(geoms, dtype=np.intp)
        # |R - R'|_F = 2 sqrt(2) sin(angle / 2): scaled so a row holds r * angle.
        self._rot_scale = model.geom_rbound[self.geoms] / np.sqrt(2.0)
        n = len(self.geoms)
        self._buffers = [np.empty((n, 12)) for _ in range(2)]
        """Two state buffers (this step's, last step's): per geom its centre [m] and its
        scaled orientation."""
        self._current = 0
        self._has_prev = False
        """Whether the other buffer holds last step's geom positions and orientations."""
        self._q_prev = b""
        """The configuration the estimate is for (its bytes: a cheap exact comparison)."""
        self._squared = np.zeros(len(self.geoms))
        """Per geom: the squared change of its row over the last step."""
        self.updates = 0
        """Configurations estimated since the last reset (the first has no motion)."""
        self.epoch = 0
        """Resets so far."""
        self._sets: list[np.ndarray] = []
        """Rows of each registered set of geoms (two per limit: its pairs' two sides)."""
        self._gather = _NO_PAIRS
        self._starts = _NO_PAIRS
        self._maxima_out = np.zeros(0)
        self._maxima: list[float] = []
        """Per registered set: the largest squared row change of the last step."""
        self._speeds: list[float] = []
        self._speeds_dt: float | None = None
        """The step ``_speeds`` were computed for (None: not since the last update)."""

    def reset(self) -> None:
        """Forget the previous positions (after a jump in configuration)."""
        self._has_prev = False
        self._q_prev = b""
        self.updates = 0
        self.epoch += 1

    def register(self, geoms: np.ndarray) -> int:
        """Add a set of this estimate's geoms (one side of a limit's pairs); its number
        indexes :meth:`speeds`.
        """
        self._sets.append(np.searchsorted(self.geoms, geoms))
        self._gather = np.concatenate(self._sets).astype(np.intp)
        self._starts = np.cumsum([0] + [len(rows) for rows in self._sets]).astype(np.intp)
        self._maxima_out = np.zeros(len(self._sets))
        # The new set's, for the configuration last estimated:
        _set_maxima(self._squared, self._gather, self._starts, self._maxima_out)
        self._maxima = self._maxima_out.tolist()
        self._speeds_dt = None
        return len(self._sets) - 1

    def speeds(self, configuration: mink.Configuration, dt: float) -> list[float]:
        """The bound of every registered set (by number) for the step of ``dt`` [s] that
        led to ``configuration`` [m/s]; computed once per configuration.
        """
        q = configuration.data.qpos.tobytes()
        if q != self._q_prev:
            self._update(configuration, q)
        if dt != self._speeds_dt:
            # sqrt(a^2 + b^2) >= (a + b) / sqrt(2): the sqrt(2) keeps it an upper bound.
            self._speeds = [2.0 * math.sqrt(2.0 * m) / dt for m in self._maxima]
            self._speeds_dt = dt
        return self._speeds

    def _update(self, configuration: mink.Configuration, q: bytes) -> None:
        """Estimate for ``configuration`` (``q``: its qpos bytes)."""
        data = configuration.data
        _geom_motion(
            data.geom_xpos,
            data.geom_xmat,
            self.geoms,
            self._rot_scale,
            self._buffers[self._current],
            self._buffers[1 - self._current],
            self._has_prev,
            self._squared,
            self._gather,
            self._starts,
            self._maxima_out,
        )
        self._maxima = self._maxima_out.tolist()
        self._speeds_dt = None
        self._has_prev = True
        self._current = 1 - self._current  # this state is the next one's previous
        self._q_prev = q
        self.updates += 1


@compiled("void(float64[:], intp[:], intp[:], float64[:])")
def _set_maxima(squared, gather, starts, out):
    """Per registered set ``k`` (the rows ``gather[starts[k]:starts[k + 1]]``): its largest
    ``squared`` into ``out[k]``.
    """
    for k in range(out.shape[0]):
        largest = squared[gather[starts[k]]]
        for j in range(starts[k] + 1, starts[k + 1]):
            value = squared[gather[j]]
            if value > largest:
                largest = value
        out[k] = largest


@compiled(
    "void(float64[:, :], float64[:, :], intp[:], float64[:], float64[:, :], float64[:, :],"
    " boolean, float64[:], intp[:], intp[:], float64[:])"
)
def _geom_motion(xpos, xmat, geoms, rot_scale, state, previous, has_prev, squared, gather, starts,
                 maxima):  # fmt: skip
    """:meth:`GeomMotion._update`: per geom its row (centre, orientation times
    ``rot_scale``) into ``state``, its squared change from ``previous`` (if ``has_prev``,
    else 0) into ``squared``, then every set's largest into ``maxima``. The change's 12
    squares are summed in numpy's order (``sum(axis=1)``'s pairwise sum: eight partial
    sums, paired, then the last four), so the same floats as numpy's.
    """
    c = np.empty(12)
    for r in range(geoms.shape[0]):
        g = geoms[r]
        for k in range(3):
            state[r, k] = xpos[g, k]
        for k in range(9):
            state[r, 3 + k] = xmat[g, k] * rot_scale[r]
        if not has_prev:
            squared[r] = 0.0
            continue
        for k in range(12):
            d = state[r, k] - previous[r, k]
            c[k] = d * d
        total = ((c[0] + c[1]) + (c[2] + c[3])) + ((c[4] + c[5]) + (c[6] + c[7]))
        for k in range(8, 12):
            total += c[k]
        squared[r] = total
    _set_maxima(squared, gather, starts, maxima)


@dataclass
class PairsInRange:
    """What a limit measured for its pairs in range (one entry per pair)."""

    pairs: np.ndarray
    """Indices into the limit's ``geom_id_pairs``."""
    witnesses: np.ndarray
    """(k, 6) mj_geomDistance's witness points [m], world frame (a view: valid until the
    limit measures again)."""
    dist: np.ndarray
    """Distances [m] (negative: penetration)."""
    h: np.ndarray
    """(k,) bounds of the rows ``G dq <= h`` [m of normal displacement]."""


class CollisionLimit(mink.CollisionAvoidanceLimit):
    """``mink.CollisionAvoidanceLimit`` in mink's displacement units, braking-aware.

    mink's limit returns ``h = gain (d - d_min) / dt``, a normal *velocity* bound,
    while ``build_ik``'s variable is the displacement ``dq = v dt`` (as in
    ``ConfigurationLimit``); this subclass multiplies ``h`` by ``dt`` so each step
    closes at most ``gain`` of the remaining gap, and further caps the approach so it
    can always brake at ``BRAKING_DECELERATION`` (discrete braking curve). The
    detection distance grows with the arm's speed (``set_speed``), so a fast approach
    is seen while it can still stop smoothly. It records the smallest distance among
    the pairs in range (``min_distance`` [m], inf if none).

    Certified skips: a full evaluation measures every pair out to ``CERTIFY_RANGE`` past
    the detection distance, which gives a lower bound on the smallest distance over all
    pairs (the nearest measured, or the range: a pair the broadphase drops at that margin
    is farther; where pairs were in range the step before, the pairs only that wider range
    keeps are measured only if none is in range now: otherwise the nearest pair in range
    is the bound already). While the arm moves, each new configuration lowers the bound
    by how far the pair distances can have changed: a point of a geom moves at most
    |dc| + r |dR| <= 2 sqrt(S) of its motion row S, and a pair distance changes by at most
    what its two geoms moved, so by the fastest geom on the pairs' first side plus the
    fastest on their second (on the Panda the floor, or the slow upper links, against
    the hand). While the bound stays at or above the detection distance, no pair can be
    in range: the step returns no rows without a broadphase or a distance query, the
    same rows a full evaluation would return. The same per pair: each evaluation leaves a
    lower bound on every pair's distance (the distance measured, or the broadphase's
    margin for a pair it drops), lowered with the limit's bound; while pairs are in range,
    a step measures only the pairs whose own bound is within the detection distance, in
    the broadphase's order, without a broadphase (a superset of the pairs in range: the
    same rows).

    Rows: mink's ``compute_contact_normal_jacobian`` for a few pairs in range; from
    ``BATCH_MIN_PAIRS`` on (a fast arm widens the detection range to every pair) the
    same rows, up to rounding, from the dof motions in one batch. A step builds the rows
    of all of a robot's limits in one such batch (:func:`collision_rows` on what each
    limit's :meth:`measure` found).
    """

    min_distance: float = float("inf")
    braking_deceleration: float = BRAKING_DECELERATION
    """Deceleration [m/s^2] the approach is planned with (lower for arms with low joint
    acceleration limits)."""
    base_detection_distance: float = DETECTION_DISTANCE
    recover: bool = True
    """Inside a margin, demand separation (``RECOVERY_SPEED``); False: mink's rule, no
    further approach (what the controller falls back to when the separation cannot be had
    within the acceleration limits, and what holds and slackened margins use)."""
    margin_slack: float = 0.0
    """How much of the minimum distance [m] the approach may use this step (0 normally;
    the controller raises it only when the limits conflict, never to the full margin),
    for the pairs at their margin (see ``SLACK_BAND``)."""
    active_pairs: np.ndarray = np.zeros(0, dtype=int)
    """Indices into ``geom_id_pairs`` of the rows the last call returned."""
    motion: GeomMotion | None = None
    """The speed estimate of this limit's geoms (shared by the limits of one robot)."""
    _motion_set: tuple[GeomMotion, int, int] | None = None
    """The estimate this limit's geoms are registered with, and the numbers there of the
    sets of its pairs' first and second geoms."""
    certify: bool = True
    """Skip the evaluation on steps certified out of range (False: always evaluate)."""
    skipped: int = 0
    """Evaluations skipped by a certificate."""
    _bound: float = -math.inf
    """Lower bound on the smallest pair distance at the current configuration [m]."""
    _travel: float = 0.0
    """How far any pair distance can have shrunk since the bounds were last unknown [m]
    (the steps' closing bounds, summed)."""
    _keys_known: bool = False
    """Whether every pair's ``_pair_keys`` entry is known (an evaluation since then)."""
    _seen: tuple[int, int] = (-1, -1)
    """(epoch, updates) of the motion estimate when the bound was last brought forward."""
    _speed: float = 0.0
    """Speed bound of the fastest geom [m/s] (what the detection distance widens with)."""
    _closing: float = 0.0
    """Bound on how fast any pair distance changed over the last step [m/s]."""

    def __init__(self, model: mujoco.MjModel, *args, **kwargs):
        super().__init__(model, *args, **kwargs)
        self._pair_bodies = model.geom_bodyid[np.array(self.geom_id_pairs, dtype=int)].reshape(
            -1, 2
        )
        """Per pair: the bodies of its two geoms."""
        n_pairs = len(self.geom_id_pairs)
        self._geom_pairs = np.array(self.geom_id_pairs, dtype=np.int32).reshape(-1, 2)
        """Per pair: its two geoms (C ints, for the compiled queries)."""
        self._witnesses = np.empty((n_pairs, 6))
        """mj_geomDistance's witness points, one row per pair in range."""
        self._distances = np.empty(n_pairs)
        """The distances [m] of the pairs in range, in the order of ``_in_range``."""
        self._in_range = np.empty(n_pairs, dtype=np.intp)
        """The pairs in range (indices into ``geom_id_pairs``)."""
        self._survivor_buffer = np.empty(n_pairs, dtype=np.intp)
        """The broadphase's survivors."""
        self._make_views()
        self._pair_keys = np.full(n_pairs, -math.inf)
        """Per pair: a lower bound on its distance when last evaluated, plus ``_travel``
        then [m]; minus ``_travel`` now, a lower bound on its distance now."""
        self._broadphase_order = np.concatenate([self._keep_idx, self._ss_idx, self._pg_idx])
        """Every pair, in the order the broadphase returns its survivors."""
        self.contact_rows = ContactRows(model)
        """Batched rows (one instance serves the limits of one robot: ``share_contact_rows``)."""
        self._pair_numbers = self._register_pairs()
        """Per pair: its number among ``contact_rows``' registered pairs."""
        self._pg_fixed: tuple[np.ndarray, np.ndarray] | None = None
        """Where every plane of the plane-geom pairs is fixed to the world (the floor): their
        positions and normals (z axes), the same numbers every configuration has (the
        model's geoms are never moved at run time); None: read them every call."""
        if self._pg_idx.size and not model.geom_bodyid[self._pg_plane].any():
            data = mujoco.MjData(model)
            mujoco.mj_kinematics(model, data)
            self._pg_fixed = (
                data.geom_xpos[self._pg_plane].copy(),
                data.geom_xmat[self._pg_plane][:, 2::3].copy(),
            )

    def _make_views(self) -> None:
        self._model_address = self.model._address
        """The structs' addresses for the compiled queries (a copy's are its own)."""
        self._witness_address = self._witnesses.ctypes.data
        self._data_seen: mujoco.MjData | None = None
        self._data_address = 0

    def __setstate__(self, state: dict) -> None:
        # copy.deepcopy and pickle copy the structs: take the copies' addresses.
        self.__dict__.update(state)
        self._make_views()

    def _register_pairs(self) -> np.ndarray:
        first = self.contact_rows.add_pairs(self._pair_bodies)
        return np.arange(first, first + len(self._pair_bodies))

    def share_contact_rows(self, rows: ContactRows) -> None:
        """Build this limit's batched rows with ``rows`` (shared by the limits of one
        robot, so that :func:`collision_rows` builds theirs in one batch).
        """
        self.contact_rows = rows
        self._pair_numbers = self._register_pairs()

    def geoms(self) -> np.ndarray:
        """The geoms of this limit's pairs (sorted, unique)."""
        return np.unique(np.array(self.geom_id_pairs, dtype=int).ravel())

    def register_motion(self, motion: GeomMotion) -> None:
        """Take ``motion`` as this limit's speed estimate (it must cover its geoms)."""
        pairs = np.array(self.geom_id_pairs, dtype=int).reshape(-1, 2)
        first, second = (motion.register(np.unique(side)) for side in pairs.T)
        self.motion, self._motion_set = motion, (motion, first, second)

    def _update_detection_distance(self, configuration: mink.Configuration, dt: float) -> None:
        """Widen the detection range by the stopping distance of the fastest geom."""
        if self.motion is None:
            self.motion = GeomMotion(self.model, self.geoms())
        if self._motion_set is None or self._motion_set[0] is not self.motion:
            self.register_motion(self.motion)
        motion, first, second = self._motion_set
        speeds = motion.speeds(configuration, dt)
        speed_first, speed_second = speeds[first], speeds[second]
        speed = max(speed_first, speed_second)
        # A point of a geom moved at most speed * dt / sqrt(2) (2 sqrt(S) of its row).
        self._closing = (speed_first + speed_second) / math.sqrt(2.0)
        self._speed = speed
        stop = speed * speed / (2.0 * self.braking_deceleration)
        self.collision_detection_distance = self.base_detection_distance + stop + 2.0 * speed * dt

    def _bring_bound_forward(self, dt: float) -> None:
        """Lower the bound by the motion to this configuration (once per configuration;
        unknown after a reset of the motion estimate or a configuration not seen).
        """
        seen = (self.motion.epoch, self.motion.updates)
        if seen == (self._seen[0], self._seen[1] + 1):
            shrink = self._closing * dt
            self._bound -= shrink
            self._travel += shrink
        elif seen != self._seen:
            self._forget_bounds()
        self._seen = seen

    def _forget_bounds(self) -> None:
        """Make the limit's bound and every pair's unknown (the next evaluation is full)."""
        self._bound = -math.inf
        self._travel = 0.0
        self._keys_known = False

    def _broadphase_survivors(self, data: mujoco.MjData, margin: float | None = None) -> np.ndarray:
        """The broadphase of mink's limit (bounding spheres, planes by signed distance;
        the same survivors, in the same order), compiled. ``margin`` [m]: the detection
        distance by default.
        """
        if margin is None:
            margin = self.collision_detection_distance
        if self._pg_fixed is not None:
            plane, normal = self._pg_fixed
        elif self._pg_idx.size:
            plane = data.geom_xpos[self._pg_plane]
            normal = data.geom_xmat[self._pg_plane][:, 2::3]  # z axis: columns 2, 5, 8
        else:
            plane = normal = _NO_PLANES
        found = _survivors(
            data.geom_xpos,
            self._keep_idx,
            self._ss_idx,
            self._ss_g1,
            self._ss_g2,
            self._ss_rsum,
            self._pg_idx,
            self._pg_other,
            plane,
            normal,
            self._pg_rother,
            margin,
            self._survivor_buffer,
        )
        return self._survivor_buffer[:found].copy()

    def reset_motion(self) -> None:
        """Forget the previous geom positions (after a jump in configuration)."""
        if self.motion is not None:
            self.motion.reset()
        self._forget_bounds()

    def compute_qp_inequalities(
        self, configuration: mink.Configuration, dt: float
    ) -> mink.Constraint:
        """Rows ``G dq <= h``, one per pair within detection range, ``h`` in [m] of
        normal displacement (no rows, an inactive constraint, if no pair is in range).

        mink's rows, built only for the pairs its broadphase keeps and mj_geomDistance
        finds in range: the same ``G`` row (the contact normal Jacobian, signed) and the
        distance it measured, instead of a row for every pair with ``h = inf`` for the
        pairs out of range.
        """
        measured = self.measure(configuration, dt)
        if measured is None:
            return _NO_ROWS
        rows = self._rows(configuration.data, measured.pairs, measured.witnesses, measured.dist)
        return mink.Constraint(G=rows, h=measured.h)

    def measure(self, configuration: mink.Configuration, dt: float) -> PairsInRange | None:
        """The pairs in range with their distances, witness points and bounds ``h``
        (None if no pair is in range): everything of :meth:`compute_qp_inequalities`
        but the rows, which :func:`collision_rows` builds for several limits at once.
        """
        self._update_detection_distance(configuration, dt)
        distmax = self.collision_detection_distance
        if self.certify:
            self._bring_bound_forward(dt)
            if self._bound - DISTANCE_TOLERANCE >= distmax:  # no pair can be in range
                self.skipped += 1
                self.active_pairs = _NO_PAIRS
                self.min_distance = float("inf")
                return None
        reach = distmax + CERTIFY_RANGE if self.certify else distmax
        data = configuration.data
        if data is not self._data_seen:
            self._data_seen, self._data_address = data, data._address
        # Where pairs were in range last time, the pairs that can be in range first: the
        # pairs only the certificate's reach keeps are farther than any pair in range (the
        # nearest in range is the bound then) and need measuring only if none is.
        # Otherwise all at once (one broadphase). The same rows and bound either way.
        first = distmax if self.active_pairs.size else reach
        keys, travel = self._pair_keys, self._travel
        if first < reach and self._keys_known:
            # Pairs in range last time: the pairs whose own bound is below the detection
            # distance, in the broadphase's order, instead of a broadphase (a superset
            # of the pairs in range: the same rows).
            order = self._broadphase_order
            near = order[keys[order] < distmax + travel + DISTANCE_TOLERANCE]
        else:
            near = self._broadphase_survivors(data, first)
            keys[:] = first + travel  # every pair the broadphase drops is farther
            self._keys_known = True
        # A pair the broadphase drops at this margin is farther than ``reach``.
        found, nearest = self._query(near, reach, distmax - 1e-12, reach, True)
        if not found and first < reach:  # the certificate's pairs, for the bound alone
            farther = self._broadphase_survivors(data, reach)
            measured = np.zeros(len(keys), dtype=bool)
            measured[near] = True
            _, nearest = self._query(farther[~measured[farther]], reach, -math.inf, nearest, False)
        self._bound = nearest
        if not found:
            self.active_pairs = _NO_PAIRS
            self.min_distance = float("inf")
            return None
        pairs, distances = self._in_range[:found].copy(), self._distances[:found].copy()
        self.active_pairs = pairs
        self.min_distance = float(distances.min())
        return PairsInRange(pairs, self._witnesses[:found], distances, self.bounds(distances, dt))

    def _query(
        self, pairs: np.ndarray, reach: float, out_of_range: float, nearest: float, witnesses: bool
    ) -> tuple[int, float]:
        """Measure ``pairs`` (their own bounds kept in ``_pair_keys``), exactly below
        ``reach`` [m] (else ``reach``: bit-identical to a query capped at the detection
        distance); those nearer than ``out_of_range`` [m] go to ``_in_range`` and
        ``_distances`` (with their witness points, if asked). Returns how many, and the
        nearest distance [m], ``nearest`` if none is nearer.
        """
        return _query_pairs(
            self._model_address,
            self._data_address,
            self._geom_pairs,
            pairs,
            reach,
            out_of_range,
            self._travel,
            self._pair_keys,
            self._witness_address,
            witnesses,
            self._distances,
            self._in_range,
            nearest,
        )

    def bounds(self, distances: np.ndarray, dt: float) -> np.ndarray:
        """The bounds ``h`` [m of normal displacement] of the rows of pairs at
        ``distances`` [m], for a step of ``dt`` [s]: each pair closes at most ``gain`` of
        its gap, and no faster than it can brake from (``braking_speed`` of the gap at
        ``braking_deceleration``, the same operations on floats, compiled:
        ``tests/test_collision.py`` holds the two equal, bit for bit).
        """
        # Inside the margin mink allows no further approach; first order that still lets
        # a rotating mesh creep in (its nearest vertex changes under the row), so here
        # the pair must move apart by GAIN of the deficit per step, at most
        # RECOVERY_SPEED (unless the controller had to drop that: see ``recover``).
        h = np.empty(len(distances))
        _bounds(
            np.asarray(distances, dtype=float),
            self.minimum_distance_from_collisions,
            self.margin_slack,
            self.gain,
            self.braking_deceleration * dt,  # braking_speed's: speed lost per step
            dt,
            -RECOVERY_SPEED * dt if self.recover else 0.0,
            self.bound_relaxation,
            h,
        )
        return h

    def _rows(
        self, data: mujoco.MjData, pairs: np.ndarray, witnesses: np.ndarray, dist: np.ndarray
    ) -> np.ndarray:
        """Contact normal Jacobian rows (k, nv) of the pairs at their witness points (k, 6),
        with mink's sign (``G dq <= h`` keeps a pair at distance ``dist`` apart).
        """
        sign = _mink_sign(dist)
        if len(pairs) >= BATCH_MIN_PAIRS:
            numbers = self._pair_numbers
            return self.contact_rows.rows(data, numbers[pairs], witnesses, sign)
        model, normal, jac1, jac2 = self.model, self._normal, self._jac1, self._jac2
        rows = np.array(
            [
                compute_contact_normal_jacobian(
                    model, data, *self.geom_id_pairs[idx], fromto, normal, jac1, jac2
                )
                for idx, fromto in zip(pairs, witnesses, strict=True)
            ]
        )
        rows *= np.reshape(sign, (-1, 1))
        return rows


def collision_rows(
    limits: list[CollisionLimit], configuration: mink.Configuration, dt: float
) -> tuple[np.ndarray, np.ndarray] | tuple[None, None]:
    """``G dq <= h`` of several limits (None, None: no pair in range): the rows each
    limit's ``compute_qp_inequalities`` returns, stacked, with the rows of limits sharing
    one :class:`ContactRows` (``share_contact_rows``) built in one batch once they reach
    ``BATCH_MIN_PAIRS`` together.
    """
    measured = [(lim, m) for lim in limits if (m := lim.measure(configuration, dt)) is not None]
    if not measured:
        return None, None
    data = configuration.data
    if len(measured) == 1:
        lim, m = measured[0]
        return lim._rows(data, m.pairs, m.witnesses, m.dist), m.h
    shared = measured[0][0].contact_rows
    dist = np.concatenate([m.dist for _, m in measured])
    h = np.concatenate([m.h for _, m in measured])
    if len(dist) >= BATCH_MIN_PAIRS and all(lim.contact_rows is shared for lim, _ in measured):
        numbers = np.concatenate([lim._pair_numbers[m.pairs] for lim, m in measured])
        witnesses = np.concatenate([m.witnesses for _, m in measured])
        return shared.rows(data, numbers, witnesses, _mink_sign(dist)), h
    G = np.concatenate([lim._rows(data, m.pairs, m.witnesses, m.dist) for lim, m in measured])
    return G, h


ROW_BYTES = 6 * 8
"""One row of witness points (6 doubles) [bytes]."""
_NO_PLANES = np.zeros((0, 3))


@compiled(
    "intp(float64[:, :], intp[:], intp[:], intp[:], intp[:], float64[:], intp[:], intp[:],"
    " float64[:, :], float64[:, :], float64[:], float64, intp[:])"
)
def _survivors(
    xpos,
    keep,
    ss_idx,
    ss_g1,
    ss_g2,
    ss_rsum,
    pg_idx,
    pg_other,
    plane,
    normal,
    pg_rother,
    margin,
    out,
):
    """:meth:`CollisionLimit._broadphase_survivors` into ``out``, returning how many: the
    pairs ``keep``, then the sphere pairs whose centres (``xpos``) are within their radii
    ``ss_rsum`` plus ``margin`` [m], then the plane pairs whose other geom's centre is within
    its radius plus ``margin`` above its plane (the same sums as numpy's, in its order).
    """
    found = 0
    for idx in keep:
        out[found] = idx
        found += 1
    for i in range(ss_idx.shape[0]):
        a, b = ss_g1[i], ss_g2[i]
        d0 = xpos[a, 0] - xpos[b, 0]
        d1 = xpos[a, 1] - xpos[b, 1]
        d2 = xpos[a, 2] - xpos[b, 2]
        bound = ss_rsum[i] + margin
        if d0 * d0 + d1 * d1 + d2 * d2 <= bound * bound:
            out[found] = ss_idx[i]
            found += 1
    for i in range(pg_idx.shape[0]):
        g = pg_other[i]
        height = (xpos[g, 0] - plane[i, 0]) * normal[i, 0]
        height += (xpos[g, 1] - plane[i, 1]) * normal[i, 1]
        height += (xpos[g, 2] - plane[i, 2]) * normal[i, 2]
        if height <= margin + pg_rother[i]:
            out[found] = pg_idx[i]
            found += 1
    return found


@compiled(
    "Tuple((intp, float64))(intp, intp, int32[:, :], intp[:], float64, float64, float64,"
    " float64[:], intp, boolean, float64[:], intp[:], float64)"
)
def _query_pairs(
    model,
    data,
    geom_pairs,
    pairs,
    reach,
    out_of_range,
    travel,
    keys,
    fromto,
    witnesses,
    distances,
    in_range,
    nearest,
):
    """:meth:`CollisionLimit._query`'s loop; ``model``, ``data`` and ``fromto`` (n, 6)
    addresses: the structs' and the witness points' rows, written in the order of
    ``in_range`` if ``witnesses``.
    """
    found = 0
    for idx in pairs:
        witness = fromto + found * ROW_BYTES if witnesses else 0
        dist = mj_geomDistance(model, data, geom_pairs[idx, 0], geom_pairs[idx, 1], reach, witness)
        keys[idx] = dist + travel
        if dist < nearest:
            nearest = dist
        if dist >= out_of_range:
            continue
        distances[found] = dist
        in_range[found] = idx
        found += 1
    return found, nearest


@compiled(
    "void(float64[:], float64, float64, float64, float64, float64, float64, float64, float64[:])"
)
def _bounds(distances, d_min, slack, gain, step, dt, recovery, relaxation, out):
    """:meth:`CollisionLimit.bounds` into ``out``: ``step`` [m/s] is the speed braking
    takes off per step, ``recovery`` [m] the least a pair inside its margin must move
    apart (0: none), ``relaxation`` [m] added to every bound.
    """
    per_step = step * dt
    for i in range(distances.shape[0]):
        gap = distances[i] - d_min
        if slack:
            # Only the pairs at their margin eat into it (fading out over SLACK_BAND):
            # slack for every pair would loosen the braking curve of pairs still
            # approaching, and they would arrive faster than the arm can brake.
            fade = 1.0 - gap / SLACK_BAND
            if 0.0 > fade:
                fade = 0.0
            if fade > 1.0:
                fade = 1.0
            gap += slack * fade
        m = 0.5 * (math.sqrt(1.0 + 8.0 * (0.0 if 0.0 > gap else gap) / per_step) - 1.0)
        braking = math.floor(m) * step * dt
        bound = gain * gap
        if braking < bound:
            bound = braking
        if recovery > bound:
            bound = recovery
        out[i] = bound + relaxation


def _mink_sign(dist: np.ndarray) -> np.ndarray:
    """Mink's row sign: ``G dq <= h`` keeps a pair at distance ``dist`` [m] apart ((k,),
    or one number (1,) for all rows where no pair penetrates, the usual case).
    """
    if dist.min() >= 0:
        return _APART
    return np.where(dist >= 0, -1.0, 1.0)


_APART = np.array([-1.0])


def _collision_geoms(model, bodies: tuple[str, ...], meshes_only: bool) -> list[int]:
    """Colliding geoms of the bodies (meshes only if asked: the Panda's fingertip pad
    boxes, inside the finger meshes, matter for grasping, not for avoidance).
    """
    ids = []
    for b in bodies:
        for g in mink.get_body_geom_ids(model, model.body(b).id):
            collides = model.geom_contype[g] or model.geom_conaffinity[g]
            if collides and (not meshes_only or model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH):
                ids.append(int(g))
    return ids


def make_collision_limits(
    robot: Arm,
    groups: tuple[CollisionGroup, ...],
    meshes_only: bool = False,
    braking_deceleration: float = BRAKING_DECELERATION,
) -> list[CollisionLimit]:
    """One :class:`CollisionLimit` per distinct minimum distance over the groups."""
    m = robot.model
    by_distance: dict[float, list] = {}
    for group in groups:
        side_a = _collision_geoms(m, group.bodies, meshes_only)
        side_b = _collision_geoms(m, group.against_bodies, meshes_only) + [
            m.geom(name).id for name in group.against_geoms
        ]
        by_distance.setdefault(group.min_distance, []).append((side_a, side_b))
    limits = [
        CollisionLimit(
            m,
            pairs,
            gain=GAIN,
            minimum_distance_from_collisions=distance,
            collision_detection_distance=DETECTION_DISTANCE,
        )
        for distance, pairs in by_distance.items()
    ]
    if limits:
        motion = GeomMotion(m, np.unique(np.concatenate([lim.geoms() for lim in limits])))
        rows = ContactRows(m)
    for limit in limits:
        limit.braking_deceleration = braking_deceleration
        limit.register_motion(motion)
        limit.share_contact_rows(rows)
    return limits
