"""What a neural SHS's calibration learnt: per seed, its moves per episode and, per margin bin,
the (decayed) training proposals, those the occupant's press matched and the calibrated press
probability its acting rule reads (README, "Smart homes that act": the Transformer's idle seeds).

    python scripts/neural_calibration.py --network transformer --occupant-counts 2 \\
        --occupants runs/occupants

Runs the network cell of Experiment B (``lstm``) or C (``transformer``) with the packaged config
on its seeds, the occupants read from (or trained into) the ``--occupants`` folder that
``bayes-home reproduce`` keeps (``OUT/occupants/``): the same cell, so the same numbers.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

MIN_PROPOSALS = 0.05  # bins with fewer (decayed) proposals are left out of the listing


def calibration_rows(
    calibration: np.ndarray, probability: np.ndarray, bin_starts: np.ndarray
) -> list[tuple[float, ...]]:
    """(margin from, matched, proposed, calibrated probability) of each bin of ``calibration``
    (bins, 2: matched, proposed) that holds proposals; ``probability`` and ``bin_starts``
    (bins,) are the controller's for each bin."""
    matched, proposed = calibration[:, 0], calibration[:, 1]
    return [
        (float(bin_starts[i]), float(matched[i]), float(proposed[i]), float(probability[i]))
        for i in range(len(calibration))
        if proposed[i] > MIN_PROPOSALS
    ]


def seed_lines(seed: int, moves: np.ndarray, phase: np.ndarray, rows) -> list[str]:
    """Two lines of one seed: moves per training and test episode, then the bins."""
    training = phase == 0
    bins = " ".join(
        f"[{start:+.1f}: {matched:.1f}/{proposed:.1f} = {p:.2f}]"
        for start, matched, proposed, p in rows
    )
    return [
        f"seed {seed}: moves per episode, training {moves[training].mean():.2f} "
        f"(last 25: {moves[training][-25:].mean():.2f}), test {moves[~training].mean():.2f}",
        f"  margin bins [from: matched/proposed = p]: {bins}",
    ]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python scripts/neural_calibration.py", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--network", choices=("lstm", "transformer"), default="transformer")
    parser.add_argument("--occupant-counts", type=int, nargs="+", default=[2], metavar="N")
    parser.add_argument("--seeds", type=int, default=5, help="number of seeds (default 5)")
    parser.add_argument(
        "--occupants", type=Path, default=Path("runs/occupants"),
        help="the trained-occupants folder of a reproduce run (default runs/occupants)",
    )  # fmt: skip
    args = parser.parse_args(argv)

    import jax

    from bayes_home.baselines.controller import (
        MARGIN_BIN,
        MARGIN_BINS,
        MARGIN_LOW,
        calibrated_press_probability,
        margin_bin,
        run_neural_shs,
    )
    from experiments.exp_bc import default_config
    from experiments.runner import first_occupants, run_shs_on_seeds, trained_occupants

    letters = len(default_config(args.network).letters)
    # each bin's start, and a margin inside it at which the acting rule reads its probability
    bin_starts = MARGIN_LOW + np.arange(MARGIN_BINS) * MARGIN_BIN
    middles = bin_starts + MARGIN_BIN / 2
    assert np.array_equal(np.asarray(margin_bin(middles)), np.arange(MARGIN_BINS))
    for n in args.occupant_counts:
        config = default_config(args.network).restrict([n], seeds=args.seeds)
        trained = (
            trained_occupants(config, config.band, seed, letters, args.occupants)
            for seed in config.seed_list
        )
        occupants = [first_occupants(every, n) for every in trained]
        result = run_shs_on_seeds(
            run_neural_shs, "network", config, config.neural,
            config.train_episodes, config.test_episodes, occupants,
        )  # fmt: skip
        log = jax.tree.map(np.asarray, result.log)
        calibration = np.asarray(result.state.calibration)
        print(f"{args.network}, N = {n}")
        for index, seed in enumerate(config.seed_list):
            probability = np.asarray(calibrated_press_probability(calibration[index], middles))
            rows = calibration_rows(calibration[index], probability, bin_starts)
            for line in seed_lines(seed, log.shs_moves[index], log.phase[index], rows):
                print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
