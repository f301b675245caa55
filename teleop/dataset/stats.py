"""Feature statistics as lerobot computes them (``datasets/compute_stats.py``).

Per episode: ``min``, ``max``, ``mean``, ``std`` (population), ``count`` and the
quantiles ``q01``, ``q10``, ``q50``, ``q90``, ``q99`` over the frames, per dimension.
Images: per channel over a sample of frames, scaled to [0, 1], shaped (3, 1, 1).
Across episodes: count-weighted mean, pooled variance, min of mins, max of maxes, and
the quantiles' envelope (min for q <= 50, max above), as lerobot aggregates them.
lerobot estimates quantiles from histograms; here they are exact (``np.quantile``).
"""

from __future__ import annotations

import numpy as np

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{int(q * 100):02d}" for q in QUANTILES)


def feature_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """Statistics of (N,) or (N, d) values over the N frames."""
    x = np.asarray(values, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    stats = {
        "min": x.min(axis=0),
        "max": x.max(axis=0),
        "mean": x.mean(axis=0),
        "std": x.std(axis=0),
        "count": np.array([len(x)]),
    }
    for key, q in zip(QUANTILE_KEYS, np.quantile(x, QUANTILES, axis=0), strict=True):
        stats[key] = q
    return stats


def sample_indices(n: int) -> np.ndarray:
    """Lerobot's image sample: ~n^0.75 frames, at least min(n, 100), at most 10 000."""
    low = min(n, 100)
    k = max(low, min(int(n**0.75), 10_000))
    return np.round(np.linspace(0, n - 1, k)).astype(int)


def image_stats(frames: np.ndarray) -> dict[str, np.ndarray]:
    """Per-channel statistics of (N, H, W, 3) uint8 frames, in [0, 1], shaped (3, 1, 1)."""
    sample = frames[sample_indices(len(frames))]
    if max(sample.shape[1:3]) >= 300:  # lerobot downsamples large images to ~150 px
        step = int(max(sample.shape[1:3]) / 150)
        sample = sample[:, ::step, ::step]
    pixels = sample.reshape(-1, 3).astype(np.float64) / 255.0
    stats = feature_stats(pixels)
    return {k: v if k == "count" else v.reshape(3, 1, 1) for k, v in stats.items()} | {
        "count": np.array([len(sample)])
    }


def aggregate(stats_list: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """One feature's statistics over several episodes."""
    means = np.stack([s["mean"] for s in stats_list])
    variances = np.stack([s["std"] ** 2 for s in stats_list])
    counts = np.stack([s["count"] for s in stats_list]).astype(np.float64)
    total = counts.sum(axis=0)
    w = counts.reshape(-1, *([1] * (means.ndim - 1)))
    mean = (means * w).sum(axis=0) / total.reshape(*([1] * (means.ndim - 1)))
    var = ((variances + (means - mean) ** 2) * w).sum(axis=0) / total.reshape(
        *([1] * (means.ndim - 1))
    )
    out = {
        "min": np.min(np.stack([s["min"] for s in stats_list]), axis=0),
        "max": np.max(np.stack([s["max"] for s in stats_list]), axis=0),
        "mean": mean,
        "std": np.sqrt(var),
        "count": total.astype(np.int64),
    }
    for key in QUANTILE_KEYS:
        values = np.stack([s[key] for s in stats_list])
        out[key] = values.min(axis=0) if int(key[1:]) <= 50 else values.max(axis=0)
    return out
