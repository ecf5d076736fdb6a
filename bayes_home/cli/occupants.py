"""``bayes-home occupants check``: are the trained occupants like people, seed after seed?"""

from __future__ import annotations

import argparse
import collections
import json
import math
import sys
from pathlib import Path

from bayes_home.cli.simulate import SEED_MAX, add_occupant_arguments, resolve_config

DESCRIPTION = """\
Train the occupants once per seed and measure each one alone in the home (no SHS), frozen:

  reward        mean and minimum episode reward over --episodes episodes from the reset point
                (maximum 294; an occupant-seed is reliable at a mean of {target:g} or more)
  TH steps      TH-setting presses per episode (incT, decT, incH, decH)
  recovery      the share of start states from which the occupant finds comfort again. A start
                state is (clothing level, activity k, T, H) over the whole grid: the occupant is
                put into k at progress 0 at that TH. It recovers when its first continue/leave
                of k is inside its comfort target after at most (grid distance to the target +
                {slack}) presses, and it then completes k within the episode. The comfort target
                is the band |PMV| <= d, or where no grid point is inside it, the grid points of
                the least comfort penalty.
  T act k       the preferred temperature of activity k: the mean over episodes of each
                episode's mean T at its valid steps (continue or leave)
  spread        per activity, the sd across episodes of those episode means: the day-to-day
                variability (clothing drawn per episode); 0 for an occupant that is the same
                every day (--paper-occupants)
  in target     per activity, the share of valid steps whose (clothing, activity, T, H) is in
                the comfort target
  ordered       ordered by metabolic rate where the comfort band allows it: for every pair of
                activities with met_j < met_k, T_j >= T_k, or both are in target at >= {share:.0%}
                of their valid steps (the band then holds both wherever they settle)

The summary line counts the reliable occupant-seeds, the recovery rate over all occupant-seeds
(mean and minimum) and the share ordered. --figure draws the first seed's policy: what each
occupant presses on entering each activity at each T, H (middle clothing level); its run record
FILE.run.json (config, seeds, package versions, git revision, the measures) goes beside it.
"""

EPILOG = """\
examples:
  bayes-home occupants check --occupants a b c d e --seeds 0-9
  bayes-home occupants check --seeds 0,3,5 --episodes 100 --json > check.json
  bayes-home occupants check --occupants a b --paper-occupants --figure policy.png

Training for the seeds runs one after another; a progress bar over the seeds shows on stderr.
"""
MAX_SEEDS = 1000  # [choice] a run trains once per seed: more than this is a typing slip


