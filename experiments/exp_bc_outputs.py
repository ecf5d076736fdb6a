"""Experiments B and C's outputs from their units: ``summary.json``, ``table1_<network>.csv``,
``table2_rewards.csv``, the printed tables, Fig. 4 (TH-setting steps) and Fig. 5 (loss).

Table 2 beside the paper's: each SHS's mean test reward, and what it gains over the home without
an SHS measured against the oracle SHS (``bayes_home.oracle_shs``), per seed, paired by seed
(every cell of a seed has the same occupants):

- ``reward_gain[N][shs]``: reward with the SHS − reward without one;
- ``gain_share[N][shs]``: its gain / the oracle's gain (1 = all the oracle gets, 0 = nothing);
- ``worst_occupant_cell[N][shs]``: the (seed, occupant) the SHS serves worst, its mean test
  reward with the SHS − its mean reward alone (negative: the SHS costs that occupant reward).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import jax
import numpy as np

from bayes_home.baselines.controller import build_network
from bayes_home.baselines.networks import parameter_count
from bayes_home.poshs import parameter_count as poshs_parameter_count
from experiments import figures
from experiments.intervals import (
    INTERVAL_TEXT,
    MISSING,
    curve_summary,
    format_interval,
    interval_summary,
)
from experiments.paper import PAPER_PARAMETERS, PAPER_TABLE1, PAPER_TABLE2, table1_cells
from experiments.scores import at_test, mean_at_test, shs_identification_cell

if TYPE_CHECKING:
    from experiments.exp_bc import NeuralExperimentConfig

__all__ = [
    "ORACLE",
    "WITHOUT_SHS",
    "format_tables",
    "gain_shares",
    "neural_experiment_summary",
    "reward_gains",
    "tables",
    "worst_occupant_cell",
    "write_figures",
]

NETWORKS_OF_THE_PAPER = ("lstm", "transformer")  # the Table 1 columns each summary carries
PARAMETER_KEY = 0  # initialises the network whose parameters are counted (any key would do)
WITHOUT_SHS = "without_shs"  # the summary key of the home without an SHS
ORACLE = "oracle_shs"  # … and of the oracle SHS, the ceiling of the gain shares


def _result(config: NeuralExperimentConfig, results: Mapping[str, Any], kind: str, n: int):
    return results.get(config.unit_name(kind, n))


def _shs_cells(config: NeuralExperimentConfig) -> tuple[tuple[str, str], ...]:
    """(cell kind, summary key) of every SHS, in Table 2's order."""
    return (("poshs", "poshs"), ("network", config.network), (ORACLE, ORACLE))


def _test_means(
    config: NeuralExperimentConfig, results: Mapping[str, Any], n: int, field_name: str
) -> dict[str, np.ndarray]:
    """Per-seed test means of ``field_name`` for every SHS (and without one) with N occupants, in
    float64 (a gain is a small difference of two of them)."""
    values = {}
    alone = _result(config, results, WITHOUT_SHS, n)
    if alone is not None:
        values[WITHOUT_SHS] = _float64(getattr(alone, field_name)).reshape(config.seeds, -1).mean(1)
    for kind, key in _shs_cells(config):
        result = _result(config, results, kind, n)
        if result is not None:
            values[key] = mean_at_test(getattr(result, field_name), result.phase)
    return values


def _float64(values) -> np.ndarray:
    """``values`` as a float64 array."""
    return np.asarray(values, np.float64)


