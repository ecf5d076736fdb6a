"""Experiments B and C (paper Section 5, SPEC §8 B–C): the neural baselines beside the POSHS.

Experiment B runs the LSTM (DRQN) baseline, Experiment C the Transformer; one declaration
serves both. For every seed the occupants are trained alone (shared with Experiment A through
the occupant cache), then, for each number of occupants N (2 … 5 by default), four cells:

- **without SHS**: each occupant alone, 50 episodes (its reward and TH-setting steps);
- **POSHS**: Experiment A's protocol (150 training episodes, 50 test episodes per occupant, all
  applied; ``experiments.poshs_cell``);
- **the network**: 175 training episodes, 50 test episodes per occupant, all applied (the
  paper trains in shadow mode: ``shadow_training = true`` in the TOML);
  identification by the KS test of embeddings;
- **the oracle SHS**: presses what the occupant at home would press next
  (``bayes_home.oracle_shs``), 50 test episodes per occupant, applied: the ceiling of Table 2.

Outputs (``experiments.exp_bc_outputs``): Table 1 (the network's accuracy and F1 beside the
paper's), Table 2 (occupant reward per SHS, each SHS's share of the oracle's gain), Fig. 4
(TH-setting steps per SHS), Fig. 5 (training loss). The cells are units of
``experiments.runner``, ``workers`` at a time.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import jax
import numpy as np

from bayes_home.baselines.controller import NETWORKS, NeuralShsConfig, run_neural_shs
from bayes_home.baselines.dqn import QLearningConfig
from bayes_home.config import HomeConfig, TrainingConfig, config_from_table
from bayes_home.occupants import TrainedOccupants, episode_metrics
from bayes_home.oracle_shs import run_oracle_shs
from bayes_home.poshs import PoshsConfig
from bayes_home.simulation import simulate
from experiments import exp_bc_outputs
from experiments.poshs_cell import poshs_unit
from experiments.runner import Experiment, Unit, run_experiment, run_shs_on_seeds, unit_record
from experiments.scores import identification_fields
from experiments.seeds import stream_seed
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

__all__ = [
    "DEFAULT_CONFIGS",
    "FOLDERS",
    "KINDS",
    "NeuralExperimentConfig",
    "NeuralUnitResult",
    "OracleUnitResult",
    "WithoutShsResult",
    "default_config",
    "load_neural_experiment_config",
    "neural_experiment",
    "run_neural_experiment",
    "units",
]

_CONFIGS = Path(__file__).resolve().parent / "configs"
DEFAULT_CONFIGS = {"lstm": _CONFIGS / "exp_b.toml", "transformer": _CONFIGS / "exp_c.toml"}
FOLDERS = {"lstm": "exp_b", "transformer": "exp_c"}
KINDS = ("without_shs", "poshs", "network", "oracle_shs")  # the cells of each N
# The protocol needs a training episode (bayes_home.shs.who_is_home); the oracle learns nothing.
ORACLE_TRAIN_EPISODES = 1


@dataclass(frozen=True)
class NeuralExperimentConfig:
    """Everything Experiment B (LSTM) or C (Transformer) needs; defaults = the paper's protocol."""

    seeds: int = 5  # SPEC §9: mean and 95% interval over seeds
    first_seed: int = 0
    train_episodes: int = 175  # SPEC §7: the networks train 175 episodes
    test_episodes: int = 50  # SPEC §7: and are tested on 50 episodes per occupant
    poshs_train_episodes: int = 150  # SPEC §8 A: the POSHS column, as in Experiment A
    occupant_counts: tuple[int, ...] = (2, 3, 4, 5)  # SPEC §8: N = 2 … 5
    letters: tuple[str, ...] = ("a", "b", "c", "d", "e")
    band: float = 0.25  # SPEC §2: d_0.25
    tau: float = TAU_TWO_OCCUPANTS  # the POSHS's τ_JSD, as Experiment A (configs/exp_a.toml)
    workers: int = 2  # units run at once (threads); the machine's cores
    home: HomeConfig = field(default_factory=HomeConfig)
    occupant_training: TrainingConfig = field(default_factory=TrainingConfig)
    occupant_model: str = "default"  # or "paper" (experiments.settings)
    clothing_spread: float | None = None  # clo; None = the occupant model's own
    neural: NeuralShsConfig = field(default_factory=NeuralShsConfig)
    poshs: PoshsConfig = field(default_factory=experiment_poshs_config)

    def __post_init__(self) -> None:
        names = ("train_episodes", "test_episodes", "poshs_train_episodes", "workers")
        check_experiment("experiment", self, names)
        largest = min(len(self.letters), self.neural.capacity, self.poshs.capacity)
        counts = check_occupant_counts("experiment", self.occupant_counts, largest)
        object.__setattr__(self, "occupant_counts", counts)
        check_threshold("experiment", "tau", self.tau)

    @property
    def network(self) -> str:
        return self.neural.network

    @property
    def folder(self) -> str:
        return FOLDERS[self.network]

    @property
    def seed_list(self) -> list[int]:
        return list(range(self.first_seed, self.first_seed + self.seeds))

    def restrict(self, occupant_counts: Sequence[int] | None = None, seeds: int | None = None):
        """A copy with only the given N and/or number of seeds."""
        changes: dict[str, Any] = {
            "occupant_counts": restricted_counts(
                "experiment", self.occupant_counts, occupant_counts
            )
        }
        if seeds is not None:
            changes["seeds"] = seeds
        return dataclasses.replace(self, **changes)

    def unit_name(self, kind: str, n: int) -> str:
        """``without_shs_n2``, ``poshs_n2``, ``lstm_n2``, ``oracle_shs_n2`` …: a cell's unit and
        file name."""
        return f"{self.network if kind == 'network' else kind}_n{n}"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class WithoutShsResult(NamedTuple):
    """Each occupant alone: (seeds, n, episodes) reward and TH-setting steps."""

    occupant_reward: np.ndarray
    th_steps: np.ndarray


