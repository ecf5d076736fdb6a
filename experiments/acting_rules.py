"""Table 2's POSHS under each acting rule, beside the home without an SHS and the oracle SHS.

``python -m experiments.acting_rules [--seeds 5] [--occupant-counts 2 3 4 5] [--out runs]
[--resume]`` runs, for every N, the home without an SHS, the oracle SHS and the POSHS of
Experiment B's config under each rule of ``RULES`` (same seeds, occupants and protocol as Table
2), and writes ``OUT/acting_rules/``: ``summary.json`` (per rule and N: reward, TH-setting steps,
gain share, worst (seed, occupant) cell, test accuracy and the identification oracle's, each
over seeds), ``acting_rules.csv`` and ``run.json``. README, "Smart homes that act".
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bayes_home.poshs import PoshsConfig
from experiments import exp_bc
from experiments.exp_bc import NeuralExperimentConfig, default_config
from experiments.exp_bc_outputs import (
    ORACLE,
    WITHOUT_SHS,
    gain_shares,
    reward_gains,
    worst_occupant_cell,
)
from experiments.intervals import INTERVAL_TEXT, format_interval, interval_summary
from experiments.poshs_cell import poshs_unit
from experiments.runner import Experiment, run_experiment
from experiments.scores import at_test, mean_at_test

__all__ = ["FOLDER", "RULES", "acting_rules_experiment", "main", "selected_rules"]

FOLDER = "acting_rules"
# Each rule's settings over Table 2's POSHS (``experiments.settings.experiment_poshs_config``).
RULES: dict[str, dict[str, Any]] = {
    "gates, shadow training (before)": {"acting": "gates", "shadow_training": True},
    "expected gain, shadow training": {"shadow_training": True},
    "expected gain, wrong move costs 2": {"wrong_move_cost": 2.0},
    "expected gain, prior weight 5": {"press_prior": 5.0},
    "expected gain (default)": {},
}


def _unit_name(rule: str, n: int) -> str:
    return f"poshs_rule{list(RULES).index(rule)}_n{n}"


def _rule_config(config: NeuralExperimentConfig, rule: str) -> PoshsConfig:
    return dataclasses.replace(config.poshs, tau=config.tau, **RULES[rule])


def _numbered_rules() -> str:
    """``0 = 'gates, shadow training (before)'; 1 = …``: how ``--rules`` numbers them."""
    return "; ".join(f"{i} = {rule!r}" for i, rule in enumerate(RULES))


def selected_rules(numbers: Sequence[int] | None) -> tuple[str, ...]:
    """The rules of ``RULES`` at positions ``numbers`` (all of them for None), in ``RULES``'
    order; a number out of range or repeated is refused, naming what is allowed."""
    if numbers is None:
        return tuple(RULES)
    if (
        not numbers
        or len(set(numbers)) != len(numbers)
        or not set(numbers) <= set(range(len(RULES)))
    ):
        raise ValueError(
            f"acting rules {list(numbers)}: distinct numbers among {_numbered_rules()}"
        )
    return tuple(rule for i, rule in enumerate(RULES) if i in numbers)


def acting_rules_experiment(
    config: NeuralExperimentConfig, rules: Sequence[str] = tuple(RULES)
) -> Experiment:
    """The runner's declaration: without SHS and oracle units (Experiment B's), a POSHS unit per
    rule of ``rules`` (names of ``RULES``; a unit keeps its rule's number, so a run of some
    rules resumes into a run of all) and N, and the summary."""
    unknown = [rule for rule in rules if rule not in RULES]
    if unknown or not rules:
        raise ValueError(f"acting rules {list(rules)}: some of {list(RULES)}")
    reference = {unit.name: unit for unit in exp_bc.units(config)}
    units = []
    for n in config.occupant_counts:
        units += [reference[config.unit_name(kind, n)] for kind in (WITHOUT_SHS, ORACLE)]
        episodes = (config.poshs_train_episodes, config.test_episodes)
        units += [
            poshs_unit(
                _unit_name(rule, n), config, config.band, n, _rule_config(config, rule), *episodes
            )  # fmt: skip
            for rule in rules
        ]
    return Experiment(
        folder=FOLDER,
        units=units,
        summary=lambda results: _summary(config, rules, results),
        tables=lambda summary: {"acting_rules.csv": _rows(config, summary)},
        figures=lambda summary, results, folder: [],
        text=lambda summary: _text(config, summary),
    )


def _accuracy(predicted, occupant) -> np.ndarray:
    return (predicted == occupant).mean(1)


def _summary(
    config: NeuralExperimentConfig, rules: Sequence[str], results: Mapping[str, Any]
) -> dict[str, Any]:
    """Per N and rule: reward, TH steps, gain share, worst cell, accuracy and oracle accuracy."""
    summary: dict[str, Any] = {"interval": INTERVAL_TEXT, "seeds": config.seed_list, "rules": {}}
    for n in config.occupant_counts:
        alone = results[config.unit_name(WITHOUT_SHS, n)]
        oracle = results[config.unit_name(ORACLE, n)]
        rewards = {
            WITHOUT_SHS: alone.occupant_reward.reshape(config.seeds, -1).astype(np.float64).mean(1),
            ORACLE: mean_at_test(oracle.occupant_reward, oracle.phase),
        }
        for rule in rules:
            poshs = results[_unit_name(rule, n)]
            rewards[rule] = mean_at_test(poshs.occupant_reward, poshs.phase)
        shares = gain_shares(reward_gains(rewards))
        for rule in rules:
            poshs = results[_unit_name(rule, n)]
            occupant = at_test(poshs.occupant, poshs.phase)
            summary["rules"].setdefault(rule, {})[str(n)] = {
                "reward": interval_summary(rewards[rule]),
                "th_steps": interval_summary(mean_at_test(poshs.th_steps, poshs.phase)),
                "gain_share": interval_summary(shares[rule]) if rule in shares else None,
                "worst_occupant_cell": worst_occupant_cell(
                    at_test(poshs.occupant_reward, poshs.phase),
                    occupant,
                    alone.occupant_reward,
                    config.seed_list,
                    config.letters[:n],
                ),  # fmt: skip
                "accuracy": interval_summary(
                    _accuracy(at_test(poshs.predicted, poshs.phase), occupant)
                ),
                "oracle_accuracy": interval_summary(_accuracy(poshs.oracle_predicted, occupant)),
            }
        summary.setdefault(WITHOUT_SHS, {})[str(n)] = interval_summary(rewards[WITHOUT_SHS])
        summary.setdefault(ORACLE, {})[str(n)] = {
            "reward": interval_summary(rewards[ORACLE]),
            "th_steps": interval_summary(mean_at_test(oracle.th_steps, oracle.phase)),
        }
    return summary


def _mean(value: Mapping[str, Any] | None) -> float | None:
    return None if value is None else value["mean"]


def _rows(config: NeuralExperimentConfig, summary: Mapping[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for rule, cells in summary["rules"].items():
        for n, cell in cells.items():
            rows.append({
                "rule": rule,
                "occupants": int(n),
                "reward": _mean(cell["reward"]),
                "th_steps": _mean(cell["th_steps"]),
                "gain_share": _mean(cell["gain_share"]),
                "worst_cell_difference": cell["worst_occupant_cell"]["reward_difference"],
                "accuracy": _mean(cell["accuracy"]),
                "oracle_accuracy": _mean(cell["oracle_accuracy"]),
                "seeds": config.seeds,
            })  # fmt: skip
    return rows


def _text(config: NeuralExperimentConfig, summary: Mapping[str, Any]) -> str:
    """A line per rule and N: reward, steps, gain share, worst cell, accuracy vs the oracle's."""
    lines = ["rule                               N  reward  steps  gain share         worst  "
             "accuracy / oracle"]  # fmt: skip
    for rule, cells in summary["rules"].items():
        for n, cell in cells.items():
            lines.append(
                f"{rule:<35}{n}  {_mean(cell['reward']):.1f}  {_mean(cell['th_steps']):5.1f}  "
                f"{format_interval(cell['gain_share'], 2):<19}"
                f"{cell['worst_occupant_cell']['reward_difference']:+5.1f}  "
                f"{_mean(cell['accuracy']):.2f} / {_mean(cell['oracle_accuracy']):.2f}"
            )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """The command line: ``python -m experiments.acting_rules --help``."""
    parser = argparse.ArgumentParser(
        prog="python -m experiments.acting_rules",
        description=__doc__.split("\n\n")[0] + " Writes OUT/acting_rules/.",
    )
    parser.add_argument("--seeds", type=int, default=5, help="number of seeds (default 5)")
    parser.add_argument(
        "--occupant-counts", type=int, nargs="+", metavar="N", default=None,
        help="numbers of occupants N (default: 2 3 4 5)",
    )  # fmt: skip
    parser.add_argument(
        "--rules", type=int, nargs="+", metavar="I", default=None,
        help=f"run only these rules, by number: {_numbered_rules()} (default: all)",
    )  # fmt: skip
    parser.add_argument("--out", default="runs", help="output folder (default: runs)")
    parser.add_argument("--resume", action="store_true", help="reuse finished units")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    try:
        rules = selected_rules(args.rules)
    except ValueError as error:
        parser.error(str(error))
    config = default_config("lstm").restrict(args.occupant_counts, seeds=args.seeds)
    run_experiment(
        acting_rules_experiment(config, rules),
        config,
        Path(args.out),
        resume=args.resume,
        workers=config.workers,
        progress=not args.no_progress,
        command=["python", "-m", "experiments.acting_rules", *(argv or sys.argv[1:])],
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
