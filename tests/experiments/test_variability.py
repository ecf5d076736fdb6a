"""The variability sweep: levels, its units (Experiment A's cells), a tiny run and its outputs.

The tiny run: one seed, N = 2, the occupants trained 25 episodes (the compiled chunk
``test_runner`` shares), the POSHS trained 20 and tested on 10 episodes per occupant, at two
spreads (0: one outfit; 0.2: three). Its scores are not checked against any value (so few
episodes say nothing about accuracy), only that they are accuracies, laid out as documented.
"""

import csv
import dataclasses
import json

import numpy as np
import pytest

from bayes_home.config import TrainingConfig
from bayes_home.occupants import load_occupants
from experiments import runner
from experiments.exp_a import Cell, ExpAConfig, Variant
from experiments.intervals import INTERVAL_TEXT
from experiments.variability import (
    DEFAULT_LEVELS,
    FIGURE,
    VariabilityConfig,
    format_table,
    run_variability,
    variability_experiment,
    variability_figure,
)

TINY = ExpAConfig(
    seeds=1,
    train_episodes=20,
    test_episodes=10,
    occupant_training=TrainingConfig(episodes=25, chunk_episodes=25),
    variants=(Variant("poshs", 0.25, "12d", (2,)),),
)
TINY_LEVELS = (0.0, 0.2)
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_the_default_levels_are_none_the_default_and_twice_and_four_times_it():
    config = VariabilityConfig()
    assert config.levels == DEFAULT_LEVELS == (0.0, 0.1, 0.2, 0.4)
    assert [variant.name for variant in config.experiment.variants] == ["poshs"]  # d_0.25, 12d
    names = [config.unit_name(level, cell) for level, cell in config.cells()]
    assert names[:5] == [
        "spread0_poshs_n2",
        "spread0_poshs_n3",
        "spread0_poshs_n4",
        "spread0_poshs_n5",
        "spread0.1_poshs_n2",
    ]
    assert len(names) == 16


@pytest.mark.parametrize(
    ("levels", "message"),
    [
        ((), r"variability\.levels = \(\) .*at least one"),
        ((0.1, 0.1), r"variability\.levels = \[0\.1, 0\.1\] .*distinct"),
        ((0.0, -0.1), r"variability\.levels = -0\.1 .*a spread in clo, 0 … 1"),
        ((1.5,), r"variability\.levels = 1\.5 "),
        (("0.1",), r"variability\.levels = '0\.1' "),
    ],
)
def test_bad_levels_are_named(levels, message):
    with pytest.raises(ValueError, match=message):
        VariabilityConfig(levels=levels)


def test_the_sweep_sets_the_spread_itself():
    with pytest.raises(ValueError, match=r"experiment\.clothing_spread = 0\.3 .*unset"):
        VariabilityConfig(dataclasses.replace(ExpAConfig(), clothing_spread=0.3))
    whole = VariabilityConfig(levels=[0, 0.3])
    assert whole.levels == (0.0, 0.3) and all(isinstance(s, float) for s in whole.levels)


def test_each_unit_is_an_experiment_a_cell_with_its_levels_occupants():
    config = VariabilityConfig(levels=(0.0, 0.1)).restrict(occupant_counts=[2], seeds=3)
    units = {unit.name: unit for unit in variability_experiment(config).units}
    assert sorted(units) == ["spread0.1_poshs_n2", "spread0_poshs_n2"]
    main = ExpAConfig().restrict(occupant_counts=[2], seeds=3)
    exp_a_unit = Cell(main.variants[0], 2).unit(main)
    # the default spread: Experiment A's unit, the same record (and occupants)
    assert units["spread0.1_poshs_n2"].record == exp_a_unit.record
    assert units["spread0_poshs_n2"].record == {
        **exp_a_unit.record,
        "occupant_model": "default",
        "clothing_spread": 0.0,
    }
    assert units["spread0_poshs_n2"].settings.clothing_spread == 0.0