class NeuralUnitResult(NamedTuple):
    """Raw results of a network unit; leading axis = seed, then episode (training, then test)."""

    occupant: np.ndarray
    phase: np.ndarray
    identified: np.ndarray  # pool entry, −1 if declared new
    predicted: np.ndarray  # occupant through the mapping, −1 = wrong in no class
    entry_to_occupant: np.ndarray  # (seeds, capacity)
    pool_size: np.ndarray  # (seeds,) entries updated during training
    novelty_score: np.ndarray  # −log10 of the best KS p-value
    loss: np.ndarray  # (seeds, E) NaN at test
    occupant_reward: np.ndarray
    th_steps: np.ndarray
    shs_moves: np.ndarray


class OracleUnitResult(NamedTuple):
    """Raw results of the oracle SHS's unit, (seeds, E) each: its training episode, then test."""

    phase: np.ndarray  # 0 = training, 1 = test
    occupant: np.ndarray  # who was home
    occupant_reward: np.ndarray  # the occupant's episode reward
    th_steps: np.ndarray  # the occupant's TH-setting steps
    shs_moves: np.ndarray  # the oracle's presses applied


def load_neural_experiment_config(path: str | Path) -> NeuralExperimentConfig:
    """Read a config from TOML: top-level settings, ``[home]`` (with ``[home.grid]``),
    ``[occupant_training]``, ``[neural]`` (with ``[neural.q_learning]``) and ``[poshs]`` (with
    ``[poshs.filter]``)."""
    table, settings = read_experiment_toml(path)
    neural = dict(table.pop("neural", {}))
    q_learning = config_from_table(
        QLearningConfig, neural.pop("q_learning", {}), "neural.q_learning"
    )
    settings["neural"] = config_from_table(
        NeuralShsConfig, {**neural, "q_learning": q_learning}, "neural"
    )
    return config_from_table(NeuralExperimentConfig, {**table, **settings}, str(path))


def default_config(network: str) -> NeuralExperimentConfig:
    """The packaged config of the experiment of ``network`` ("lstm" → B, "transformer" → C)."""
    if network not in NETWORKS:
        raise ValueError(f"network={network!r}: allowed {sorted(NETWORKS)}")
    return load_neural_experiment_config(DEFAULT_CONFIGS[network])


# -- the cells -------------------------------------------------------------------------------


def _run_network(
    config: NeuralExperimentConfig, occupants: Sequence[TrainedOccupants]
) -> NeuralUnitResult:
    """The network SHS on every seed at once, its pool entries mapped to the occupants."""
    n = len(occupants[0].config.occupants)
    train, test = config.train_episodes, config.test_episodes
    result = run_shs_on_seeds(
        run_neural_shs, "network", config, config.neural, train, test, occupants
    )
    log = jax.tree.map(np.asarray, result.log)
    training = log.phase[0] == 0
    return NeuralUnitResult(
        **identification_fields(log, config.neural.capacity, n),
        pool_size=np.array([len(set(entries[training])) for entries in log.updated_entry]),
        novelty_score=log.novelty_score,
        loss=log.loss,
        occupant_reward=log.occupant_reward,
        th_steps=log.th_steps,
        shs_moves=log.shs_moves,
    )


