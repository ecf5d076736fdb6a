"""What every experiment runner shares: trained occupants (cached), unit files, scores, CSV.

- Occupants are trained once per (comfort band, seed) and kept in ``OUT/occupants/`` so that
  ``reproduce all`` trains them once for the three experiments; a cached file is used only if it
  was trained with exactly the requested configuration.
- A unit is one cell of an experiment with all its seeds; its raw arrays are saved atomically
  with the record of the settings that made them, and reused on ``--resume`` only if the record
  matches.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import jax
import numpy as np

from bayes_home.config import HomeConfig, OccupantSpec, SimulationConfig, TrainingConfig
from bayes_home.occupants import (
    TrainedOccupants,
    load_occupants,
    save_occupants,
    train_occupants,
)
from experiments.metrics import accuracy_per_occupant, f1_per_occupant, interval_over_seeds
from inference.files import atomic_write

__all__ = [
    "OCCUPANT_CACHE",
    "csv_bytes",
    "curve_summary",
    "first_occupants",
    "identification_cell",
    "interval_summary",
    "load_unit",
    "save_unit",
    "scores_per_seed",
    "trained_occupants",
]

OCCUPANT_CACHE = "occupants"  # folder under OUT holding trained occupants per (band, seed)


class OccupantSettings(Protocol):
    """What training the occupants of an experiment needs from its config."""

    letters: tuple[str, ...]
    home: HomeConfig
    occupant_training: TrainingConfig


def trained_occupants(
    config: OccupantSettings, band: float, seed: int, n: int, cache: Path | None = None
) -> TrainedOccupants:
    """The first ``n`` occupants of ``config.letters`` in comfort band ``band``, trained alone
    with ``seed``; read from / written to ``cache`` when given."""
    specs = tuple(OccupantSpec.paper(letter, band=band) for letter in config.letters[:n])
    simulation = SimulationConfig(
        home=config.home, occupants=specs, training=config.occupant_training
    )
    path = None if cache is None else cache / f"d{band:.2f}_n{n}_seed{seed}.npz"
    if path is not None and path.exists():
        stored = load_occupants(path)
        if stored.config == simulation and stored.seed == seed:
            return stored
    trained = train_occupants(seed, simulation)
    if path is not None:
        save_occupants(path, trained)
    return trained


def first_occupants(trained: TrainedOccupants, n: int) -> TrainedOccupants:
    """The first ``n`` occupants of a trained set (each learnt alone, so this is exact)."""
    config = dataclasses.replace(trained.config, occupants=trained.config.occupants[:n])
    return trained._replace(
        config=config,
        tables=jax.tree.map(lambda table: table[:n], trained.tables),
        training_metrics=jax.tree.map(lambda curve: curve[:n], trained.training_metrics),
    )


# -- unit files ------------------------------------------------------------------------------


def save_unit(path: Path, record: dict[str, Any], result: NamedTuple) -> None:
    """Save a unit's arrays (a NamedTuple of arrays) with its settings record, atomically."""
    buffer = io.BytesIO()
    np.savez_compressed(buffer, record=json.dumps(record, sort_keys=True), **result._asdict())
    atomic_write(path, buffer.getvalue())


def load_unit(path: Path, record: dict[str, Any], result_type: type):
    """The unit stored at ``path`` if it exists and was made with ``record``; else None."""
    if not path.exists():
        return None
    with np.load(path) as data:
        if str(data["record"]) != json.dumps(record, sort_keys=True):
            return None
        if not set(result_type._fields) <= set(data.files):
            return None
        return result_type(**{name: data[name] for name in result_type._fields})


# -- scores ----------------------------------------------------------------------------------


def interval_summary(values) -> dict[str, Any]:
    """``{"mean": m, "ci95": [low, high]}`` over seeds (``None`` bounds with one seed)."""
    interval = interval_over_seeds(values)
    bounds = [None if math.isnan(b) else b for b in (interval.low, interval.high)]
    return {"mean": interval.mean, "ci95": bounds}


def curve_summary(values) -> dict[str, Any]:
    """A curve (seeds, points) as its mean and 95% band over seeds, rounded for JSON."""
    interval = interval_over_seeds(values)
    return {
        "mean": np.round(interval.mean, 5).tolist(),
        "ci95_low": None if interval.seeds == 1 else np.round(interval.low, 5).tolist(),
        "ci95_high": None if interval.seeds == 1 else np.round(interval.high, 5).tolist(),
    }


def scores_per_seed(true: np.ndarray, predicted: np.ndarray, n: int):
    """Accuracy and F1 per seed and occupant, each (seeds, n)."""
    accuracy = np.stack(
        [accuracy_per_occupant(t, p, n) for t, p in zip(true, predicted, strict=True)]
    )
    f1 = np.stack([f1_per_occupant(t, p, n) for t, p in zip(true, predicted, strict=True)])
    return accuracy, f1


def identification_cell(
    accuracy: np.ndarray, f1: np.ndarray, letters: Sequence[str]
) -> dict[str, Any]:
    """Mean accuracy and F1 over occupants, and each occupant's, as intervals over seeds."""
    return {
        "mean_accuracy": interval_summary(accuracy.mean(1)),
        "mean_f1": interval_summary(f1.mean(1)),
        "per_occupant": {
            letter: {
                "accuracy": interval_summary(accuracy[:, i]),
                "f1": interval_summary(f1[:, i]),
            }
            for i, letter in enumerate(letters)
        },
    }


def csv_bytes(rows: list[dict[str, Any]]) -> bytes:
    """Rows of equal keys as CSV (``None`` → empty)."""
    buffer = io.StringIO()
    if rows:
        writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if v is None else v for k, v in row.items()})
    return buffer.getvalue().encode()
