"""Property-based tests of the step-log CSV reader and the pool reader, directly and via the CLI.

For any generated input the reader returns a result or raises ValueError with one line naming
what is wrong; the CLI exits 0, or 2 with one line on stderr, and leaves no output (or temporary)
file behind on failure. The generators mix valid and broken pieces so both paths are taken:
header names (known, unknown, repeated, BOM), rows of the wrong length, integers beyond int64,
readings beyond float32 or the physical range, NaN, text, quotes and line breaks.

Bounded by ``max_examples`` (see ``_SETTINGS``) so the file runs in a few seconds; run with
``--hypothesis-show-statistics`` for the number of cases tried.
"""

import csv
import io
import json
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from bayes_home.cli import main
from bayes_home.steplog import STEP_LOG_COLUMNS, read_step_log, step_log_to_episodes
from inference import load_pool, pool_from_dict

# [choice] 100 direct examples each (a few ms to read), 8 through the CLI (a valid log is
# identified, which compiles the filter); no deadline: the first call compiles. capsys is read
# (and so reset) after every call, so sharing it between examples is safe.
_CHECKS = [HealthCheck.too_slow, HealthCheck.function_scoped_fixture]
# derandomize: the same examples on every run, so a CI run cannot differ from the last local one
_SETTINGS = settings(
    max_examples=100, deadline=None, suppress_health_check=_CHECKS, derandomize=True
)
_CLI_SETTINGS = settings(
    max_examples=8, deadline=None, suppress_health_check=_CHECKS, derandomize=True
)

_NAMES = st.one_of(
    st.sampled_from((*STEP_LOG_COLUMNS, "extra", "", " humidity", "Episode")), st.text(max_size=4)
)
_NUMBER_TEXT = st.one_of(
    st.integers(-3, 40).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(("1e308", "-1e39", "3.4e38", "500", "-25", "150", "nan", "inf", "")),
    st.integers(-(2**70), 2**70).map(str),
)
_FIELD = st.one_of(
    _NUMBER_TEXT,
    st.sampled_from(("a", "b", "continue", "leave", "incT", "none", "0", "1", "2")),
    st.text(max_size=5),
)
_HEADER = st.one_of(
    st.just(["episode", "step", "occupant", "activity", "temperature", "humidity", "valid"]),
    st.just(["episode", "occupant", "activity", "temperature", "humidity"]),
    st.lists(_NAMES, min_size=0, max_size=8),
)