def add_parser(subparsers) -> None:
    from bayes_home.occupant_check import COMFORTABLE_SHARE, REWARD_TARGET, SLACK_PRESSES

    parser = subparsers.add_parser(
        "occupants",
        help="check that trained occupants behave like people",
        description="Measure trained occupants without an SHS ('check').",
    )
    actions = parser.add_subparsers(dest="occupants_command", metavar="ACTION", required=True)
    check = actions.add_parser(
        "check",
        help="train per seed and measure reward, recovery, spread and met order",
        description=DESCRIPTION.format(
            target=REWARD_TARGET, slack=SLACK_PRESSES, share=COMFORTABLE_SHARE
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_occupant_arguments(check, "check")
    check.add_argument(
        "--seeds",
        default="0",
        metavar="SPEC",
        help="training seeds: a range 0-9, a list 0,3,5, a single 4, or a mix 0-2,7 (default 0); "
        "seed s trains with s and measures with s + 1",
    )
    check.add_argument(
        "--episodes",
        type=int,
        default=50,
        help="frozen episodes per occupant and seed (default 50)",
    )
    check.add_argument("--json", action="store_true", help="print everything as JSON only")
    check.add_argument(
        "--figure",
        type=Path,
        metavar="FILE.png",
        help="draw the first seed's policy map as PNG (and its run record FILE.run.json)",
    )
    check.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    check.set_defaults(run=run)


def parse_seeds(spec: str) -> list[int]:
    """The seeds of ``--seeds``: comma-separated whole numbers and ranges ``a-b`` (a ≤ b, both
    included), each 0 … SEED_MAX, none twice. ValueError naming the text otherwise."""
    allowed = (
        f"seeds like 0-9, 0,3,5 or 4 (whole numbers 0 … {SEED_MAX}, each once, at most {MAX_SEEDS})"
    )

    def refuse(reason: str):
        return ValueError(f"--seeds = {spec!r} is not allowed: {reason}; give {allowed}")

    seeds: list[int] = []
    for part in spec.split(","):
        bounds = [text.strip() for text in part.split("-")]
        if len(bounds) > 2 or not all(text.isascii() and text.isdigit() for text in bounds):
            raise refuse(f"{part.strip()!r} is not a seed or a range a-b")
        if max(len(text) for text in bounds) > len(str(SEED_MAX)):  # int() of any length
            raise refuse(f"{part.strip()} is larger than {SEED_MAX}")
        first, last = int(bounds[0]), int(bounds[-1])
        if last > SEED_MAX:
            raise refuse(f"{last} is larger than {SEED_MAX} (JAX seeds are 32-bit; s + 1 is used)")
        if first > last:
            raise refuse(f"the range {part.strip()} runs backwards")
        if len(seeds) + last - first + 1 > MAX_SEEDS:
            raise refuse(f"more than {MAX_SEEDS} seeds")
        seeds.extend(range(first, last + 1))
    repeated = [seed for seed, count in collections.Counter(seeds).items() if count > 1]
    if repeated:
        raise refuse(f"seed {repeated[0]} is given more than once")
    return seeds


def _check_arguments(args: argparse.Namespace) -> list[int]:
    """Refuse bad numbers and an unwritable figure before any work; return the seeds."""
    from inference.files import check_output_file

    seeds = parse_seeds(args.seeds)
    if args.episodes < 1:
        raise ValueError(f"--episodes = {args.episodes} is not allowed: a whole number ≥ 1")
    if args.figure is not None:
        check_output_file(args.figure, "--figure")
        check_output_file(_record_path(args.figure), "--figure's run record")
    return seeds


def _record_path(figure: Path) -> Path:
    """The run record written beside the figure: FILE.run.json."""
    return figure.with_suffix(".run.json")


def _finite_or_none(value):
    """JSON has no NaN: an activity never settled is ``null``."""
    if isinstance(value, tuple | list):
        return [_finite_or_none(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def summarise(rows: list[dict]) -> dict:
    """The summary of all occupant-seeds: reliable count, recovery mean and min, share ordered."""
    from bayes_home.occupant_check import REWARD_TARGET

    recovery = [row["recovery_rate"] for row in rows]
    return {
        "reward_target": REWARD_TARGET,
        "occupant_seeds": len(rows),
        "reliable": sum(row["mean_reward"] >= REWARD_TARGET for row in rows),
        "recovery_mean": sum(recovery) / len(rows),
        "recovery_min": min(recovery),
        "ordered_share": sum(row["ordered_by_met"] for row in rows) / len(rows),
    }


def summary_line(summary: dict) -> str:
    return (
        f"reward ≥ {summary['reward_target']:g}: {summary['reliable']}/{summary['occupant_seeds']} "
        f"occupant-seeds; recovery {100 * summary['recovery_mean']:.1f} % mean, "
        f"{100 * summary['recovery_min']:.1f} % min; ordered by met "
        f"{100 * summary['ordered_share']:.0f} %"
    )


def format_table(rows: list[dict]) -> str:
    def values(numbers, width: int, scale: float = 1.0, digits: int = 1) -> str:
        return " ".join(
            f"{'–':>{width}}" if n is None else f"{scale * n:{width}.{digits}f}" for n in numbers
        )

    lines = [
        f"{'occupant':>8} {'seed':>4}  {'reward mean/min':>15}  {'TH steps':>8}  "
        f"{'recovery %':>10}  {'T act0/1/2 °C':>14}  {'spread °C':>14}  {'in target %':>11}  "
        "ordered"
    ]
    for row in rows:
        lines.append(
            f"{row['occupant']:>8} {row['seed']:>4}  "
            f"{row['mean_reward']:7.1f}/{row['min_reward']:7.1f}  {row['mean_th_steps']:8.1f}  "
            f"{100 * row['recovery_rate']:10.1f}  {values(row['preferred_temperature'], 4)}  "
            f"{values(row['temperature_spread'], 4)}  "
            f"{values(row['settled_comfortable'], 3, 100, 0)}  "
            f"{'yes' if row['ordered_by_met'] else 'no':>7}"
        )
    return "\n".join(lines)


def _policy_figure(trained):
    """The figure of the policy map of ``trained`` (middle clothing level)."""
    import numpy as np

    from bayes_home.occupant_check import comfort_targets, policy_map
    from bayes_home.occupant_plots import policy_figure

    targets = np.asarray(comfort_targets(trained.params()))
    level = targets.shape[1] // 2  # policy_map's default level
    grid = trained.config.home.grid
    specs = trained.config.occupants
    return policy_figure(
        policy_map(trained, level),
        targets[:, level],
        grid.temperatures,
        grid.humidities,
        trained.names,
        [spec.met for spec in specs],
        [np.resize(spec.clothing_levels, targets.shape[1])[level] for spec in specs],
    )


def run(args: argparse.Namespace) -> int:
    seeds = _check_arguments(args)
    config = resolve_config(args)

    from tqdm import tqdm

    from bayes_home.occupant_check import check_occupants
    from bayes_home.occupant_plots import save_figure
    from bayes_home.occupants import train_occupants
    from bayes_home.provenance import run_metadata, write_run_metadata

    rows, figure = [], None
    with tqdm(seeds, desc="seeds", unit="seed", disable=args.no_progress, file=sys.stderr) as bar:
        for seed in bar:
            bar.set_postfix_str(f"seed {seed}: training")
            trained = train_occupants(seed, config)
            bar.set_postfix_str(f"seed {seed}: checking")
            checks = check_occupants(trained, args.episodes, seed + 1)
            if args.figure is not None and figure is None:
                figure = _policy_figure(trained)
            rows.extend(
                {"occupant": name, "seed": seed}
                | {field: _finite_or_none(value) for field, value in check._asdict().items()}
                for name, check in zip(trained.names, checks, strict=True)
            )
    result = run_metadata(config.to_dict(), seeds, ["bayes-home", *sys.argv[1:]]) | {
        "episodes": args.episodes,
        "paper_occupants": args.paper_occupants,
        "occupants": rows,
        "summary": summarise(rows),
    }
    if figure is not None:
        save_figure(figure, args.figure)
        write_run_metadata(_record_path(args.figure), result | {"figure_seed": seeds[0]})
    if args.json:
        print(json.dumps(result))
    else:
        print(format_table(rows))
        print(summary_line(result["summary"]))
        if args.figure is not None:
            record = _record_path(args.figure)
            print(f"policy map of seed {seeds[0]}: {args.figure} (run record: {record})")
    return 0
