"""Experiment A (paper Section 5, SPEC §8 A): who is home, from the TH the occupant settles on.

For every seed the occupants are trained alone, then the POSHS trains for 150 episodes (a random
occupant each, its actions applied; the paper's shadow mode is ``shadow_training = true``) and
is tested on 50 episodes per occupant (SHS applied)
(``experiments.poshs_cell``). Scores are accuracy and F1 per occupant and their mean, with the
mean and a 95% Student-t interval over seeds, beside the paper's Table 1 and a Bayes-optimal
oracle (``experiments.oracle``); the new-occupant ROC compares the JSD and Bayesian rules.

The cells are the (variant, N) pairs of the config, each a unit of ``experiments.runner`` with
all its seeds: saved as it finishes, reused by ``--resume``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from bayes_home.config import HomeConfig, TrainingConfig, config_from_table, reject
from bayes_home.poshs import PoshsConfig, parameter_count
from experiments import exp_a_outputs
from experiments.intervals import INTERVAL_TEXT, curve_summary, interval_summary
from experiments.paper import PAPER_PARAMETERS, table1_cells
from experiments.poshs_cell import PoshsUnitResult, poshs_unit
from experiments.runner import Experiment, Unit, run_experiment
from experiments.scores import at_test, identification_cell, shs_identification_cell
from experiments.settings import (
    check_experiment,
    check_occupant_counts,
    check_threshold,
    experiment_poshs_config,
    occupant_model_summary,
    read_experiment_toml,
    restricted_counts,
)
from inference.novelty import TAU_TWO_OCCUPANTS
from models import REPRESENTATIONS

__all__ = [
    "DEFAULT_CONFIG",
    "Cell",
    "ExpAConfig",
    "Variant",
    "cell_summaries",
    "exp_a_summary",
    "experiment_a",
    "load_exp_a_config",
    "run_exp_a",
]

DEFAULT_CONFIG = Path(__file__).resolve().parent / "configs" / "exp_a.toml"
FOLDER = "exp_a"


@dataclass(frozen=True)
class Variant:
    """One row family of the experiment: a comfort band, a representation, the N to run.

    ``name`` is the summary key (``"poshs"``, ``"poshs_d050"``, …); the oracle's results go under
    the same name with ``poshs`` replaced by ``oracle``.
    """

    name: str = "poshs"
    band: float = 0.25  # SPEC §2: d_0.25 (default) or d_0.50
    representation: str = "12d"  # SPEC §5: "12d" per activity, "4d" activity ignored
    occupant_counts: tuple[int, ...] = (2, 3, 4, 5)  # SPEC §8 A: N = 2 … 5

    def __post_init__(self) -> None:
        owner = f"variant {self.name!r}"
        if not (isinstance(self.name, str) and self.name.isidentifier()):
            reject("variant", "name", self.name, "a word of letters, digits and '_'")
        if not (math.isfinite(self.band) and self.band > 0):
            reject(owner, "band", self.band, "a positive PMV half-width such as 0.25 or 0.5")
        if self.representation not in REPRESENTATIONS:
            reject(owner, "representation", self.representation, f"one of {list(REPRESENTATIONS)}")
        counts = check_occupant_counts(owner, self.occupant_counts)
        object.__setattr__(self, "occupant_counts", counts)

    @property
    def oracle_name(self) -> str:
        stem = self.name.removeprefix("poshs")
        return "oracle" + stem if stem != self.name else f"oracle_{self.name}"


@dataclass(frozen=True)
class ExpAConfig:
    """Everything Experiment A needs; the defaults are the paper's protocol (SPEC §8 A)."""

    seeds: int = 10  # SPEC §9: many seeds, 10 by default
    first_seed: int = 0
    train_episodes: int = 150  # SPEC §8 A: the POSHS trains 150 episodes
    test_episodes: int = 50  # SPEC §8 A: then is tested on 50 episodes per occupant
    tau_two_occupants: float = TAU_TWO_OCCUPANTS  # SPEC §5: τ_JSD = 0.13 with 2 occupants
    # SPEC §5 gives τ_JSD = 0.20 with more occupants (TAU_MANY_OCCUPANTS); [choice] 0.13 here:
    # with 0.20 the pool merged occupants whose TH habits are close (configs/exp_a.toml).
    tau_many_occupants: float = TAU_TWO_OCCUPANTS
    letters: tuple[str, ...] = ("a", "b", "c", "d", "e")  # SPEC §3: N occupants = first N rows
    home: HomeConfig = field(default_factory=HomeConfig)
    occupant_training: TrainingConfig = field(default_factory=TrainingConfig)  # 350 episodes
    occupant_model: str = "default"  # or "paper" (experiments.settings)
    clothing_spread: float | None = None  # clo; None = the occupant model's own
    # tau/representation set per cell; the humidity sd floor is half a grid step (exp_a.toml)
    poshs: PoshsConfig = field(default_factory=experiment_poshs_config)
    variants: tuple[Variant, ...] = (
        Variant("poshs", 0.25, "12d", (2, 3, 4, 5)),
        Variant("poshs_d050", 0.50, "12d", (2,)),
        Variant("poshs_4d", 0.25, "4d", (2,)),
        Variant("poshs_d050_4d", 0.50, "4d", (2,)),
    )

    def __post_init__(self) -> None:
        check_experiment("exp_a", self, ("train_episodes", "test_episodes"))
        for name in ("tau_two_occupants", "tau_many_occupants"):
            check_threshold("exp_a", name, getattr(self, name))
        if not self.variants:
            reject("exp_a", "variants", self.variants, "at least one variant")
        names = [variant.name for variant in self.variants]
        if len(set(names)) != len(names):
            reject("exp_a", "variants", names, "distinct variant names")
        for variant in self.variants:
            owner = f"variant {variant.name!r}"
            check_occupant_counts(owner, variant.occupant_counts, len(self.letters))
            if max(variant.occupant_counts) > self.poshs.capacity:
                n = max(variant.occupant_counts)
                reject("poshs", "capacity", self.poshs.capacity, f"at least N = {n}")

    @property
    def seed_list(self) -> list[int]:
        return list(range(self.first_seed, self.first_seed + self.seeds))

    @property
    def occupant_counts(self) -> list[int]:
        """Every N of some variant, in increasing order."""
        return sorted({n for variant in self.variants for n in variant.occupant_counts})

    def tau(self, n_occupants: int) -> float:
        """τ_JSD for N occupants (SPEC §5)."""
        return self.tau_two_occupants if n_occupants <= 2 else self.tau_many_occupants

    def cells(self) -> list[Cell]:
        return [Cell(v, n) for v in self.variants for n in v.occupant_counts]

    def restrict(self, occupant_counts: Sequence[int] | None = None, seeds: int | None = None):
        """A copy running only the given N (variants left without any N are dropped)."""
        config = self if seeds is None else dataclasses.replace(self, seeds=seeds)
        if occupant_counts is None:
            return config
        wanted = restricted_counts("exp_a", self.occupant_counts, occupant_counts)
        variants = tuple(
            dataclasses.replace(
                v, occupant_counts=tuple(n for n in v.occupant_counts if n in wanted)
            )
            for v in config.variants
            if set(wanted) & set(v.occupant_counts)
        )
        return dataclasses.replace(config, variants=variants)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class Cell(NamedTuple):
    """One cell of the experiment: a variant with N occupants, all seeds."""

    variant: Variant
    n_occupants: int

    @property
    def name(self) -> str:
        return f"{self.variant.name}_n{self.n_occupants}"

    def poshs_config(self, config: ExpAConfig) -> PoshsConfig:
        return dataclasses.replace(
            config.poshs,
            representation=self.variant.representation,
            tau=config.tau(self.n_occupants),
        )

    def unit(self, config: ExpAConfig) -> Unit:
        return poshs_unit(
            self.name,
            config,
            self.variant.band,
            self.n_occupants,
            self.poshs_config(config),
            config.train_episodes,
            config.test_episodes,
        )


