"""The step log: one CSV row per environment step, written by simulations, read by inference tools.

Columns, in this order:

| column            | type  | meaning                                                              |
|-------------------|-------|----------------------------------------------------------------------|
| `episode`         | int   | episode index, 0-based                                               |
| `step`            | int   | step within the episode, 0-based                                     |
| `occupant`        | str   | name of the occupant present (ground truth; an SHS never sees it)    |
| `activity`        | int   | the occupant's current activity: 0, 1 or 2                           |
| `temperature`     | float | air temperature, °C                                                  |
| `humidity`        | float | relative humidity, %RH                                               |
| `occupant_action` | str   | `continue`, `leave`, `incT`, `decT`, `incH` or `decH`                |
| `shs_action`      | str   | `incT`, `decT`, `incH`, `decH` or `none`                             |
| `valid`           | 0 / 1 | 1 when the occupant executes `continue` or `leave` (not changing TH) |
| `reward`          | float | the occupant's reward that step                                      |

Writing (:func:`write_step_log`) requires every column. Reading (:func:`read_step_log`) for
inference requires only ``episode, activity, temperature, humidity``: ``valid`` is honoured when
present (rows with ``valid = 0`` are not observations of the preference), ``occupant`` is kept when
present (``fit-pool`` needs it), and a row whose temperature or humidity is empty or NaN (a missed
sensor reading) is skipped and counted, never fatal. A reading outside -50..70 °C or 0..100 %RH
(or beyond float32) is refused with its line; one outside 10..30 °C or 30..70 %RH, the range the
comfort model is meant for, is kept and counted in ``StepLog.notes`` (see
:mod:`inference.readings`). A repeated column, a header without rows and a row whose field count
differs from the header's are refused; a UTF-8 byte-order mark is accepted.
:func:`step_log_to_episodes` turns the rows
into the padded :class:`models.preferences.EpisodeBatch` the filter and the models consume.
"""

import csv
import io
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bayes_home.home import OCCUPANT_ACTIONS, SHS_ACTIONS
from bayes_home.steplog_rows import parse_row
from inference.files import atomic_write
from inference.readings import PHYSICAL_RANGE, unusual_readings
from models import N_ACTIVITIES, EpisodeBatch, episode_batch

__all__ = [
    "OCCUPANT_ACTIONS",
    "REQUIRED_COLUMNS",
    "SHS_ACTIONS",
    "STEP_LOG_COLUMNS",
    "StepLog",
    "read_step_log",
    "step_log_to_episodes",
    "write_step_log",
]

STEP_LOG_COLUMNS = (
    "episode",
    "step",
    "occupant",
    "activity",
    "temperature",
    "humidity",
    "occupant_action",
    "shs_action",
    "valid",
    "reward",
)
REQUIRED_COLUMNS = ("episode", "activity", "temperature", "humidity")
# Primitive actions of the occupant and of the SHS (SPEC §1, §3); index = action code.
# Occupant actions whose step is a valid preference observation (SPEC §4).
_VALID_OCCUPANT_ACTIONS = frozenset({"continue", "leave"})


@dataclass(frozen=True)
class StepLog:
    """The usable rows of a step log, as NumPy arrays of equal length (one entry per row kept).

    Optional columns absent from the file are ``None``. ``valid`` is all True when the file has no
    ``valid`` column. ``episodes_seen`` lists every episode id of the file, including episodes
    whose rows were all skipped, so that an episode left without observations can be reported.
    ``notes`` are one-line remarks for the user (readings kept although outside the model's
    range), empty when there is nothing to say.
    """

    episode: np.ndarray
    activity: np.ndarray
    temperature: np.ndarray
    humidity: np.ndarray
    valid: np.ndarray
    step: np.ndarray | None
    occupant: np.ndarray | None
    occupant_action: np.ndarray | None
    shs_action: np.ndarray | None
    reward: np.ndarray | None
    columns: tuple[str, ...]
    episodes_seen: np.ndarray
    skipped_rows: int
    notes: tuple[str, ...] = ()

    @property
    def n_rows(self) -> int:
        """Number of rows kept (rows with both readings)."""
        return int(self.episode.shape[0])


