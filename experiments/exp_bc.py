"""Experiments B and C (paper Section 5, SPEC §8 B–C): the neural baselines beside the POSHS.

Experiment B runs the LSTM (DRQN) baseline, Experiment C the Transformer; one runner serves
both. For every seed the occupants are trained alone (shared with Experiment A through the
occupant cache), then, for N = 2 … 5 occupants:

- **without SHS**: each occupant alone, 50 episodes (its reward and TH-setting steps);
- **POSHS**: Experiment A's protocol (150 training episodes in shadow mode, 50 test episodes per
  occupant, applied);
- **the network**: 175 training episodes in shadow mode, 50 test episodes per occupant, applied;
  identification by the KS test of embeddings.

Outputs: Table 1 (the network's accuracy and F1 beside the paper's), Table 2 (occupant reward per
SHS), Fig. 4 (TH-setting steps per SHS), Fig. 5 (training loss). Units (one per (kind, N) with
all seeds) are saved as they finish and reused by ``--resume``; independent units run in
``workers`` threads at once (JAX releases the interpreter while it computes).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import tomllib
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayes_home.baselines.controller import (
    NETWORKS,
    NeuralShsConfig,
    build_network,
    run_neural_shs,
)
from bayes_home.baselines.dqn import QLearningConfig
from bayes_home.baselines.networks import (
    PAPER_LSTM_PARAMETERS,
    PAPER_TRANSFORMER_PARAMETERS,
    parameter_count,
)
from bayes_home.config import HomeConfig, SimulationConfig, TrainingConfig, config_from_table
from bayes_home.occupants import TrainedOccupants, episode_metrics
from bayes_home.poshs import PoshsConfig
from bayes_home.poshs import parameter_count as poshs_parameter_count
from bayes_home.provenance import run_metadata, write_run_metadata
from bayes_home.simulation import simulate
from experiments import exp_a, figures
from experiments.common import (
    OCCUPANT_CACHE,
    csv_bytes,
    curve_summary,
    first_occupants,
    identification_cell,
    interval_summary,
    load_unit,
    save_unit,
    scores_per_seed,
    trained_occupants,
)
from experiments.metrics import NEW, interval_over_seeds, map_entries_to_occupants, mapped_labels
from inference.files import atomic_write
from inference.filter import FilterConfig
from inference.novelty import TAU_TWO_OCCUPANTS

__all__ = [
    "DEFAULT_CONFIGS",
    "PAPER_TABLE1",
    "PAPER_TABLE2",
    "NeuralExperimentConfig",
    "NeuralUnitResult",
    "load_neural_experiment_config",
    "run_neural_experiment",
    "summarise",
]

_CONFIGS = Path(__file__).resolve().parent / "configs"
DEFAULT_CONFIGS = {"lstm": _CONFIGS / "exp_b.toml", "transformer": _CONFIGS / "exp_c.toml"}
FOLDERS = {"lstm": "exp_b", "transformer": "exp_c"}
# Paper, Table 1 (LSTM and Transformer columns): mean accuracy and mean F1 over occupants, by N.
PAPER_TABLE1: dict[str, dict[int, tuple[float, float]]] = {
    "lstm": {2: (0.94, 0.94), 3: (0.88, 0.88), 4: (0.70, 0.71), 5: (0.62, 0.63)},
    "transformer": {2: (0.95, 0.95), 3: (0.91, 0.87), 4: (0.76, 0.71), 5: (0.69, 0.67)},
}
# Paper, Table 2: mean occupant reward by N and SHS.
PAPER_TABLE2: dict[int, dict[str, float]] = {
    2: {"without_shs": 284, "poshs": 291, "lstm": 290, "transformer": 293},
    3: {"without_shs": 283, "poshs": 291, "lstm": 286, "transformer": 291},
    4: {"without_shs": 283, "poshs": 287, "lstm": 284, "transformer": 289},
    5: {"without_shs": 283, "poshs": 286, "lstm": 283, "transformer": 283},
}
PAPER_PARAMETERS = {
    "lstm": PAPER_LSTM_PARAMETERS,
    "transformer": PAPER_TRANSFORMER_PARAMETERS,
    "poshs_5_occupants": exp_a.PAPER_PARAMETERS_5_OCCUPANTS,
}
KINDS = ("without_shs", "poshs", "network")
_NETWORK_KEY_SALT = 2  # the network's key of a seed: fold_in(key(seed), 2)
_WITHOUT_SHS_SALT = 3  # the without-SHS rollouts' seed: 1000 · seed + 3


def _fail(name: str, value: Any, allowed: str) -> None:
    raise ValueError(f"experiment.{name} = {value!r} is not allowed: {allowed}")


@dataclass(frozen=True)
class NeuralExperimentConfig:
    """Everything Experiment B (LSTM) or C (Transformer) needs; defaults = the paper's protocol."""

    seeds: int = 5  # SPEC §9: mean and 95% interval over seeds
    first_seed: int = 0
    train_episodes: int = 175  # SPEC §7: the networks train 175 episodes
    test_episodes: int = 50  # SPEC §7: and are tested on 50 episodes per occupant
    poshs_train_episodes: int = 150  # SPEC §8 A: the POSHS column, as in Experiment A
    occupants: tuple[int, ...] = (2, 3, 4, 5)  # SPEC §8: N = 2 … 5
    letters: tuple[str, ...] = ("a", "b", "c", "d", "e")
    band: float = 0.25  # SPEC §2: d_0.25
    tau: float = TAU_TWO_OCCUPANTS  # the POSHS's τ_JSD, as Experiment A (configs/exp_a.toml)
    workers: int = 2  # units run at once (threads); the machine's cores
    home: HomeConfig = field(default_factory=HomeConfig)
    occupant_training: TrainingConfig = field(default_factory=TrainingConfig)
    neural: NeuralShsConfig = field(default_factory=NeuralShsConfig)
    poshs: PoshsConfig = field(
        default_factory=lambda: PoshsConfig(filter=FilterConfig(std_floor=exp_a.EXP_A_STD_FLOOR))
    )

    def __post_init__(self) -> None:
        for name in ("seeds", "train_episodes", "test_episodes", "poshs_train_episodes", "workers"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                _fail(name, value, "a whole number ≥ 1")
        if not isinstance(self.first_seed, int) or self.first_seed < 0:
            _fail("first_seed", self.first_seed, "a whole number ≥ 0")
        occupants = tuple(self.occupants)
        object.__setattr__(self, "occupants", occupants)
        object.__setattr__(self, "letters", tuple(self.letters))
        capacity = min(self.neural.capacity, self.poshs.capacity)
        if not occupants or len(set(occupants)) != len(occupants):
            _fail("occupants", occupants, "distinct numbers of occupants, at least one")
        for n in occupants:
            if not (isinstance(n, int) and 1 <= n <= min(len(self.letters), capacity)):
                _fail("occupants", occupants, f"numbers in 1..{min(len(self.letters), capacity)}")
        if not (math.isfinite(self.tau) and self.tau > 0):
            _fail("tau", self.tau, "a positive divergence threshold")

    @property
    def network(self) -> str:
        return self.neural.network

    @property
    def folder(self) -> str:
        return FOLDERS[self.network]

    @property
    def seed_list(self) -> list[int]:
        return list(range(self.first_seed, self.first_seed + self.seeds))

    def restrict(self, occupants: Sequence[int] | None = None, seeds: int | None = None):
        """A copy with only the given N and/or number of seeds."""
        changes: dict[str, Any] = {}
        if occupants is not None:
            missing = sorted(set(occupants) - set(self.occupants))
            if missing:
                _fail("occupants", sorted(occupants), f"some of {list(self.occupants)}")
            changes["occupants"] = tuple(n for n in self.occupants if n in set(occupants))
        if seeds is not None:
            changes["seeds"] = seeds
        return dataclasses.replace(self, **changes)

    def exp_a_config(self) -> exp_a.ExpAConfig:
        """Experiment A's settings for the POSHS column (same seeds, occupants and home)."""
        return exp_a.ExpAConfig(
            seeds=self.seeds,
            first_seed=self.first_seed,
            train_episodes=self.poshs_train_episodes,
            test_episodes=self.test_episodes,
            tau_two_occupants=self.tau,
            tau_many_occupants=self.tau,
            letters=self.letters,
            home=self.home,
            occupant_training=self.occupant_training,
            poshs=self.poshs,
            variants=(
                exp_a.Variant("poshs", self.band, self.poshs.representation, self.occupants),
            ),
        )

    def units(self) -> list[Unit]:
        return [Unit(kind, n) for n in self.occupants for kind in KINDS]

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class Unit(NamedTuple):
    """One cell: ``kind`` (without_shs, poshs or network) with N occupants, all seeds."""

    kind: str
    n_occupants: int

    def name(self, config: NeuralExperimentConfig) -> str:
        kind = config.network if self.kind == "network" else self.kind
        return f"{kind}_n{self.n_occupants}"

    def record(self, config: NeuralExperimentConfig) -> dict[str, Any]:
        """Everything the unit's results depend on (compared when resuming)."""
        common = {
            "kind": self.kind,
            "occupants": list(config.letters[: self.n_occupants]),
            "band": config.band,
            "seeds": config.seed_list,
            "test_episodes": config.test_episodes,
            "home": dataclasses.asdict(config.home),
            "occupant_training": dataclasses.asdict(config.occupant_training),
        }
        if self.kind == "poshs":
            unit = exp_a.Unit(config.exp_a_config().variants[0], self.n_occupants)
            return common | {"poshs": unit.record(config.exp_a_config())}
        if self.kind == "network":
            return common | {
                "train_episodes": config.train_episodes,
                "neural": dataclasses.asdict(config.neural),
            }
        return common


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
    pool_size: np.ndarray  # (seeds,)
    novelty_score: np.ndarray  # −log10 of the best KS p-value
    loss: np.ndarray  # (seeds, E) NaN at test
    occupant_reward: np.ndarray
    th_steps: np.ndarray
    shs_moves: np.ndarray


# -- configuration files ---------------------------------------------------------------------


def load_neural_experiment_config(path: str | Path) -> NeuralExperimentConfig:
    """Read a config from TOML: top-level settings, ``[home]`` (with ``[home.grid]``),
    ``[occupant_training]``, ``[neural]`` (with ``[neural.q_learning]``) and ``[poshs]`` (with
    ``[poshs.filter]``)."""
    with open(path, "rb") as handle:
        table = tomllib.load(handle)
    simulation = SimulationConfig.from_dict(
        {"home": table.pop("home", {}), "training": table.pop("occupant_training", {})}
    )
    neural = dict(table.pop("neural", {}))
    q_learning = config_from_table(
        QLearningConfig, neural.pop("q_learning", {}), "neural.q_learning"
    )
    settings = {
        "home": simulation.home,
        "occupant_training": simulation.training,
        "neural": config_from_table(
            NeuralShsConfig, {**neural, "q_learning": q_learning}, "neural"
        ),
        "poshs": exp_a.poshs_config_from_table(table.pop("poshs", {})),
    }
    return config_from_table(NeuralExperimentConfig, {**table, **settings}, str(path))


# -- running units ---------------------------------------------------------------------------


@functools.cache
def _network_runner(home: HomeConfig, config: NeuralShsConfig, train: int, test: int):
    """``run(keys, home_params)`` of many seeds at once, compiled once per config (and shape)."""

    def run(key, home_params):
        return run_neural_shs(key, home_params, home, config, train, test)

    return jax.jit(jax.vmap(run))


def _run_network(unit: Unit, config, trained: Sequence[TrainedOccupants]) -> NeuralUnitResult:
    n = unit.n_occupants
    homes = [first_occupants(t, n).params() for t in trained]
    home_params = jax.tree.map(lambda *parts: jnp.stack(parts), *homes)
    keys = jnp.stack(
        [jax.random.fold_in(jax.random.key(s), _NETWORK_KEY_SALT) for s in config.seed_list]
    )
    runner = _network_runner(
        config.home, config.neural, config.train_episodes, config.test_episodes
    )
    log = jax.tree.map(np.asarray, runner(keys, home_params).log)
    training = log.phase[0] == 0
    capacity = config.neural.capacity
    mappings = np.stack(
        [
            map_entries_to_occupants(
                log.updated_entry[s, training], log.occupant[s, training], capacity, n
            )  # fmt: skip
            for s in range(len(trained))
        ]
    )
    predicted = np.stack(
        [mapped_labels(log.identified[s], mappings[s]) for s in range(len(trained))]
    )
    pool_size = np.array([len(set(log.updated_entry[s, training])) for s in range(len(trained))])
    return NeuralUnitResult(
        occupant=log.occupant,
        phase=log.phase,
        identified=log.identified,
        predicted=predicted,
        entry_to_occupant=mappings,
        pool_size=pool_size,
        novelty_score=log.novelty_score,
        loss=log.loss,
        occupant_reward=log.occupant_reward,
        th_steps=log.th_steps,
        shs_moves=log.shs_moves,
    )


def _run_without_shs(unit: Unit, config, trained: Sequence[TrainedOccupants]) -> WithoutShsResult:
    metrics = [
        episode_metrics(
            simulate(
                first_occupants(t, unit.n_occupants),
                config.test_episodes,
                1000 * seed + _WITHOUT_SHS_SALT,
            )
        )  # fmt: skip
        for t, seed in zip(trained, config.seed_list, strict=True)
    ]
    return WithoutShsResult(
        occupant_reward=np.stack([np.asarray(m.reward) for m in metrics]),
        th_steps=np.stack([np.asarray(m.th_steps) for m in metrics]),
    )


def _run_poshs(unit: Unit, config, trained: Sequence[TrainedOccupants]) -> exp_a.UnitResult:
    a_config = config.exp_a_config()
    return exp_a.run_unit(exp_a.Unit(a_config.variants[0], unit.n_occupants), a_config, trained)


_RUNNERS = {"without_shs": _run_without_shs, "poshs": _run_poshs, "network": _run_network}
_RESULT_TYPES = {
    "without_shs": WithoutShsResult,
    "poshs": exp_a.UnitResult,
    "network": NeuralUnitResult,
}


# -- summary ---------------------------------------------------------------------------------


def _test(values: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """The test episodes' values, (seeds, test E)."""
    return values[:, phase[0] == 1]


def _identification(result, n: int, letters) -> dict[str, Any]:
    true = _test(result.occupant, result.phase)
    predicted = _test(result.predicted, result.phase)
    accuracy, f1 = scores_per_seed(true, predicted, n)
    return identification_cell(accuracy, f1, letters) | {
        "declared_new_at_test": interval_summary(
            (_test(result.identified, result.phase) == NEW).mean(1)
        ),
        "pool_size": interval_summary(result.pool_size),
        "test_occupant_reward": interval_summary(
            _test(result.occupant_reward, result.phase).mean(1)
        ),
        "test_th_steps": interval_summary(_test(result.th_steps, result.phase).mean(1)),
    }


def _per_seed(results: dict[str, Any], config, n: int, field_name: str) -> dict[str, np.ndarray]:
    """Per-seed test means of ``field_name`` for every SHS (and without one) with N occupants."""
    values = {}
    alone = results.get(Unit("without_shs", n).name(config))
    if alone is not None:
        values["without_shs"] = getattr(alone, field_name).reshape(config.seeds, -1).mean(1)
    for kind, key in (("poshs", "poshs"), ("network", config.network)):
        result = results.get(Unit(kind, n).name(config))
        if result is not None:
            values[key] = _test(getattr(result, field_name), result.phase).mean(1)
    return values


def summarise(config: NeuralExperimentConfig, results: dict[str, Any]) -> dict[str, Any]:
    """The JSON summary of the finished units (missing units are left out)."""
    network = config.network
    summary: dict[str, Any] = {
        "interval": "mean over seeds with a 95% Student-t interval, mean ± t(n−1) · s / √n",
        "seeds": config.seed_list,
        "network": network,
    }
    for n in config.occupants:
        key, letters = str(n), config.letters[:n]
        for kind, name in (("network", network), ("poshs", "poshs")):
            result = results.get(Unit(kind, n).name(config))
            if result is not None:
                summary.setdefault(name, {})[key] = _identification(result, n, letters)
        for block, field_name in (("rewards", "occupant_reward"), ("th_steps", "th_steps")):
            values = _per_seed(results, config, n, field_name)
            if values:
                summary.setdefault(block, {})[key] = {
                    shs: interval_summary(v) for shs, v in values.items()
                }
        result = results.get(Unit("network", n).name(config))
        if result is not None:
            summary.setdefault("loss", {})[key] = curve_summary(
                result.loss[:, result.phase[0] == 0]
            )
            summary.setdefault("shs_moves_at_test", {})[key] = interval_summary(
                _test(result.shs_moves, result.phase).mean(1)
            )
    model = build_network(config.neural, jax.random.key(0))
    summary["parameters"] = {
        network: parameter_count(model),
        "poshs_5_occupants": poshs_parameter_count(5, config.home),
    }
    summary["paper"] = {
        "table1": {
            name: {
                str(n): {"mean_accuracy": accuracy, "mean_f1": f1}
                for n, (accuracy, f1) in columns.items()
            }
            for name, columns in PAPER_TABLE1.items()
        },
        "table2": {str(n): row for n, row in PAPER_TABLE2.items()},
        "parameters": PAPER_PARAMETERS,
    }
    return summary


def _table_rows(config: NeuralExperimentConfig, summary: dict[str, Any]) -> list[dict[str, Any]]:
    """Rows of ``table1_<network>.csv`` (accuracy and F1) and ``table2_rewards.csv``."""
    rows = []
    for n in config.occupants:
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
                "accuracy": accuracy["mean"],
                "accuracy_ci95_low": accuracy["ci95"][0],
                "accuracy_ci95_high": accuracy["ci95"][1],
                "f1": f1["mean"],
                "f1_ci95_low": f1["ci95"][0],
                "f1_ci95_high": f1["ci95"][1],
                "paper_accuracy": paper_accuracy if occupant == "mean" else None,
                "paper_f1": paper_f1 if occupant == "mean" else None,
                "seeds": config.seeds,
            })  # fmt: skip
    return rows


