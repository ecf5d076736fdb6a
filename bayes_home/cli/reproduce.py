"""``bayes-home reproduce``: run one of the paper's experiments and write its tables and figures."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

__all__ = ["add_parser", "run_exp_a_command"]

_EXP_A_DESCRIPTION = """\
Experiment A of the paper (Section 5): how well the POSHS identifies who is home from the
temperature and humidity the occupant settles on. For every seed the occupants a … e (the first
N) are trained alone, the POSHS trains for 150 episodes and is tested on 50 episodes per
occupant. Cells: N = 2, 3, 4, 5 (d_0.25, 12d), and N = 2 with the wide band d_0.50 and with the
episode-level 4d preferences. All seeds of a cell run at once.

Writes into OUT/exp_a/:
  summary.json               every score as mean and 95% Student-t interval over seeds
  table1_poshs.csv           Table 1 (POSHS): accuracy and F1 per occupant and their mean,
                             with the paper's values and the Bayes-optimal oracle's
  fig2_training_accuracy.png Fig. 2: identification accuracy per training episode, per N
  fig3_belief.png            Fig. 3: belief in the true occupant over test steps,
                             d_0.25 / d_0.50 x 12d / 4d (N = 2)
  roc_new_occupant.png       new-occupant detection: JSD rule against the Bayesian rule
  run.json                   resolved config, seeds, package versions, git revision
  units/                     raw results of each finished cell (used by --resume)
"""

_EXP_A_EPILOG = """\
examples:
  bayes-home reproduce exp-a
  bayes-home reproduce exp-a --occupants 2 3 --seeds 3 --out results
  bayes-home reproduce exp-a --resume          # after an interruption: skip finished cells
"""


def add_parser(subparsers) -> None:
    """Register ``reproduce`` and its experiments."""
    parser = subparsers.add_parser(
        "reproduce",
        help="run one of the paper's experiments (tables, figures, many seeds)",
        description="Reproduce an experiment of the paper with many seeds.",
    )
    experiments = parser.add_subparsers(dest="experiment", metavar="EXPERIMENT", required=True)
    exp_a = experiments.add_parser(
        "exp-a",
        help="Experiment A: occupant identification (Table 1 POSHS, Figs. 2 and 3, ROC)",
        description=_EXP_A_DESCRIPTION,
        epilog=_EXP_A_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    exp_a.add_argument(
        "--occupants",
        type=int,
        nargs="+",
        metavar="N",
        help="numbers of occupants to run (default: those of the config, 2 3 4 5)",
    )
    exp_a.add_argument("--seeds", type=int, help="number of seeds (default 10)")
    exp_a.add_argument(
        "--out",
        type=Path,
        default=Path("runs"),
        help="output folder; results go to OUT/exp_a/ (default: runs)",
    )
    exp_a.add_argument(
        "--resume",
        action="store_true",
        help="reuse cells already finished in OUT/exp_a/units/ with the same settings",
    )
    exp_a.add_argument(
        "--config", type=Path, help="experiment TOML (default: the packaged exp_a.toml)"
    )
    exp_a.add_argument("--train-episodes", type=int, help="POSHS training episodes (default 150)")
    exp_a.add_argument(
        "--test-episodes", type=int, help="POSHS test episodes per occupant (default 50)"
    )
    exp_a.add_argument(
        "--occupant-episodes",
        type=int,
        help="episodes each occupant trains alone before the experiment (default 350)",
    )
    exp_a.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    exp_a.set_defaults(run=run_exp_a_command)


def run_exp_a_command(args: argparse.Namespace) -> int:
    """Resolve the configuration from the TOML file and the options, then run Experiment A."""
    from experiments.exp_a import DEFAULT_CONFIG, load_exp_a_config, run_exp_a

    config = load_exp_a_config(args.config or DEFAULT_CONFIG)
    config = config.restrict(args.occupants, args.seeds)
    overrides = {
        name: value
        for name, value in (
            ("train_episodes", args.train_episodes),
            ("test_episodes", args.test_episodes),
        )
        if value is not None
    }
    if args.occupant_episodes is not None:
        overrides["occupant_training"] = dataclasses.replace(
            config.occupant_training, episodes=args.occupant_episodes
        )
    config = dataclasses.replace(config, **overrides)
    run_exp_a(
        config,
        args.out,
        resume=args.resume,
        progress=not args.no_progress,
        command=_command_line(args),
    )
    return 0


def _command_line(args: argparse.Namespace) -> list[str]:
    """The command as the user could type it again (for the run record)."""
    words = ["bayes-home", "reproduce", args.experiment]
    for name, value in sorted(vars(args).items()):
        if name in ("command", "experiment", "run") or value in (None, False):
            continue
        words.append(f"--{name.replace('_', '-')}")
        if isinstance(value, list):
            words += [str(v) for v in value]
        elif value is not True:
            words.append(str(value))
    return words
