"""The variability sweep: Experiment A's POSHS as the occupants' clothing varies from day to day.

At each clothing spread s (clo: each episode the occupant wears clo − s, clo or clo + s, and has
learnt one policy per outfit; ``bayes_home.config.OccupantSpec``) the occupants are trained anew
and Experiment A's main cell (its first variant, the paper's d_0.25 and 12d) runs for each N: the
same POSHS, protocol, oracle and scores (``experiments.exp_a``). The default levels are none, the
default spread and twice and four times it.

Each (spread, N) is a unit of ``experiments.runner`` with all its seeds, its occupants trained
with its own spread (``Unit.settings``) and kept in the shared occupant cache, so the sweep
resumes like the experiments. Outputs in ``OUT/variability/``: ``summary.json`` (per spread and
N, the POSHS's and the oracle's cells as in Experiment A's summary), ``variability.csv``,
``variability.png`` (test accuracy against spread, a panel per N) and ``run.json``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from bayes_home.config import CLOTHING_SPREAD, reject
from experiments import figures
from experiments.exp_a import Cell, ExpAConfig, Variant, cell_summaries
from experiments.intervals import INTERVAL_TEXT, format_interval, interval_row
from experiments.poshs_cell import PoshsUnitResult
from experiments.runner import Experiment, Unit, run_experiment
from experiments.settings import check_clothing_spread

__all__ = [
    "DEFAULT_LEVELS",
    "FIGURE",
    "FOLDER",
    "VariabilityConfig",
    "format_table",
    "level_key",
    "run_variability",
    "table_rows",
    "variability_experiment",
    "variability_figure",
    "variability_summary",
]

# [choice] no day-to-day clothing, the default spread, twice and four times it (clo).
DEFAULT_LEVELS = tuple(factor * CLOTHING_SPREAD for factor in (0, 1, 2, 4))
FOLDER = "variability"
FIGURE = "variability.png"
METHODS = {"poshs": "POSHS", "oracle": "oracle"}  # summary key → legend


def level_key(level: float) -> str:
    """A spread as the summary's key and in unit names: ``"0"``, ``"0.1"``, ``"0.25"``."""
    return f"{level:g}"


@dataclass(frozen=True)
class VariabilityConfig:
    """The sweep: Experiment A's settings (only its first variant runs) at each spread."""

    experiment: ExpAConfig = field(default_factory=ExpAConfig)
    levels: tuple[float, ...] = DEFAULT_LEVELS  # clo

    def __post_init__(self) -> None:
        if not isinstance(self.levels, list | tuple) or not self.levels:
            reject("variability", "levels", self.levels, "at least one clothing spread in clo")
        levels = tuple(check_clothing_spread("variability", "levels", s) for s in self.levels)
        keys = [level_key(s) for s in levels]
        if len(set(keys)) != len(keys):
            reject("variability", "levels", list(levels), "distinct clothing spreads")
        object.__setattr__(self, "levels", levels)
        if self.experiment.clothing_spread is not None:
            reject("variability", "experiment.clothing_spread", self.experiment.clothing_spread,
                   "unset: the sweep sets the spread of each level")  # fmt: skip
        first = dataclasses.replace(self.experiment, variants=self.experiment.variants[:1])
        object.__setattr__(self, "experiment", first)

    @property
    def variant(self) -> Variant:
        return self.experiment.variants[0]

    @property
    def seed_list(self) -> list[int]:
        return self.experiment.seed_list

    def level_config(self, level: float) -> ExpAConfig:
        """Experiment A's settings with clothing spread ``level``."""
        return dataclasses.replace(self.experiment, clothing_spread=level)

    def cells(self) -> list[tuple[float, Cell]]:
        """(spread, Experiment A's cell) of every unit, spread by spread."""
        return [
            (s, Cell(self.variant, n)) for s in self.levels for n in self.variant.occupant_counts
        ]

    def unit_name(self, level: float, cell: Cell) -> str:
        """``spread0.1_poshs_n2``: a unit's name and file name."""
        return f"spread{level_key(level)}_{cell.name}"

    def restrict(self, occupant_counts: Sequence[int] | None = None, seeds: int | None = None):
        """A copy running only the given N and/or number of seeds."""
        experiment = self.experiment.restrict(occupant_counts=occupant_counts, seeds=seeds)
        return dataclasses.replace(self, experiment=experiment)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _unit(config: VariabilityConfig, level: float, cell: Cell) -> Unit:
    """Experiment A's unit of ``cell`` with the occupants of spread ``level``."""
    settings = config.level_config(level)
    unit = cell.unit(settings)
    return dataclasses.replace(unit, name=config.unit_name(level, cell), settings=settings)


# -- outputs ---------------------------------------------------------------------------------