def test_the_table_and_figure_show_intervals():
    config = VariabilityConfig(ExpAConfig().restrict([2, 3]), levels=(0.0, 0.1))
    cell = {"mean_accuracy": {"mean": 0.9, "ci95": [0.8, 1.0]}}
    by_level = {"0": {"2": cell, "3": cell}, "0.1": {"2": cell}}  # one unit not finished
    summary = {"poshs": by_level, "oracle": by_level}
    lines = format_table(config, summary).splitlines()
    assert len(lines) == 4  # a header and the three finished units
    assert lines[1].split() == ["0", "2", *["0.90", "[0.80,", "1.00]"] * 2]
    figure = variability_figure(config, summary)
    assert [axes.get_title() for axes in figure.axes] == ["N = 2", "N = 3"]
    assert variability_figure(config, {}) is None


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory):
    """(output folder, summary, printed lines) of one tiny sweep, the code version pinned."""
    version = runner.code_version()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(runner, "code_version", lambda: version)
        out = tmp_path_factory.mktemp("sweep")
        printed = []
        config = VariabilityConfig(TINY, TINY_LEVELS)
        summary = run_variability(config, out, progress=False, echo=printed.append)
        again = []
        resumed = run_variability(config, out, resume=True, progress=False, echo=again.append)
    return out, summary, printed, resumed, again


def test_the_sweep_writes_its_summary_table_and_figure(tiny_sweep):
    out, summary, printed, _, _ = tiny_sweep
    folder = out / "variability"
    assert json.loads((folder / "summary.json").read_text()) == summary
    assert summary["interval"] == INTERVAL_TEXT and summary["seeds"] == [0]
    assert summary["levels"] == [0.0, 0.2] and summary["variant"]["band"] == 0.25
    for method in ("poshs", "oracle"):
        assert list(summary[method]) == ["0", "0.2"]
        for level in ("0", "0.2"):
            accuracy = summary[method][level]["2"]["mean_accuracy"]
            assert accuracy["ci95"] == [None, None]  # one seed
    # The oracle is the ceiling at every spread, in expectation: one test episode of slack.
    one_episode = 1 / (2 * TINY.test_episodes)
    for level in ("0", "0.2"):
        oracle, poshs = (
            summary[m][level]["2"]["mean_accuracy"]["mean"] for m in ("oracle", "poshs")
        )
        assert oracle >= poshs - one_episode, level
    assert (folder / FIGURE).read_bytes().startswith(PNG_SIGNATURE)
    with open(folder / "variability.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [(row["clothing_spread"], row["occupants"]) for row in rows] == [
        ("0.0", "2"),
        ("0.2", "2"),
    ]
    table = printed[0].splitlines()
    assert table[0].startswith("spread (clo)") and [line.split()[:2] for line in table[1:]] == [
        ["0", "2"],
        ["0.2", "2"],
    ]
    assert printed[-1].startswith(f"wrote {folder}: summary.json, variability.csv, {FIGURE}")
    record = json.loads((folder / "run.json").read_text())
    assert record["config"]["levels"] == [0.0, 0.2]
    assert sorted(record["units"]) == ["spread0.2_poshs_n2", "spread0_poshs_n2"]


def test_each_spread_reaches_the_trained_occupants(tiny_sweep):
    out = tiny_sweep[0] / "occupants"
    for name, spread, levels in (
        ("default_clo0_d0.25_n2_seed0.npz", 0.0, 1),
        ("default_clo0.2_d0.25_n2_seed0.npz", 0.2, 3),
    ):
        trained = load_occupants(out / name)
        assert {spec.clothing_spread for spec in trained.config.occupants} == {spread}
        assert trained.config.clothing_levels == levels
        assert np.shape(trained.tables.root)[1] == levels  # one policy per outfit


def test_the_sweep_resumes_from_its_units(tiny_sweep):
    _, summary, _, resumed, again = tiny_sweep
    assert again[0] == "resuming: reusing finished unit(s) spread0.2_poshs_n2, spread0_poshs_n2"
    assert resumed == summary
