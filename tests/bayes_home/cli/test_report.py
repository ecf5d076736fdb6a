"""``bayes-home report``: the default folder, the report written, exit codes and the help."""

import json

import pytest

from bayes_home.cli import build_parser, main

# The smallest Experiment A summary: one seed, POSHS and oracle at N = 2, the paper's cell.
SUMMARY = {
    "interval": "mean over seeds with a 95% Student-t interval",
    "seeds": [0],
    "poshs": {"2": {"mean_accuracy": {"mean": 0.9, "ci95": [None, None]}}},
    "oracle": {"2": {"mean_accuracy": {"mean": 1.0, "ci95": [None, None]}}},
    "paper": {"table1_poshs": {"2": {"mean_accuracy": 0.98, "mean_f1": 0.96}}},
}


def test_the_default_folder_is_runs():
    args = build_parser().parse_args(["report"])
    assert str(args.dir) == "runs"


def test_the_report_is_written_and_its_path_printed(tmp_path, capsys):
    (tmp_path / "exp_a").mkdir()
    (tmp_path / "exp_a" / "summary.json").write_text(json.dumps(SUMMARY))
    assert main(["report", str(tmp_path)]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "report.md")
    assert "| 2 | 0.90 (paper 0.98) | — | — | 1.00 |" in (tmp_path / "report.md").read_text()


def test_a_folder_without_summaries_exits_2_naming_it(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert error.startswith(f"bayes-home report: error: {tmp_path}: no experiment summary found")
    assert not (tmp_path / "report.md").exists()


def test_a_malformed_summary_exits_2_naming_the_file(tmp_path, capsys):
    (tmp_path / "exp_c").mkdir()
    (tmp_path / "exp_c" / "summary.json").write_text("{")
    assert main(["report", str(tmp_path)]) == 2
    assert f"{tmp_path / 'exp_c' / 'summary.json'}: not a valid JSON" in capsys.readouterr().err


def test_an_empty_summary_exits_2_naming_the_file(tmp_path, capsys):
    """Case 8: ``{}`` gave an all-dash report and exit 0."""
    (tmp_path / "exp_a").mkdir()
    (tmp_path / "exp_a" / "summary.json").write_text("{}")
    assert main(["report", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert error.startswith(f"bayes-home report: error: {tmp_path / 'exp_a' / 'summary.json'}: ")
    assert "holds no results" in error and len(error.splitlines()) == 1
    assert not (tmp_path / "report.md").exists()


def test_the_help_says_what_is_read_and_written(capsys):
    with pytest.raises(SystemExit):
        main(["report", "--help"])
    text = capsys.readouterr().out
    for expected in (
        "DIR/exp_a/summary.json",
        "DIR/exp_b/summary.json",
        "DIR/exp_c/summary.json",
        "DIR/report.md",
        "fig4_th_steps_all.png",
        "(default: runs)",
    ):
        assert expected in text