@st.composite
def csv_texts(draw) -> str:
    """A step-log-like CSV: a header and rows, most of them well formed."""
    header = draw(_HEADER)
    n_rows = draw(st.integers(0, 8))
    rows = []
    for index in range(n_rows):
        if draw(st.integers(0, 7)):  # mostly a plausible row for the header
            plausible = {
                "episode": str(index // 3),
                "step": str(index % 3),
                "occupant": "ab"[index // 3 % 2],
                "activity": draw(st.sampled_from("012")),
                "temperature": draw(st.sampled_from(("24.5", "26", "22", "9", ""))),
                "humidity": draw(st.sampled_from(("50", "45.5", "75"))),
                "valid": draw(st.sampled_from("01")),
            }
            rows.append([plausible.get(name, draw(_FIELD)) for name in header])
        else:
            rows.append(draw(st.lists(_FIELD, max_size=len(header) + 1)))
    text = io.StringIO()
    csv.writer(text).writerows([header, *rows])
    return draw(st.sampled_from(("", "\ufeff"))) + text.getvalue()


_NUMBER = st.one_of(
    st.floats(-100, 120),
    st.floats(allow_nan=False),
    st.integers(-5, 200),
    st.sampled_from((1e300, 0.0, -1.0, True)),
    st.text(max_size=3),
)


@st.composite
def pool_documents(draw):
    """A pool-like JSON document: occupants with lists of 0..4 numbers, sometimes malformed."""
    if draw(st.integers(0, 9)) == 0:
        return draw(st.recursive(st.none() | st.integers() | st.text(max_size=3), st.lists))
    occupants = []
    for index in range(draw(st.sampled_from((2, 2, 1, 3, 0)))):
        n_values = draw(st.sampled_from((3,) * 6 + (1, 1, 0, 2, 4)))
        entry = {"name": draw(st.sampled_from((f"o{index}",) * 5 + ("o0", "", 7)))}
        for variable, typical in (("temperature", (24.0, 1.0)), ("humidity", (50.0, 2.0))):
            block = {}
            for statistic, value in zip(("mean", "std"), typical, strict=True):
                values = [value] * n_values
                if values and not draw(st.integers(0, 5)):
                    values[draw(st.integers(0, n_values - 1))] = draw(_NUMBER)
                block[statistic] = values
            entry[variable] = block
        occupants.append(entry)
    return {"occupants": occupants}


def _assert_one_line(error: Exception) -> None:
    message = str(error)
    assert message and "\n" not in message, repr(message)
    event("refused")


@_SETTINGS
@given(text=csv_texts())
def test_the_csv_reader_returns_a_log_or_one_line(text):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "log.csv"
        path.write_text(text, encoding="utf-8")
        try:
            episodes, ids, _ = step_log_to_episodes(read_step_log(path))
        except ValueError as error:
            _assert_one_line(error)
            return
    event("read")
    mask = np.asarray(episodes.mask)
    assert mask.shape[0] == ids.size and mask.any(axis=1).all()
    assert np.all(np.abs(np.asarray(episodes.temperature)[mask]) <= 70)


def _read_bytes_or_one_line(name: str, content: bytes, read) -> None:
    """``read`` a file of ``content``: a result or a one-line ValueError, nothing else."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / name
        path.write_bytes(content)
        try:
            read(path)
        except ValueError as error:
            _assert_one_line(error)


@_SETTINGS
@given(data=st.binary(max_size=60))
def test_the_csv_reader_survives_arbitrary_bytes(data):
    header = b"episode,activity,temperature,humidity\n"
    _read_bytes_or_one_line(
        "log.csv", header + data, lambda path: step_log_to_episodes(read_step_log(path))
    )


@_SETTINGS
@given(document=pool_documents())
def test_the_pool_reader_returns_a_pool_or_one_line(document):
    try:
        pool = pool_from_dict(document)
    except ValueError as error:
        _assert_one_line(error)
        return
    event("read")
    std = np.asarray(pool.preferences.std)
    assert np.all(np.isfinite(std.astype(np.float32) ** 2)) and np.all(std > 0)
    assert np.asarray(pool.preferences.mean).shape[1] in (1, 3)


@_SETTINGS
@given(data=st.binary(max_size=40))
def test_the_pool_file_reader_survives_arbitrary_bytes(data):
    _read_bytes_or_one_line("pool.json", b'{"occupants": ' + data, load_pool)


_VALID_POOL = {
    "occupants": [
        {
            "name": name,
            "temperature": {"mean": [24.0 + shift] * 3, "std": [1.0] * 3},
            "humidity": {"mean": [50.0] * 3, "std": [2.0] * 3},
        }
        for name, shift in (("a", 0.0), ("b", 2.0))
    ]
}


def _run_cli(capsys, argv: list[str]) -> tuple[int, str]:
    code = main(argv)
    err = capsys.readouterr().err
    assert code in (0, 2), err
    event(f"{argv[0]} exit {code}")
    if code == 2:
        assert len(err.splitlines()) == 1 and err.startswith(f"bayes-home {argv[0]}: error: "), err
        assert "Traceback" not in err
    return code, err


@_CLI_SETTINGS
@given(text=csv_texts(), document=st.one_of(st.just(_VALID_POOL), pool_documents()))
def test_identify_and_fit_pool_exit_0_or_2_with_one_line(capsys, text, document):
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        log, pool, output = folder / "log.csv", folder / "pool.json", folder / "out.json"
        log.write_text(text, encoding="utf-8")
        pool.write_text(json.dumps(document))
        _run_cli(capsys, ["identify", "--pool", str(pool), str(log), "--json"])
        code, _ = _run_cli(
            capsys, ["fit-pool", str(log), "-o", str(output), "--representation", "4d"]
        )
        assert output.exists() == (code == 0)
        assert sorted(p.name for p in folder.iterdir()) == sorted(
            ["log.csv", "pool.json"] + (["out.json"] if code == 0 else [])
        )
