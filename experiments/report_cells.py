"""The report's cells: our interval and the paper's value of every Table 1 and Table 2 cell,
read from the summaries, and the cells that differ notably from the paper.

A summary is the ``summary.json`` of one experiment (``experiments.exp_a``, ``experiments.exp_bc``);
nothing is recomputed here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

from experiments.figures import SHS_LABELS
from experiments.intervals import format_interval, format_number

__all__ = [
    "ACCURACY",
    "AUC_DIGITS",
    "F1",
    "LABELS",
    "NEURAL_EXPERIMENTS",
    "OCCUPANT_COUNTS",
    "REWARD",
    "SHARE_DIGITS",
    "SHS_ORDER",
    "TABLE1_COLUMNS",
    "TH_STEPS",
    "Cell",
    "Quantity",
    "cell_text",
    "first_found",
    "merged",
    "notable_differences",
    "shs_cells",
    "table1_cells",
]

OCCUPANT_COUNTS = ("2", "3", "4", "5")  # SPEC §8: the paper's N
# Experiments B and C both score the home without an SHS, the POSHS and the oracle SHS,
# identically; B is read first and C fills in what B lacks.
NEURAL_EXPERIMENTS = ("exp_b", "exp_c")
LABELS = {**SHS_LABELS, "oracle": "oracle"}  # how each method is named in the report
# Table 1 columns: (experiment folder, summary key of its identification cells).
TABLE1_COLUMNS = (
    ("exp_a", "poshs"),
    ("exp_b", "lstm"),
    ("exp_c", "transformer"),
    ("exp_a", "oracle"),
)
SHS_ORDER = tuple(SHS_LABELS)  # Table 2 and Fig. 4 columns: without SHS, POSHS, … oracle SHS


class Quantity(NamedTuple):
    """How a kind of value is printed and when it differs notably from the paper's."""

    name: str
    digits: int  # decimals of our values
    paper_digits: int  # decimals of the paper's values
    tolerance: float  # a difference from the paper larger than this is notable


ACCURACY = Quantity("accuracy", 2, 2, 0.05)  # the lead's threshold for identification scores
F1 = Quantity("F1", 2, 2, 0.05)
REWARD = Quantity("mean occupant reward", 1, 0, 2.0)  # reward points (maximum 294 per episode)
TH_STEPS = Quantity("TH-setting steps", 1, 0, math.inf)  # the paper gives a figure, no numbers
AUC_DIGITS = 3
SHARE_DIGITS = 2  # decimals of a share of the oracle's gain


class Cell(NamedTuple):
    """A table cell: our interval (``{"mean", "ci95"}``, None if not run), the paper's value and
    the SHS's share of the oracle's gain (an interval, Table 2 only)."""

    ours: Mapping[str, Any] | None
    paper: float | None = None
    share: Mapping[str, Any] | None = None


# -- reading ---------------------------------------------------------------------------------


def first_found(summaries: Mapping[str, Mapping], path: Sequence[str]) -> Any:
    """The value at ``path`` (nested keys) in the first summary that has it, else None."""
    for summary in summaries.values():
        value: Any = summary
        for key in path:
            value = value.get(key) if isinstance(value, Mapping) else None
        if value is not None:
            return value
    return None


def merged(summaries: Mapping[str, Mapping], path: Sequence[str]) -> dict[str, Any]:
    """The dictionaries at ``path`` of every summary merged, the first summary's entries winning."""
    merged: dict[str, Any] = {}
    for name in summaries:
        found = first_found({name: summaries[name]}, path) or {}
        for key, value in found.items():
            merged.setdefault(key, value)
    return merged


def _paper_table1(summaries: Mapping[str, Mapping], key: str) -> dict[str, Any]:
    """The paper's Table 1 cells of one method by N (``paper.table1.<key>`` or ``table1_<key>``)."""
    return (
        first_found(summaries, ("paper", "table1", key))
        or first_found(summaries, ("paper", f"table1_{key}"))
        or {}
    )


def _shs_block(summaries: Mapping[str, Mapping], block: str) -> dict[str, dict[str, Any]]:
    """``{N: {shs: interval}}`` of ``block`` ("rewards", "th_steps") from Experiment B, then C."""
    cells: dict[str, dict[str, Any]] = {}
    for experiment in NEURAL_EXPERIMENTS:
        for n, row in summaries.get(experiment, {}).get(block, {}).items():
            for shs, interval in row.items():
                cells.setdefault(n, {}).setdefault(shs, interval)
    return cells


# -- cells -----------------------------------------------------------------------------------