def load_exp_a_config(path: str | Path = DEFAULT_CONFIG) -> ExpAConfig:
    """Read an ``ExpAConfig`` from TOML: top-level settings, ``[home]`` (with ``[home.grid]``),
    ``[occupant_training]``, ``[poshs]`` (with ``[poshs.filter]``) and ``[[variants]]``; the
    occupant model is the top-level ``occupant_model`` and ``clothing_spread``."""
    table, settings = read_experiment_toml(path)
    variants = [config_from_table(Variant, v, "variants") for v in table.pop("variants", [])]
    if variants:
        settings["variants"] = tuple(variants)
    return config_from_table(ExpAConfig, {**table, **settings}, str(path))


# -- summary ---------------------------------------------------------------------------------


def cell_summaries(result: PoshsUnitResult, letters: Sequence[str]):
    """(POSHS cell, oracle cell) of one finished unit of ``letters``: identification scores
    (``experiments.scores``) and the belief in the true occupant, as intervals over seeds."""
    poshs = shs_identification_cell(result, letters) | {
        "belief_in_true_occupant": curve_summary(result.belief_true),
    }
    true_test = at_test(result.occupant, result.phase)
    oracle = identification_cell(true_test, result.oracle_predicted, letters) | {
        "belief_in_true_occupant": curve_summary(result.oracle_belief_true)
    }
    return poshs, oracle