# ----------------------------------------------------------------------------------------------
# Writing


def _as_action_names(values, names: tuple[str, ...], column: str) -> list[str]:
    """Action codes (ints) or names -> names, validated against ``names``."""
    result = []
    for row, value in enumerate(values):
        if isinstance(value, str):
            if value not in names:
                raise ValueError(
                    f"{column}: row {row} has action {value!r}; allowed names are "
                    f"{', '.join(names)} (or codes 0..{len(names) - 1})"
                )
            result.append(value)
            continue
        code = int(value)
        if code != value or not 0 <= code < len(names):
            raise ValueError(
                f"{column}: row {row} has action code {value!r}; allowed codes are "
                f"0..{len(names) - 1} ({', '.join(names)})"
            )
        result.append(names[code])
    return result


def _as_integers(values, column: str, low: int, high: int | None = None) -> np.ndarray:
    """Integer column within [low, high] (high None = unbounded), with a message naming the row."""
    array = np.asarray(values)
    if array.dtype.kind not in "iub" and not (
        array.dtype.kind == "f" and np.all(np.isfinite(array)) and np.all(array == np.round(array))
    ):
        raise ValueError(f"{column}: must hold integers, got values of type {array.dtype}")
    array = array.astype(np.int64)
    outside = (array < low) | (array > high if high is not None else False)
    if np.any(outside):
        row = int(np.flatnonzero(outside)[0])
        allowed = f"{low}..{high}" if high is not None else f">= {low}"
        raise ValueError(f"{column}: row {row} has value {array[row]}; allowed {allowed}")
    return array


def _format_number(value: float) -> str:
    """A float as CSV text; a missing reading (NaN) as an empty field."""
    return "" if math.isnan(value) else f"{value:.10g}"


def write_step_log(path: str | os.PathLike, columns: Mapping[str, Sequence]) -> None:
    """Write a step log CSV atomically (temp file in the same folder, then ``os.replace``).

    ``columns`` maps every name of :data:`STEP_LOG_COLUMNS` to a sequence of equal length;
    actions may be given as codes (index into :data:`OCCUPANT_ACTIONS` / :data:`SHS_ACTIONS`) or
    names and are written as names. Temperature/humidity NaN (a missed reading) is written as an
    empty field. Raises ValueError naming the column and the offending value.
    """
    missing = [name for name in STEP_LOG_COLUMNS if name not in columns]
    if missing:
        raise ValueError(
            f"columns: missing {', '.join(missing)}; a step log needs {', '.join(STEP_LOG_COLUMNS)}"
        )
    unknown = sorted(set(columns) - set(STEP_LOG_COLUMNS))
    if unknown:
        raise ValueError(
            f"columns: unknown {', '.join(unknown)}; allowed are {', '.join(STEP_LOG_COLUMNS)}"
        )
    lengths = {name: len(columns[name]) for name in STEP_LOG_COLUMNS}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"columns: lengths differ: {lengths}; every column needs one entry a row")

    episode = _as_integers(columns["episode"], "episode", 0)
    step = _as_integers(columns["step"], "step", 0)
    activity = _as_integers(columns["activity"], "activity", 0, N_ACTIVITIES - 1)
    valid = _as_integers(columns["valid"], "valid", 0, 1)
    occupant = [str(name) for name in columns["occupant"]]
    empty_names = [row for row, name in enumerate(occupant) if not name]
    if empty_names:
        raise ValueError(f"occupant: row {empty_names[0]} has an empty name")
    occupant_action = _as_action_names(
        columns["occupant_action"], OCCUPANT_ACTIONS, "occupant_action"
    )
    shs_action = _as_action_names(columns["shs_action"], SHS_ACTIONS, "shs_action")
    expected_valid = np.array([action in _VALID_OCCUPANT_ACTIONS for action in occupant_action])
    mismatch = np.flatnonzero(expected_valid != valid.astype(bool))
    if mismatch.size:
        row = int(mismatch[0])
        raise ValueError(
            f"valid: row {row} has valid={valid[row]} with occupant_action "
            f"{occupant_action[row]!r}; valid must be 1 exactly for continue/leave"
        )
    numbers = {}
    for name in ("temperature", "humidity", "reward"):
        numbers[name] = np.asarray(columns[name], dtype=np.float64)
    if not np.all(np.isfinite(numbers["reward"])):
        row = int(np.flatnonzero(~np.isfinite(numbers["reward"]))[0])
        raise ValueError(f"reward: row {row} is {numbers['reward'][row]}; must be finite")

    rows = zip(
        episode,
        step,
        occupant,
        activity,
        numbers["temperature"],
        numbers["humidity"],
        occupant_action,
        shs_action,
        valid,
        numbers["reward"],
        strict=True,
    )
    text = io.StringIO(newline="")
    writer = csv.writer(text)
    writer.writerow(STEP_LOG_COLUMNS)
    for e, s, name, k, t, h, a_occ, a_shs, v, r in rows:
        writer.writerow(
            [e, s, name, k, _format_number(t), _format_number(h), a_occ, a_shs, v]
            + [_format_number(r)]
        )
    atomic_write(path, text.getvalue().encode())


