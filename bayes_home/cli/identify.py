"""``bayes-home identify`` (who was home in each logged episode) and ``bayes-home fit-pool``."""

import argparse
import json
import math
import sys

import numpy as np

from bayes_home.cli.readings import add_readings_argument, describe_readings, readings_grid
from bayes_home.steplog import read_step_log, step_log_to_episodes
from inference import (
    BAYES_THRESHOLD,
    LIKELIHOODS,
    NOVELTY_RULES,
    TAU_TWO_OCCUPANTS,
    EpisodeIdentification,
    Pool,
    fit_pool,
    identify_episodes,
    load_pool,
    save_pool,
)
from inference.files import check_output_file
from models import REPRESENTATIONS

__all__ = ["add_parser", "run_fit_pool", "run_identify"]

_POOL_HELP = """\
The pool file is the JSON list of known occupants and their Gaussian temperature/humidity
preferences, one entry per activity (three for the 12d representation, one for 4d):

  {"occupants": [{"name": "a",
                  "temperature": {"mean": [26.0, 24.0, 22.0], "std": [0.7, 0.7, 0.7]},
                  "humidity": {"mean": [50.0, 50.0, 50.0], "std": [1.2, 1.2, 1.2]}}]}

Temperatures in degC, humidities in %RH; lists of exactly 1 (4d) or 3 (12d) values, means
within -50..70 degC / 0..100 %RH, every std > 0 and at most the width of that range (120 degC,
100 %RH). 'bayes-home fit-pool' writes one from a labelled log.
The log is a step-log CSV ('bayes-home simulate' writes one); only the columns episode,
activity, temperature and humidity are needed, 'valid' is honoured when present and rows with
a missing temperature or humidity are skipped."""

_IDENTIFY_EPILOG = f"""{_POOL_HELP}

Examples:
  bayes-home identify --pool pool.json log.csv
  bayes-home identify --pool pool.json log.csv --rule jsd --tau 0.13 --json
  bayes-home identify --pool pool.json log.csv --likelihood conjugate --threshold 0.9
  bayes-home identify --pool pool.json log.csv --readings auto

Readings: continuous by default (Gaussian densities with the sd floor, 0.5 degC and 1 %RH).
--readings auto or grid gives readings on a grid (a log of 'bayes-home simulate': the home's
1 degC and 5 %RH steps, from the log's run record LOG.run.json, or a grid its values show) the
probability of their grid cell and no floor, as the POSHS's filter; the JSD rule then compares
preferences on that grid. With a pool from fit-pool (one Gaussian per occupant and activity,
over all outfits) the grid makes more known episodes look new: an occupant keeps one grid point
within an episode, tighter than the pool's spread over days. A line before the table says which
likelihood was used.

With --json the output is exactly
  {{"episodes": [{{"episode": 0, "belief": {{"a": 0.99, "b": 0.01}}, "identified": "a",
                 "new_occupant": false, "score": 0.02}}]}}
A belief or score that is not a finite number is written null (JSON has no Infinity or NaN).
Notes on the log (readings outside the range the comfort model is meant for: 10..30 degC,
30..70 %RH) go to stderr; readings outside -50..70 degC or 0..100 %RH are refused."""

_FIT_POOL_EPILOG = f"""{_POOL_HELP}

fit-pool needs the 'occupant' column: every valid observation of an occupant's episodes is
pooled per activity (sample mean, population sd raised to a floor).

Example:
  bayes-home fit-pool log.csv -o pool.json --representation 12d"""


def _json_number(value) -> float | None:
    """A finite float, or None (JSON null) for inf and NaN, which JSON cannot hold."""
    value = float(value)
    return value if math.isfinite(value) else None


def _identification_document(pool: Pool, episode_ids, result: EpisodeIdentification) -> dict:
    """The ``--json`` document."""
    return {
        "episodes": [
            {
                "episode": int(episode),
                "belief": {
                    name: _json_number(p)
                    for name, p in zip(pool.names, result.belief[i], strict=True)
                },
                "identified": pool.names[result.identified[i]],
                "new_occupant": bool(result.new_occupant[i]),
                "score": _json_number(result.score[i]),
            }
            for i, episode in enumerate(episode_ids)
        ]
    }


def _print_table(pool: Pool, episode_ids, labels, result: EpisodeIdentification, rule: str):
    """Human-readable table, one line per episode, then the accuracy when labels are known."""
    name_width = max(len(name) for name in pool.names)
    belief_width = max(name_width, 6)
    label_width = max(len(label) for label in (labels or ("logged",)) + ("logged",))
    header = ["episode"]
    if labels is not None:
        header.append(f"{'logged':>{label_width}}")
    header += [f"{'P(' + name + ')':>{belief_width + 3}}" for name in pool.names]
    header += [f"{'identified':>{max(name_width, 10)}}", "new", f"{rule + ' score':>10}"]
    print("  ".join(header))
    for i, episode in enumerate(episode_ids):
        row = [f"{int(episode):>7}"]
        if labels is not None:
            row.append(f"{labels[i]:>{label_width}}")
        row += [f"{p:>{belief_width + 3}.4f}" for p in result.belief[i]]
        row += [
            f"{pool.names[result.identified[i]]:>{max(name_width, 10)}}",
            "yes" if result.new_occupant[i] else " no",
            f"{result.score[i]:>10.4g}",
        ]
        print("  ".join(row))
    summary = f"{len(episode_ids)} episodes, {int(result.new_occupant.sum())} declared new"
    if labels is not None:
        identified = [pool.names[i] for i in result.identified]
        known = [label in pool.names for label in labels]
        if any(known):
            correct = sum(
                guess == label
                for guess, label, ok in zip(identified, labels, known, strict=True)
                if ok
            )
            summary += f"; identified correctly {correct}/{sum(known)} of the pool's occupants"
    print(summary)


