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
