"""Envelope decimation of long time series for plotting.

A line of K samples drawn into a few hundred pixels looks the same when only,
per bucket of consecutive samples, its first and last sample, its minimum,
its maximum and the two ends of its largest one-step jump are kept. So every
extremum stays where it is, every jump of the original stays a jump between
two consecutive drawn points (a velocity jump at a switch stays as tall as it
is), and every gap (NaN: a task not active) stays a gap.
"""

from __future__ import annotations

import numpy as np

__all__ = ["envelope_indices", "decimate", "DEFAULT_POINTS"]

#: series longer than this are decimated by the figures (about 2 points per
#: pixel of a 9-inch axes at 150 dpi)
DEFAULT_POINTS = 2400


def envelope_indices(y: np.ndarray, buckets: int) -> np.ndarray:
    """Sorted sample indices of ``y`` (1-D) to keep with ``buckets`` buckets.

    Kept per bucket: first, last, argmin, argmax, and both ends of the
    largest absolute one-step difference inside the bucket; over the whole
    series: both samples around every change between finite and NaN."""
    y = np.asarray(y, dtype=float)
    K = y.shape[0]
    if buckets < 1 or K <= 6 * buckets:
        return np.arange(K)
    edges = np.linspace(0, K, buckets + 1).round().astype(int)
    finite = np.isfinite(y)
    keep = [edges[:-1], edges[1:] - 1]
    safe = np.where(finite, y, np.nan)
    dy = np.abs(np.diff(safe))  # dy[k] = |y[k+1] - y[k]|, NaN next to a gap
    for a, b in zip(edges[:-1], edges[1:]):
        seg = safe[a:b]
        if np.any(np.isfinite(seg)):
            keep.append(np.array([a + np.nanargmin(seg), a + np.nanargmax(seg)]))
        if b - a >= 2:
            d = dy[a:b - 1]
            if np.any(np.isfinite(d)):
                k = a + int(np.nanargmax(d))
                keep.append(np.array([k, k + 1]))
    change = np.nonzero(finite[1:] != finite[:-1])[0]
    keep += [change, change + 1]
    return np.unique(np.concatenate(keep))


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = DEFAULT_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` reduced to about ``max_points`` samples by
    :func:`envelope_indices` (unchanged when already short enough)."""
    t = np.asarray(t)
    y = np.asarray(y)
    if y.shape[0] <= max_points:
        return t, y
    idx = envelope_indices(y, max(max_points // 6, 1))
    return t[idx], y[idx]
