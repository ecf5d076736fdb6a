"""One experiment runner: units, resuming, progress, atomic saves, worker threads, occupants.

An experiment declares its cells as ``Unit``\\ s (a name, the occupants it needs, the record of
every setting its results depend on, and how to run it on all seeds at once) and how its
summary, tables, figures and printed table are made from the finished units: an
``Experiment``. ``run_experiment`` does the rest, the same way for Experiments A, B and C:

- **Occupants** are trained once per (comfort band, occupant model, seed), as many as the
  largest pending cell of that band and model needs, and kept in ``OUT/occupants/``:
  ``reproduce all`` trains them once for the three experiments, and a cached file is used only
  if it was trained with exactly the requested configuration (its name tells the band, N, the
  seed and, unless they are the defaults, the occupant model and clothing spread). A cell with N
  occupants gets the first N of them (each occupant learns alone from its own key, so these are
  exactly the N trained on their own). A unit may bring its own settings for its occupants
  (``Unit.settings``, e.g. another clothing spread); the experiment's settings serve the others.
- **Units** are saved atomically to ``OUT/<experiment>/units/<name>.npz`` with their record
  and the code version that made them (``experiments.unit_files``: git revision, dirty flag, a
  digest of the uncommitted changes) as they finish. ``resume`` reuses a saved unit whose record
  and code version both match; any other is recomputed, and one made by other code is named on
  stderr with both versions. Running only some units reuses the saved ones of the others for
  the summary (those of other code are left out, with the same message). The code version is
  not part of the results: ``summary.json`` does not change with it.
- Pending units run one after the other in the declared order, or ``workers`` at a time in
  threads (JAX releases the interpreter while it computes).
- The outputs: ``summary.json``, the CSV tables, the figures and ``run.json`` (resolved config,
  seeds, package versions, git revision), every file written atomically.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import io
import json
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import jax
import jax.numpy as jnp

from bayes_home.config import HomeConfig, TrainingConfig
from bayes_home.devices import is_main_process, map_over_devices, shard_batch
from bayes_home.occupants import TrainedOccupants, stored_or_trained
from bayes_home.provenance import run_metadata, write_run_metadata
from experiments.seeds import stream_keys, stream_seed
from experiments.settings import (
    occupant_clothing_spread,
    occupant_model_record,
    occupant_simulation,
)
from experiments.unit_files import code_version, load_unit, read_unit, save_unit
from inference.files import atomic_write, check_output_folder

__all__ = [
    "OCCUPANT_CACHE",
    "UNIT_FOLDER",
    "Experiment",
    "check_outputs",
    "ExperimentSettings",
    "Unit",
    "code_version",
    "csv_bytes",
    "first_occupants",
    "load_unit",
    "occupant_cache_name",
    "run_experiment",
    "run_shs_on_seeds",
    "run_units",
    "save_unit",
    "stacked_home_params",
    "trained_occupants",
    "unit_record",
]

OCCUPANT_CACHE = "occupants"  # folder under OUT holding trained occupants per (band, seed)
UNIT_FOLDER = "units"  # folder under OUT/<experiment> holding one file per finished unit


class ExperimentSettings(Protocol):
    """What the runner needs from an experiment's config."""

    seeds: int
    letters: tuple[str, ...]
    home: HomeConfig
    occupant_training: TrainingConfig
    occupant_model: str  # experiments.settings.OCCUPANT_MODELS
    clothing_spread: float | None  # clo; None = the occupant model's own

    @property
    def seed_list(self) -> list[int]: ...


@dataclass(frozen=True, eq=False)
class Unit:
    """One cell of an experiment with all its seeds.

    ``run(occupants)`` gets one ``TrainedOccupants`` of exactly ``n_occupants`` per seed (comfort
    band ``band``) and returns a NamedTuple of arrays (leading axis: seed) of type
    ``result_type``. ``record`` holds every setting the result depends on: a saved unit is
    reused only if its record is equal. ``settings``, when given, are those its occupants are
    trained with (home, letters, occupant model and training; the experiment's seeds), else the
    experiment's.
    """

    name: str
    band: float
    n_occupants: int
    record: Mapping[str, Any]
    result_type: type
    run: Callable[[Sequence[TrainedOccupants]], Any]
    settings: ExperimentSettings | None = None


