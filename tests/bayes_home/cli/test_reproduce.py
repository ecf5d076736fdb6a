"""``bayes-home reproduce exp-a``: options, outputs, resuming and errors (tiny settings)."""

import argparse
import json

import pytest

from bayes_home.cli import reproduce

# One cell (d_0.25, 12d, N = 2), one seed, the POSHS trained 20 and tested on 10 episodes per
# occupant: the shapes of the experiments tests' tiny run, so the compiled POSHS is shared.
TINY_TOML = """\
seeds = 1
[[variants]]
name = "poshs"
occupant_counts = [2, 3]
"""
TINY_OPTIONS = ["--occupant-counts", "2", "--train-episodes", "20", "--test-episodes", "10"]


def _parse(argv):
    parser = argparse.ArgumentParser(prog="bayes-home")
    reproduce.add_parser(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


@pytest.fixture(scope="module")
def tiny_toml(tmp_path_factory):
    path = tmp_path_factory.mktemp("config") / "tiny.toml"
    path.write_text(TINY_TOML)
    return path


def test_defaults_write_under_runs_with_the_papers_settings():
    args = _parse(["reproduce", "exp-a"])
    assert str(args.out) == "runs" and not args.resume
    assert args.occupant_counts is None and args.seeds is None


def test_the_help_maps_outputs_to_the_paper(capsys):
    with pytest.raises(SystemExit):
        _parse(["reproduce", "exp-a", "--help"])
    text = capsys.readouterr().out
    for expected in ("table1_poshs.csv", "Fig. 2", "fig3_belief.png", "--resume"):
        assert expected in text


def test_an_experiment_must_be_named(capsys):
    with pytest.raises(SystemExit):
        _parse(["reproduce"])
    assert "EXPERIMENT" in capsys.readouterr().err


def test_run_then_resume(tiny_toml, tmp_path, capsys, monkeypatch):
    from experiments import runner

    version = runner.code_version()  # pinned: a commit elsewhere meanwhile is no code change
    monkeypatch.setattr(runner, "code_version", lambda: version)
    argv = ["reproduce", "exp-a", "--config", str(tiny_toml), "--out", str(tmp_path)]
    args = _parse([*argv, *TINY_OPTIONS, "--no-progress"])
    assert args.run(args) == 0
    printed = capsys.readouterr().out
    assert "poshs" in printed and "0.98/0.96" in printed  # the table, with the paper's cell
    assert f"wrote {tmp_path / 'exp_a'}" in printed
    summary = json.loads((tmp_path / "exp_a" / "summary.json").read_text())
    assert list(summary["poshs"]) == ["2"]  # --occupant-counts 2 dropped N = 3
    record = json.loads((tmp_path / "exp_a" / "run.json").read_text())
    assert record["command"][:3] == ["bayes-home", "reproduce", "exp-a"]
    assert "--resume" not in record["command"]
    assert record["config"]["test_episodes"] == 10

    args = _parse([*argv, *TINY_OPTIONS, "--no-progress", "--resume"])
    assert args.run(args) == 0
    assert "reusing finished unit(s) poshs_n2" in capsys.readouterr().out
    assert json.loads((tmp_path / "exp_a" / "summary.json").read_text()) == summary


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--occupant-counts", "7"], r"exp_a\.occupant_counts = \[7\]"),
        (["--seeds", "0"], r"exp_a\.seeds = 0"),
        (["--test-episodes", "0"], r"exp_a\.test_episodes = 0"),
    ],
)
def test_bad_options_are_named(tiny_toml, tmp_path, options, message):
    args = _parse(
        ["reproduce", "exp-a", "--config", str(tiny_toml), "--out", str(tmp_path), *options]
    )
    with pytest.raises(ValueError, match=message):
        args.run(args)
    assert not (tmp_path / "exp_a").exists()  # nothing written before the settings are valid


@pytest.fixture
def no_experiment(monkeypatch):
    """Any experiment that starts fails the test: the output checks come first."""

    def started(*args, **kwargs):
        raise AssertionError("an experiment started")

    from experiments import exp_a, exp_bc

    monkeypatch.setattr(exp_a, "run_exp_a", started)
    monkeypatch.setattr(exp_bc, "run_neural_experiment", started)


@pytest.mark.parametrize(
    ("command", "blocker", "out", "named"),
    [
        ("exp-a", "out", "out", "out: it exists and is not a folder"),
        ("exp-a", "out/exp_a", "out", "out/exp_a: it exists and is not a folder"),
        ("exp-b", "out/occupants", "out", "out/occupants: it exists and is not a folder"),
        ("all", "out/exp_c", "out", "out/exp_c: it exists and is not a folder"),  # before exp-a
        ("all", "out/report.md/", "out", "report.md: is a folder"),
    ],
)
def test_an_unwritable_out_is_refused_before_any_work(
    tmp_path, capsys, no_experiment, command, blocker, out, named
):
    from bayes_home.cli import main

    blocked = tmp_path / blocker
    blocked.parent.mkdir(parents=True, exist_ok=True)
    if blocker.endswith("/"):
        blocked.mkdir()
    else:
        blocked.write_text("a file")
    code = main(["reproduce", command, "--out", str(tmp_path / out), "--no-progress"])
    assert code == 2
    error = capsys.readouterr().err
    assert error.startswith("bayes-home reproduce: error: --out ") and named in error
    assert error.count("\n") == 1