def variability_summary(
    config: VariabilityConfig, results: Mapping[str, PoshsUnitResult]
) -> dict[str, Any]:
    """``summary.json``: per method (``poshs``, ``oracle``), spread and N, Experiment A's cell;
    missing units are left out."""
    summary: dict[str, Any] = {
        "interval": INTERVAL_TEXT,
        "seeds": config.seed_list,
        "occupant_model": config.experiment.occupant_model,
        "variant": {
            "name": config.variant.name,
            "band": config.variant.band,
            "representation": config.variant.representation,
        },
        "levels": list(config.levels),
    }
    for level, cell in config.cells():
        result = results.get(config.unit_name(level, cell))
        if result is None:
            continue
        cells = cell_summaries(result, config.experiment.letters[: cell.n_occupants])
        for method, value in zip(METHODS, cells, strict=True):
            by_level = summary.setdefault(method, {}).setdefault(level_key(level), {})
            by_level[str(cell.n_occupants)] = value
    return summary


def _summarised(config: VariabilityConfig, summary: Mapping[str, Any]):
    """(spread, N, {method: its cell}) of each unit the summary has, in the config's order."""
    for level, cell in config.cells():
        found = {
            method: summary.get(method, {}).get(level_key(level), {}).get(str(cell.n_occupants))
            for method in METHODS
        }
        if all(value is not None for value in found.values()):
            yield level, cell.n_occupants, found


def table_rows(config: VariabilityConfig, summary: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Rows of ``variability.csv``: per spread and N, each method's mean test accuracy and F1."""
    rows = []
    for level, n, cells in _summarised(config, summary):
        row: dict[str, Any] = {"clothing_spread": level, "occupants": n}
        for method, cell in cells.items():
            for metric in ("accuracy", "f1"):
                interval = cell[f"mean_{metric}"]
                row[f"{method}_{metric}"] = interval["mean"]
                row[f"{method}_{metric}_ci95_low"], row[f"{method}_{metric}_ci95_high"] = interval[
                    "ci95"
                ]
        row["seeds"] = config.experiment.seeds
        rows.append(row)
    return rows


def format_table(config: VariabilityConfig, summary: Mapping[str, Any]) -> str:
    """The mean test accuracy of each spread and N with its interval, POSHS and oracle."""
    lines = [f"{'spread (clo)':<14}{'N':>2}  {'POSHS accuracy (95% CI)':<26}{'oracle accuracy'}"]
    for level, n, cells in _summarised(config, summary):
        poshs, oracle = (format_interval(cells[m]["mean_accuracy"], 2) for m in METHODS)
        lines.append(f"{level_key(level):<14}{n:>2}  {poshs:<26}{oracle}")
    return "\n".join(lines)


def variability_figure(config: VariabilityConfig, summary: Mapping[str, Any]) -> Figure | None:
    """Mean test accuracy against clothing spread, a line per method with its 95% band, a panel
    per N; None if the summary has no unit."""
    counts = sorted({n for _, n, _ in _summarised(config, summary)})
    if not counts:
        return None
    figure = Figure(figsize=(3.2 * len(counts), 3.2), layout="constrained")
    panels = figure.subplots(1, len(counts), sharey=True, squeeze=False)[0]
    for axes, n in zip(panels, counts, strict=True):
        points = [(level, cells) for level, m, cells in _summarised(config, summary) if m == n]
        spreads = [level for level, _ in points]
        for method, label in METHODS.items():
            mean, low, high = zip(
                *(interval_row(cells[method]["mean_accuracy"]) for _, cells in points),
                strict=True,
            )
            (line,) = axes.plot(spreads, mean, marker="o", label=label)
            axes.fill_between(spreads, low, high, color=line.get_color(), alpha=0.2, lw=0)
        axes.set_title(f"N = {n}")
        axes.set_xlabel("clothing spread (clo)")
        axes.set_ylim(0, 1.02)
    panels[0].set_ylabel("test accuracy")
    panels[0].legend(loc="lower left")
    return figure


def _write_figures(config: VariabilityConfig, summary: Mapping[str, Any], folder: Path):
    figure = variability_figure(config, summary)
    if figure is None:
        return []
    path = folder / FIGURE
    figures.save_figure(figure, path)
    return [path]


# -- the whole sweep -------------------------------------------------------------------------


def variability_experiment(config: VariabilityConfig) -> Experiment:
    """The sweep as the runner's declaration: its units and its outputs."""
    return Experiment(
        folder=FOLDER,
        units=[_unit(config, level, cell) for level, cell in config.cells()],
        summary=lambda results: variability_summary(config, results),
        tables=lambda summary: {"variability.csv": table_rows(config, summary)},
        figures=lambda summary, _, folder: _write_figures(config, summary, folder),
        text=lambda summary: format_table(config, summary),
        config=config,
    )


def run_variability(
    config: VariabilityConfig,
    out: str | Path,
    *,
    resume: bool = False,
    progress: bool = True,
    command: list[str] | None = None,
    echo: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run the sweep into ``out/variability/`` and return its summary; ``resume`` reuses the
    finished units made with the same settings (the occupants of ``out/occupants/`` too)."""
    return run_experiment(
        variability_experiment(config),
        config.experiment,
        out,
        resume=resume,
        progress=progress,
        command=command,
        echo=echo,
    )