def reward_gains(rewards: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per seed, each SHS's mean test reward − the home's without an SHS (``rewards``: per-seed
    means by summary key, as ``_test_means``); none without the home's own."""
    if WITHOUT_SHS not in rewards:
        return {}
    alone = _float64(rewards[WITHOUT_SHS])
    return {shs: _float64(v) - alone for shs, v in rewards.items() if shs != WITHOUT_SHS}


def gain_shares(gains: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per seed, each SHS's gain / the oracle SHS's gain (``gains``: ``reward_gains``); none
    without the oracle, or when on some seed the oracle gains nothing (no share is defined)."""
    ceiling = gains.get(ORACLE)
    if ceiling is None or np.any(ceiling <= 0):
        return {}
    return {shs: gain / ceiling for shs, gain in gains.items() if shs != ORACLE}


def worst_occupant_cell(
    reward: np.ndarray,
    occupant: np.ndarray,
    alone: np.ndarray,
    seeds: Sequence[int],
    letters: Sequence[str],
) -> dict[str, Any]:
    """The (seed, occupant) an SHS serves worst: the smallest mean test reward of an occupant
    with the SHS (``reward``, true ``occupant``: (seeds, test E)) − its mean reward alone
    (``alone``: (seeds, n, episodes), occupant-major as ``simulate``), on the same seed."""
    n = len(letters)
    home = occupant[..., None] == np.arange(n)  # (seeds, test E, n)
    with_shs = (_float64(reward)[..., None] * home).sum(1) / home.sum(1)
    difference = with_shs - _float64(alone).reshape(len(seeds), n, -1).mean(-1)
    s, i = np.unravel_index(np.argmin(difference), difference.shape)
    return {"reward_difference": float(difference[s, i]), "seed": seeds[s], "occupant": letters[i]}


def _worst_cells(config, results, n: int) -> dict[str, dict[str, Any]]:
    """``worst_occupant_cell`` of every SHS run with N occupants (none without the home's own)."""
    alone = _result(config, results, WITHOUT_SHS, n)
    cells = {}
    for kind, name in _shs_cells(config):
        result = _result(config, results, kind, n)
        if result is not None and alone is not None:
            cells[name] = worst_occupant_cell(
                at_test(result.occupant_reward, result.phase),
                at_test(result.occupant, result.phase),
                alone.occupant_reward,
                config.seed_list,
                config.letters[:n],
            )
    return cells


def _summary_of_n(config, results, n: int, summary: dict[str, Any]) -> None:
    """Add the cells of N occupants to ``summary``."""
    key, letters = str(n), config.letters[:n]
    for kind, name in (("network", config.network), ("poshs", "poshs")):
        result = _result(config, results, kind, n)
        if result is not None:
            summary.setdefault(name, {})[key] = shs_identification_cell(result, letters)
    rewards = _test_means(config, results, n, "occupant_reward")
    gains = reward_gains(rewards)
    blocks = {
        "rewards": rewards,
        "reward_gain": gains,
        "gain_share": gain_shares(gains),
        "th_steps": _test_means(config, results, n, "th_steps"),
    }
    for block, values in blocks.items():
        if values:
            summary.setdefault(block, {})[key] = {
                shs: interval_summary(v) for shs, v in values.items()
            }
    worst = _worst_cells(config, results, n)
    if worst:
        summary.setdefault("worst_occupant_cell", {})[key] = worst
    network = _result(config, results, "network", n)
    if network is not None:
        training = network.phase[0] == 0
        summary.setdefault("loss", {})[key] = curve_summary(network.loss[:, training])
        summary.setdefault("shs_moves_at_test", {})[key] = interval_summary(
            at_test(network.shs_moves, network.phase).mean(1)
        )


def neural_experiment_summary(
    config: NeuralExperimentConfig, results: Mapping[str, Any]
) -> dict[str, Any]:
    """Experiment B's or C's ``summary.json`` from the finished units (missing ones left out)."""
    network = config.network
    summary: dict[str, Any] = {"interval": INTERVAL_TEXT, "seeds": config.seed_list}
    summary["network"] = network
    for n in config.occupant_counts:
        _summary_of_n(config, results, n, summary)
    model = build_network(config.neural, jax.random.key(PARAMETER_KEY))
    summary["parameters"] = {
        network: parameter_count(model),
        "poshs_5_occupants": poshs_parameter_count(5, config.home),
    }
    summary["paper"] = {
        "table1": {name: table1_cells(name) for name in NETWORKS_OF_THE_PAPER},
        "table2": {str(n): row for n, row in PAPER_TABLE2.items()},
        "parameters": PAPER_PARAMETERS,
    }
    return summary


def _interval_columns(name: str, value: Mapping[str, Any] | None) -> dict[str, Any]:
    """``name``, ``name_ci95_low``, ``name_ci95_high`` of an interval (None where missing)."""
    low, high = (None, None) if value is None else value["ci95"]
    return {
        name: None if value is None else value["mean"],
        f"{name}_ci95_low": low,
        f"{name}_ci95_high": high,
    }


def _table1_rows(config: NeuralExperimentConfig, summary: Mapping[str, Any]) -> list[dict]:
    """Rows of ``table1_<network>.csv``: per N, each occupant's and the mean accuracy and F1."""
    rows = []
    for n in config.occupant_counts:
        cell = summary.get(config.network, {}).get(str(n))
        if cell is None:
            continue
        paper_accuracy, paper_f1 = PAPER_TABLE1[config.network].get(n, (None, None))
        entries = [("mean", cell["mean_accuracy"], cell["mean_f1"])] + [
            (letter, s["accuracy"], s["f1"]) for letter, s in cell["per_occupant"].items()
        ]
        for occupant, accuracy, f1 in entries:
            rows.append({
                "occupants": n,
                "occupant": occupant,
                **_interval_columns("accuracy", accuracy),
                **_interval_columns("f1", f1),
                "paper_accuracy": paper_accuracy if occupant == "mean" else None,
                "paper_f1": paper_f1 if occupant == "mean" else None,
                "seeds": config.seeds,
            })  # fmt: skip
    return rows


def _of_n(summary: Mapping[str, Any], block: str, n: int) -> Mapping[str, Any]:
    """The cells of ``block`` with N occupants (empty where none was computed)."""
    return summary.get(block, {}).get(str(n), {})


def _reward_rows(config: NeuralExperimentConfig, summary: Mapping[str, Any]) -> list[dict]:
    """Rows of ``table2_rewards.csv``: per N and SHS, reward, its gain over the home without an
    SHS and share of the oracle's gain, the occupant it serves worst, and TH-setting steps."""
    rows = []
    for n in config.occupant_counts:
        for shs, value in _of_n(summary, "rewards", n).items():
            worst = _of_n(summary, "worst_occupant_cell", n).get(shs, {})
            rows.append({
                "occupants": n,
                "shs": shs,
                **_interval_columns("reward", value),
                "paper_reward": PAPER_TABLE2.get(n, {}).get(shs),
                **_interval_columns("reward_gain", _of_n(summary, "reward_gain", n).get(shs)),
                **_interval_columns("gain_share", _of_n(summary, "gain_share", n).get(shs)),
                "worst_occupant_difference": worst.get("reward_difference"),
                "worst_occupant_seed": worst.get("seed"),
                "worst_occupant": worst.get("occupant"),
                **_interval_columns("th_steps", _of_n(summary, "th_steps", n).get(shs)),
                "seeds": config.seeds,
            })  # fmt: skip
    return rows


def tables(config: NeuralExperimentConfig, summary: Mapping[str, Any]) -> dict[str, list[dict]]:
    """The CSV tables by file name."""
    return {
        f"table1_{config.network}.csv": _table1_rows(config, summary),
        "table2_rewards.csv": _reward_rows(config, summary),
    }


def format_tables(config: NeuralExperimentConfig, summary: Mapping[str, Any]) -> str:
    """Table 1 (the network) and Table 2 (rewards) as text, ours beside the paper's."""
    network = config.network
    lines = [f"{network}: N  accuracy (95% CI)   F1 (95% CI)          paper acc/F1"]
    for n in config.occupant_counts:
        cell = summary.get(network, {}).get(str(n))
        if cell is not None:
            paper = "/".join(f"{v:.2f}" for v in PAPER_TABLE1[network].get(n, ()))
            lines.append(
                f"{'':<{len(network) + 2}}{n}  {format_interval(cell['mean_accuracy'], 2):<20}"
                f"{format_interval(cell['mean_f1'], 2):<21}{paper}"
            )
    lines.append(
        "occupant reward: N  SHS          mean (95% CI)            gain share (95% CI)  "
        "worst occupant (seed)  paper"
    )
    for n in config.occupant_counts:
        for shs, value in _of_n(summary, "rewards", n).items():
            share = format_interval(_of_n(summary, "gain_share", n).get(shs), 2)
            worst = _worst_text(_of_n(summary, "worst_occupant_cell", n).get(shs))
            paper = PAPER_TABLE2.get(n, {}).get(shs, MISSING)
            lines.append(
                f"{'':<17}{n}  {shs:<13}{format_interval(value, 1):<25}{share:<21}{worst:<23}"
                f"{paper}"
            )
    return "\n".join(lines)


def _worst_text(cell: Mapping[str, Any] | None) -> str:
    """``"-1.3 b (3)"``: the worst-served occupant's reward difference, letter and seed."""
    if cell is None:
        return MISSING
    return f"{cell['reward_difference']:+.1f} {cell['occupant']} ({cell['seed']})"


def write_figures(
    config: NeuralExperimentConfig,
    summary: Mapping[str, Any],
    results: Mapping[str, Any],
    folder: Path,
) -> list[Path]:
    """Fig. 4 (TH-setting steps per SHS) and Fig. 5 (the network's training loss)."""
    written = []
    figure = figures.th_steps_figure(summary.get("th_steps", {}))
    if figure is not None:
        path = folder / "fig4_th_steps.png"
        figures.save_figure(figure, path)
        written.append(path)
    curves = {}
    for n in config.occupant_counts:
        result = _result(config, results, "network", n)
        if result is not None:
            curves[f"N = {n}"] = result.loss[:, result.phase[0] == 0]
    if curves:
        path = folder / "fig5_loss.png"
        figures.save_figure(figures.loss_figure(curves, f"{config.network} training loss"), path)
        written.append(path)
    return written
