"""``bayes-home occupants check``: the seed spec and its errors, the JSON's keys and summary, the
policy-map figure, the text table, and the paper's occupants being the same every day."""

import contextlib
import io
import json

import pytest

from bayes_home import cli
from bayes_home.cli.occupants import (
    MAX_SEEDS,
    format_table,
    parse_seeds,
    summarise,
    summary_line,
)
from bayes_home.cli.simulate import SEED_MAX
from bayes_home.occupant_check import REWARD_TARGET, OccupantCheck

# The same configuration as the shared ``small_config`` fixture, so compiled code is reused.
SMALL = ["--occupants", "a", "b", "--training-episodes", "50", "--episodes", "3"]
RUN_KEYS = {"command", "config", "seeds", "versions", "python", "git_revision", "created"}
TOP_KEYS = RUN_KEYS | {"episodes", "paper_occupants", "occupants", "summary"}
SUMMARY_KEYS = {
    "reward_target",
    "occupant_seeds",
    "reliable",
    "recovery_mean",
    "recovery_min",
    "ordered_share",
}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def run(argv: list[str]) -> tuple[int, str, str]:
    """``bayes-home occupants check ARGV``: exit code, stdout, stderr."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(["occupants", "check", *argv])
    return code, out.getvalue(), err.getvalue()


@pytest.mark.parametrize(
    ("spec", "seeds"),
    [
        ("0-9", list(range(10))),
        ("0,3,5", [0, 3, 5]),
        ("4", [4]),
        ("0-2,7", [0, 1, 2, 7]),
        (" 1 , 2 - 3 ", [1, 2, 3]),
        ("5-5", [5]),
        (f"{SEED_MAX}", [SEED_MAX]),
    ],
)
def test_seed_specs(spec, seeds):
    assert parse_seeds(spec) == seeds


@pytest.mark.parametrize(
    ("spec", "reason"),
    [
        ("", "'' is not a seed or a range"),
        ("x", "'x' is not a seed or a range"),
        ("1.5", "'1.5' is not a seed or a range"),
        ("-1", "'-1' is not a seed or a range"),
        ("1-2-3", "'1-2-3' is not a seed or a range"),
        ("0,", "'' is not a seed or a range"),
        ("٣", "'٣' is not a seed or a range"),  # a digit, but not one int() should be given
        ("3-1", "the range 3-1 runs backwards"),
        ("1,1", "seed 1 is given more than once"),
        ("0-2,2", "seed 2 is given more than once"),
        (f"{SEED_MAX + 1}", f"{SEED_MAX + 1} is larger than {SEED_MAX}"),
        (f"0-{MAX_SEEDS}", f"more than {MAX_SEEDS} seeds"),
        ("9" * 5000, f"is larger than {SEED_MAX}"),  # refused before int() reads it
    ],
)
def test_bad_seed_specs_are_refused_naming_the_text(spec, reason):
    with pytest.raises(ValueError) as error:
        parse_seeds(spec)
    message = str(error.value)
    assert message.startswith(f"--seeds = {spec!r} is not allowed: ")
    assert reason in message and "like 0-9, 0,3,5 or 4" in message


def test_bad_arguments_are_one_line_before_any_training(tmp_path, monkeypatch):
    def no_training(*_):
        raise AssertionError("trained before refusing the arguments")

    monkeypatch.setattr("bayes_home.occupants.train_occupants", no_training)
    for argv, message in [
        (["--seeds", "x"], "--seeds = 'x' is not allowed"),
        (["--episodes", "0"], "--episodes = 0 is not allowed"),
        (["--figure", str(tmp_path)], f"--figure {tmp_path}: is a folder"),
        (["--occupants", "zz"], "unknown occupant 'zz'"),
    ]:
        code, out, err = run(argv)
        assert (code, out) == (2, "")
        assert err.count("\n") == 1 and err.startswith("bayes-home occupants: error: ")
        assert message in err, err


@pytest.fixture(scope="module")
def checked(tmp_path_factory):
    """Two seeds with JSON and a figure, the progress bar left on (it must go to stderr)."""
    figure = tmp_path_factory.mktemp("occupants") / "policy.png"
    code, out, err = run([*SMALL, "--seeds", "0-1", "--json", "--figure", str(figure)])
    assert code == 0, err
    return json.loads(out), figure, err


def test_json_has_every_measure_per_occupant_and_seed(checked):
    result, _, _ = checked
    assert set(result) == TOP_KEYS
    assert result["seeds"] == [0, 1] and result["episodes"] == 3
    assert [(row["occupant"], row["seed"]) for row in result["occupants"]] == [
        ("a", 0),
        ("b", 0),
        ("a", 1),
        ("b", 1),
    ]
    for row in result["occupants"]:
        assert set(row) == {"occupant", "seed", *OccupantCheck._fields}
        assert 0 <= row["recovery_rate"] <= 1
        assert row["min_reward"] <= row["mean_reward"]
        for name in ("preferred_temperature", "temperature_spread", "settled_comfortable"):
            assert len(row[name]) == 3


def test_json_summary_counts_the_rows(checked):
    result, _, _ = checked
    rows, summary = result["occupants"], result["summary"]
    assert set(summary) == SUMMARY_KEYS
    assert summary == summarise(rows)
    assert summary["occupant_seeds"] == 4
    assert summary["reliable"] == sum(row["mean_reward"] >= REWARD_TARGET for row in rows)
    assert summary["recovery_min"] == min(row["recovery_rate"] for row in rows)


def test_progress_goes_to_stderr_and_figure_is_a_png_with_its_record(checked):
    result, figure, err = checked
    assert "seeds" in err and "seed 1: checking" in err
    assert figure.read_bytes().startswith(PNG_SIGNATURE)
    record = json.loads(figure.with_suffix(".run.json").read_text())
    assert record == result | {"figure_seed": 0}
    # No temporary file is left beside them.
    assert sorted(path.name for path in figure.parent.iterdir()) == [
        "policy.png",
        "policy.run.json",
    ]


def test_table_has_a_row_per_occupant_seed_and_the_summary_line(checked):
    result, _, _ = checked
    table = format_table(result["occupants"]).splitlines()
    assert len(table) == 1 + 4
    assert table[1].split()[:2] == ["a", "0"] and table[4].split()[:2] == ["b", "1"]
    summary = result["summary"]
    line = summary_line(summary)
    assert line.startswith(f"reward ≥ 280: {summary['reliable']}/4 occupant-seeds; recovery ")


def test_paper_occupants_are_the_same_every_day():
    code, out, err = run([*SMALL, "--seeds", "0", "--json", "--no-progress", "--paper-occupants"])
    assert code == 0 and err == ""
    result = json.loads(out)
    assert result["paper_occupants"] is True
    assert all(spec["clothing_spread"] == 0 for spec in result["config"]["occupants"])
    spreads = [
        value
        for row in result["occupants"]
        for value in row["temperature_spread"] + row["humidity_spread"]
        if value is not None  # an activity never settled by the briefly trained occupant
    ]
    assert spreads
    # One outfit and a greedy occupant from the same reset: every episode is the same, and the
    # sd of identical episode means is zero up to the float64 rounding of their mean.
    assert max(spreads) < 1e-9
