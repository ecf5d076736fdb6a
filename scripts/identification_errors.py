"""Where the POSHS's test identification falls short of the oracle's, read from Experiment A's
saved units (README, "Experiment A results"): the test episodes declared new, the wrongly
identified ones the oracle gets right, and, with readings on the grid, the steps the JSD rule's
scores come in.

    python scripts/identification_errors.py runs/exp_a/units/poshs_n4.npz \\
        runs/exp_a/units/poshs_n5.npz

A unit is ``OUT/exp_a/units/<variant>_n<N>.npz`` of ``bayes-home reproduce exp-a --out OUT``, or
``OUT/variability/units/spread<S>_poshs_n<N>.npz`` of ``reproduce variability`` (the same fields;
``--trace`` reruns Experiment A's cells only). Each is read as saved (whatever code made it);
nothing is recomputed. With ``--trace`` the unit's cell is run again with the packaged Experiment A
config on its seeds, the occupants read from (or trained into) ``--occupants``
(``OUT/occupants/``), checked to identify as the saved unit did, and for each seed's first test
episode declared new it lists where that episode settles against its occupant's training episodes
in the same outfit, and the SHS's moves in the activities that differ with the belief-weighted
press probability each acted on:

    python scripts/identification_errors.py --trace --occupants runs/occupants \
        runs/exp_a/units/poshs_n4.npz

``--press-evidence`` runs the cell again the same way and prints, per seed, the log evidence of
its final pool's press counts under each Dirichlet prior weight of ``PRIOR_WEIGHTS``
(``bayes_home.shs.press_log_evidence``): what the trained counts say of the POSHS's
``press_prior``.
"""

from __future__ import annotations

import argparse
import json
import sys
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

FIELDS = ("occupant", "phase", "identified", "predicted", "oracle_predicted", "jsd_known")
# A score within this of a multiple of the step is on it (float32 divergences are ~1e-4 off).
LEVEL_TOLERANCE = 1e-3
# The press priors --press-evidence compares: Perks's (1, the default), Jeffreys's (2.5) and
# Laplace's (5) total weight over the five actions, and one sparser.
PRIOR_WEIGHTS = (0.2, 1.0, 2.5, 5.0)


def score_step(n_activities: int) -> float:
    """The JSD rule's score of an episode one of whose 2 n_activities (activity, variable) pairs
    sits on another grid cell than the entry's, all of them point masses: √ln 2 (the largest
    square-rooted JS divergence) over the number of pairs."""
    return float(np.sqrt(np.log(2.0)) / (2 * n_activities))


def score_levels(scores: np.ndarray, step: float) -> dict[str, int]:
    """How many ``scores`` are k steps, by k ("0", "1", …), and how many ("other") are none."""
    ratio = np.asarray(scores, float).ravel() / step
    k = np.rint(ratio)
    on_step = np.abs(ratio - k) * step < LEVEL_TOLERANCE
    levels = {
        str(int(level)): int(np.sum(on_step & (k == level))) for level in np.unique(k[on_step])
    }
    return {**levels, "other": int(np.sum(~on_step))}


