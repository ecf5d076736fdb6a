"""Which likelihood a command gives a log's readings (``--readings`` of ``diagnose`` and
``identify``): the home's grid when the readings lie on one, Gaussian densities otherwise."""

import json
from pathlib import Path

from bayes_home.config import GridConfig
from bayes_home.provenance import record_describes_log
from inference.readings import reading_grid
from models import ReadingGrid

__all__ = [
    "READINGS",
    "add_readings_argument",
    "describe_readings",
    "readings_grid",
    "recorded_home_grid",
]

READINGS = ("auto", "grid", "continuous")


def recorded_home_grid(log_path: str | Path) -> ReadingGrid | None:
    """The home's grid from the log's run record (``LOG.run.json`` of ``simulate``), if the
    record exists and describes this very log; else None."""
    record_path = Path(log_path).with_suffix(".run.json")
    if not record_describes_log(record_path, log_path):
        return None
    try:
        grid = json.loads(record_path.read_text())["config"]["home"]["grid"]
        return GridConfig(**grid).reading_grid()
    except (KeyError, TypeError, ValueError):
        return None


def readings_grid(readings: str, episodes, log_path) -> tuple[ReadingGrid | None, str]:
    """(the readings' grid or None, where it came from) for ``--readings`` auto/grid/continuous:
    the home's grid of the log's run record, else the grid found in the log's values."""
    if readings == "continuous":
        return None, "--readings continuous"
    recorded = recorded_home_grid(log_path)
    if recorded is not None:
        return recorded, "the home's grid, from the log's run record"
    grid = reading_grid(episodes.temperature, episodes.humidity, episodes.mask)
    if grid is None and readings == "grid":
        raise ValueError(
            "--readings grid: the log has no run record naming its home's grid and its "
            "temperature and humidity do not show one (each takes ≥ 2 values, a whole number of "
            "steps apart, each repeated); use --readings auto or continuous"
        )
    return grid, ("found in the log's values" if grid is not None else "no grid in the log")


def describe_readings(grid: ReadingGrid | None, source: str) -> str:
    """One line saying which likelihood the readings got and why."""
    if grid is None:
        return f"readings: continuous, Gaussian densities ({source})"
    steps = f"{grid.step[0]:g} °C and {grid.step[1]:g} %RH"
    return f"readings: on a grid of {steps}, {source} (discretised likelihood, no sd floor)"


def add_readings_argument(parser, default: str = "auto") -> None:
    """The ``--readings`` option."""
    parser.add_argument(
        "--readings",
        choices=READINGS,
        default=default,
        help=f"likelihood of the readings (default {default}): auto (grid if the log's readings "
        "lie on one), grid (discretised, no sd floor) or continuous (Gaussian densities with the "
        "floor)",
    )
