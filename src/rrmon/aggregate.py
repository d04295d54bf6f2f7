"""Aggregation of window estimates into one respiratory rate (paper §III-E).

The final rate is the SQI-weighted median of the accepted windows: the value at which
the cumulative SQI weight of the sorted estimates reaches half of the total weight.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def weighted_median(values: Sequence[float], weights: Sequence[float]) -> float | None:
    """The smallest value whose cumulative weight reaches half the total (paper §III-E).

    Non-positive or non-finite weights are ignored; returns None when nothing remains.
    When the cumulative weight equals exactly half at a value, the midpoint with the next
    value is returned, so two equal-weight windows give their mean.
    """
    v = np.asarray(values, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    keep = np.isfinite(v) & np.isfinite(w) & (w > 0)
    v, w = v[keep], w[keep]
    if v.size == 0:
        return None
    order = np.argsort(v, kind="stable")
    v, w = v[order], w[order]
    cum = np.cumsum(w)
    half = cum[-1] / 2.0
    i = int(np.searchsorted(cum, half - 1e-12 * cum[-1]))
    if np.isclose(cum[i], half, rtol=1e-12, atol=0) and i + 1 < v.size:
        return float((v[i] + v[i + 1]) / 2.0)
    return float(v[i])