class Experiment(NamedTuple):
    """An experiment as its runner sees it: where it writes, its units, and its outputs."""

    folder: str  # under OUT: "exp_a", "exp_b", "exp_c"
    units: Sequence[Unit]  # every cell, in the order they run
    summary: Callable[[Mapping[str, Any]], dict[str, Any]]  # finished units → summary.json
    tables: Callable[[dict[str, Any]], dict[str, list[dict[str, Any]]]]  # → {CSV name: rows}
    # (summary, finished units, folder) → the figure files written
    figures: Callable[[dict[str, Any], Mapping[str, Any], Path], list[Path]]
    text: Callable[[dict[str, Any]], str]  # summary → the table printed at the end
    config: Any = None  # the dataclass run.json records as the resolved config (default: settings)


# -- occupants -------------------------------------------------------------------------------


def occupant_cache_name(settings: ExperimentSettings, band: float, n: int, seed: int) -> str:
    """The occupant cache's file of ``n`` occupants: ``d0.25_n5_seed0.npz`` for the default
    occupant model, ``paper_clo0_d0.25_n5_seed0.npz`` or ``default_clo0.2_…`` for another model or
    clothing spread. Two settings of one name only overwrite each other's file: a cached file is
    used only if its stored configuration is the one requested."""
    model = occupant_model_record(settings)
    tag = "" if not model else f"{model['occupant_model']}_clo{model['clothing_spread']:g}_"
    return f"{tag}d{band:.2f}_n{n}_seed{seed}.npz"


def trained_occupants(
    settings: ExperimentSettings, band: float, seed: int, n: int, cache: Path | None = None
) -> TrainedOccupants:
    """The first ``n`` occupants of ``settings.letters`` in comfort band ``band`` with the
    settings' occupant model (``experiments.settings.occupant_simulation``), trained alone from
    ``seed``'s occupant stream; read from / written to ``cache`` when given."""
    simulation = occupant_simulation(settings, band, settings.letters[:n])
    path = None if cache is None else cache / occupant_cache_name(settings, band, n, seed)
    own_seed = stream_seed("occupants", seed)
    return stored_or_trained(path, own_seed, simulation, save=is_main_process())


def first_occupants(trained: TrainedOccupants, n: int) -> TrainedOccupants:
    """The first ``n`` occupants of a trained set (each learnt alone, so this is exact)."""
    config = dataclasses.replace(trained.config, occupants=trained.config.occupants[:n])
    return trained._replace(
        config=config,
        tables=jax.tree.map(lambda table: table[:n], trained.tables),
        training_metrics=jax.tree.map(lambda curve: curve[:n], trained.training_metrics),
    )


def stacked_home_params(occupants: Sequence[TrainedOccupants]):
    """The frozen occupants of every seed as one ``HomeParams`` (leading axis: seed)."""
    return jax.tree.map(lambda *parts: jnp.stack(parts), *(t.params() for t in occupants))


@functools.cache
def _vmapped_protocol(protocol: Callable, home: HomeConfig, config, train: int, test: int):
    """``run(keys, home_params)`` of many seeds at once, compiled once per config (and shape)."""

    def run(key, home_params):
        return protocol(key, home_params, home, config, train, test)

    return jax.jit(jax.vmap(run))


def run_shs_on_seeds(
    protocol: Callable,
    stream: str,
    settings: ExperimentSettings,
    config: Any,
    train_episodes: int,
    test_episodes: int,
    occupants: Sequence[TrainedOccupants],
):
    """``protocol(key, home_params, home, config, train_episodes, test_episodes)`` (the POSHS's
    ``run_poshs`` or the networks' ``run_neural_shs``) on every seed at once, each seed's key from
    ``stream`` and its frozen ``occupants``; returns the protocol's result, leading axis seed.
    The seeds are spread over every device (``bayes_home.devices.shard_batch``)."""
    vmapped = _vmapped_protocol(protocol, settings.home, config, train_episodes, test_episodes)
    runner = shard_batch(vmapped, (0, 0))
    return runner(stream_keys(stream, settings.seed_list), stacked_home_params(occupants))


def unit_record(
    settings: ExperimentSettings, band: float, n_occupants: int, **own: Any
) -> dict[str, Any]:
    """A unit's record: what every unit depends on (its occupants, seeds, home, the occupants'
    training as trained, their model and clothing spread unless the defaults:
    ``experiments.settings.occupant_model_record``) and ``own``, the settings of its controller
    and protocol."""
    simulation = occupant_simulation(settings, band, settings.letters[:n_occupants])
    return {
        "band": band,
        "occupant_letters": list(settings.letters[:n_occupants]),
        "seeds": settings.seed_list,
        "home": dataclasses.asdict(settings.home),
        "occupant_training": dataclasses.asdict(simulation.training),
        **occupant_model_record(settings),
        **own,
    }


