"""Property-based fuzz of ``bayes-home simulate``'s arguments and TOML config values (issue 12).

For any generated input the command gives a result (exit 0) or refuses it (exit 2) with one line
on stderr; never a traceback, never a partial output (the log folder holds nothing or the whole
log with its record, no temporaries), and the occupants file is never rewritten. Each example
loads the small trained pair from a file (no training), so a valid one runs 2 × 3 tiny episodes
and most invalid ones fail before any work: the examples run in seconds.
"""

import collections
import contextlib
import io
import json
import math
import os
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from bayes_home import cli
from bayes_home.occupants import save_occupants
from bayes_home.provenance import record_describes_log

MAX_EXAMPLES = int(
    os.environ.get("FUZZ_EXAMPLES", 120)
)  # a few seconds: invalid inputs fail fast, valid ones reuse one compilation

NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.integers(-(2**70), 2**70),
    st.sampled_from([0.0, 0.25, 0.5, 1.2, 3.0, 7.0, 500.0, -1.0]),
)
VALUES = st.one_of(
    NUMBERS,
    st.booleans(),
    st.text(max_size=4),
    st.lists(NUMBERS, max_size=4),
    st.lists(st.text(max_size=2), max_size=2),
)
SECTION_KEYS = {
    "occupants": ["name", "met", "clothing", "band", "age"],
    "training": ["episodes", "learning_rate", "chunk_episodes", "discount_root", "random_start"],
    "home": ["max_steps", "mean_radiant_temperature", "air_speed", "shs_applied", "colour"],
    "home.grid": ["temperature_min", "temperature_step", "reset_humidity", "random_reset"],
}


def toml_value(value) -> str:
    """A TOML literal for a generated value (floats as TOML writes nan and inf)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, int):
        return str(value) if -(2**63) <= value < 2**63 else str(float(value))
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string for this alphabet
    return "[" + ", ".join(toml_value(item) for item in value) + "]"


@st.composite
def toml_configs(draw) -> str:
    """A TOML file: a few sections with a few known or unknown keys of any type."""
    lines = []
    if draw(st.booleans()):
        lines.append(f"occupants = {toml_value(draw(VALUES))}")
    for section, keys in SECTION_KEYS.items():
        if not draw(st.booleans()):
            continue
        header = "[[occupants]]" if section == "occupants" else f"[{section}]"
        if section == "occupants" and lines and lines[0].startswith("occupants ="):
            continue  # a key and a table of the same name is not TOML
        lines.append(header)
        for key in draw(st.lists(st.sampled_from(keys), unique=True, max_size=3)):
            lines.append(f"{key} = {toml_value(draw(VALUES))}")
    return "\n".join(lines) + "\n"


INT_TEXT = st.one_of(
    st.sampled_from(["3", "0", "-1", "x", "1.5", "", "1e3"]),
    st.integers(-(2**70), 2**70).map(str),
)
ARGUMENTS = st.fixed_dictionaries(
    {},
    optional={
        "--occupants": st.lists(st.sampled_from(["a", "b", "zed", "", "guest"]), max_size=3),
        "--seed": st.one_of(st.just("0"), INT_TEXT),
        "--episodes": st.sampled_from(["3", "0", "-1", "x", "2.5", "1e9x"]),
        "--band": st.one_of(NUMBERS.map(str), st.sampled_from(["0.25", "abc", "nan"])),
        "--training-episodes": st.sampled_from(["50", "0", "-3", "x"]),
        "--log": st.sampled_from(["out/steps.csv", "file/x.csv", ".", "out/deeper/s.csv"]),
        "--occupants-file": st.sampled_from(["trained.npz", "garbage.npz", "."]),
        "--config": toml_configs(),
    },
)


# The settings the trained file was made with (tests/bayes_home/conftest.py): a line that must
# give a result, so that the result branch is always exercised.
VALID = {"--config": "[training]\nepisodes = 50\nchunk_episodes = 25\n", "--episodes": "3"}


def command_line(arguments: dict, folder: Path) -> list[str]:
    """The argv of one example; paths inside ``folder``, the config written there."""
    argv = ["simulate", "--no-progress", "--json"]
    arguments = {"--occupants-file": "trained.npz", **arguments}  # never train: too slow
    for option, value in arguments.items():
        if option == "--config":
            (folder / "config.toml").write_text(value, encoding="utf-8")
            value = str(folder / "config.toml")
        elif option in ("--log", "--occupants-file"):
            value = str(folder / value)
        if isinstance(value, list):
            argv += [option, *value] if value else []
        else:
            argv.append(f"{option}={value}")
    return argv


def outputs_are_whole(folder: Path) -> bool:
    """No temporaries anywhere; every log has its record, and the record describes it."""
    if any(path.name.endswith(".tmp") for path in folder.rglob("*")):
        return False
    for log in folder.rglob("*.csv"):
        if not record_describes_log(log.with_suffix(".run.json"), log):
            return False
    return True


@pytest.fixture(scope="module")
def trained_file(small_trained, tmp_path_factory) -> bytes:
    path = tmp_path_factory.mktemp("fuzz") / "trained.npz"
    save_occupants(path, small_trained)
    return path.read_bytes()


def run_example(argv: list[str]) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(argv)
        except SystemExit as exit_:  # argparse refuses the command line
            code = exit_.code
    return code, err.getvalue()


def test_simulate_gives_a_result_or_one_line_naming_the_problem(trained_file):
    tried = collections.Counter()

    @settings(
        max_examples=MAX_EXAMPLES,
        deadline=None,
        database=None,
        derandomize=True,  # the same examples on every run: CI cannot be unlucky
        suppress_health_check=[HealthCheck.too_slow],
    )
    @given(arguments=ARGUMENTS)
    @example(arguments=VALID)
    def simulate_any(arguments):
        with tempfile.TemporaryDirectory() as name:
            folder = Path(name)
            (folder / "trained.npz").write_bytes(trained_file)
            (folder / "garbage.npz").write_bytes(b"not an npz file")
            (folder / "file").write_text("a regular file")
            code, err = run_example(command_line(arguments, folder))
            assert code in (0, 2), (code, err)
            if code == 2:
                assert err.count("\n") == 1 and "error: " in err, err
                assert "Traceback" not in err
            assert (folder / "trained.npz").read_bytes() == trained_file  # never overwritten
            assert outputs_are_whole(folder)
            if code == 0:
                tried["result"] += 1
            else:  # what the message names first: an option, a config field, a file
                problem = err.replace(f"{folder}/", "").split("error: ")[1].split(" ")[0]
                tried[problem.rstrip(":")] += 1

    simulate_any()
    print(f"simulate fuzz: {sum(tried.values())} examples tried: {dict(tried)}")
    assert sum(tried.values()) >= MAX_EXAMPLES // 2 and tried["result"] >= 1