def _print_notes(log, command: str) -> None:
    """The log's notes (readings outside the model's range) on stderr, once the command has
    succeeded (a failing command prints its error line alone)."""
    for note in log.notes:
        print(f"bayes-home {command}: note: {note}", file=sys.stderr)


def run_identify(args: argparse.Namespace) -> int:
    """``identify``: print each episode's final belief, identity and new-occupant decision."""
    pool = load_pool(args.pool)
    log = read_step_log(args.log)
    episodes, episode_ids, labels = step_log_to_episodes(log)
    grid, source = readings_grid(args.readings, episodes, args.log)
    result = identify_episodes(
        pool,
        episodes,
        rule=args.rule,
        likelihood=args.likelihood,
        tau=args.tau,
        threshold=args.threshold,
        grid=grid,
    )
    _print_notes(log, "identify")
    if args.json:
        print(json.dumps(_identification_document(pool, episode_ids, result), allow_nan=False))
        return 0
    if log.skipped_rows:
        print(f"skipped {log.skipped_rows} row(s) with a missing temperature or humidity")
    print(describe_readings(grid, source))
    _print_table(pool, episode_ids, labels, result, args.rule)
    return 0


def run_fit_pool(args: argparse.Namespace) -> int:
    """``fit-pool``: estimate the pool from a log labelled by occupant and write it."""
    check_output_file(args.output, "-o/--output")
    log = read_step_log(args.log)
    if log.occupant is None:
        raise ValueError(
            f"{args.log}: no 'occupant' column; fit-pool needs logs labelled by occupant "
            f"(columns found: {', '.join(log.columns)})"
        )
    episodes, _, labels = step_log_to_episodes(log)
    pool = fit_pool(episodes, labels, args.representation)
    save_pool(pool, args.output)
    _print_notes(log, "fit-pool")
    mean = np.asarray(pool.preferences.mean)
    std = np.asarray(pool.preferences.std)
    print(f"wrote {args.output}: {len(pool.names)} occupants, {args.representation}")
    for i, name in enumerate(pool.names):
        cells = ", ".join(
            f"T {mean[i, k, 0]:.2f}±{std[i, k, 0]:.2f} H {mean[i, k, 1]:.1f}±{std[i, k, 1]:.1f}"
            for k in range(mean.shape[1])
        )
        print(f"  {name}: {cells}")
    return 0


def add_parser(subparsers) -> None:
    """Register the ``identify`` and ``fit-pool`` subcommands."""
    formatter = argparse.RawDescriptionHelpFormatter
    identify = subparsers.add_parser(
        "identify",
        help="who was home in each episode of a step log, given a pool of known occupants",
        description=(
            "For every episode of the log: the final belief over the pool's occupants (the "
            "online Bayesian filter), the identified occupant (highest final belief) and whether "
            "the episode looks like a new occupant, with the rule's score."
        ),
        epilog=_IDENTIFY_EPILOG,
        formatter_class=formatter,
    )
    identify.add_argument("log", metavar="LOG.csv", help="step log to identify")
    identify.add_argument(
        "--pool", required=True, metavar="POOL.json", help="known occupants (see below)"
    )
    identify.add_argument(
        "--rule",
        choices=NOVELTY_RULES,
        default="bayes",
        help="new-occupant rule: Bayesian model comparison (bayes, default) or the paper's "
        "Jensen-Shannon threshold (jsd)",
    )
    identify.add_argument(
        "--likelihood",
        choices=LIKELIHOODS,
        default="plugin",
        help="filter likelihood: pool entries as true Gaussians (plugin, the paper's, default) "
        "or integrated out with a Normal-Inverse-Gamma posterior (conjugate)",
    )
    identify.add_argument(
        "--tau",
        type=float,
        default=TAU_TWO_OCCUPANTS,
        help=f"jsd rule: new if the smallest divergence exceeds tau (default {TAU_TWO_OCCUPANTS},"
        " the paper's for 2 occupants; 0.20 for more)",
    )
    identify.add_argument(
        "--threshold",
        type=float,
        default=BAYES_THRESHOLD,
        help=f"bayes rule: new if P(new | episode) exceeds this (default {BAYES_THRESHOLD})",
    )
    add_readings_argument(identify, default="continuous")
    identify.add_argument("--json", action="store_true", help="print JSON instead of a table")
    identify.set_defaults(run=run_identify)

    fit = subparsers.add_parser(
        "fit-pool",
        help="estimate a pool of occupants' preferences from a step log labelled by occupant",
        description="Estimate each logged occupant's temperature/humidity preferences and "
        "write them as a pool file for 'bayes-home identify'.",
        epilog=_FIT_POOL_EPILOG,
        formatter_class=formatter,
    )
    fit.add_argument("log", metavar="LOG.csv", help="step log with an 'occupant' column")
    fit.add_argument(
        "-o", "--output", required=True, metavar="POOL.json", help="pool file to write"
    )
    fit.add_argument(
        "--representation",
        choices=tuple(REPRESENTATIONS),
        default="12d",
        help="12d: one preference per activity (default); 4d: one for the whole episode",
    )
    fit.set_defaults(run=run_fit_pool)
