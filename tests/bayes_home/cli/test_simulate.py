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
        (["--band", "7"], "band = 7.0 is not allowed: .*≤ 3"),
    ],
)
def test_bad_arguments_raise_value_error_naming_the_value(argv, message):
    args = parse(argv)
    with pytest.raises(ValueError, match=message):
        args.run(args)


# -- issue 12: bad input and faults (cases 4, 5, 6, 7, 10) ---------------------------------------


@pytest.fixture
def no_training(monkeypatch):
    """Fail the test if the command trains: checks must come before the work."""
    import bayes_home.occupants

    def refuse(*args, **kwargs):
        raise AssertionError("trained although the arguments are refused")

    monkeypatch.setattr(bayes_home.occupants, "train_occupants", refuse)


@pytest.fixture
def copied(first_run, tmp_path):
    """The first run's occupants file and log pair, copied to a fresh folder."""
    _, paths, printed = first_run
    copies = {}
    for name, path in [*paths.items(), ("record", paths["log"].with_suffix(".run.json"))]:
        copies[name] = tmp_path / path.name
        copies[name].write_bytes(path.read_bytes())
    return copies, printed


def test_unwritable_log_paths_are_refused_before_training(tmp_path, no_training):
    regular = tmp_path / "file"
    regular.write_text("x")
    for log, message in [(regular / "x.csv", "is not a folder"), (tmp_path, "is a folder")]:
        args = parse([*SMALL, "--log", str(log)])
        with pytest.raises(ValueError, match=f"--log {log}: .*{message}"):
            args.run(args)


@pytest.mark.parametrize("seed", ["99999999999999999999", "-1", str(2**32 - 1)])
def test_seeds_jax_cannot_take_are_refused(seed, no_training):
    args = parse([*SMALL, "--seed", seed])
    with pytest.raises(ValueError, match=rf"--seed = {seed} is not allowed: .*0 … 4294967294"):
        args.run(args)


def test_occupants_file_that_is_a_folder_is_refused(tmp_path, no_training):
    args = parse([*SMALL, "--occupants-file", str(tmp_path)])
    with pytest.raises(ValueError, match="--occupants-file .*is a folder"):
        args.run(args)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (["--training-episodes", "60"], "training.episodes 50 → 60"),
        (["--seed", "1"], "seed 0 → 1"),
        (["--band", "0.5"], "occupants.a.band 0.25 → 0.5"),
    ],
)
def test_occupants_file_of_other_settings_is_refused_not_overwritten(copied, change, message):
    copies, _ = copied
    before = copies["occupants"].read_bytes()
    args = parse([*SMALL, *change, "--occupants-file", str(copies["occupants"])])
    with pytest.raises(ValueError, match=f"other settings .*{message}.*not overwritten"):
        args.run(args)
    assert copies["occupants"].read_bytes() == before


def test_interrupt_before_the_record_leaves_the_old_log_and_record(copied, monkeypatch):
    import bayes_home.provenance

    copies, _ = copied
    before = {name: copies[name].read_bytes() for name in ("log", "record")}

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(bayes_home.provenance, "run_metadata", interrupted)
    argv = [*SMALL, "--seed", "0", "--episodes", "4", "--no-progress"]
    args = parse([*argv, "--occupants-file", str(copies["occupants"]), "--log", str(copies["log"])])
    with pytest.raises(KeyboardInterrupt):
        args.run(args)
    assert {name: copies[name].read_bytes() for name in before} == before
    assert sorted(p.name for p in copies["log"].parent.iterdir()) == sorted(
        p.name for p in copies.values()
    )  # no temporaries left


def test_many_chunks_write_the_log_and_summary_of_one(copied, tmp_path, monkeypatch):
    import bayes_home.simulation

    copies, printed = copied
    monkeypatch.setattr(bayes_home.simulation, "CHUNK_HOMES", 4)  # 6 homes: 2 chunks, 1 padded
    log = tmp_path / "chunked" / "steps.csv"
    argv = [*SMALL, "--json", "--no-progress", "--occupants-file", str(copies["occupants"])]
    summary = json.loads(run([*argv, "--log", str(log)]))
    assert log.read_bytes() == copies["log"].read_bytes()
    one = json.loads(printed)["occupants"]
    for name, row in summary["occupants"].items():
        # float64 merge of chunks against numpy's float32 one-shot mean: round-off only
        assert row["mean_reward"] == pytest.approx(one[name]["mean_reward"], rel=1e-6)
        assert row["preferred_temperature"]["mean"] == pytest.approx(
            one[name]["preferred_temperature"]["mean"], rel=1e-6
        )


def test_ctrl_c_between_chunks_stops_and_writes_nothing(copied, tmp_path, monkeypatch):
    import bayes_home.simulation

    copies, _ = copied
    monkeypatch.setattr(bayes_home.simulation, "CHUNK_HOMES", 2)
    calls = []

    def add_then_interrupt(self, first, records):
        calls.append(first)
        if len(calls) == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(bayes_home.simulation.SummaryAccumulator, "add", add_then_interrupt)
    folder = tmp_path / "out"
    folder.mkdir()
    argv = [*SMALL, "--no-progress", "--occupants-file", str(copies["occupants"])]
    args = parse([*argv, "--log", str(folder / "steps.csv")])
    with pytest.raises(KeyboardInterrupt):
        args.run(args)
    assert calls == [0, 2] and list(folder.iterdir()) == []


def test_progress_bar_on_stderr_unless_no_progress(copied, capsys):
    copies, _ = copied
    argv = [*SMALL, "--json", "--occupants-file", str(copies["occupants"])]
    run(argv)
    assert "simulating" in capsys.readouterr().err
    run([*argv, "--no-progress"])
    assert capsys.readouterr().err == ""


def test_broken_pipe_exits_quietly(tmp_path, monkeypatch, capsys):
    from bayes_home import cli

    class ClosedPipe:
        def __init__(self, fd):
            self.fd = fd

        def write(self, text):
            raise BrokenPipeError

        def flush(self):
            raise BrokenPipeError

        def fileno(self):
            return self.fd

    def prints(args):
        print("a row")
        return 0

    with open(tmp_path / "stdout", "w") as target:
        monkeypatch.setattr(simulate_command, "run", prints)
        monkeypatch.setattr("sys.stdout", ClosedPipe(target.fileno()))
        assert cli.main(["simulate"]) == 141
    assert capsys.readouterr().err == ""


def test_argument_errors_are_one_line(capsys):
    from bayes_home import cli

    with pytest.raises(SystemExit) as exit_info:
        cli.main(["simulate", "--seed", "x"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "argument --seed: invalid int value: 'x'" in err


def test_paper_occupants_gives_the_papers_occupant_model():
    from bayes_home.config import paper_occupant_model

    plain = simulate_command.resolve_config(parse(["--occupants", "a", "b"]))
    paper = simulate_command.resolve_config(parse(["--occupants", "a", "b", "--paper-occupants"]))
    assert paper == paper_occupant_model(plain) and paper != plain
