"""``bayes-home simulate``: train (or load) occupants and run them alone in the home."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
from pathlib import Path

from bayes_home.config import (
    PAPER_OCCUPANT_MET,
    OccupantSpec,
    SimulationConfig,
    TrainingConfig,
    load_config,
    paper_occupant_model,
)

DESCRIPTION = """\
Train hierarchical-RL occupants alone in the home (or load them), then run each for a number of
episodes without a smart home system, and report per occupant the mean ± sd episode reward
(maximum 294), the TH-setting steps per episode, the episode length, and per activity the mean
and sd of the temperature and humidity it settles on (its valid steps: continue or leave).

The paper's occupants are a … e (met per activity: a 1.00/1.20/1.40, b 1.15/1.25/1.45,
c 1.15/1.22/1.35, d 1.15/1.25/1.40, e 1.05/1.30/1.45). Define your own in a TOML file:

    [[occupants]]
    name = "guest"
    met = [1.1, 1.3, 1.5]
    clothing = 0.7
    clothing_spread = 0.1   # clo drawn per episode from 0.6, 0.7, 0.8 (0: the same every day)
    band = 0.5

    [training]
    episodes = 350
"""

EPILOG = """\
examples:
  bayes-home simulate --occupants a b --episodes 50
  bayes-home simulate --occupants a b c d e --episodes 200 --json > summary.json
  bayes-home simulate --occupants a --log steps.csv --occupants-file trained.npz
  bayes-home simulate --config my_home.toml --band 0.5

Episodes run in chunks of a few thousand homes: memory stays bounded however many are asked
for, and Ctrl-C stops the run within a chunk. The step log and its run record FILE.run.json are
replaced together or not at all; the record holds the log's SHA-256. An --occupants-file made
with other settings is refused, never overwritten.
"""
# JAX seeds are 32-bit (larger ones are cut to their low bits); simulation uses seed + 1.
SEED_MAX = 2**32 - 2


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "simulate",
        help="train occupants and simulate them without an SHS",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_occupant_arguments(parser, "simulate")
    parser.add_argument(
        "--episodes", type=int, default=50, help="simulated episodes per occupant (default 50)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of training and simulation")
    parser.add_argument(
        "--occupants-file",
        type=Path,
        metavar="FILE.npz",
        help="load trained occupants from FILE if it holds this configuration; "
        "otherwise train them and save them there",
    )
    parser.add_argument("--log", type=Path, metavar="FILE.csv", help="write the step log as CSV")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON only")
    parser.add_argument(
        "--no-progress", action="store_true", help="hide the training and simulation progress bars"
    )
    parser.set_defaults(run=run)


def add_occupant_arguments(parser: argparse.ArgumentParser, verb: str) -> None:
    """The options ``resolve_config`` reads: --occupants, --config, --band, --training-episodes
    and --paper-occupants (``verb``: what the command does with the occupants)."""
    parser.add_argument(
        "--occupants",
        nargs="+",
        metavar="NAME",
        help=f"occupants to {verb}: the paper's letters a … e, or names from --config "
        "(default: a b, or every occupant of --config)",
    )
    parser.add_argument(
        "--config", type=Path, help="TOML file with [home], [training], [[occupants]]"
    )
    parser.add_argument(
        "--band",
        type=float,
        help="comfort band d, |PMV| ≤ d, for every occupant (paper: 0.25, 0.5)",
    )
    parser.add_argument(
        "--training-episodes",
        type=int,
        help=f"training episodes per occupant (default {TrainingConfig().episodes})",
    )
    parser.add_argument(
        "--paper-occupants",
        action="store_true",
        help="the paper's occupant model: the same clothing every day, trained from the reset "
        "point only (a frozen occupant then repeats one path and is lost off it)",
    )


def resolve_config(args: argparse.Namespace) -> SimulationConfig:
    """The simulation config from --config, --occupants, --band, --training-episodes and
    --paper-occupants."""
    config = load_config(args.config) if args.config else SimulationConfig()
    defined = {spec.name: spec for spec in config.occupants} if args.config else {}
    names = args.occupants or (list(defined) if defined else ["a", "b"])
    occupants = []
    for name in names:
        if name in defined:
            occupants.append(defined[name])
        elif name in PAPER_OCCUPANT_MET:
            occupants.append(OccupantSpec.paper(name))
        else:
            known = sorted(set(defined) | set(PAPER_OCCUPANT_MET))
            raise ValueError(f"unknown occupant {name!r}: choose from {', '.join(known)}")
    if args.band is not None:
        occupants = [dataclasses.replace(spec, band=args.band) for spec in occupants]
    training = config.training
    if args.training_episodes is not None:
        training = dataclasses.replace(training, episodes=args.training_episodes)
    config = dataclasses.replace(config, occupants=tuple(occupants), training=training)
    return paper_occupant_model(config) if args.paper_occupants else config


def _check_arguments(args: argparse.Namespace) -> None:
    """Refuse bad numbers and unwritable outputs before any work (ValueError naming them)."""
    from inference.files import check_output_file

    if args.episodes < 1:
        raise ValueError(f"--episodes = {args.episodes} is not allowed: a whole number ≥ 1")
    if not 0 <= args.seed <= SEED_MAX:
        raise ValueError(
            f"--seed = {args.seed} is not allowed: a whole number 0 … {SEED_MAX} "
            "(JAX seeds are 32-bit; the simulation uses seed + 1)"
        )
    if args.log is not None:
        check_output_file(args.log, "--log")
        check_output_file(args.log.with_suffix(".run.json"), "--log's run record")
    if args.occupants_file is not None and not args.occupants_file.is_file():
        check_output_file(args.occupants_file, "--occupants-file")  # to be written after training


def _trained(config: SimulationConfig, seed: int, path: Path | None, quiet: bool):
    """Occupants from ``path`` when it holds this config and seed; trained (and saved to a
    ``path`` that does not exist yet) otherwise. A file made with other settings is refused,
    never overwritten."""
    from tqdm import tqdm

    from bayes_home.occupants import (
        config_differences,
        load_occupants,
        save_occupants,
        train_occupants,
    )

    if path is not None and path.exists():
        trained = load_occupants(path)
        if trained.config == config and trained.seed == seed:
            return trained
        differences = (
            [] if trained.config == config else [config_differences(trained.config, config)]
        )
        if trained.seed != seed:
            differences.append(f"seed {trained.seed} → {seed}")
        raise ValueError(
            f"--occupants-file {path}: holds occupants trained with other settings "
            f"({', '.join(differences)}); it is not overwritten: give another file to train "
            "and save these, or delete it"
        )
    names = " ".join(spec.name for spec in config.occupants)
    with tqdm(
        total=config.training.episodes,
        desc=f"training {names}",
        unit="episode",
        disable=quiet,
        file=sys.stderr,
    ) as bar:
        trained = train_occupants(seed, config, progress=lambda done: bar.update(done - bar.n))
    if path is not None:
        save_occupants(path, trained)
    return trained


def _format_table(summary: dict) -> str:
    def pair(mean, std):
        return "–" if mean is None else f"{mean:5.1f}±{std:3.1f}"

    lines = [
        f"{'occupant':>8}  {'reward':>11}  {'TH steps':>8}  {'length':>6}  "
        f"{'T act0 °C':>10} {'T act1':>10} {'T act2':>10}  {'H act0 %':>10} {'H act1':>10} "
        f"{'H act2':>10}"
    ]
    for name, row in summary["occupants"].items():
        t, h = row["preferred_temperature"], row["preferred_humidity"]
        lines.append(
            f"{name:>8}  {row['mean_reward']:6.1f}±{row['std_reward']:4.1f}  "
            f"{row['mean_th_steps']:8.1f}  {row['mean_length']:6.1f}  "
            + " ".join(f"{pair(m, s):>10}" for m, s in zip(t["mean"], t["std"], strict=True))
            + "  "
            + " ".join(f"{pair(m, s):>10}" for m, s in zip(h["mean"], h["std"], strict=True))
        )
    return "\n".join(lines)


def _log_chunk(unit, first: int, records, names: tuple[str, ...]) -> None:
    """Append one chunk's rows to the log being written (the CSV header with the first)."""
    from bayes_home.simulation import chunk_log_columns
    from bayes_home.steplog import write_step_log
    from inference.files import create_temporary

    part = create_temporary(unit.log_path)
    try:
        write_step_log(part, chunk_log_columns(first, records, names))
        data = part.read_bytes()
    finally:
        part.unlink(missing_ok=True)
    unit.write(data if first == 0 else data[data.index(b"\n") + 1 :])


