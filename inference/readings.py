"""The ranges a temperature or humidity reading (a step log's row, a pool's preference) may take.

Two ranges per variable:

- ``PHYSICAL_RANGE`` — outside it a value is refused: a reading of a lived-in room cannot lie
  there, so it is a broken sensor or a wrong unit (°F, a fraction instead of %RH), and a value
  beyond it (1e308 becomes inf in float32) would silently wreck the belief.
- ``MODEL_RANGE`` — the inputs the comfort model is meant for; a reading outside it is kept (a
  real home may run a little colder or damper than the simulated one) and reported with a count.

A pool's std is refused above ``MAX_STD``: wider than the whole physical range it says nothing,
and its variance (std**2) would overflow float32 from about 1.8e19 on.

``reading_grid`` tells whether a log's readings lie on a grid (as the home's do) and which.
"""

from __future__ import annotations

from types import MappingProxyType

import numpy as np

from models import ReadingGrid

__all__ = [
    "MAX_STD",
    "MODEL_RANGE",
    "PHYSICAL_RANGE",
    "UNITS",
    "outside",
    "reading_grid",
    "unusual_readings",
]

# [choice] A variable's readings are on a grid when they take at most this share of distinct
# values (continuous sensor readings are almost all distinct) and at most MAX_GRID_POINTS points.
MAX_DISTINCT_SHARE = 0.5
MAX_GRID_POINTS = 1000
GRID_TOLERANCE = 1e-4  # |reading - nearest grid point| allowed, as a share of the step

UNITS = MappingProxyType({"temperature": "°C", "humidity": "%RH"})
PHYSICAL_RANGE = MappingProxyType(
    {
        # [choice] -50..70 °C: beyond the coldest and hottest inhabited places and inside the span
        # of common room sensors (e.g. -40..80 °C); relative humidity is 0..100 % by definition.
        "temperature": (-50.0, 70.0),
        "humidity": (0.0, 100.0),
    }
)
MODEL_RANGE = MappingProxyType(
    {
        # ISO 7730:2005 Clause 4 air temperature range (bayes_home.comfort.ISO_7730_LIMITS).
        "temperature": (10.0, 30.0),
        # The home's humidity grid (SPEC §1); ISO 7730 bounds vapour pressure, not %RH.
        "humidity": (30.0, 70.0),
    }
)
MAX_STD = MappingProxyType({name: high - low for name, (low, high) in PHYSICAL_RANGE.items()})


def outside(values: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
    """Mask of the values outside [low, high] (bounds inclusive; NaN is not outside)."""
    low, high = bounds
    values = np.asarray(values, dtype=float)
    with np.errstate(invalid="ignore"):
        return (values < low) | (values > high)


def unusual_readings(name: str, values: np.ndarray, lines: np.ndarray) -> str | None:
    """A one-line note on the readings of ``name`` outside ``MODEL_RANGE``, or None."""
    mask = outside(values, MODEL_RANGE[name])
    if not mask.any():
        return None
    low, high = MODEL_RANGE[name]
    first = int(np.flatnonzero(mask)[0])
    return (
        f"{name}: {int(mask.sum())} reading(s) outside {low:g}..{high:g} {UNITS[name]}, the range "
        f"the comfort model is meant for (first: line {int(lines[first])}, {values[first]:g}); "
        "kept"
    )


def _axis_grid(values: np.ndarray) -> tuple[float, float, float] | None:
    """(low, high, step) of the grid ``values`` lie on, or None if they look continuous."""
    distinct = np.unique(values)
    if distinct.size < 2 or distinct.size > MAX_DISTINCT_SHARE * values.size:
        return None
    # float32 logs: round the gaps to 6 significant digits before taking the smallest
    step = float(np.min(np.round(np.diff(distinct), 6)))
    low, high = float(distinct[0]), float(distinct[-1])
    points = (distinct - low) / step
    if (high - low) / step + 1 > MAX_GRID_POINTS or np.any(
        np.abs(points - np.round(points)) > GRID_TOLERANCE
    ):
        return None
    return low, float(low + step * np.round((high - low) / step)), step


def reading_grid(temperature, humidity, mask=None) -> ReadingGrid | None:
    """The grid a log's valid readings (°C, %RH) lie on: each variable's lowest and highest value
    and the smallest gap between its values, when every value is a whole number of gaps from the
    lowest and few values repeat often (``MAX_DISTINCT_SHARE``); None when either variable looks
    continuous. The log's range is the grid's: a reading beyond it was never seen."""
    temperature, humidity = np.asarray(temperature, float), np.asarray(humidity, float)
    mask = np.ones(temperature.shape, bool) if mask is None else np.asarray(mask, bool)
    mask = mask & np.isfinite(temperature) & np.isfinite(humidity)
    axes = [_axis_grid(values[mask]) for values in (temperature, humidity)]
    if any(axis is None for axis in axes):
        return None
    (t_low, t_high, t_step), (h_low, h_high, h_step) = axes
    return ReadingGrid(low=(t_low, h_low), high=(t_high, h_high), step=(t_step, h_step))
