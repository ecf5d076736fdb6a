"""The report beside the paper: ``DIR/report.md`` built from the experiments' summaries.

``write_report(folder)`` reads whichever of ``exp_a/summary.json`` (POSHS and the oracle),
``exp_b/summary.json`` (LSTM) and ``exp_c/summary.json`` (Transformer) exist and writes one
markdown file: Table 1 (mean accuracy and F1), the Experiment A variants and new-occupant ROC
AUCs, Table 2 (mean occupant reward), the TH-setting steps with a combined Fig. 4
(``fig4_th_steps_all.png``), parameter counts, the cells that differ notably from the paper, and
links to every figure. Our values are written ``mean [low, high]`` (the 95% interval over seeds)
with the paper's value beside them. Nothing is recomputed: every number comes from a summary.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from matplotlib.figure import Figure

from experiments.figures import grouped_bars_figure, save_figure
from inference.files import atomic_write

__all__ = [
    "REPORT_NAME",
    "TH_STEPS_FIGURE",
    "Quantity",
    "format_interval",
    "load_summaries",
    "notable_differences",
    "render_report",
    "write_report",
]

EXPERIMENTS = ("exp_a", "exp_b", "exp_c")  # sub-folders written by ``bayes-home reproduce``
SUMMARY_NAME = "summary.json"
REPORT_NAME = "report.md"
TH_STEPS_FIGURE = "fig4_th_steps_all.png"
OCCUPANT_COUNTS = ("2", "3", "4", "5")  # SPEC §8: the paper's N
# Experiments B and C both score the home without an SHS and the POSHS, identically; B is read
# first and C fills in what B lacks.
NEURAL_EXPERIMENTS = ("exp_b", "exp_c")
LABELS = {
    "without_shs": "without SHS",
    "poshs": "POSHS",
    "lstm": "LSTM",
    "transformer": "Transformer",
    "oracle": "oracle",
}
# Table 1 columns: (experiment folder, summary key of its identification cells).
TABLE1_COLUMNS = (
    ("exp_a", "poshs"),
    ("exp_b", "lstm"),
    ("exp_c", "transformer"),
    ("exp_a", "oracle"),
)
SHS_ORDER = ("without_shs", "poshs", "lstm", "transformer")  # Table 2 and Fig. 4 columns
FIGURES = (  # (experiment folder, file, caption) of the figures the runners write
    ("exp_a", "fig2_training_accuracy.png", "Fig. 2: identification accuracy per training episode"),
    ("exp_a", "fig3_belief.png", "Fig. 3: belief in the true occupant over test steps"),
    ("exp_a", "roc_new_occupant.png", "new-occupant detection: JSD rule against Bayesian rule"),
    ("exp_b", "fig4_th_steps.png", "Fig. 4, Experiment B: TH-setting steps per SHS"),
    ("exp_b", "fig5_loss.png", "Fig. 5a: LSTM training loss"),
    ("exp_c", "fig4_th_steps.png", "Fig. 4, Experiment C: TH-setting steps per SHS"),
    ("exp_c", "fig5_loss.png", "Fig. 5b: Transformer training loss"),
)
MISSING = "—"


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


class Cell(NamedTuple):
    """A table cell: our interval (``{"mean", "ci95"}``, None if not run), the paper's value."""

    ours: Mapping[str, Any] | None
    paper: float | None = None


# -- reading ---------------------------------------------------------------------------------


def load_summaries(folder: str | Path) -> dict[str, dict[str, Any]]:
    """The summaries found in ``folder``, by experiment (``"exp_a"`` …), in experiment order.

    Raises ValueError naming the folder when none exists, or naming the file that is not a
    JSON object.
    """
    folder = Path(folder)
    summaries = {}
    for experiment in EXPERIMENTS:
        path = folder / experiment / SUMMARY_NAME
        if not path.is_file():
            continue
        try:
            summary = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise ValueError(f"{path}: not a valid JSON summary ({error})") from None
        if not isinstance(summary, dict):
            raise ValueError(f"{path}: expected a JSON object, found {type(summary).__name__}")
        summaries[experiment] = summary
    if not summaries:
        looked = ", ".join(f"{e}/{SUMMARY_NAME}" for e in EXPERIMENTS)
        raise ValueError(
            f"{folder}: no experiment summary found (looked for {looked}); "
            "run 'bayes-home reproduce' into this folder first"
        )
    return summaries


def _first_found(summaries: Mapping[str, Mapping], path: Sequence[str]) -> Any:
    """The value at ``path`` (nested keys) in the first summary that has it, else None."""
    for summary in summaries.values():
        value: Any = summary
        for key in path:
            value = value.get(key) if isinstance(value, Mapping) else None
        if value is not None:
            return value
    return None