def _reward_rows(config: NeuralExperimentConfig, summary: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for n in config.occupants:
        for shs, value in summary.get("rewards", {}).get(str(n), {}).items():
            steps = summary["th_steps"][str(n)].get(shs)
            rows.append({
                "occupants": n,
                "shs": shs,
                "reward": value["mean"],
                "reward_ci95_low": value["ci95"][0],
                "reward_ci95_high": value["ci95"][1],
                "paper_reward": PAPER_TABLE2.get(n, {}).get(shs),
                "th_steps": None if steps is None else steps["mean"],
                "th_steps_ci95_low": None if steps is None else steps["ci95"][0],
                "th_steps_ci95_high": None if steps is None else steps["ci95"][1],
                "seeds": config.seeds,
            })  # fmt: skip
    return rows


def format_tables(config: NeuralExperimentConfig, summary: dict[str, Any]) -> str:
    """Table 1 (the network) and Table 2 (rewards) as text, ours beside the paper's."""

    def interval(value, digits):
        low, high = value["ci95"]
        spread = "" if low is None else f" [{low:.{digits}f}, {high:.{digits}f}]"
        return f"{value['mean']:.{digits}f}{spread}"

    network = config.network
    lines = [f"{network}: N  accuracy (95% CI)   F1 (95% CI)          paper acc/F1"]
    for n in config.occupants:
        cell = summary.get(network, {}).get(str(n))
        if cell is not None:
            paper = "/".join(f"{v:.2f}" for v in PAPER_TABLE1[network].get(n, ()))
            lines.append(
                f"{'':<{len(network) + 2}}{n}  {interval(cell['mean_accuracy'], 2):<20}"
                f"{interval(cell['mean_f1'], 2):<21}{paper}"
            )
    lines.append("occupant reward: N  SHS          mean (95% CI)            paper")
    for n in config.occupants:
        for shs, value in summary.get("rewards", {}).get(str(n), {}).items():
            paper = PAPER_TABLE2.get(n, {}).get(shs, "—")
            lines.append(f"{'':<17}{n}  {shs:<13}{interval(value, 1):<25}{paper}")
    return "\n".join(lines)


def _write_figures(config, summary, results, folder: Path) -> list[Path]:
    written = []
    label = {"without_shs": "without SHS", "poshs": "POSHS", config.network: config.network}
    per_n = {n: _per_seed(results, config, n, "th_steps") for n in config.occupants}
    per_n = {n: values for n, values in per_n.items() if values}
    if per_n:
        bars = {}
        for shs, name in label.items():
            rows = []
            for values in per_n.values():
                if shs in values:
                    interval = interval_over_seeds(values[shs])
                    rows.append([interval.mean, interval.low, interval.high])
                else:
                    rows.append([math.nan] * 3)
            bars[name] = np.array(rows)
        path = folder / "fig4_th_steps.png"
        figure = figures.grouped_bars_figure(
            [f"N = {n}" for n in per_n],
            bars,
            xlabel="occupants in the home",
            ylabel="TH-setting steps per test episode",
            title="bars: mean; whiskers: 95% over seeds",
        )
        figures.save_figure(figure, path)
        written.append(path)
    curves = {}
    for n in config.occupants:
        result = results.get(Unit("network", n).name(config))
        if result is not None:
            curves[f"N = {n}"] = result.loss[:, result.phase[0] == 0]
    if curves:
        path = folder / "fig5_loss.png"
        figures.save_figure(figures.loss_figure(curves, f"{config.network} training loss"), path)
        written.append(path)
    return written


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
    from tqdm import tqdm

    folder = Path(out) / config.folder
    unit_folder = folder / "units"
    units = config.units()
    results: dict[str, Any] = {}
    if resume:
        for unit in units:
            path = unit_folder / f"{unit.name(config)}.npz"
            stored = load_unit(path, unit.record(config), _RESULT_TYPES[unit.kind])
            if stored is not None:
                results[unit.name(config)] = stored
        if results:
            echo(f"resuming: reusing finished unit(s) {', '.join(sorted(results))}")
    pending = [unit for unit in units if unit.name(config) not in results]

    largest = max((unit.n_occupants for unit in pending), default=0)
    with tqdm(total=config.seeds * bool(pending) + len(pending), desc=config.folder,
              unit="step", disable=not progress) as bar:  # fmt: skip
        trained = []
        if pending:
            for seed in config.seed_list:
                bar.set_postfix_str(f"occupants, seed {seed}")
                trained.append(
                    trained_occupants(
                        config, config.band, seed, largest, Path(out) / OCCUPANT_CACHE
                    )
                )
                bar.update()

        def run(unit: Unit):
            result = _RUNNERS[unit.kind](unit, config, trained)
            save_unit(unit_folder / f"{unit.name(config)}.npz", unit.record(config), result)
            return unit, result

        with ThreadPoolExecutor(max_workers=config.workers) as pool:
            # the slowest (network, large N) first, so the workers finish together
            order = sorted(pending, key=lambda u: (u.kind != "network", -u.n_occupants))
            futures = [pool.submit(run, unit) for unit in order]
            for future in as_completed(futures):
                unit, result = future.result()
                results[unit.name(config)] = result
                bar.set_postfix_str(f"finished {unit.name(config)}")
                bar.update()

    summary = summarise(config, results)
    atomic_write(folder / "summary.json", json.dumps(summary, indent=2).encode())
    atomic_write(folder / f"table1_{config.network}.csv", csv_bytes(_table_rows(config, summary)))
    atomic_write(folder / "table2_rewards.csv", csv_bytes(_reward_rows(config, summary)))
    figure_paths = _write_figures(config, summary, results, folder)
    record = run_metadata(config.to_dict(), config.seed_list, command or [])
    record["units"] = sorted(results)
    write_run_metadata(folder / "run.json", record)
    echo(format_tables(config, summary))
    names = [
        "summary.json",
        f"table1_{config.network}.csv",
        "table2_rewards.csv",
        *(p.name for p in figure_paths),
        "run.json",
    ]
    echo(f"wrote {folder}: {', '.join(names)}, units/")
    return summary


def default_config(network: str) -> NeuralExperimentConfig:
    """The packaged config of the experiment of ``network`` ("lstm" → B, "transformer" → C)."""
    if network not in NETWORKS:
        raise ValueError(f"network={network!r}: allowed {sorted(NETWORKS)}")
    return load_neural_experiment_config(DEFAULT_CONFIGS[network])
