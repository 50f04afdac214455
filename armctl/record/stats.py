"""Feature statistics as LeRobot computes them (``src/lerobot/datasets/compute_stats.py``):
per episode (``get_feature_stats``; images per channel in [0, 1]) and aggregated over episodes
(``aggregate_feature_stats``), for ``meta/stats.json`` and the episodes' ``stats/*`` columns."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)  # compute_stats.py DEFAULT_QUANTILES


def feature_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """LeRobot's ``get_feature_stats`` over frames (axis 0): min, max, mean, std (population),
    count and the quantiles; quantiles exact here (LeRobot's are histogram estimates within a
    5000th of the range), the mean of a single frame for each quantile (``_compute_basic_stats``).
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 1:
        v = v[:, None]
    out = {"min": v.min(axis=0), "max": v.max(axis=0), "mean": v.mean(axis=0),
           "std": v.std(axis=0), "count": np.array([v.shape[0]])}
    for q in QUANTILES:
        key = f"q{int(q * 100):02d}"
        out[key] = np.quantile(v, q, axis=0) if v.shape[0] >= 2 else out["mean"].copy()
    return out


def image_stats(frames: np.ndarray) -> dict[str, np.ndarray]:
    """Per-channel stats of (k, H, W, 3) uint8 frames, in [0, 1], shaped (3, 1, 1) as
    ``compute_episode_stats`` keeps them for a video; ``count`` is the sampled frames."""
    f = np.asarray(frames, dtype=np.float64) / 255.0
    flat = f.reshape(-1, 3)
    out = {"min": flat.min(axis=0), "max": flat.max(axis=0), "mean": flat.mean(axis=0),
           "std": flat.std(axis=0)}
    for q in QUANTILES:
        out[f"q{int(q * 100):02d}"] = np.quantile(flat, q, axis=0)
    shaped = {k: v.reshape(3, 1, 1) for k, v in out.items()}
    shaped["count"] = np.array([f.shape[0]])
    return shaped


def aggregate(stats: Sequence[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """LeRobot's ``aggregate_feature_stats``: weighted mean, parallel variance, envelope of the
    quantiles (min of the lower, max of the upper)."""
    means = np.stack([s["mean"] for s in stats])
    variances = np.stack([s["std"] ** 2 for s in stats])
    counts = np.stack([s["count"] for s in stats]).astype(np.float64)
    total = counts.sum(axis=0)
    while counts.ndim < means.ndim:
        counts = np.expand_dims(counts, axis=-1)
    mean = (means * counts).sum(axis=0) / total
    var = ((variances + (means - mean) ** 2) * counts).sum(axis=0) / total
    out = {"min": np.min(np.stack([s["min"] for s in stats]), axis=0),
           "max": np.max(np.stack([s["max"] for s in stats]), axis=0),
           "mean": mean, "std": np.sqrt(var),
           "count": np.stack([s["count"] for s in stats]).sum(axis=0)}
    for key in stats[0]:
        if key.startswith("q") and key[1:].isdigit() and all(key in s for s in stats):
            qs = np.stack([s[key] for s in stats])
            out[key] = qs.min(axis=0) if int(key[1:]) <= 50 else qs.max(axis=0)
    return out


def plain(stats: Mapping[str, Mapping[str, np.ndarray]]) -> dict[str, dict[str, Any]]:
    return {f: {k: np.asarray(v).tolist() for k, v in s.items()} for f, s in stats.items()}


def flat_stats(stats: Mapping[str, Mapping[str, np.ndarray]]) -> dict[str, Any]:
    """``stats/<feature>/<stat>`` columns, as LeRobot's ``flatten_dict({"stats": ...})``."""
    return {f"stats/{f}/{k}": np.asarray(v).tolist() for f, s in stats.items()
            for k, v in s.items()}


__all__ = ["QUANTILES", "aggregate", "feature_stats", "flat_stats", "image_stats", "plain"]
