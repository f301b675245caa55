"""Axis shaping shared by the analog devices: deadzone, response curve, clip, axis map."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.exceptions import InvalidParameterError


@dataclass(frozen=True)
class AxisShaping:
    """From normalised deflections in [-1, 1] to command fractions in [-1, 1].

    Per axis: values within ``deadzone`` are exactly 0 (a device at rest reports small
    noise; drift is the most reported complaint), the rest is rescaled so the output
    starts at 0 at the deadzone edge and reaches 1 at full deflection, then raised to
    ``exponent`` (1: linear; 2: finer control near the centre), sign kept.
    """

    deadzone: tuple[float, ...] = (0.1,) * 6
    """Per-axis deadzone, fraction of full scale in [0, 1)."""
    exponent: float = 1.5

    def __post_init__(self) -> None:
        dz = np.asarray(self.deadzone, float)
        if dz.ndim != 1 or np.any(dz < 0) or np.any(dz >= 1):
            raise InvalidParameterError(f"deadzones must be in [0, 1), got {self.deadzone}")
        if not (np.isfinite(self.exponent) and self.exponent >= 1.0):
            raise InvalidParameterError(f"response exponent must be >= 1, got {self.exponent}")

    def apply(self, values: np.ndarray) -> np.ndarray:
        """Shape normalised deflections (shape like ``deadzone``)."""
        x = np.clip(np.asarray(values, float), -1.0, 1.0)
        dz = np.asarray(self.deadzone, float)
        mag = np.maximum(np.abs(x) - dz, 0.0) / (1.0 - dz)
        return np.sign(x) * mag**self.exponent


@dataclass(frozen=True)
class AxisMap:
    """Signed permutation from six device axes to the twist ``[vx vy vz wx wy wz]``.

    ``twist[i] = sign[i] * axes[source[i]]``.
    """

    source: tuple[int, int, int, int, int, int]
    sign: tuple[float, float, float, float, float, float]

    def __post_init__(self) -> None:
        if sorted(self.source) != list(range(6)) or any(s not in (-1.0, 1.0) for s in self.sign):
            raise InvalidParameterError(
                f"axis map needs a permutation of 0..5 and signs +-1, got {self}"
            )

    def apply(self, axes: np.ndarray) -> np.ndarray:
        """The twist fractions for six device axes."""
        return np.asarray(self.sign) * np.asarray(axes, float)[list(self.source)]