# ----------------------------------------------------------------------------------------------
# Reading

_DTYPES = {
    "episode": np.int64,
    "step": np.int64,
    "activity": np.int32,
    "temperature": np.float64,
    "humidity": np.float64,
    "valid": bool,
    "occupant_action": np.int32,
    "shs_action": np.int32,
    "reward": np.float64,
    "occupant": object,
}


def _columns_present(path: Path, reader: csv.DictReader) -> tuple[str, ...]:
    """The known columns of the header (names stripped); ValueError if a required one is
    missing or a known one appears twice."""
    header = tuple(name.strip() for name in (reader.fieldnames or ()))
    reader.fieldnames = list(header)
    twice = sorted({name for name in header if name in STEP_LOG_COLUMNS and header.count(name) > 1})
    if twice:
        raise ValueError(
            f"{path.name}: column(s) {', '.join(twice)} appear more than once in the header; "
            "each column is allowed once"
        )
    missing = [name for name in REQUIRED_COLUMNS if name not in header]
    if missing:
        shown = [name if name.isprintable() else repr(name) for name in header]  # one line
        found = ", ".join(shown) if header else "none (empty file)"
        raise ValueError(
            f"{path.name}: missing column(s) {', '.join(missing)}; "
            f"required are {', '.join(REQUIRED_COLUMNS)}; found: {found}"
        )
    return tuple(name for name in STEP_LOG_COLUMNS if name in header)


def _read_rows(path: Path, handle) -> tuple[tuple[str, ...], dict[str, list], set[int], int]:
    """(columns present, kept values by column plus ``line``, episode ids seen, rows skipped)."""
    reader = csv.DictReader(handle)
    present = _columns_present(path, reader)
    kept: dict[str, list] = {name: [] for name in (*present, "line")}
    episodes_seen: set[int] = set()
    skipped = 0
    for row in reader:
        line = reader.line_num  # the file's line (blank lines and quoted line breaks count)
        episode, values = parse_row(row, present, line)
        episodes_seen.add(episode)
        if values is None:
            skipped += 1
            continue
        kept["line"].append(line)
        for name, value in values.items():
            kept[name].append(value)
    if not episodes_seen:  # every row adds its episode, so no id means no row
        raise ValueError(f"{path.name}: no rows after the header; a step log needs one row a step")
    return present, kept, episodes_seen, skipped


