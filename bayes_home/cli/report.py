"""``bayes-home report``: the results of ``reproduce`` as one markdown report beside the paper."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_parser", "run_report"]

DESCRIPTION = """\
Gather the experiments' results into DIR/report.md, ours beside the paper's: each of our values
is the mean over seeds with its 95% interval, `mean [low, high]`, with the paper's in
parentheses. Nothing is rerun; the report reads whichever of these exist (at least one):

  DIR/exp_a/summary.json   Experiment A: POSHS and Bayes-optimal oracle identification,
                           the d_0.50 and 4d variants, new-occupant ROC AUCs
  DIR/exp_b/summary.json   Experiment B: LSTM identification, rewards, TH-setting steps
  DIR/exp_c/summary.json   Experiment C: Transformer identification, rewards, TH-setting steps

and writes:

  DIR/report.md            Table 1 (accuracy, F1), Experiment A variants, ROC AUCs, Table 2
                           (mean occupant reward), TH-setting steps (Fig. 4), parameter counts,
                           "Notable differences": the cells far from the paper's (thresholds
                           stated there) and any SHS whose reward is not above the home's
                           without one; links to every figure in DIR
  DIR/fig4_th_steps_all.png  Fig. 4 with every SHS together (when exp_b or exp_c exists)
"""

EPILOG = """\
examples:
  bayes-home reproduce exp-a && bayes-home report
  bayes-home report results            # after 'bayes-home reproduce exp-a --out results'
"""


def add_parser(subparsers) -> None:
    """Register ``report``."""
    parser = subparsers.add_parser(
        "report",
        help="write DIR/report.md: every table of the paper, ours beside theirs",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "dir",
        metavar="DIR",
        nargs="?",
        type=Path,
        default=Path("runs"),
        help="the output folder of 'bayes-home reproduce' (default: runs)",
    )
    parser.set_defaults(run=run_report)


def run_report(args: argparse.Namespace) -> int:
    """Write the report and print its path (a folder without summaries raises ValueError)."""
    from experiments.report import write_report

    print(write_report(args.dir))
    return 0