def _run_oracle(
    config: NeuralExperimentConfig, occupants: Sequence[TrainedOccupants]
) -> OracleUnitResult:
    """The oracle SHS on every seed at once."""
    result = run_shs_on_seeds(
        run_oracle_shs,
        "oracle_shs",
        config,
        None,
        ORACLE_TRAIN_EPISODES,
        config.test_episodes,
        occupants,
    )
    log = result.log
    return OracleUnitResult(*(np.asarray(getattr(log, name)) for name in OracleUnitResult._fields))


def _run_without_shs(
    config: NeuralExperimentConfig, occupants: Sequence[TrainedOccupants]
) -> WithoutShsResult:
    """Each occupant alone for ``test_episodes`` episodes, every seed."""
    metrics = [
        episode_metrics(simulate(trained, config.test_episodes, stream_seed("without_shs", seed)))
        for trained, seed in zip(occupants, config.seed_list, strict=True)
    ]
    return WithoutShsResult(
        occupant_reward=np.stack([np.asarray(m.reward) for m in metrics]),
        th_steps=np.stack([np.asarray(m.th_steps) for m in metrics]),
    )


def _unit(config: NeuralExperimentConfig, kind: str, n: int) -> Unit:
    """The runner's unit of cell ``kind`` with N occupants."""
    name = config.unit_name(kind, n)
    if kind == "poshs":
        poshs = dataclasses.replace(config.poshs, tau=config.tau)
        episodes = (config.poshs_train_episodes, config.test_episodes)
        return poshs_unit(name, config, config.band, n, poshs, *episodes)
    if kind == "network":
        own = {"train_episodes": config.train_episodes, "neural": dataclasses.asdict(config.neural)}
        result_type, run = NeuralUnitResult, _run_network
    elif kind == "oracle_shs":
        own = {"train_episodes": ORACLE_TRAIN_EPISODES}
        result_type, run = OracleUnitResult, _run_oracle
    else:
        own, result_type, run = {}, WithoutShsResult, _run_without_shs
    record = unit_record(
        config, config.band, n, controller=kind, test_episodes=config.test_episodes, **own
    )
    return Unit(name, config.band, n, record, result_type, functools.partial(run, config))


def units(config: NeuralExperimentConfig) -> list[Unit]:
    """Every cell's unit, the slowest first (network, large N) so that the workers finish
    together."""
    cells = [(kind, n) for n in config.occupant_counts for kind in KINDS]
    cells.sort(key=lambda cell: (cell[0] != "network", -cell[1]))
    return [_unit(config, kind, n) for kind, n in cells]


# -- the whole experiment --------------------------------------------------------------------


def neural_experiment(config: NeuralExperimentConfig) -> Experiment:
    """Experiment B or C as the runner's declaration: its units and its outputs."""
    outputs = exp_bc_outputs
    return Experiment(
        folder=config.folder,
        units=units(config),
        summary=lambda results: {
            **outputs.neural_experiment_summary(config, results),
            "occupant_model": occupant_model_summary(config),
        },
        tables=lambda summary: outputs.tables(config, summary),
        figures=lambda summary, results, folder: outputs.write_figures(
            config, summary, results, folder
        ),
        text=lambda summary: outputs.format_tables(config, summary),
    )


def run_neural_experiment(
    config: NeuralExperimentConfig,
    out: str | Path,
    *,
    resume: bool = False,
    progress: bool = True,
    command: list[str] | None = None,
    echo: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run Experiment B (LSTM) or C (Transformer) into ``out/exp_b/`` or ``out/exp_c/``.

    ``resume`` reuses finished unit files made with the same settings. Writes ``summary.json``,
    ``table1_<network>.csv``, ``table2_rewards.csv``, ``fig4_th_steps.png``, ``fig5_loss.png``
    and ``run.json`` (resolved config, versions, git revision); returns the summary.
    """
    return run_experiment(
        neural_experiment(config),
        config,
        out,
        resume=resume,
        workers=config.workers,
        progress=progress,
        command=command,
        echo=echo,
    )