# -- tables ----------------------------------------------------------------------------------


def csv_bytes(rows: list[dict[str, Any]]) -> bytes:
    """Rows of equal keys as CSV (``None`` → empty)."""
    buffer = io.StringIO()
    if rows:
        writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if v is None else v for k, v in row.items()})
    return buffer.getvalue().encode()


# -- running units ---------------------------------------------------------------------------


def _finished(
    units: Sequence[Unit],
    folder: Path,
    selected: Sequence[Unit],
    resume: bool,
    code: Mapping[str, Any],
) -> dict[str, Any]:
    """The saved units to reuse: every matching one when resuming, else the unselected ones.
    A saved unit of other code is named on stderr: recomputed if selected, else left out."""
    finished = {}
    for unit in units:
        if resume or unit not in selected:
            path = folder / f"{unit.name}.npz"
            stored, stale = read_unit(path, unit.record, unit.result_type, code)
            if stored is not None:
                finished[unit.name] = stored
            elif stale is not None:
                fate = "recomputing it" if unit in selected else "left out of the summary"
                print(f"unit {unit.name}: {stale}: {fate}", file=sys.stderr)
    return finished


class _OccupantSet(NamedTuple):
    """Occupants some pending units share: their settings, comfort band and the most needed."""

    settings: ExperimentSettings
    band: float
    n: int


def _occupant_key(unit: Unit, settings: ExperimentSettings) -> tuple:
    """What tells the occupants of ``unit`` apart: its band and their whole configuration."""
    own = settings if unit.settings is None else unit.settings
    return unit.band, occupant_simulation(own, unit.band, own.letters)


def _occupants_needed(
    pending: Sequence[Unit], settings: ExperimentSettings
) -> dict[tuple, _OccupantSet]:
    """Per set of occupants (``_occupant_key``), the most a pending unit of that set needs."""
    needed: dict[tuple, _OccupantSet] = {}
    for unit in pending:
        own = settings if unit.settings is None else unit.settings
        if own.seed_list != settings.seed_list:
            raise ValueError(
                f"unit {unit.name}: its settings' seeds {own.seed_list} are not the "
                f"experiment's {settings.seed_list}"
            )
        key = _occupant_key(unit, settings)
        largest = needed[key].n if key in needed else 0
        needed[key] = _OccupantSet(own, unit.band, max(largest, unit.n_occupants))
    return needed


def _completed(pending: Sequence[Unit], run: Callable, workers: int) -> Iterator[tuple]:
    """(unit, result) of each pending unit as it finishes, ``workers`` at a time (one at a time
    when many processes run together: their collectives must come in the same order)."""
    if workers == 1 or jax.process_count() > 1:
        for unit in pending:
            yield run(unit)
        return
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run, unit) for unit in pending]
        try:
            for future in as_completed(futures):
                yield future.result()
        finally:
            for future in futures:
                future.cancel()  # after a failure, start no other unit


