"""A mean over seeds with its 95% interval: as JSON in the summaries, and as text.

Every table cell of the summaries is ``{"mean": m, "ci95": [low, high]}`` (``None`` bounds with
one seed), and every curve ``{"mean": […], "ci95_low": […], "ci95_high": […]}``; the printed
tables and the report write a cell ``"0.86 [0.74, 0.98]"``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from experiments.metrics import interval_over_seeds

__all__ = [
    "INTERVAL_TEXT",
    "MISSING",
    "curve_summary",
    "format_interval",
    "format_number",
    "interval_row",
    "interval_summary",
]

INTERVAL_TEXT = "mean over seeds with a 95% Student-t interval, mean ± t(n−1) · s / √n"
MISSING = "—"  # printed for a value that was not computed
CURVE_DECIMALS = 5  # curves are rounded in JSON: plotted, never compared with the paper


def interval_summary(values) -> dict[str, Any]:
    """``{"mean": m, "ci95": [low, high]}`` over seeds (``None`` bounds with one seed)."""
    interval = interval_over_seeds(values)
    bounds = [None if math.isnan(b) else b for b in (interval.low, interval.high)]
    return {"mean": interval.mean, "ci95": bounds}


def curve_summary(values) -> dict[str, Any]:
    """A curve (seeds, points) as its mean and 95% band over seeds, rounded for JSON."""
    interval = interval_over_seeds(values)
    one_seed = interval.seeds == 1
    return {
        "mean": np.round(interval.mean, CURVE_DECIMALS).tolist(),
        "ci95_low": None if one_seed else np.round(interval.low, CURVE_DECIMALS).tolist(),
        "ci95_high": None if one_seed else np.round(interval.high, CURVE_DECIMALS).tolist(),
    }


def format_number(value: float | None, digits: int) -> str:
    """``value`` with ``digits`` decimals, ``"—"`` for None."""
    return MISSING if value is None else f"{value:.{digits}f}"


def format_interval(interval: Mapping[str, Any] | None, digits: int) -> str:
    """``"0.86 [0.74, 0.98]"`` from ``{"mean": m, "ci95": [low, high]}``; the mean alone when the
    bounds are None (one seed); ``"—"`` for a missing interval."""
    if interval is None:
        return MISSING
    low, high = interval.get("ci95") or (None, None)
    mean = format_number(interval["mean"], digits)
    if low is None or high is None:
        return mean
    return f"{mean} [{format_number(low, digits)}, {format_number(high, digits)}]"


def interval_row(interval: Mapping[str, Any] | None) -> list[float]:
    """(mean, low, high) of a summary interval, NaN where missing (a bar of a figure)."""
    if interval is None:
        return [math.nan] * 3
    low, high = interval.get("ci95") or (None, None)
    return [interval["mean"], *(math.nan if b is None else b for b in (low, high))]
