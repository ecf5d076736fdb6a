"""Experiment A's outputs beside its summary: ``table1_poshs.csv``, the printed table, the ROC,
Fig. 2 (training accuracy), Fig. 3 (belief in the true occupant) and the ROC figure."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from experiments import figures
from experiments.intervals import format_interval
from experiments.metrics import RocCurve, roc_curve
from experiments.paper import PAPER_TABLE1
from experiments.poshs_cell import PoshsUnitResult
from models import REPRESENTATIONS

if TYPE_CHECKING:
    from experiments.exp_a import Cell, ExpAConfig

__all__ = ["format_table", "roc", "roc_cells", "seed_aucs", "table_rows", "write_figures"]


def roc_cells(config: ExpAConfig, results: Mapping[str, Any]) -> list[Cell]:
    """The finished cells of the first variant (the paper's d_0.25, 12d): the ROC pools them."""
    first = config.variants[0]
    return [c for c in config.cells() if c.variant == first and c.name in results]


def roc(results: Iterable[PoshsUnitResult], rule: str) -> RocCurve:
    """The ROC of rule ``"jsd"`` or ``"bayes"``: new-occupant scores against known ones."""
    results = list(results)
    negative = np.concatenate([getattr(r, f"{rule}_known").ravel() for r in results])
    positive = np.concatenate([getattr(r, f"{rule}_new").ravel() for r in results])
    return roc_curve(negative, positive)


def seed_aucs(result: PoshsUnitResult, rule: str) -> np.ndarray:
    """The ROC area of ``rule`` on each seed of one unit alone, (seeds,)."""
    known, new = getattr(result, f"{rule}_known"), getattr(result, f"{rule}_new")
    return np.array([roc_curve(k, n).auc for k, n in zip(known, new, strict=True)])


def _paper_cell(config: ExpAConfig, cell: Cell) -> tuple[float, float] | None:
    """The paper's (accuracy, F1) of a cell: Table 1 has the first variant only."""
    if cell.variant != config.variants[0]:
        return None
    return PAPER_TABLE1["poshs"].get(cell.n_occupants)


def _summarised_cells(config: ExpAConfig, summary: Mapping[str, Any]):
    """(cell, POSHS summary, oracle summary) of each cell the summary has, in config order."""
    for cell in config.cells():
        ours = summary.get(cell.variant.name, {}).get(str(cell.n_occupants))
        if ours is not None:
            yield cell, ours, summary[cell.variant.oracle_name][str(cell.n_occupants)]


def table_rows(config: ExpAConfig, summary: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Rows of ``table1_poshs.csv``: per variant and N, each occupant and their mean."""
    rows = []
    for cell, ours, oracle in _summarised_cells(config, summary):
        entries = [("mean", ours["mean_accuracy"], ours["mean_f1"], oracle["mean_accuracy"],
                    oracle["mean_f1"], _paper_cell(config, cell))]  # fmt: skip
        for letter, scores in ours["per_occupant"].items():
            truth = oracle["per_occupant"][letter]
            entries.append(
                (letter, scores["accuracy"], scores["f1"], truth["accuracy"], truth["f1"], None)
            )
        for occupant, accuracy, f1, oracle_accuracy, oracle_f1, paper in entries:
            row = {"variant": cell.variant.name, "occupants": cell.n_occupants}
            row["occupant"] = occupant
            for name, value in (
                ("accuracy", accuracy),
                ("f1", f1),
                ("oracle_accuracy", oracle_accuracy),
                ("oracle_f1", oracle_f1),
            ):
                row[name] = value["mean"]
                row[f"{name}_ci95_low"], row[f"{name}_ci95_high"] = value["ci95"]
            row["paper_accuracy"] = None if paper is None else paper[0]
            row["paper_f1"] = None if paper is None else paper[1]
            row["seeds"] = config.seeds
            rows.append(row)
    return rows


def format_table(config: ExpAConfig, summary: Mapping[str, Any]) -> str:
    """The mean of each cell as text: ours with their interval, the oracle's and the paper's."""
    lines = [
        f"{'variant':<15}{'N':>2}  {'accuracy (95% CI)':<20}{'F1 (95% CI)':<20}"
        f"{'oracle acc/F1':<15}{'paper acc/F1':<12}"
    ]
    for cell, ours, oracle in _summarised_cells(config, summary):
        paper = _paper_cell(config, cell)
        paper_text = "—" if paper is None else f"{paper[0]:.2f}/{paper[1]:.2f}"
        oracle_text = f"{oracle['mean_accuracy']['mean']:.2f}/{oracle['mean_f1']['mean']:.2f}"
        lines.append(
            f"{cell.variant.name:<15}{cell.n_occupants:>2}  "
            f"{format_interval(ours['mean_accuracy'], 2):<20}"
            f"{format_interval(ours['mean_f1'], 2):<20}{oracle_text:<15}{paper_text:<12}"
        )
    return "\n".join(lines)


def _training_correct(config: ExpAConfig, results: Mapping[str, PoshsUnitResult]):
    """Fig. 2's curves: per N of the first variant, (seeds, training episodes) correct or not."""
    curves = {}
    for cell in roc_cells(config, results):
        result = results[cell.name]
        training = result.phase[0] == 0
        correct = result.predicted[:, training] == result.occupant[:, training]
        curves[f"N = {cell.n_occupants}"] = correct
    return curves


def _belief_panels(config: ExpAConfig, results: Mapping[str, PoshsUnitResult]):
    """Fig. 3's panels: per representation, the N = 2 belief curves of each band."""
    panels: dict[str, dict[str, np.ndarray]] = {name: {} for name in REPRESENTATIONS}
    for cell in config.cells():
        result = results.get(cell.name)
        if cell.n_occupants == 2 and result is not None:
            band = f"d_{cell.variant.band:.2f}"
            panels[cell.variant.representation][f"POSHS {band}"] = result.belief_true
            panels[cell.variant.representation][f"oracle {band}"] = result.oracle_belief_true
    return panels


def write_figures(
    config: ExpAConfig, results: Mapping[str, PoshsUnitResult], folder: Path
) -> list[Path]:
    """Fig. 2, Fig. 3 and the ROC figure of the finished units; returns the files written."""
    written = []
    training_correct = _training_correct(config, results)
    if training_correct:
        path = folder / "fig2_training_accuracy.png"
        figures.save_figure(figures.training_accuracy_figure(training_correct), path)
        written.append(path)
    panels = _belief_panels(config, results)
    if any(panels.values()):
        path = folder / "fig3_belief.png"
        figures.save_figure(figures.belief_figure(panels), path)
        written.append(path)
    chosen = roc_cells(config, results)
    if chosen:
        units = [results[cell.name] for cell in chosen]
        curves = {"JSD rule": roc(units, "jsd"), "Bayesian rule": roc(units, "bayes")}
        sizes = ", ".join(str(cell.n_occupants) for cell in chosen)
        path = folder / "roc_new_occupant.png"
        figures.save_figure(figures.roc_figure(curves, f"new occupant, N = {sizes}"), path)
        written.append(path)
    return written
