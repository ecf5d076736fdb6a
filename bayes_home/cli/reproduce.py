"""``bayes-home reproduce``: run one of the paper's experiments and write its tables and figures."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

__all__ = [
    "add_parser",
    "run_all_command",
    "run_exp_a_command",
    "run_neural_command",
    "run_variability_command",
]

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

_NEURAL_DESCRIPTION = """\
Experiment {letter} of the paper (Section 5): the {title} baseline beside the POSHS. For every
seed the occupants a … e are trained alone (or read from OUT/occupants/), then for N = 2, 3,
4, 5: each occupant alone (50 episodes), the oracle SHS (it knows who is home and presses what
they would press next: the ceiling of Table 2), the POSHS (Experiment A's protocol) and the
{title} Q-network (175 training episodes, 50 test episodes per occupant with its action
applied; the occupant identified by KS tests of the network's embeddings). Every SHS applies a
move when the chance that the occupant would press that button makes pressing it pay. All seeds
of a cell run at once; two cells at a time.

Writes into OUT/{folder}/:
  summary.json          every score as mean and 95% Student-t interval over seeds
  table1_{network}.csv{pad}Table 1 ({title}): accuracy and F1 per occupant and their
                        mean, the paper's beside
  table2_rewards.csv    Table 2: occupant reward (and TH-setting steps) without SHS, with the
                        oracle SHS, the POSHS and the {title}, paper beside; each SHS's
                        gain over no SHS, its share of the oracle's gain, its worst
                        (seed, occupant)
  fig4_th_steps.png     Fig. 4: TH-setting steps per test episode, per SHS and N
  fig5_loss.png         Fig. 5: the network's training loss per episode, per N
  run.json              resolved config, seeds, package versions, git revision
  units/                raw results of each finished cell (used by --resume)
"""

_ALL_DESCRIPTION = """\
Experiments A, B and C one after another into OUT/ (exp_a/, exp_b/, exp_c/, occupants/ shared
by all three), then the report OUT/report.md with every table and figure beside the paper's.
--seeds, --occupant-counts and the occupant model (--clothing-spread, --paper-occupants) apply
to every experiment; --resume skips finished cells. The variability sweep is not part of it
(bayes-home reproduce variability).
"""

_VARIABILITY_DESCRIPTION = """\
The variability sweep: Experiment A's main cells (d_0.25, 12d; N = 2, 3, 4, 5) as the
occupants' clothing varies more from day to day. At each clothing spread S (clo: each episode an
occupant wears clo - S, clo or clo + S, with one learnt policy per outfit) the occupants are
trained anew (kept in OUT/occupants/) and the POSHS and the Bayes-optimal oracle run with
Experiment A's protocol. Default spreads: 0 (one outfit), 0.1 (the default), 0.2 and 0.4.

Writes into OUT/variability/:
  summary.json     per spread and N, the POSHS's and the oracle's scores as in Experiment A's
                   summary (mean and 95% Student-t interval over seeds)
  variability.csv  mean test accuracy and F1 of both, per spread and N
  variability.png  test accuracy against clothing spread, a panel per N, 95% bands
  run.json         resolved config, seeds, package versions, git revision
  units/           raw results of each finished (spread, N) (used by --resume)
"""

_EXP_A_EPILOG = """\
examples:
  bayes-home reproduce exp-a
  bayes-home reproduce exp-a --occupant-counts 2 3 --seeds 3 --out results
  bayes-home reproduce exp-a --resume          # after an interruption: skip finished cells
"""


def _add_common_options(parser, default_seeds: str, episodes: str) -> None:
    """The options every experiment shares."""
    parser.add_argument(
        "--occupant-counts",
        type=int,
        nargs="+",
        metavar="N",
        help="numbers of occupants N to run (default: those of the config, 2 3 4 5)",
    )
    parser.add_argument("--seeds", type=int, help=f"number of seeds (default {default_seeds})")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("runs"),
        help="output folder (default: runs)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="reuse cells already finished in OUT/<experiment>/units/ with the same settings",
    )
    parser.add_argument("--train-episodes", type=int, help=f"SHS training episodes ({episodes})")
    parser.add_argument(
        "--test-episodes", type=int, help="SHS test episodes per occupant (default 50)"
    )
    parser.add_argument(
        "--occupant-episodes",
        type=int,
        help="episodes each occupant trains alone before the experiment (default 350)",
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    hosts = parser.add_argument_group(
        "many hosts",
        "every process runs the same command with its own --process-id (or the environment "
        "variables JAX_COORDINATOR_ADDRESS, JAX_NUM_PROCESSES, JAX_PROCESS_ID); seeds and homes "
        "are spread over the devices of all hosts; process 0 writes OUT, which all must see",
    )
    hosts.add_argument(
        "--coordinator",
        metavar="HOST:PORT",
        help="address of process 0, where JAX's distributed runtime starts its coordinator",
    )
    hosts.add_argument(
        "--process-count", type=int, metavar="N", help="number of processes (hosts) in the run"
    )
    hosts.add_argument("--process-id", type=int, metavar="I", help="this process: 0 … N − 1")


def _clothing_spread(text: str) -> float:
    """``--clothing-spread`` / a ``--levels`` entry: a spread in clo, 0 … CLOTHING_SPREAD_MAX."""
    from bayes_home.config import CLOTHING_SPREAD_MAX

    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or not 0 <= value <= CLOTHING_SPREAD_MAX:  # NaN fails too
        raise argparse.ArgumentTypeError(
            f"{text!r} is not allowed: a spread in clo, 0 … {CLOTHING_SPREAD_MAX:g} "
            "(0 = the same clothing every day)"
        )
    return value


def _levels(text: str) -> tuple[float, ...]:
    """``--levels 0,0.1,0.2``: distinct spreads in clo, comma-separated."""
    words = text.split(",")
    if any(not word.strip() for word in words):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not allowed: spreads in clo separated by commas, such as 0,0.1,0.2"
        )
    levels = tuple(_clothing_spread(word.strip()) for word in words)
    if len(set(levels)) != len(levels):
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: distinct spreads")
    return levels


def _add_occupant_options(parser, spread: bool = True) -> None:
    """The occupant model's options (``spread``: with ``--clothing-spread``)."""
    if spread:
        parser.add_argument(
            "--clothing-spread",
            type=_clothing_spread,
            metavar="CLO",
            help="the occupants' day-to-day clothing: each episode clo - CLO, clo or clo + CLO "
            "(default: the occupant model's, 0.1; 0 with --paper-occupants)",
        )
    parser.add_argument(
        "--paper-occupants",
        action="store_true",
        help="the paper's occupant model: one outfit, reset-only training from the optimistic "
        "start"
        + (" (with --clothing-spread: the paper's training, that clothing)" if spread else ""),
    )


def add_parser(subparsers) -> None:
    """Register ``reproduce`` and its experiments."""
    parser = subparsers.add_parser(
        "reproduce",
        help="run the paper's experiments (tables, figures, many seeds)",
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
    _add_common_options(exp_a, "10", "default 150")
    _add_occupant_options(exp_a)
    exp_a.add_argument(
        "--config", type=Path, help="experiment TOML (default: the packaged exp_a.toml)"
    )
    exp_a.set_defaults(run=run_exp_a_command)
    for name, letter, title, network in (
        ("exp-b", "B", "LSTM", "lstm"),
        ("exp-c", "C", "Transformer", "transformer"),
    ):
        folder = name.replace("-", "_")
        command = experiments.add_parser(
            name,
            help=f"Experiment {letter}: the {title} baseline (Table 1, Table 2, Figs. 4 and 5)",
            description=_NEURAL_DESCRIPTION.format(
                letter=letter,
                title=title,
                folder=folder,
                network=network,
                pad=" " * max(1, 22 - len(f"table1_{network}.csv")),
            ),  # fmt: skip
            epilog=(
                f"examples:\n  bayes-home reproduce {name}\n"
                f"  bayes-home reproduce {name} --occupant-counts 2 --seeds 2 --out results\n"
                f"  bayes-home reproduce {name} --resume     # after an interruption"
            ),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        _add_common_options(command, "5", "default 175")
        _add_occupant_options(command)
        command.add_argument(
            "--config", type=Path, help=f"experiment TOML (default: the packaged {folder}.toml)"
        )
        command.set_defaults(run=run_neural_command, network=network)
    every = experiments.add_parser(
        "all",
        help="Experiments A, B and C, then the report (OUT/report.md)",
        description=_ALL_DESCRIPTION,
        epilog=(
            "examples:\n  bayes-home reproduce all --seeds 5\n"
            "  bayes-home reproduce all --resume     # after an interruption"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_common_options(every, "10 for A, 5 for B and C", "defaults 150 / 175")
    _add_occupant_options(every)
    every.set_defaults(run=run_all_command)
    sweep = experiments.add_parser(
        "variability",
        help="Experiment A's POSHS and oracle against the occupants' day-to-day clothing spread",
        description=_VARIABILITY_DESCRIPTION,
        epilog=(
            "examples:\n  bayes-home reproduce variability --seeds 5\n"
            "  bayes-home reproduce variability --levels 0,0.1,0.3 --occupant-counts 2 3\n"
            "  bayes-home reproduce variability --resume     # after an interruption"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_common_options(sweep, "10", "default 150")
    sweep.add_argument(
        "--levels",
        type=_levels,
        metavar="S,S,...",
        help="the clothing spreads in clo, comma-separated (default 0,0.1,0.2,0.4)",
    )
    _add_occupant_options(sweep, spread=False)
    sweep.add_argument(
        "--config", type=Path, help="Experiment A's TOML (default: the packaged exp_a.toml)"
    )
    sweep.set_defaults(run=run_variability_command)


def _overrides(args: argparse.Namespace, config):
    """The config with the command line's episode counts and occupant model applied."""
    changes = {
        name: value
        for name, value in (
            ("train_episodes", args.train_episodes),
            ("test_episodes", args.test_episodes),
        )
        if value is not None
    }
    if args.occupant_episodes is not None:
        changes["occupant_training"] = dataclasses.replace(
            config.occupant_training, episodes=args.occupant_episodes
        )
    if args.paper_occupants:
        changes["occupant_model"] = "paper"
    if getattr(args, "clothing_spread", None) is not None:
        changes["clothing_spread"] = args.clothing_spread
    return dataclasses.replace(config, **changes)


def _check_out(out: Path, folders: tuple[str, ...], report: bool = False) -> None:
    """Refuse (ValueError, naming --out) an output folder the experiments cannot write, before
    any work: ``OUT/<folder>/`` and its ``units/`` for each experiment, ``OUT/occupants/``, and
    with ``report`` the file ``OUT/report.md``."""
    from experiments.runner import check_outputs
    from inference.files import check_output_file

    for folder in folders:
        check_outputs(out, folder)
    if report:
        check_output_file(out / "report.md", "--out")


def _start_distributed(args: argparse.Namespace) -> None:
    """JAX's distributed runtime from --coordinator, --process-count, --process-id or their
    environment variables (nothing on one host). Call it before importing the experiments:
    importing some of them makes JAX arrays, which starts JAX on this host alone."""
    from bayes_home.devices import initialize_distributed

    initialize_distributed(args.coordinator, args.process_count, args.process_id)


def _run(runner, config, args: argparse.Namespace) -> int:
    """``runner(config, out, resume=…, progress=…, command=…)`` with the options; exit code 0."""
    runner(
        config,
        args.out,
        resume=args.resume,
        progress=not args.no_progress,
        command=command_line(args),
    )
    return 0


def run_exp_a_command(args: argparse.Namespace) -> int:
    """Resolve the configuration from the TOML file and the options, then run Experiment A."""
    _start_distributed(args)  # before the imports: some make JAX arrays
    from experiments.exp_a import DEFAULT_CONFIG, load_exp_a_config, run_exp_a

    _check_out(args.out, ("exp_a",))
    config = load_exp_a_config(getattr(args, "config", None) or DEFAULT_CONFIG)
    config = config.restrict(occupant_counts=args.occupant_counts, seeds=args.seeds)
    config = _overrides(args, config)
    return _run(run_exp_a, config, args)


def run_neural_command(args: argparse.Namespace) -> int:
    """Resolve the configuration, then run Experiment B (LSTM) or C (Transformer)."""
    _start_distributed(args)
    from experiments.exp_bc import (
        FOLDERS,
        default_config,
        load_neural_experiment_config,
        run_neural_experiment,
    )

    _check_out(args.out, (FOLDERS[args.network],))
    config_path = getattr(args, "config", None)
    if config_path is None:
        config = default_config(args.network)
    else:
        config = load_neural_experiment_config(config_path)
        if config.network != args.network:
            raise ValueError(
                f"{config_path}: neural.network = {config.network!r}, but "
                f"reproduce {args.experiment} runs {args.network!r}"
            )
    config = config.restrict(occupant_counts=args.occupant_counts, seeds=args.seeds)
    config = _overrides(args, config)
    return _run(run_neural_experiment, config, args)


def run_variability_command(args: argparse.Namespace) -> int:
    """Resolve Experiment A's configuration and the levels, then run the variability sweep."""
    _start_distributed(args)
    from experiments.exp_a import DEFAULT_CONFIG, load_exp_a_config
    from experiments.variability import DEFAULT_LEVELS, FOLDER, VariabilityConfig, run_variability

    _check_out(args.out, (FOLDER,))
    experiment = _overrides(args, load_exp_a_config(args.config or DEFAULT_CONFIG))
    config = VariabilityConfig(experiment, args.levels or DEFAULT_LEVELS)
    config = config.restrict(occupant_counts=args.occupant_counts, seeds=args.seeds)
    return _run(run_variability, config, args)


def run_all_command(args: argparse.Namespace) -> int:
    """Experiments A, B and C into the same folder, then the report."""
    _start_distributed(args)
    _check_out(args.out, ("exp_a", "exp_b", "exp_c"), report=True)  # all before the first
    run_exp_a_command(args)
    for network in ("lstm", "transformer"):
        run_neural_command(argparse.Namespace(**{**vars(args), "network": network}))
    from bayes_home.devices import is_main_process
    from experiments.report import write_report

    if is_main_process():
        print(f"wrote {write_report(args.out)}")
    return 0


def command_line(args: argparse.Namespace) -> list[str]:
    """The command as the user could type it again (for the run record)."""
    words = ["bayes-home", "reproduce", args.experiment]
    for name, value in sorted(vars(args).items()):
        if name in ("command", "experiment", "run") or value in (None, False):
            continue
        words.append(f"--{name.replace('_', '-')}")
        if isinstance(value, list):
            words += [str(v) for v in value]
        elif isinstance(value, tuple):  # --levels
            words.append(",".join(f"{v:g}" for v in value))
        elif value is not True:
            words.append(str(value))
    return words