def run_units(
    units: Sequence[Unit],
    settings: ExperimentSettings,
    out: Path,
    folder: Path,
    *,
    resume: bool = False,
    selected: Sequence[str] | None = None,
    workers: int = 1,
    progress: bool = True,
    echo: Callable[[str], None] = print,
) -> dict[str, Any]:
    """The results of every finished unit by name: reused from ``folder/units/`` or computed.

    ``selected`` names the units to run (default: all); the others are read if saved. Occupants
    are trained (or read from ``out/occupants/``) for the pending units only.
    """
    from tqdm import tqdm

    known = [unit.name for unit in units]
    if selected is not None and not set(selected) <= set(known):
        raise ValueError(f"units={sorted(set(selected) - set(known))}: allowed {sorted(known)}")
    chosen = [unit for unit in units if selected is None or unit.name in selected]
    unit_folder = folder / UNIT_FOLDER
    code = code_version()  # the code that runs now (its modules are already imported)
    results = _finished(units, unit_folder, chosen, resume, code)
    reused = sorted(unit.name for unit in chosen if unit.name in results)
    if reused:
        echo(f"resuming: reusing finished unit(s) {', '.join(reused)}")
    pending = [unit for unit in chosen if unit.name not in results]
    needed = _occupants_needed(pending, settings)
    steps = len(needed) * settings.seeds + len(pending)
    desc = folder.name.replace("_", "-")
    with tqdm(total=steps, desc=desc, unit="step", disable=not progress) as bar:
        trained: dict[tuple, list[TrainedOccupants]] = {}
        for key, (own, band, n) in needed.items():
            clothing = f", clo ± {occupant_clothing_spread(own):g}"

            def train(seed, own=own, band=band, n=n, clothing=clothing):
                bar.set_postfix_str(f"training {n} occupants, d={band}{clothing}, seed {seed}")
                occupants = trained_occupants(own, band, seed, n, cache=out / OCCUPANT_CACHE)
                bar.update()
                return occupants

            trained[key] = map_over_devices(train, settings.seed_list)  # a seed per device

        def run(unit: Unit) -> tuple[Unit, Any]:
            given = trained[_occupant_key(unit, settings)]
            occupants = [first_occupants(t, unit.n_occupants) for t in given]
            result = unit.run(occupants)
            if is_main_process():
                save_unit(unit_folder / f"{unit.name}.npz", unit.record, result, code)
            return unit, result

        for unit, result in _completed(pending, run, workers):
            results[unit.name] = result
            bar.set_postfix_str(f"finished {unit.name}")
            bar.update()
    return results


# -- the whole experiment --------------------------------------------------------------------


def check_outputs(out: str | Path, folder: str, unit_names: Sequence[str] = ()) -> None:
    """ValueError (naming ``--out``) unless ``out/folder/`` (with ``units/``) and
    ``out/occupants/`` are folders this process can create or write into, and none of the files
    it writes there (``summary.json``, ``run.json``, each unit's file) is a folder. Cheap: call
    it before any work."""
    out = Path(out)
    check_output_folder(out, "--out")
    check_output_folder(out / OCCUPANT_CACHE, "--out")
    check_output_folder(out / folder, "--out", files=("summary.json", "run.json"))
    unit_files = [f"{name}.npz" for name in unit_names]
    check_output_folder(out / folder / UNIT_FOLDER, "--out", files=unit_files)


def run_experiment(
    experiment: Experiment,
    settings: ExperimentSettings,
    out: str | Path,
    *,
    resume: bool = False,
    units: Sequence[str] | None = None,
    workers: int = 1,
    progress: bool = True,
    command: list[str] | None = None,
    echo: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run ``experiment``'s units (see ``run_units``) into ``out/<experiment.folder>/``, write
    its outputs and return its summary (built from every finished unit). When many processes
    run it together (``bayes_home.devices.initialize_distributed``), each computes its share
    and process 0 alone prints and writes."""
    out = Path(out)
    check_outputs(out, experiment.folder, [unit.name for unit in experiment.units])
    folder = out / experiment.folder
    main = is_main_process()
    results = run_units(
        experiment.units,
        settings,
        out,
        folder,
        resume=resume,
        selected=units,
        workers=workers,
        progress=progress and main,
        echo=echo if main else _silent,
    )
    summary = experiment.summary(results)
    if main:
        _write_outputs(experiment, settings, results, summary, folder, command or [], echo)
    return summary


def _silent(_: str) -> None:
    """The echo of a process that does not print."""


def _write_outputs(
    experiment: Experiment,
    settings: ExperimentSettings,
    results: Mapping[str, Any],
    summary: dict[str, Any],
    folder: Path,
    command: list[str],
    echo: Callable[[str], None],
) -> None:
    """``summary.json``, the tables, the figures and ``run.json`` into ``folder``; echo the
    printed table and what was written."""
    atomic_write(folder / "summary.json", json.dumps(summary, indent=2).encode())
    tables = experiment.tables(summary)
    for name, rows in tables.items():
        atomic_write(folder / name, csv_bytes(rows))
    figure_paths = experiment.figures(summary, results, folder)
    config = settings if experiment.config is None else experiment.config
    record = run_metadata(dataclasses.asdict(config), settings.seed_list, command)
    record["units"] = sorted(results)
    write_run_metadata(folder / "run.json", record)
    echo(experiment.text(summary))
    names = ["summary.json", *tables, *(p.name for p in figure_paths), "run.json"]
    echo(f"wrote {folder}: {', '.join(names)}, units/")