def _merged(summaries: Mapping[str, Mapping], path: Sequence[str]) -> dict[str, Any]:
    """The dictionaries at ``path`` of every summary merged, the first summary's entries winning."""
    merged: dict[str, Any] = {}
    for name in summaries:
        found = _first_found({name: summaries[name]}, path) or {}
        for key, value in found.items():
            merged.setdefault(key, value)
    return merged


def _paper_table1(summaries: Mapping[str, Mapping], key: str) -> dict[str, Any]:
    """The paper's Table 1 cells of one method by N (``paper.table1.<key>`` or ``table1_<key>``)."""
    return (
        _first_found(summaries, ("paper", "table1", key))
        or _first_found(summaries, ("paper", f"table1_{key}"))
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


def _table1_cells(summaries: Mapping[str, Mapping]) -> dict[str, dict[str, dict[str, Cell]]]:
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


def _shs_cells(
    summaries: Mapping[str, Mapping], block: str, paper_table: str | None = None
) -> dict[str, dict[str, Cell]]:
    """``{N: {shs: Cell}}`` of ``block``, with the paper's values from ``paper.<paper_table>``."""
    ours = _shs_block(summaries, block)
    paper = (paper_table and _first_found(summaries, ("paper", paper_table))) or {}
    return {
        n: {shs: Cell(ours.get(n, {}).get(shs), paper.get(n, {}).get(shs)) for shs in SHS_ORDER}
        for n in OCCUPANT_COUNTS
    }


# -- formatting ------------------------------------------------------------------------------


def _number(value: float | None, digits: int) -> str:
    return MISSING if value is None else f"{value:.{digits}f}"


def format_interval(interval: Mapping[str, Any] | None, digits: int) -> str:
    """``"0.86 [0.74, 0.98]"`` from ``{"mean": m, "ci95": [low, high]}``; the mean alone when the
    bounds are None (one seed); ``"—"`` for a missing interval."""
    if interval is None:
        return MISSING
    low, high = interval.get("ci95") or (None, None)
    mean = _number(interval["mean"], digits)
    if low is None or high is None:
        return mean
    return f"{mean} [{_number(low, digits)}, {_number(high, digits)}]"


def _cell_text(cell: Cell, quantity: Quantity) -> str:
    """Our interval with the paper's value beside it in parentheses (when the paper has one)."""
    ours = format_interval(cell.ours, quantity.digits)
    if cell.paper is None:
        return ours
    return f"{ours} (paper {_number(cell.paper, quantity.paper_digits)})"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """A markdown table: header, rule, one line per row."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def _seeds_text(seeds: Sequence[int] | None) -> str:
    """``"0–4 (5 seeds)"`` for consecutive seeds, else the list."""
    if not seeds:
        return "not recorded"
    seeds = list(seeds)
    consecutive = seeds == list(range(seeds[0], seeds[0] + len(seeds)))
    listed = (
        f"{seeds[0]}–{seeds[-1]}" if consecutive and len(seeds) > 1 else ", ".join(map(str, seeds))
    )
    return f"{listed} ({len(seeds)} seed{'s' if len(seeds) > 1 else ''})"


def _grouped(values: Mapping[str, str]) -> str:
    """The value shared by every experiment, else ``"exp_a, exp_b: A; exp_c: B"``."""
    groups: dict[str, list[str]] = {}
    for experiment, value in values.items():
        groups.setdefault(value, []).append(experiment)
    if len(groups) == 1:
        return next(iter(groups))
    return "; ".join(f"{', '.join(names)}: {value}" for value, names in groups.items())


# -- sections --------------------------------------------------------------------------------


def _header(summaries: Mapping[str, Mapping]) -> list[str]:
    seeds = {name: _seeds_text(s.get("seeds")) for name, s in summaries.items()}
    intervals = {name: s.get("interval", "not recorded") for name, s in summaries.items()}
    missing = [f"{e}/{SUMMARY_NAME}" for e in EXPERIMENTS if e not in summaries]
    lines = [
        "# Results beside the paper",
        "",
        f"Seeds: {_grouped(seeds)}.",
        "",
        f"Our values: {_grouped(intervals)}, written `mean [low, high]` (the mean alone with one "
        "seed); the paper's value is beside ours in parentheses.",
        "",
        f"Summaries read: {', '.join(f'{e}/{SUMMARY_NAME}' for e in summaries)}.",
    ]
    if missing:
        lines.append(f"Not found (their cells are empty): {', '.join(missing)}.")
    return lines


def _table1_section(cells: Mapping[str, Mapping[str, Mapping[str, Cell]]]) -> list[str]:
    lines = [
        "## Table 1: identification",
        "",
        "Mean over occupants of the per-occupant score on the test episodes; an episode declared "
        "new counts as wrong. The oracle knows every occupant's true TH distributions and "
        "identifies by the exact posterior: the ceiling.",
    ]
    header = ["N", *(LABELS[key] for _, key in TABLE1_COLUMNS)]
    for metric, quantity in (("mean_accuracy", ACCURACY), ("mean_f1", F1)):
        rows = [
            [n, *(_cell_text(cells[key][n][metric], quantity) for _, key in TABLE1_COLUMNS)]
            for n in OCCUPANT_COUNTS
        ]
        lines += ["", f"Mean {quantity.name}:", "", *_table(header, rows)]
    return lines


def _variant_names(exp_a: Mapping[str, Any]) -> list[str]:
    """Experiment A's variants besides the paper's d_0.25, 12d POSHS (``poshs_d050`` …)."""
    return [name for name, value in exp_a.items() if name.startswith("poshs_") and value]


def _variants_section(exp_a: Mapping[str, Any]) -> list[str]:
    names = _variant_names(exp_a)
    if not names:
        return []
    rows = []
    for name in names:
        oracle = exp_a.get("oracle" + name.removeprefix("poshs"), {})
        for n, cell in exp_a[name].items():
            truth = oracle.get(n, {})
            rows.append(
                [
                    f"`{name}`",
                    n,
                    format_interval(cell.get("mean_accuracy"), ACCURACY.digits),
                    format_interval(cell.get("mean_f1"), F1.digits),
                    format_interval(truth.get("mean_accuracy"), ACCURACY.digits),
                    format_interval(truth.get("mean_f1"), F1.digits),
                    format_interval(cell.get("declared_new_at_test"), ACCURACY.digits),
                ]
            )
    header = ["variant", "N", "accuracy", "F1", "oracle accuracy", "oracle F1", "declared new"]
    return [
        "## Experiment A variants",
        "",
        "The wide comfort band (`d050`: d = 0.50) and episode-level preferences (`4d`) beside "
        "Table 1's POSHS (d = 0.25, 12d); 'declared new' is the share of test episodes the POSHS "
        "called a new occupant.",
        "",
        *_table(header, rows),
    ]


def _roc_section(exp_a: Mapping[str, Any]) -> list[str]:
    roc = exp_a.get("roc_new_occupant")
    if not roc:
        return []
    rules = ("jsd", "bayes")
    rows = [
        [f"`{unit}`", *(_number(roc[r]["auc_per_unit"].get(unit), AUC_DIGITS) for r in rules)]
        for unit in roc["units"]
    ]
    rows.append(["pooled", *(_number(roc[r]["auc_pooled"], AUC_DIGITS) for r in rules)])
    return [
        "## New-occupant detection (ROC AUC)",
        "",
        "Test episodes scored against the final pool with and without the true occupant's "
        "entries; AUC = P(a new occupant scores above a known one). 0.5 is chance, 1 perfect.",
        "",
        *_table(["cells", "JSD rule", "Bayesian rule"], rows),
    ]


def _shs_section(
    title: str, text: str, cells: Mapping[str, Mapping[str, Cell]], quantity: Quantity
) -> list[str]:
    if all(cell == Cell(None) for row in cells.values() for cell in row.values()):
        sources = " nor ".join(f"{e}/{SUMMARY_NAME}" for e in NEURAL_EXPERIMENTS)
        return [title, "", f"Not run: neither {sources} was found."]
    rows = [[n, *(_cell_text(cells[n][shs], quantity) for shs in SHS_ORDER)] for n in cells]
    return [title, "", text, "", *_table(["N", *(LABELS[s] for s in SHS_ORDER)], rows)]


def _parameter_order(key: str) -> tuple[int, int, str]:
    """POSHS counts first by N, then the networks alphabetically."""
    parts = key.split("_")
    if parts[0] == "poshs" and len(parts) == 3 and parts[1].isdigit():
        return (0, int(parts[1]), key)
    return (1, 0, key)


def _parameter_label(key: str) -> str:
    parts = key.split("_")
    if _parameter_order(key)[0] == 0:
        return f"POSHS, {parts[1]} occupants"
    return LABELS.get(key, key)


def _parameters_section(summaries: Mapping[str, Mapping]) -> list[str]:
    ours = _merged(summaries, ("parameters",))
    paper = _merged(summaries, ("paper", "parameters"))
    keys = sorted(set(ours) | set(paper), key=_parameter_order)
    if not keys:
        return []

    def count(value: int | None) -> str:
        return MISSING if value is None else f"{value:,}"

    rows = [[_parameter_label(k), count(ours.get(k)), count(paper.get(k))] for k in keys]
    return ["## Parameters", "", *_table(["model", "ours", "paper"], rows)]


def _figures_section(folder: Path, drew_th_steps: bool) -> list[str]:
    links = [
        f"- {caption}: [{experiment}/{name}]({experiment}/{name})"
        for experiment, name, caption in FIGURES
        if (folder / experiment / name).is_file()
    ]
    if drew_th_steps:
        links.append(
            f"- Fig. 4, every SHS (drawn by this report): [{TH_STEPS_FIGURE}]({TH_STEPS_FIGURE})"
        )
    return ["## Figures", "", *(links or ["No figure found."])]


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
        f"{_number(cell.paper, quantity.paper_digits)}; {inside}."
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


def _differences_section(lines: Sequence[str]) -> list[str]:
    rule = (
        f"Cells where our mean differs from the paper's by more than {ACCURACY.tolerance} in "
        f"accuracy or F1 or {REWARD.tolerance:g} reward points, and SHS rewards not above the "
        "home's without an SHS."
    )
    body = [f"- {line}" for line in lines] or ["None."]
    return ["## Notable differences", "", rule, "", *body]


# -- figure ----------------------------------------------------------------------------------


def _interval_row(interval: Mapping[str, Any] | None) -> list[float]:
    """(mean, low, high) of an interval, NaN where missing."""
    if interval is None:
        return [math.nan] * 3
    low, high = interval.get("ci95") or (None, None)
    return [interval["mean"], *(math.nan if b is None else b for b in (low, high))]


def _th_steps_figure(cells: Mapping[str, Mapping[str, Cell]]) -> Figure | None:
    """Fig. 4 for every SHS at once, or None if no TH-setting steps were summarised."""
    groups = [n for n in cells if any(c.ours is not None for c in cells[n].values())]
    shs_present = [s for s in SHS_ORDER if any(cells[n][s].ours is not None for n in groups)]
    if not shs_present:
        return None
    bars = {
        LABELS[shs]: np.array([_interval_row(cells[n][shs].ours) for n in groups])
        for shs in shs_present
    }
    return grouped_bars_figure(
        [f"N = {n}" for n in groups],
        bars,
        xlabel="occupants",
        ylabel="TH-setting steps per test episode",
        title="Fig. 4: mean over seeds, error bars: 95% interval",
    )


# -- the report ------------------------------------------------------------------------------


def render_report(folder: Path, summaries: Mapping[str, Mapping], drew_th_steps: bool) -> str:
    """The markdown text of the report (figures are linked relative to ``folder``)."""
    table1 = _table1_cells(summaries)
    rewards = _shs_cells(summaries, "rewards", paper_table="table2")
    th_steps = _shs_cells(summaries, "th_steps")
    exp_a = summaries.get("exp_a", {})
    sections = [
        _header(summaries),
        _table1_section(table1),
        _variants_section(exp_a),
        _roc_section(exp_a),
        _shs_section(
            "## Table 2: mean occupant reward",
            "The occupant's episode reward on the test episodes (maximum 294), per SHS.",
            rewards,
            REWARD,
        ),
        _shs_section(
            "## TH-setting steps (Fig. 4)",
            "Steps per test episode the occupant spent setting the TH itself: fewer means the SHS "
            "had already set what the occupant wanted."
            + (f"\n\n![Fig. 4, every SHS]({TH_STEPS_FIGURE})" if drew_th_steps else ""),
            th_steps,
            TH_STEPS,
        ),
        _parameters_section(summaries),
        _differences_section(notable_differences(table1, rewards)),
        _figures_section(folder, drew_th_steps),
    ]
    return "\n\n".join("\n".join(section) for section in sections if section) + "\n"


def write_report(folder: str | Path) -> Path:
    """Write ``folder/report.md`` (and ``folder/fig4_th_steps_all.png`` when Experiment B or C
    summarised TH-setting steps) from the summaries in ``folder``; returns the report's path."""
    folder = Path(folder)
    summaries = load_summaries(folder)
    figure = _th_steps_figure(_shs_cells(summaries, "th_steps"))
    if figure is not None:
        save_figure(figure, folder / TH_STEPS_FIGURE)
    path = folder / REPORT_NAME
    text = render_report(folder, summaries, drew_th_steps=figure is not None)
    atomic_write(path, text.encode("utf-8"))
    return path
