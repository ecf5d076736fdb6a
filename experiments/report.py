"""The report beside the paper: ``DIR/report.md`` built from the experiments' summaries.

``write_report(folder)`` reads whichever of ``exp_a/summary.json`` (POSHS and the oracle),
``exp_b/summary.json`` (LSTM) and ``exp_c/summary.json`` (Transformer) exist and writes one
markdown file: Table 1 (mean accuracy and F1), the Experiment A variants and new-occupant ROC
AUCs, Table 2 (mean occupant reward, with the oracle SHS and each SHS's share of its gain over
the home without an SHS), the TH-setting steps with a combined Fig. 4
(``fig4_th_steps_all.png``), parameter counts, the cells that differ notably from the paper, and
links to every figure. Our values are written ``mean [low, high]`` (the 95% interval over seeds)
with the paper's value beside them. Nothing is recomputed: every number comes from a summary.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from experiments.figures import save_figure, th_steps_figure
from experiments.intervals import MISSING, format_interval, format_number
from experiments.report_cells import (
    ACCURACY,
    AUC_DIGITS,
    F1,
    LABELS,
    NEURAL_EXPERIMENTS,
    OCCUPANT_COUNTS,
    REWARD,
    SHS_ORDER,
    TABLE1_COLUMNS,
    TH_STEPS,
    Cell,
    Quantity,
    cell_text,
    merged,
    notable_differences,
    shs_cells,
    table1_cells,
)
from inference.files import atomic_write

__all__ = [
    "EXPERIMENTS",
    "REPORT_NAME",
    "RESULT_KEYS",
    "SUMMARY_NAME",
    "TH_STEPS_FIGURE",
    "load_summaries",
    "render_report",
    "write_report",
]

EXPERIMENTS = ("exp_a", "exp_b", "exp_c")  # sub-folders written by ``bayes-home reproduce``
SUMMARY_NAME = "summary.json"
RESULT_KEYS = {  # the result tables of each summary; a summary without any is refused
    "exp_a": ("poshs", "oracle"),
    "exp_b": ("poshs", "lstm", "rewards", "th_steps"),
    "exp_c": ("poshs", "transformer", "rewards", "th_steps"),
}
REPORT_NAME = "report.md"
TH_STEPS_FIGURE = "fig4_th_steps_all.png"
FIGURES = (  # (experiment folder, file, caption) of the figures the runners write
    ("exp_a", "fig2_training_accuracy.png", "Fig. 2: identification accuracy per training episode"),
    ("exp_a", "fig3_belief.png", "Fig. 3: belief in the true occupant over test steps"),
    ("exp_a", "roc_new_occupant.png", "new-occupant detection: JSD rule against Bayesian rule"),
    ("exp_b", "fig4_th_steps.png", "Fig. 4, Experiment B: TH-setting steps per SHS"),
    ("exp_b", "fig5_loss.png", "Fig. 5a: LSTM training loss"),
    ("exp_c", "fig4_th_steps.png", "Fig. 4, Experiment C: TH-setting steps per SHS"),
    ("exp_c", "fig5_loss.png", "Fig. 5b: Transformer training loss"),
)


# -- reading ---------------------------------------------------------------------------------


def _check_results(path: Path, experiment: str, summary: Mapping[str, Any]) -> None:
    """ValueError naming the file unless ``summary`` holds at least one result table (an object
    with entries) among its experiment's ``RESULT_KEYS``, and every one present is an object."""
    keys = RESULT_KEYS[experiment]
    for key in keys:
        if key in summary and not isinstance(summary[key], dict):
            found = type(summary[key]).__name__
            raise ValueError(f"{path}: {key!r} must be a JSON object, found {found}")
    if not any(summary.get(key) for key in keys):
        raise ValueError(
            f"{path}: holds no results (none of {', '.join(keys)} has entries); rerun "
            f"'bayes-home reproduce {experiment.replace('_', '-')}' into this folder"
        )


