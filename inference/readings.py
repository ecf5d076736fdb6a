"""The ranges a temperature or humidity reading (a step log's row, a pool's preference) may take.

Two ranges per variable:

- ``PHYSICAL_RANGE`` — outside it a value is refused: a reading of a lived-in room cannot lie
  there, so it is a broken sensor or a wrong unit (°F, a fraction instead of %RH), and a value
  beyond it (1e308 becomes inf in float32) would silently wreck the belief.
- ``MODEL_RANGE`` — the inputs the comfort model is meant for; a reading outside it is kept (a
  real home may run a little colder or damper than the simulated one) and reported with a count.

A pool's std is refused above ``MAX_STD``: wider than the whole physical range it says nothing,
and its variance (std**2) would overflow float32 from about 1.8e19 on.
"""

from __future__ import annotations

from types import MappingProxyType

import numpy as np

__all__ = ["MAX_STD", "MODEL_RANGE", "PHYSICAL_RANGE", "UNITS", "outside", "unusual_readings"]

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
