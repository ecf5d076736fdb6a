"""``bayes-home simulate``: JSON summary keys, the CSV step log, loading saved occupants, a
user-defined occupant from TOML, and errors that name the bad value."""

import argparse
import contextlib
import csv
import io
import json

import pytest

from bayes_home.cli import simulate as simulate_command
from bayes_home.config import OccupantSpec, TrainingConfig
from bayes_home.steplog import STEP_LOG_COLUMNS

# The same configuration as the shared ``small_config`` fixture, so compiled code is reused.
SMALL = ["--occupants", "a", "b", "--training-episodes", "50", "--episodes", "3"]
ROW_KEYS = {
    "mean_reward",
    "std_reward",
    "mean_th_steps",
    "mean_length",
    "preferred_temperature",
    "preferred_humidity",
}


def parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="bayes-home")
    simulate_command.add_parser(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(["simulate", *argv])


def run(argv: list[str]) -> str:
    """Run the command and return what it printed on stdout."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        args = parse(argv)
        assert args.run(args) == 0
    return out.getvalue()


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    """One run that trains, saves the occupants, writes a log and prints JSON."""
    folder = tmp_path_factory.mktemp("simulate")
    paths = {"occupants": folder / "trained.npz", "log": folder / "steps.csv"}
    argv = [
        *SMALL,
        "--json",
        "--occupants-file",
        str(paths["occupants"]),
        "--log",
        str(paths["log"]),
    ]
    return argv, paths, run(argv)


def test_json_prints_exactly_the_documented_keys(first_run):
    _, _, printed = first_run
    summary = json.loads(printed)  # nothing but the JSON on stdout
    assert list(summary) == ["occupants"] and list(summary["occupants"]) == ["a", "b"]
    for row in summary["occupants"].values():
        assert set(row) == ROW_KEYS
        for variable in ("preferred_temperature", "preferred_humidity"):
            assert set(row[variable]) == {"mean", "std"}
            assert len(row[variable]["mean"]) == len(row[variable]["std"]) == 3
        assert row["mean_reward"] <= 294 and 0 < row["mean_length"] <= 140


def test_log_is_a_csv_with_the_documented_columns_in_order(first_run):
    _, paths, printed = first_run
    with open(paths["log"], newline="") as handle:
        rows = list(csv.reader(handle))
    assert tuple(rows[0]) == STEP_LOG_COLUMNS
    summary = json.loads(printed)["occupants"]
    # 3 episodes per occupant: the log holds every step of the 6 episodes.
    lengths = sum(row["mean_length"] * 3 for row in summary.values())
    assert len(rows) - 1 == round(lengths)
    assert {row[2] for row in rows[1:]} == {"a", "b"}
    run_record = json.loads(paths["log"].with_suffix(".run.json").read_text())
    assert run_record["summary"] == json.loads(printed) and run_record["seeds"] == [0]


def test_saved_occupants_match_library_training(first_run, small_trained):
    from bayes_home.occupants import load_occupants

    _, paths, _ = first_run
    saved = load_occupants(paths["occupants"])
    assert saved.config == small_trained.config and saved.seed == 0
    for got, want in zip(saved.tables, small_trained.tables, strict=True):
        assert (got == want).all()


def test_second_run_loads_the_occupants_file_instead_of_training(first_run, monkeypatch):
    argv, paths, printed = first_run
    import bayes_home.occupants

    def no_training(*args, **kwargs):
        raise AssertionError("trained although the occupants file matches")

    monkeypatch.setattr(bayes_home.occupants, "train_occupants", no_training)
    before = paths["occupants"].stat().st_mtime_ns
    assert run(argv) == printed  # same seed, same occupants: the same summary
    assert paths["occupants"].stat().st_mtime_ns == before


def write_toml(tmp_path) -> str:
    path = tmp_path / "home.toml"
    path.write_text(
        '[[occupants]]\nname = "guest"\nmet = [1.1, 1.3, 1.5]\nclothing = 0.7\nband = 0.5\n\n'
        "[training]\nepisodes = 80\n",
        encoding="utf-8",
    )
    return str(path)


def test_config_defines_an_occupant(tmp_path):
    args = parse(["--config", write_toml(tmp_path), "--occupants", "guest", "a"])
    config = simulate_command.resolve_config(args)
    guest = OccupantSpec("guest", met=(1.1, 1.3, 1.5), clothing=0.7, band=0.5)
    assert config.occupants == (guest, OccupantSpec.paper("a"))
    assert config.training == TrainingConfig(episodes=80)


def test_config_occupants_are_the_default_and_flags_override(tmp_path):
    args = parse(["--config", write_toml(tmp_path), "--band", "0.4", "--training-episodes", "50"])
    config = simulate_command.resolve_config(args)
    assert [spec.name for spec in config.occupants] == ["guest"]
    assert config.occupants[0].band == 0.4 and config.training.episodes == 50


def test_run_with_a_user_defined_occupant(tmp_path):
    toml = write_toml(tmp_path)
    argv = ["--config", toml, "--occupants", "guest", "a", "--training-episodes", "50"]
    summary = json.loads(run([*argv, "--episodes", "2", "--json"]))
    assert list(summary["occupants"]) == ["guest", "a"]
    assert set(summary["occupants"]["guest"]) == ROW_KEYS


def test_table_output_names_every_occupant(first_run):
    argv, _, _ = first_run
    table = run([arg for arg in argv if arg != "--json"])
    lines = table.splitlines()
    assert lines[0].split()[0] == "occupant"
    assert [line.split()[0] for line in lines[1:3]] == ["a", "b"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--occupants", "a", "zed"], "unknown occupant 'zed'"),
        (["--episodes", "0"], "--episodes = 0"),
        (["--training-episodes", "0"], "training.episodes = 0"),
        (["--band", "-0.5"], "band = -0.5"),
    ],
)
def test_bad_arguments_raise_value_error_naming_the_value(argv, message):
    args = parse(argv)
    with pytest.raises(ValueError, match=message):
        args.run(args)
