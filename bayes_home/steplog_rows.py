"""Parsing one row of a step log CSV: its integers, readings, actions and optional columns.

Every error names the column, the line and the text found, and what is allowed. Readings
outside :data:`inference.readings.PHYSICAL_RANGE` (or beyond float32) are refused here.
"""

import math

import numpy as np

from bayes_home.home import OCCUPANT_ACTIONS, SHS_ACTIONS
from inference.readings import PHYSICAL_RANGE, UNITS
from models import N_ACTIVITIES

__all__ = ["parse_row"]

_INT64_MAX = np.iinfo(np.int64).max
_FLOAT32_MAX = float(np.finfo(np.float32).max)


def _parse_int(text: str, column: str, line: int) -> int:
    try:
        value = int(text)
    except (TypeError, ValueError):
        raise ValueError(f"{column}: line {line} has {text!r}; expected an integer") from None
    if abs(value) > _INT64_MAX:
        raise ValueError(f"{column}: line {line} has {text!r}; allowed up to {_INT64_MAX}")
    return value


def _parse_reading(text: str | None, column: str, line: int) -> float:
    """A sensor reading; empty or NaN text is a missed reading (NaN)."""
    if text is None or not text.strip():
        return math.nan
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{column}: line {line} has {text!r}; expected a number") from None
    if value != value:  # NaN: a missed reading
        return value
    low, high = PHYSICAL_RANGE.get(column, (-_FLOAT32_MAX, _FLOAT32_MAX))
    if not low <= value <= high:  # plain comparisons: this runs for every reading
        allowed = f"{low:g}..{high:g} {UNITS[column]}" if column in UNITS else "finite in float32"
        raise ValueError(
            f"{column}: line {line} has {text.strip()!r}; allowed {allowed} (empty for a missed "
            "reading)"
        )
    return value


def _parse_action(text: str, names: tuple[str, ...], column: str, line: int) -> int:
    """An action name (or its code as digits) -> code."""
    text = (text or "").strip()
    if text in names:
        return names.index(text)
    if text.isdigit() and int(text) < len(names):
        return int(text)
    raise ValueError(f"{column}: line {line} has {text!r}; allowed are {', '.join(names)}")


def _optional_values(row: dict, present: tuple[str, ...], line: int) -> dict:
    """The row's values of the optional columns present."""
    values: dict = {}
    if "step" in present:
        values["step"] = _parse_int(row["step"], "step", line)
    if "occupant" in present:
        name = (row["occupant"] or "").strip()
        if not name:
            raise ValueError(f"occupant: line {line} has an empty name")
        values["occupant"] = name
    if "valid" in present:
        flag = _parse_int(row["valid"], "valid", line)
        if flag not in (0, 1):
            raise ValueError(f"valid: line {line} has {flag}; allowed are 0 and 1")
        values["valid"] = bool(flag)
    for name, actions in (("occupant_action", OCCUPANT_ACTIONS), ("shs_action", SHS_ACTIONS)):
        if name in present:
            values[name] = _parse_action(row[name], actions, name, line)
    if "reward" in present:
        values["reward"] = _parse_reading(row["reward"], "reward", line)
    return values


def parse_row(row: dict, present: tuple[str, ...], line: int) -> tuple[int, dict | None]:
    """(episode, the row's values), the values None for a row with an empty/NaN reading."""
    if None in row or None in row.values():
        fields = len(row) - (None in row) + len(row.get(None, ())) - list(row.values()).count(None)
        raise ValueError(
            f"line {line}: {fields} field(s) but the header has {len(row) - (None in row)}; "
            "every row needs one field per header column"
        )
    episode = _parse_int(row["episode"], "episode", line)
    if episode < 0:
        raise ValueError(f"episode: line {line} has {episode}; allowed >= 0")
    activity = _parse_int(row["activity"], "activity", line)
    if not 0 <= activity < N_ACTIVITIES:
        raise ValueError(f"activity: line {line} has {activity}; allowed are 0..{N_ACTIVITIES - 1}")
    temperature = _parse_reading(row["temperature"], "temperature", line)
    humidity = _parse_reading(row["humidity"], "humidity", line)
    if math.isnan(temperature) or math.isnan(humidity):
        return episode, None
    values = {"episode": episode, "activity": activity, "temperature": temperature}
    values["humidity"] = humidity
    return episode, values | _optional_values(row, present, line)