def table1_cells(summaries: Mapping[str, Mapping]) -> dict[str, dict[str, dict[str, Cell]]]:
    """``{method: {N: {"mean_accuracy" | "mean_f1": Cell}}}`` for the Table 1 columns."""
    cells = {}
    for experiment, key in TABLE1_COLUMNS:
        ours = summaries.get(experiment, {}).get(key, {})
        paper = _paper_table1(summaries, key)
        cells[key] = {
            n: {
                metric: Cell(ours.get(n, {}).get(metric), paper.get(n, {}).get(metric))
                for metric in ("mean_accuracy", "mean_f1")
            }
            for n in OCCUPANT_COUNTS
        }
    return cells


def shs_cells(
    summaries: Mapping[str, Mapping],
    block: str,
    paper_table: str | None = None,
    share_block: str | None = None,
) -> dict[str, dict[str, Cell]]:
    """``{N: {shs: Cell}}`` of ``block``, with the paper's values from ``paper.<paper_table>``
    and the shares of the oracle's gain from ``share_block`` (read as ``block``, from Experiment
    B then C: each SHS's share against the oracle of its own experiment)."""
    ours = _shs_block(summaries, block)
    paper = (paper_table and first_found(summaries, ("paper", paper_table))) or {}
    shares = _shs_block(summaries, share_block) if share_block else {}
    return {
        n: {
            shs: Cell(
                ours.get(n, {}).get(shs), paper.get(n, {}).get(shs), shares.get(n, {}).get(shs)
            )
            for shs in SHS_ORDER
        }
        for n in OCCUPANT_COUNTS
    }


def cell_text(cell: Cell, quantity: Quantity) -> str:
    """Our interval with the paper's value beside it in parentheses (when the paper has one),
    then the share of the oracle's gain (when there is one)."""
    text = format_interval(cell.ours, quantity.digits)
    if cell.paper is not None:
        text += f" (paper {format_number(cell.paper, quantity.paper_digits)})"
    if cell.share is not None:
        text += f"; share {format_interval(cell.share, SHARE_DIGITS)}"
    return text


# -- notable differences ---------------------------------------------------------------------


def _exceeds(value: float, tolerance: float) -> bool:
    """``value > tolerance``, not counting a rounding error (0.81 − 0.76 exceeds 0.05 in floats)."""
    return value > tolerance and not math.isclose(value, tolerance, rel_tol=1e-9)


def _difference_line(where: str, cell: Cell, quantity: Quantity) -> str | None:
    """A line when our mean and the paper's value differ by more than the quantity's tolerance."""
    if cell.ours is None or cell.paper is None:
        return None
    difference = cell.ours["mean"] - cell.paper
    if not _exceeds(abs(difference), quantity.tolerance):
        return None
    low, high = cell.ours.get("ci95") or (None, None)
    if low is None or high is None:
        inside = "one seed, so no interval to hold the paper's value"
    elif low <= cell.paper <= high:
        inside = "the paper's value lies inside our 95% interval"
    else:
        inside = "the paper's value lies outside our 95% interval"
    direction = "above" if difference > 0 else "below"
    return (
        f"{where}, {quantity.name}: ours {format_interval(cell.ours, quantity.digits)} is "
        f"{abs(difference):.{quantity.digits}f} {direction} the paper's "
        f"{format_number(cell.paper, quantity.paper_digits)}; {inside}."
    )


def _not_above_line(n: str, shs: str, row: Mapping[str, Cell]) -> str | None:
    """A line when an SHS's mean reward is not above the home's without an SHS."""
    ours, baseline = row[shs].ours, row["without_shs"].ours
    if ours is None or baseline is None or ours["mean"] > baseline["mean"]:
        return None
    return (
        f"Table 2, N = {n}: {LABELS[shs]}'s mean reward "
        f"{format_interval(ours, REWARD.digits)} is not above "
        f"{LABELS['without_shs']}'s {format_interval(baseline, REWARD.digits)} "
        f"(difference {ours['mean'] - baseline['mean']:+.{REWARD.digits}f})."
    )


def notable_differences(
    table1: Mapping[str, Mapping[str, Mapping[str, Cell]]],
    table2: Mapping[str, Mapping[str, Cell]],
) -> list[str]:
    """One line per Table 1 or Table 2 cell far from the paper, and per SHS whose reward is not
    above the home's without an SHS."""
    candidates = [
        _difference_line(f"Table 1, {LABELS[key]}, N = {n}", table1[key][n][metric], quantity)
        for _, key in TABLE1_COLUMNS
        for n in OCCUPANT_COUNTS
        for metric, quantity in (("mean_accuracy", ACCURACY), ("mean_f1", F1))
    ]
    candidates += [
        _difference_line(f"Table 2, {LABELS[shs]}, N = {n}", table2[n][shs], REWARD)
        for n in OCCUPANT_COUNTS
        for shs in SHS_ORDER
    ]
    candidates += [
        _not_above_line(n, shs, table2[n]) for n in OCCUPANT_COUNTS for shs in SHS_ORDER[1:]
    ]
    return [line for line in candidates if line is not None]
