"""Reading and writing a pool of known occupants' preferences as JSON.

Format (a 4d pool has lists of length 1; 12d lists of length 3, one entry per activity)::

    {"occupants": [{"name": "a",
                    "temperature": {"mean": [m0, m1, m2], "std": [s0, s1, s2]},
                    "humidity": {"mean": [...], "std": [...]}}]}

Temperatures in degC, humidities in %RH.
"""

import json
import math
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from inference.files import atomic_write
from models import Preferences, validated_preferences

__all__ = ["Pool", "load_pool", "pool_from_dict", "pool_to_dict", "save_pool"]

_VARIABLES = ("temperature", "humidity")  # order of the last axis of Preferences
_STATISTICS = ("mean", "std")


class Pool(NamedTuple):
    """Occupant ``names`` and their ``preferences`` (n_occupants, n_activities, 2)."""

    names: tuple[str, ...]
    preferences: Preferences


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
            if not all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                for v in values
            ):
                raise ValueError(f"{field}={values!r}: expected finite numbers")
            if statistic == "std" and min(values) <= 0:
                raise ValueError(f"{field}={values!r}: every std must be > 0")
            columns.append(values)
    lengths = {len(values) for values in columns}
    if len(lengths) != 1:
        raise ValueError(
            f"occupant {name!r} (#{index}): lists of lengths {[len(v) for v in columns]}; "
            "all must have the same length (1 for 4d, 3 for 12d)"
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
        document = json.loads(Path(path).read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"pool file {os.fspath(path)!r}: malformed JSON ({error})") from error
    return pool_from_dict(document)


def save_pool(pool: Pool, path: str | os.PathLike) -> None:
    """Write a pool JSON file atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    text = json.dumps(pool_to_dict(pool), indent=2) + "\n"
    pool_from_dict(json.loads(text))  # refuse to write a pool that would not load back
    atomic_write(path, text.encode())