def load_summaries(folder: str | Path) -> dict[str, dict[str, Any]]:
    """The summaries found in ``folder``, by experiment (``"exp_a"`` …), in experiment order.

    Raises ValueError naming the folder when none exists, or naming the file that is not a
    JSON object or holds no results (an empty summary would give a report of dashes).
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
        _check_results(path, experiment, summary)
        summaries[experiment] = summary
    if not summaries:
        looked = ", ".join(f"{e}/{SUMMARY_NAME}" for e in EXPERIMENTS)
        raise ValueError(
            f"{folder}: no experiment summary found (looked for {looked}); "
            "run 'bayes-home reproduce' into this folder first"
        )
    return summaries


# -- formatting ------------------------------------------------------------------------------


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


def _occupant_model_text(model: Mapping[str, Any] | None) -> str:
    """``"default, clothing ± 0.1 clo per day"`` from a summary's ``occupant_model``."""
    if not model:
        return "not recorded"
    spread = model.get("clothing_spread", 0)
    clothing = f"clothing ± {spread:g} clo per day" if spread else "the same clothing every day"
    return f"{model.get('model', 'default')}, {clothing}"


# -- sections --------------------------------------------------------------------------------


def _header(summaries: Mapping[str, Mapping]) -> list[str]:
    seeds = {name: _seeds_text(s.get("seeds")) for name, s in summaries.items()}
    intervals = {name: s.get("interval", "not recorded") for name, s in summaries.items()}
    missing = [f"{e}/{SUMMARY_NAME}" for e in EXPERIMENTS if e not in summaries]
    models = {name: _occupant_model_text(s.get("occupant_model")) for name, s in summaries.items()}
    lines = [
        "# Results beside the paper",
        "",
        f"Seeds: {_grouped(seeds)}.",
        "",
        f"Occupant model: {_grouped(models)}.",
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
            [n, *(cell_text(cells[key][n][metric], quantity) for _, key in TABLE1_COLUMNS)]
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
        [f"`{unit}`", *(format_number(roc[r]["auc_per_unit"].get(unit), AUC_DIGITS) for r in rules)]
        for unit in roc["units"]
    ]
    rows.append(["pooled", *(format_number(roc[r]["auc_pooled"], AUC_DIGITS) for r in rules)])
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
    rows = [[n, *(cell_text(cells[n][shs], quantity) for shs in SHS_ORDER)] for n in cells]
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
    ours = merged(summaries, ("parameters",))
    paper = merged(summaries, ("paper", "parameters"))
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


def _differences_section(lines: Sequence[str]) -> list[str]:
    rule = (
        f"Cells where our mean differs from the paper's by more than {ACCURACY.tolerance} in "
        f"accuracy or F1 or {REWARD.tolerance:g} reward points, and SHS rewards not above the "
        "home's without an SHS."
    )
    body = [f"- {line}" for line in lines] or ["None."]
    return ["## Notable differences", "", rule, "", *body]


# -- the report ------------------------------------------------------------------------------


def render_report(folder: Path, summaries: Mapping[str, Mapping], drew_th_steps: bool) -> str:
    """The markdown text of the report (figures are linked relative to ``folder``)."""
    table1 = table1_cells(summaries)
    rewards = shs_cells(summaries, "rewards", paper_table="table2", share_block="gain_share")
    th_steps = shs_cells(summaries, "th_steps")
    exp_a = summaries.get("exp_a", {})
    sections = [
        _header(summaries),
        _table1_section(table1),
        _variants_section(exp_a),
        _roc_section(exp_a),
        _shs_section(
            "## Table 2: mean occupant reward",
            "The occupant's episode reward on the test episodes (maximum 294), per SHS. The "
            "oracle SHS knows who is home and presses what they would press next: the ceiling. "
            "share: the SHS's gain over the home without an SHS as a part of the oracle's, per "
            "seed (1 = all the oracle gets, 0 = nothing), against the oracle of its own "
            "experiment.",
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
    steps = shs_cells(summaries, "th_steps")
    figure = th_steps_figure({n: {s: c.ours for s, c in row.items()} for n, row in steps.items()})
    if figure is not None:
        save_figure(figure, folder / TH_STEPS_FIGURE)
    path = folder / REPORT_NAME
    text = render_report(folder, summaries, drew_th_steps=figure is not None)
    atomic_write(path, text.encode("utf-8"))
    return path
