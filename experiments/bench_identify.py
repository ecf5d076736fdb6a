"""Rows per second of ``bayes-home identify`` on a synthetic step log, by stage.

Run: ``python -m experiments.bench_identify --rows 200000 --episode-rows 10 2``. For each
episode length it writes a log of ``--rows`` rows (two occupants, the required columns plus
``occupant``), then times reading it, padding it into episodes and identifying them. Each figure
is the median of ``--repeats`` runs; identification is run once first so that the compile is not
timed (the result is NumPy, so it is complete when the call returns).
"""

from __future__ import annotations

import argparse
import csv
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["main", "write_log"]


def write_log(path: Path, n_rows: int, episode_rows: int, seed: int = 0) -> None:
    """A log of ``n_rows`` rows in episodes of ``episode_rows`` rows, readings near 24 °C/50 %RH."""
    rng = np.random.default_rng(seed)
    episode = np.arange(n_rows) // episode_rows
    activity = rng.integers(0, 3, n_rows)
    temperature = rng.normal(24.0, 1.0, n_rows)
    humidity = rng.normal(50.0, 2.0, n_rows)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["episode", "occupant", "activity", "temperature", "humidity"])
        for e, k, t, h in zip(episode, activity, temperature, humidity, strict=True):
            writer.writerow([e, "ab"[e % 2], k, f"{t:.3f}", f"{h:.3f}"])


def _median_seconds(function, repeats: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def _measure(path: Path, n_rows: int, repeats: int) -> dict[str, float]:
    from bayes_home.steplog import read_step_log, step_log_to_episodes
    from inference import Pool, identify_episodes
    from models import validated_preferences

    mean = np.array([[[24.0, 50.0]] * 3, [[25.0, 48.0]] * 3])
    pool = Pool(("a", "b"), validated_preferences(mean, np.ones_like(mean)))
    read, log = _median_seconds(lambda: read_step_log(path), repeats)
    pad, (episodes, _, _) = _median_seconds(lambda: step_log_to_episodes(log), repeats)
    identify_episodes(pool, episodes)  # compile
    filtered, _ = _median_seconds(lambda: identify_episodes(pool, episodes), repeats)
    total = read + pad + filtered
    return {
        "read_s": read,
        "episodes_s": pad,
        "identify_s": filtered,
        "total_s": total,
        "rows_per_s": n_rows / total,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=200_000)
    parser.add_argument("--episode-rows", type=int, nargs="+", default=[10, 2])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        for episode_rows in args.episode_rows:
            path = Path(folder) / f"log_{episode_rows}.csv"
            write_log(path, args.rows, episode_rows)
            figures = _measure(path, args.rows, args.repeats)
            cells = ", ".join(f"{name} {value:.3g}" for name, value in figures.items())
            print(f"{args.rows} rows as {args.rows // episode_rows} episodes: {cells}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
