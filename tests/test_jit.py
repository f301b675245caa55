"""The compiled pieces: a fused multiply-add, and MuJoCo's C distance query."""

from fractions import Fraction
from pathlib import Path

import mujoco
import numpy as np
import pytest

from tasks import jit
from tasks.jit import fmuladd, mj_geomDistance, njit


@njit
def _fmuladd(a, b, c):
    return fmuladd(a, b, c)


@njit
def _geom_distance(model, data, geom1, geom2, distmax, fromto):
    return mj_geomDistance(model, data, geom1, geom2, distmax, fromto)


def _has_fma() -> bool:
    cpuinfo = Path("/proc/cpuinfo")
    return cpuinfo.exists() and " fma " in cpuinfo.read_text()


def test_fmuladd_rounds_once_where_the_cpu_fuses():
    """Where the CPU has an FMA unit, ``a * b + c`` rounded once (the exact value's
    nearest double), which the two roundings of ``a * b + c`` in Python miss."""
    rng = np.random.default_rng(0)
    a, b, c = rng.normal(size=(3, 2000))
    triples = list(zip(a, b, c, strict=True))
    exact = np.array([float(Fraction(x) * Fraction(y) + Fraction(z)) for x, y, z in triples])
    got = np.array([_fmuladd(x, y, z) for x, y, z in triples])
    unfused = a * b + c
    assert np.all((got == exact) | (got == unfused))
    assert (exact != unfused).sum() > 100  # cases that tell the two apart
    if _has_fma():
        np.testing.assert_array_equal(got, exact)


def test_the_c_query_is_the_bindings_bit_for_bit(panda):
    """``mj_geomDistance`` called from compiled code on the structs' addresses gives the
    bindings' distance and witness points, at random configurations and ranges."""
    model = panda.model
    data = mujoco.MjData(model)
    geoms = [g for g in range(model.ngeom) if model.geom_contype[g] or model.geom_conaffinity[g]]
    rng = np.random.default_rng(1)
    compared = 0
    for _ in range(20):
        data.qpos[:] = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])
        mujoco.mj_kinematics(model, data)
        for g1, g2 in rng.choice(geoms, size=(10, 2)):
            if g1 == g2:
                continue
            reach = rng.uniform(0.0, 0.5)
            ours, theirs = np.full(6, np.nan), np.full(6, np.nan)
            dist = _geom_distance(model._address, data._address, g1, g2, reach, ours.ctypes.data)
            assert dist == mujoco.mj_geomDistance(model, data, int(g1), int(g2), reach, theirs)
            np.testing.assert_array_equal(ours, theirs)
            assert dist == _geom_distance(model._address, data._address, g1, g2, reach, 0)
            compared += dist < reach
    assert compared > 20  # pairs in range, not only the capped distance


def test_a_missing_c_library_says_how_to_fix_it(monkeypatch, tmp_path):
    monkeypatch.setattr(mujoco, "__path__", [str(tmp_path)])
    with pytest.raises(ImportError, match="reinstall mujoco"):
        jit._mujoco_library()


def test_add_to_diagonal_equals_numpys_add_on_the_diagonal():
    rng = np.random.default_rng(8)
    for shape in [(7, 7), (6, 6), (3, 5), (5, 3)]:
        matrix = rng.normal(size=shape)
        value = float(rng.normal())
        want = matrix.copy()
        want[np.diag_indices(min(shape))] += value
        jit.add_to_diagonal(matrix, value)
        np.testing.assert_array_equal(matrix, want)
