"""`bayes-home bench`: the figures it prints and its bad-input error."""

import argparse
import json

import pytest

from bayes_home.cli import bench


def _run(argv):
    parser = argparse.ArgumentParser()
    bench.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["bench", *argv])
    return args.run(args)


def test_json_reports_throughput_for_each_size(capsys):
    assert (
        _run(
            [
                "--homes",
                "1",
                "2",
                "--filter-homes",
                "8",
                "--repeats",
                "1",
                "--skip-training",
                "--skip-devices",
                "--skip-envs",
                "--json",
            ]
        )
        == 0
    )
    figures = json.loads(capsys.readouterr().out)
    assert [row["homes"] for row in figures["frozen"]] == [1, 2]
    assert all(row["episodes_per_s"] > 0 and row["compile_s"] >= 0 for row in figures["frozen"])
    assert figures["frozen"][0]["ratio_to_first"] == 1.0
    assert figures["training"] == []
    assert figures["belief_filter"]["homes"] == 8 and figures["belief_filter"]["updates_per_s"] > 0
    grid = figures["belief_filter_grid"]
    assert grid["homes"] == 8 and grid["updates_per_s"] > 0
    assert "devices" not in figures and "environments" not in figures


@pytest.mark.parametrize("argv", [["--repeats", "0"], ["--homes", "0"], ["--filter-homes", "0"]])
def test_non_positive_sizes_are_refused(argv):
    with pytest.raises(ValueError, match="must be whole numbers ≥ 1"):
        _run([*argv, "--skip-training"])


def test_training_throughput_trains_one_learner_per_home():
    # Each home is one learner of a one-outfit occupant: keys (homes, 1), a clothing axis of 1.
    row = bench.training_throughput(2, 1)
    assert row["homes"] == 2 and row["episodes_per_s"] > 0 and row["compile_s"] >= 0