def _test_outcomes(unit: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(true occupant, the POSHS's occupant (−1: declared new), the oracle's), each (seed, test
    episode)."""
    test = np.asarray(unit["phase"]) == 1
    n_seeds = test.shape[0]
    occupant = np.asarray(unit["occupant"])[test].reshape(n_seeds, -1)
    predicted = np.asarray(unit["predicted"])[test].reshape(n_seeds, -1)
    return occupant, predicted, np.asarray(unit["oracle_predicted"])


def identification_errors(unit: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per seed, over its test episodes: the POSHS's and the oracle's accuracy, the share
    declared new, the share wrongly identified without being declared new (and how many of
    those there are, and how many of them the oracle gets right), and the gap (oracle − POSHS)
    as scored and with the declared-new episodes counted right. ``unit`` holds ``FIELDS``
    (leading axis seed; ``occupant``, ``phase`` and ``predicted`` over all episodes,
    ``oracle_predicted`` and ``jsd_known`` over the test episodes)."""
    occupant, predicted, oracle = _test_outcomes(unit)
    declared_new = predicted == -1
    wrong_known = ~declared_new & (predicted != occupant)
    oracle_right = oracle == occupant
    accuracy = (predicted == occupant).mean(1)
    oracle_accuracy = oracle_right.mean(1)
    return {
        "accuracy": accuracy,
        "oracle_accuracy": oracle_accuracy,
        "declared_new": declared_new.mean(1),
        "wrong_known": wrong_known.mean(1),
        "wrong_known_count": wrong_known.sum(1),
        "oracle_right_on_wrong_known_count": (wrong_known & oracle_right).sum(1),
        "gap": oracle_accuracy - accuracy,
        "gap_if_new_were_right": oracle_accuracy - accuracy - declared_new.mean(1),
    }


def _listed(levels: Mapping[str, int]) -> str:
    return ", ".join(f"{k} → {count}" for k, count in levels.items())


def report_lines(name: str, unit: Mapping[str, np.ndarray], record: Mapping) -> list[str]:
    """The lines printed for one unit (``record``: its saved settings). Shares pooled over the
    seeds are their means (every seed has as many test episodes)."""
    errors = identification_errors(unit)
    pooled = {name: float(np.mean(values)) for name, values in errors.items()}
    wrong = int(errors["wrong_known_count"].sum())
    right = int(errors["oracle_right_on_wrong_known_count"].sum())
    n_seeds, n_test = np.asarray(unit["oracle_predicted"]).shape
    per_seed = " / ".join
    lines = [
        f"{name} (N = {len(record['occupant_letters'])}, {n_seeds} seeds, "
        f"{n_seeds * n_test} test episodes)",
        f"  accuracy {pooled['accuracy']:.3f}, oracle {pooled['oracle_accuracy']:.3f}, "
        f"gap {pooled['gap']:+.3f}",
        f"  declared new {pooled['declared_new']:.3f}; the gap were they identified right "
        f"{pooled['gap_if_new_were_right']:+.3f}",
        f"  wrongly identified, not declared new {pooled['wrong_known']:.3f}; the oracle gets "
        f"{right} of these {wrong} right",
        f"  per seed: gap {per_seed(f'{g:+.3f}' for g in errors['gap'])}; declared new "
        f"{per_seed(f'{d:.3f}' for d in errors['declared_new'])}",
    ]
    from experiments.settings import poshs_config_from_table

    poshs = poshs_config_from_table(record["poshs"])
    if poshs.readings == "grid" or poshs.filter.grid is not None:  # as PoshsConfig.for_home
        step = score_step(poshs.n_activities)
        scores = np.asarray(unit["jsd_known"])
        declared_new = _test_outcomes(unit)[1] == -1
        lines.append(
            f"  JSD scores in steps of {step:.4f} (a pair on another cell): "
            f"{_listed(score_levels(scores, step))}; "
            f"of those declared new: {_listed(score_levels(scores[declared_new], step))}"
        )
    return lines


def settled_cells(activity, temperature, humidity, valid) -> tuple[tuple, ...]:
    """Per activity (0, 1, 2) of one episode, the distinct (°C, %RH) of its valid steps."""
    from bayes_home.config import N_ACTIVITIES

    return tuple(
        tuple(
            sorted({(float(a), float(b)) for a, b in zip(temperature[m], humidity[m], strict=True)})
        )
        for m in ((activity == k) & valid for k in range(N_ACTIVITIES))
    )


def cells_text(cells: tuple[tuple, ...]) -> str:
    """``settled_cells`` as "°C/%RH" per activity, activities apart by " | " (— : none valid)."""
    return " | ".join(" + ".join(f"{a:g}/{b:g}" for a, b in k) or "—" for k in cells)


def th_before_shs(temperature_index, humidity_index, shs_action, occupant_action, grid):
    """The grid indices (S,) the SHS saw at each step of an episode, before its own move: where
    the occupant's press left the TH at the step before; at the first step, the logged TH with
    the SHS's own move reversed (incT ↔ decT, incH ↔ decH, as ``undoes_shs_action`` pairs
    them). ``grid``: the home's ``GridConfig``."""
    from bayes_home.home import SHS_NONE, move_th, pressed_button

    sizes = grid.n_temperatures, grid.n_humidities
    pressed = pressed_button(occupant_action[:-1])
    after_t, after_h = move_th(temperature_index[:-1], humidity_index[:-1], pressed, *sizes)
    first = int(shs_action[0])
    reverse = first if first == SHS_NONE else first ^ 1
    start_t, start_h = move_th(temperature_index[0], humidity_index[0], reverse, *sizes)
    return np.append(int(start_t), np.asarray(after_t)), np.append(
        int(start_h), np.asarray(after_h)
    )


def trace_lines(seed: int, log, pool, letters, grid, press_prior: float) -> list[str]:
    """What happened in seed ``seed``'s first test episode declared new (``log``: the protocol's
    EpisodeLog of that seed, ``pool`` its final PoolState, as NumPy; ``grid``: the home's
    ``GridConfig``)."""
    from bayes_home.config import N_ACTIVITIES
    from bayes_home.home import SHS_ACTIONS, SHS_NONE
    from bayes_home.shs import press_probabilities
    from models.grid import grid_index

    new = np.flatnonzero((log.phase == 1) & log.declared_new)
    if not len(new):
        return [f"seed {seed}: no test episode declared new"]
    e = new[0]
    occupant, clothing = int(log.occupant[e]), int(log.clothing[e])

    def cells(i):
        return settled_cells(log.activity[i], log.temperature[i], log.humidity[i], log.valid[i])

    training = np.flatnonzero(
        (log.phase == 0) & (log.occupant == occupant) & (log.clothing == clothing)
    )
    seen = [cells(i) for i in training]
    here = cells(e)
    habits = "; ".join(f"{cells_text(c)} ×{seen.count(c)}" for c in dict.fromkeys(seen))
    lines = [
        f"seed {seed}: test episode {e - np.sum(log.phase == 0)} (first of {len(new)} declared "
        f"new): occupant {letters[occupant]}, clothing level {clothing}, settles at "
        f"{cells_text(here)} (°C/%RH per activity)",
        f"  its {len(training)} training episodes in that outfit settle at {habits}",
    ]
    readings = grid.reading_grid()
    t_index = np.asarray(grid_index(log.temperature[e], readings, 0))
    h_index = np.asarray(grid_index(log.humidity[e], readings, 1))
    before_t, before_h = th_before_shs(
        t_index, h_index, log.shs_action[e], log.occupant_action[e], grid
    )
    active = pool.active.astype(float)
    for k in range(N_ACTIVITIES):
        if any(here[k] == cells_[k] for cells_ in seen):
            continue
        moves = []
        for s in np.flatnonzero((log.activity[e] == k) & (log.shs_action[e] != SHS_NONE)):
            belief = log.belief[e][s - 1] if s else active / active.sum()
            counts = pool.presses[:, k, before_t[s], before_h[s]]
            probability = np.asarray(press_probabilities(counts, press_prior))
            p = float(belief @ probability[:, log.shs_action[e][s]])
            moves.append(
                f"{SHS_ACTIONS[log.shs_action[e][s]]} at "
                f"{grid.temperatures[before_t[s]]:g} °C / {grid.humidities[before_h[s]]:g} %RH "
                f"(p {p:.4f}, belief at most {belief.max():.2f})"
            )
        lines.append(f"  activity {k} differs; the SHS's moves there: " + ", ".join(moves))
    return lines


class Rerun(NamedTuple):
    """A cell run again: its POSHS config, home, occupants' letters, seeds, and the protocol's
    result as NumPy (leading axis seed)."""

    poshs: Any
    home: Any
    letters: Sequence[str]
    seeds: Sequence[int]
    result: Any


def rerun_cell(name: str, n_seeds: int, occupant_folder: Path) -> Rerun:
    """Experiment A's cell ``name`` (a unit's file name, e.g. ``poshs_n4``) run again with the
    packaged config."""
    import jax

    from bayes_home.poshs import run_poshs
    from experiments.exp_a import load_exp_a_config
    from experiments.runner import first_occupants, run_shs_on_seeds, trained_occupants

    config = load_exp_a_config()
    cells = {cell.name: cell for cell in config.cells()}
    if name not in cells:
        raise ValueError(f"{name}: not a cell of the packaged Experiment A ({', '.join(cells)})")
    cell = cells[name]
    config = config.restrict([cell.n_occupants], seeds=n_seeds)
    band, letters = cell.variant.band, len(config.letters)
    occupants = [
        first_occupants(
            trained_occupants(config, band, seed, letters, occupant_folder), cell.n_occupants
        )
        for seed in config.seed_list
    ]
    poshs = cell.poshs_config(config).for_home(occupants[0].config.home)  # as run_poshs_cell
    result = run_shs_on_seeds(
        run_poshs, "poshs", config, poshs, config.train_episodes, config.test_episodes, occupants
    )
    home, letters = occupants[0].config.home, config.letters[: cell.n_occupants]
    return Rerun(poshs, home, letters, config.seed_list, jax.tree.map(np.asarray, result))


def read_unit_arrays(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    """(the ``FIELDS`` arrays, the settings record) of a saved POSHS unit; ValueError naming the
    file and what is wrong with it otherwise."""
    try:
        data = np.load(path, allow_pickle=False)
    except OSError as error:
        raise ValueError(f"{path}: cannot be read ({error.strerror or error})") from error
    except (ValueError, zipfile.BadZipFile) as error:  # numpy calls any non-archive "pickled"
        raise ValueError(f"{path}: not a unit file (an .npz archive)") from error
    with data:
        missing = [name for name in (*FIELDS, "record") if name not in data.files]
        if missing:
            raise ValueError(f"{path}: not a POSHS unit (it has no {', '.join(missing)})")
        return {name: data[name] for name in FIELDS}, json.loads(str(data["record"]))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python scripts/identification_errors.py",
        description=__doc__.split("\n\n")[0],
        epilog="A unit: OUT/exp_a/units/<variant>_n<N>.npz of bayes-home reproduce exp-a.",
    )
    parser.add_argument("units", type=Path, nargs="+", metavar="UNIT", help="saved unit files")
    parser.add_argument(
        "--trace", action="store_true",
        help="run each unit's cell again and trace each seed's first test episode declared new",
    )  # fmt: skip
    parser.add_argument(
        "--press-evidence", action="store_true",
        help="run each unit's cell again and print the log evidence of its final pools' press "
        f"counts under the press prior weights {', '.join(map(str, PRIOR_WEIGHTS))}",
    )  # fmt: skip
    parser.add_argument(
        "--occupants", type=Path, default=Path("runs/occupants"),
        help="with --trace or --press-evidence: the trained-occupants folder of the reproduce "
        "run (default runs/occupants)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    for path in args.units:
        try:
            unit, record = read_unit_arrays(path)
            for line in report_lines(path.stem, unit, record):
                print(line)
            if args.trace or args.press_evidence:
                rerun = rerun_as_saved(path.stem, unit, args.occupants)
            if args.trace:
                trace_unit(rerun)
            if args.press_evidence:
                for line in press_evidence_lines(rerun):
                    print("  " + line)
        except ValueError as error:
            print(f"error: {error}", file=sys.stderr)
            return 2
    return 0


def rerun_as_saved(name: str, unit: Mapping[str, np.ndarray], occupant_folder: Path) -> Rerun:
    """``rerun_cell`` on the unit's seeds; ValueError if the run does not identify as the saved
    unit did (other code, config or occupants)."""
    n_seeds = np.asarray(unit["phase"]).shape[0]
    rerun = rerun_cell(name, n_seeds, occupant_folder)
    if not np.array_equal(rerun.result.log.identified, unit["identified"]):
        raise ValueError(
            f"{name}: run again, the cell identifies otherwise than the saved unit (other code, "
            "config or occupants than made it)"
        )
    print("  run again: identifies as the saved unit")
    return rerun


def press_evidence_lines(rerun: Rerun, weights: Sequence[float] = PRIOR_WEIGHTS) -> list[str]:
    """Per seed of a cell run again: the log evidence (nats) of the final pool's press counts
    (its active entries) under each prior weight, as differences from the configured
    ``press_prior``'s, and the weight they favour."""
    from bayes_home.shs import press_log_evidence

    prior, pool = rerun.poshs.press_prior, rerun.result.state
    lines = [
        f"press counts' log evidence (nats) against press_prior {prior:g}, "
        f"weights {' / '.join(f'{w:g}' for w in weights)}:"
    ]
    for index, seed in enumerate(rerun.seeds):
        counts = np.asarray(pool.presses[index])[np.asarray(pool.active[index])]
        evidence = np.array([float(press_log_evidence(counts, w)) for w in weights])
        own = float(press_log_evidence(counts, prior))
        lines.append(
            f"  seed {seed}: {' / '.join(f'{e - own:+.1f}' for e in evidence)}; most probable "
            f"{weights[int(np.argmax(evidence))]:g}"
        )
    return lines


def trace_unit(rerun: Rerun) -> None:
    """Print ``trace_lines`` of every seed of a cell run again (``rerun_as_saved``)."""
    import jax

    poshs, home, letters, seeds, result = rerun
    for index, seed in enumerate(seeds):
        log, pool = jax.tree.map(lambda a, i=index: a[i], (result.log, result.state))
        for line in trace_lines(seed, log, pool, letters, home.grid, poshs.press_prior):
            print("  " + line)


if __name__ == "__main__":
    sys.exit(main())