def exp_a_summary(config: ExpAConfig, results: Mapping[str, PoshsUnitResult]) -> dict[str, Any]:
    """Experiment A's ``summary.json`` from the finished units (missing units are left out)."""
    summary: dict[str, Any] = {"interval": INTERVAL_TEXT, "seeds": config.seed_list}
    summary["occupant_model"] = occupant_model_summary(config)
    for cell in config.cells():
        result = results.get(cell.name)
        if result is None:
            continue
        letters = config.letters[: cell.n_occupants]
        poshs, oracle = cell_summaries(result, letters)
        summary.setdefault(cell.variant.name, {})[str(cell.n_occupants)] = poshs
        summary.setdefault(cell.variant.oracle_name, {})[str(cell.n_occupants)] = oracle
    summary["paper"] = {
        "table1_poshs": table1_cells("poshs"),
        "parameters": {"poshs_5_occupants": PAPER_PARAMETERS["poshs_5_occupants"]},
    }
    summary["parameters"] = {
        f"poshs_{n}_occupants": parameter_count(n, config.home)
        for n in sorted({*config.occupant_counts, 5})
    }
    roc_cells = exp_a_outputs.roc_cells(config, results)
    if roc_cells:
        chosen = {cell.name: results[cell.name] for cell in roc_cells}
        summary["roc_new_occupant"] = {
            "units": list(chosen),
            **{
                rule: {
                    "auc_pooled": exp_a_outputs.roc(chosen.values(), rule).auc,
                    "auc_per_unit": {
                        name: exp_a_outputs.roc([result], rule).auc
                        for name, result in chosen.items()
                    },
                    "auc_per_seed": {
                        name: interval_summary(exp_a_outputs.seed_aucs(result, rule))
                        for name, result in chosen.items()
                    },
                }
                for rule in ("jsd", "bayes")
            },
        }
    return summary


# -- the whole experiment --------------------------------------------------------------------


def experiment_a(config: ExpAConfig) -> Experiment:
    """Experiment A as the runner's declaration: its units and its outputs."""
    return Experiment(
        folder=FOLDER,
        units=[cell.unit(config) for cell in config.cells()],
        summary=lambda results: exp_a_summary(config, results),
        tables=lambda summary: {"table1_poshs.csv": exp_a_outputs.table_rows(config, summary)},
        figures=lambda _, results, folder: exp_a_outputs.write_figures(config, results, folder),
        text=lambda summary: exp_a_outputs.format_table(config, summary),
    )


def run_exp_a(
    config: ExpAConfig,
    out: str | Path,
    *,
    resume: bool = False,
    units: Sequence[str] | None = None,
    progress: bool = True,
    command: list[str] | None = None,
    echo: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run Experiment A into ``out/exp_a/`` and return the summary.

    ``resume`` reuses finished unit files made with the same settings; ``units`` runs only the
    named units (the summary still includes every finished one). Writes ``summary.json``,
    ``table1_poshs.csv``, the figures and ``run.json`` (resolved config, versions, git revision).
    """
    return run_experiment(
        experiment_a(config),
        config,
        out,
        resume=resume,
        units=units,
        progress=progress,
        command=command,
        echo=echo,
    )