def _simulate(trained, args: argparse.Namespace, unit) -> dict:
    """Run the episodes chunk by chunk (progress bar, log rows streamed); return the summary."""
    from tqdm import tqdm

    from bayes_home.simulation import SummaryAccumulator, simulate_chunks

    summary = SummaryAccumulator(trained.names, args.episodes)
    total = len(trained.names) * args.episodes
    with tqdm(
        total=total, desc="simulating", unit="episode", disable=args.no_progress, file=sys.stderr
    ) as bar:
        for first, records in simulate_chunks(trained, args.episodes, args.seed + 1):
            summary.add(first, records)
            if unit is not None:
                _log_chunk(unit, first, records, trained.names)
            bar.update(len(records.active))
    return summary.summary()


def run(args: argparse.Namespace) -> int:
    _check_arguments(args)
    config = resolve_config(args)

    from bayes_home.provenance import LogWithRecord, run_metadata

    trained = _trained(config, args.seed, args.occupants_file, quiet=args.no_progress)
    record_path = None if args.log is None else args.log.with_suffix(".run.json")
    with contextlib.ExitStack() as stack:
        unit = (
            None if args.log is None else stack.enter_context(LogWithRecord(args.log, record_path))
        )
        summary = _simulate(trained, args, unit)
        if unit is not None:
            metadata = run_metadata(config.to_dict(), [args.seed], ["bayes-home", *sys.argv[1:]])
            unit.commit(metadata | {"summary": summary})
    if args.json:
        print(json.dumps(summary))
    else:
        print(_format_table(summary))
        if args.log is not None:
            print(f"step log: {args.log} (run record: {record_path})")
    return 0
