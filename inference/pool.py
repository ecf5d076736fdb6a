"""Reading and writing a pool of known occupants' preferences as JSON.

Format (a 4d pool has lists of length 1; 12d lists of length 3, one entry per activity; no other
length is accepted)::

    {"occupants": [{"name": "a",
                    "temperature": {"mean": [m0, m1, m2], "std": [s0, s1, s2]},
                    "humidity": {"mean": [...], "std": [...]}}]}

Temperatures in degC, humidities in %RH. Means must lie in
:data:`inference.readings.PHYSICAL_RANGE` and every std in (0, ``MAX_STD``]: a std of 1e300 would
overflow float32 and make every reading equally likely.
"""

import json
import math
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from inference.files import atomic_write
from inference.readings import MAX_STD, PHYSICAL_RANGE, UNITS, outside
from models import REPRESENTATIONS, Preferences, validated_preferences

__all__ = ["Pool", "load_pool", "pool_from_dict", "pool_to_dict", "save_pool"]

_VARIABLES = ("temperature", "humidity")  # order of the last axis of Preferences
_STATISTICS = ("mean", "std")


class Pool(NamedTuple):
    """Occupant ``names`` and their ``preferences`` (n_occupants, n_activities, 2)."""

    names: tuple[str, ...]
    preferences: Preferences


def _is_finite_number(value) -> bool:
    """A JSON number that is finite as a float (an integer of 400 digits is not)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


_LIST_LENGTHS = frozenset(REPRESENTATIONS.values())
_LENGTHS_TEXT = ", ".join(f"{n} for {name}" for name, n in sorted(REPRESENTATIONS.items()))


def _check_range(field: str, values: list, variable: str, statistic: str) -> None:
    """Means inside the physical range of the variable; std in (0, MAX_STD]."""
    if statistic == "mean":
        low, high = PHYSICAL_RANGE[variable]
        if outside(np.asarray(values, dtype=float), (low, high)).any():
            raise ValueError(f"{field}={values!r}: allowed {low:g}..{high:g} {UNITS[variable]}")
    elif not all(0 < v <= MAX_STD[variable] for v in values):
        raise ValueError(
            f"{field}={values!r}: every std must be > 0 and at most {MAX_STD[variable]:g} "
            f"{UNITS[variable]} (the width of the physical range)"
        )


def _entry_values(entry: dict, index: int, name: str) -> np.ndarray:
    """One occupant's (n_activities, 2, 2) values [activity, variable, mean/std], checked."""
    columns = []
    for variable in _VARIABLES:
        block = entry.get(variable)
        if not isinstance(block, dict):
            raise ValueError(f"occupant {name!r} (#{index}): missing object {variable!r}")
        for statistic in _STATISTICS:
            values = block.get(statistic)
            field = f"occupant {name!r} (#{index}) {variable}.{statistic}"
            if not isinstance(values, list) or not values:
                raise ValueError(f"{field}={values!r}: expected a non-empty list of numbers")
            if not all(_is_finite_number(v) for v in values):
                raise ValueError(f"{field}={values!r}: expected finite numbers")
            _check_range(field, values, variable, statistic)
            columns.append(values)
    lengths = [len(values) for values in columns]
    if len(set(lengths)) != 1 or lengths[0] not in _LIST_LENGTHS:
        raise ValueError(
            f"occupant {name!r} (#{index}): lists of lengths {lengths}; "
            f"all must have the same length ({_LENGTHS_TEXT})"
        )
    # columns: T.mean, T.std, H.mean, H.std -> (n_activities, variable, statistic)
    return np.asarray(columns, dtype=float).T.reshape(-1, 2, 2)


def pool_from_dict(document: dict) -> Pool:
    """A Pool from the decoded JSON document; ValueError names the occupant, field and value."""
    occupants = document.get("occupants") if isinstance(document, dict) else None
    if not isinstance(occupants, list):
        raise ValueError(f"pool: expected an object with a list 'occupants', got {document!r}")
    names, values = [], []
    for index, entry in enumerate(occupants):
        name = entry.get("name") if isinstance(entry, dict) else None
        if not isinstance(name, str) or not name:
            raise ValueError(f"occupant #{index}: 'name'={name!r}, expected a non-empty string")
        if name in names:
            raise ValueError(f"occupant #{index}: duplicate name {name!r}")
        values.append(_entry_values(entry, index, name))
        names.append(name)
    if len({v.shape for v in values}) > 1:
        shapes = {n: v.shape[0] for n, v in zip(names, values, strict=True)}
        raise ValueError(f"pool: occupants have different numbers of activities {shapes}")
    if not values:
        raise ValueError("pool: 'occupants' is empty")
    stacked = np.stack(values)  # (n_occupants, n_activities, variable, statistic)
    return Pool(
        names=tuple(names),
        preferences=validated_preferences(stacked[..., 0], stacked[..., 1]),
    )


def _numbers(values: np.ndarray) -> list[float]:
    """The shortest decimals that round-trip in the values' own precision (float32: 0.8, not
    0.800000011920929)."""
    return [float(str(value)) for value in values]


def pool_to_dict(pool: Pool) -> dict:
    """The JSON document of a pool."""
    mean = np.asarray(pool.preferences.mean)
    std = np.asarray(pool.preferences.std)
    if len(pool.names) != mean.shape[0]:
        raise ValueError(f"pool: {len(pool.names)} names for {mean.shape[0]} occupants")
    return {
        "occupants": [
            {
                "name": name,
                **{
                    variable: {
                        "mean": _numbers(mean[i, :, v]),
                        "std": _numbers(std[i, :, v]),
                    }
                    for v, variable in enumerate(_VARIABLES)
                },
            }
            for i, name in enumerate(pool.names)
        ]
    }


def load_pool(path: str | os.PathLike) -> Pool:
    """Read a pool JSON file; ValueError on malformed JSON or content."""
    try:
        document = json.loads(Path(path).read_text(encoding="utf-8-sig"))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as error:
        reason = "nested too deeply" if isinstance(error, RecursionError) else error
        raise ValueError(f"pool file {os.fspath(path)!r}: malformed JSON ({reason})") from None
    return pool_from_dict(document)


def save_pool(pool: Pool, path: str | os.PathLike) -> None:
    """Write a pool JSON file atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    text = json.dumps(pool_to_dict(pool), indent=2) + "\n"
    pool_from_dict(json.loads(text))  # refuse to write a pool that would not load back
    atomic_write(path, text.encode())