def read_step_log(path: str | os.PathLike) -> StepLog:
    """Read a step log CSV (see the module docstring for the columns).

    Raises FileNotFoundError if the file does not exist and ValueError for a missing required
    or a repeated column, a header without rows, a row whose field count differs from the
    header's, or a malformed value (naming the line, the column and the value). Rows with an
    empty/NaN temperature or humidity are skipped and counted; readings outside
    :data:`inference.readings.PHYSICAL_RANGE` are refused, those outside ``MODEL_RANGE`` kept
    and described in ``notes``. A UTF-8 byte-order mark is accepted.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as handle:
            present, kept, episodes_seen, skipped = _read_rows(path, handle)
    except UnicodeDecodeError as error:
        raise ValueError(
            f"{path.name}: not UTF-8 text ({error.reason} at byte {error.start})"
        ) from None
    except csv.Error as error:
        raise ValueError(f"{path.name}: not a readable CSV file ({error})") from None
    lines = np.asarray(kept.pop("line"), dtype=np.int64)
    arrays = {name: np.asarray(values, dtype=_DTYPES[name]) for name, values in kept.items()}
    notes = (unusual_readings(name, arrays[name], lines) for name in PHYSICAL_RANGE)
    return StepLog(
        episode=arrays["episode"],
        activity=arrays["activity"],
        temperature=arrays["temperature"],
        humidity=arrays["humidity"],
        valid=arrays.get("valid", np.ones(lines.size, dtype=bool)),
        step=arrays.get("step"),
        occupant=arrays.get("occupant"),
        occupant_action=arrays.get("occupant_action"),
        shs_action=arrays.get("shs_action"),
        reward=arrays.get("reward"),
        columns=present,
        episodes_seen=np.array(sorted(episodes_seen), dtype=np.int64),
        skipped_rows=skipped,
        notes=tuple(note for note in notes if note is not None),
    )


def _episode_labels(log: StepLog, episode_ids: np.ndarray) -> tuple[str, ...]:
    """Each episode's occupant; ValueError naming an episode with several."""
    names, code = np.unique(log.occupant.astype(str), return_inverse=True)
    index = np.searchsorted(episode_ids, log.episode)
    first = np.full(episode_ids.size, names.size)
    np.minimum.at(first, index, code)
    last = np.full(episode_ids.size, -1)
    np.maximum.at(last, index, code)
    several = np.flatnonzero(first != last)
    if several.size:
        episode = episode_ids[several[0]]
        found = sorted(set(log.occupant[log.episode == episode]))
        raise ValueError(
            f"occupant: episode {episode} has several occupants ({', '.join(found)}); "
            "an episode has one occupant"
        )
    return tuple(str(name) for name in names[first])


def step_log_to_episodes(
    log: StepLog,
) -> tuple[EpisodeBatch, np.ndarray, tuple[str, ...] | None]:
    """The valid observations of each episode, padded into one batch (one pass, no loop over
    episodes).

    Returns ``(episodes, episode_ids, occupant_labels)``: the batch has one row per episode id in
    increasing order, observations in step order (file order without a ``step`` column), padded
    to the longest episode; ``occupant_labels`` names each episode's occupant, or is None when the
    log has no ``occupant`` column. Raises ValueError naming an episode that has no usable
    observation (every row invalid or missing a reading), or one with more than one occupant.
    """
    order = np.lexsort((log.step if log.step is not None else np.arange(log.n_rows), log.episode))
    order = order[log.valid[order]]
    episode_ids = log.episodes_seen
    index = np.searchsorted(episode_ids, log.episode[order])  # every id is in episodes_seen
    counts = np.bincount(index, minlength=episode_ids.size)
    if np.any(counts == 0):
        empty = episode_ids[counts == 0]
        raise ValueError(
            f"episode {', '.join(str(e) for e in empty)}: no usable observation (every row is "
            f"invalid or misses a temperature/humidity reading); remove the episode or fix the log"
        )
    position = np.arange(order.size) - (np.cumsum(counts) - counts)[index]
    shape = (episode_ids.size, int(counts.max()))
    activity = np.zeros(shape, dtype=np.int32)
    temperature = np.zeros(shape)  # padding is masked out; 0 keeps NaN away from gradients
    humidity = np.zeros(shape)
    mask = np.zeros(shape, dtype=bool)
    activity[index, position] = log.activity[order]
    temperature[index, position] = log.temperature[order]
    humidity[index, position] = log.humidity[order]
    mask[index, position] = True
    episodes = episode_batch(activity, temperature, humidity, mask)
    if log.occupant is None:
        return episodes, episode_ids, None
    return episodes, episode_ids, _episode_labels(log, episode_ids)