# -- the occupant model and the variability sweep ---------------------------------------------


@pytest.fixture
def started(monkeypatch):
    """The configs the experiments were started with (none of them runs)."""
    from experiments import exp_a, exp_bc, variability

    configs = []

    def start(config, out, **options):
        configs.append(config)
        return {}

    for module, name in (
        (exp_a, "run_exp_a"),
        (exp_bc, "run_neural_experiment"),
        (variability, "run_variability"),
    ):
        monkeypatch.setattr(module, name, start)
    return configs


def test_the_occupant_options_reach_the_config(tmp_path, started):
    out = ["--out", str(tmp_path)]
    for argv in (["exp-a", *out], ["exp-b", *out]):
        args = _parse(["reproduce", *argv, "--clothing-spread", "0.2", "--paper-occupants"])
        assert args.run(args) == 0
    assert [(c.occupant_model, c.clothing_spread) for c in started] == [("paper", 0.2)] * 2
    args = _parse(["reproduce", "exp-c", *out])
    args.run(args)
    assert (started[-1].occupant_model, started[-1].clothing_spread) == ("default", None)


@pytest.mark.parametrize("value", ["-0.1", "1.5", "nan", "thick"])
def test_a_bad_clothing_spread_is_named(capsys, value):
    with pytest.raises(SystemExit):
        _parse(["reproduce", "exp-a", "--clothing-spread", value])
    error = capsys.readouterr().err
    assert f"argument --clothing-spread: {value!r} is not allowed: a spread in clo, 0 … 1" in error


def test_the_sweep_resolves_its_levels_and_experiment(tmp_path, started):
    argv = ["reproduce", "variability", "--out", str(tmp_path), "--seeds", "2"]
    args = _parse([*argv, "--levels", "0,0.3", "--occupant-counts", "2", "--paper-occupants"])
    assert args.run(args) == 0
    (config,) = started
    assert config.levels == (0.0, 0.3) and config.experiment.seeds == 2
    assert config.experiment.occupant_model == "paper"
    assert [cell.name for _, cell in config.cells()] == ["poshs_n2", "poshs_n2"]
    assert reproduce.command_line(args) == [
        *("bayes-home", "reproduce", "variability", "--levels", "0,0.3", "--occupant-counts", "2"),
        *("--out", str(tmp_path), "--paper-occupants", "--seeds", "2"),
    ]  # as run.json records it
    args = _parse(argv)
    args.run(args)
    assert started[-1].levels == (0.0, 0.1, 0.2, 0.4)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--levels", "0,,0.2"], "argument --levels: '0,,0.2' is not allowed: spreads in clo"),
        (["--levels", "0,0.1,0"], "argument --levels: '0,0.1,0' is not allowed: distinct spreads"),
        (["--levels", "0,2"], "argument --levels: '2' is not allowed: a spread in clo"),
        (["--clothing-spread", "0.1"], "unrecognized arguments: --clothing-spread"),  # it sweeps
    ],
)
def test_bad_sweep_options_are_named(capsys, options, message):
    with pytest.raises(SystemExit):
        _parse(["reproduce", "variability", *options])
    assert message in capsys.readouterr().err


def test_the_sweep_help_names_its_outputs(capsys):
    with pytest.raises(SystemExit):
        _parse(["reproduce", "variability", "--help"])
    text = capsys.readouterr().out
    for expected in ("variability.png", "summary.json", "--levels", "--paper-occupants"):
        assert expected in text


def test_all_runs_a_b_and_c_with_the_occupant_options_and_not_the_sweep(
    tmp_path, started, monkeypatch
):
    from experiments import report

    monkeypatch.setattr(report, "write_report", lambda out: out / "report.md")
    args = _parse(["reproduce", "all", "--out", str(tmp_path), "--clothing-spread", "0"])
    assert args.run(args) == 0
    kinds = [getattr(config, "network", "exp_a") for config in started]
    assert kinds == ["exp_a", "lstm", "transformer"]
    assert {config.clothing_spread for config in started} == {0.0}


def test_the_sweep_refuses_an_unwritable_out_before_any_work(tmp_path, capsys, started):
    from bayes_home.cli import main

    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "variability").write_text("a file")
    assert main(["reproduce", "variability", "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert error.startswith("bayes-home reproduce: error: --out ") and "out/variability" in error
    assert started == []
