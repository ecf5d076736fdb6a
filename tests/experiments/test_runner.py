"""The runner's shared machinery on cheap units: resuming, records, selection, threads, outputs.

The units here do no simulation: each returns its name's length and the occupants it was
given, and counts its calls. Only the occupants are real (one seed, trained for 25 episodes,
the compiled chunk ``test_exp_a`` shares), trained once and then read from the cache.
"""

import dataclasses
import json
import re
from typing import NamedTuple

import numpy as np
import pytest

from bayes_home.config import (
    CLOTHING_SPREAD,
    PAPER_OCCUPANT_TRAINING,
    OccupantSpec,
    SimulationConfig,
    TrainingConfig,
)
from bayes_home.provenance import run_metadata
from experiments import runner
from experiments.exp_a import Cell, ExpAConfig, load_exp_a_config
from experiments.runner import Experiment, Unit, run_experiment, run_units
from experiments.settings import occupant_simulation
from experiments.unit_files import code_version

SETTINGS = ExpAConfig(
    seeds=1, first_seed=4, occupant_training=TrainingConfig(episodes=25, chunk_episodes=25)
)


class CheapResult(NamedTuple):
    value: np.ndarray  # (seeds,)
    occupants: np.ndarray  # (seeds,) how many occupants the unit was given


def cheap_unit(name: str, calls: list[str], record=None, n: int = 2) -> Unit:
    """A unit whose result is its name's length; ``calls`` records each run."""

    def run(occupants):
        calls.append(name)
        assert len(occupants) == SETTINGS.seeds
        return CheapResult(
            value=np.full(len(occupants), len(name), dtype=float),
            occupants=np.array([len(t.config.occupants) for t in occupants]),
        )

    return Unit(name, 0.25, n, record or {"name": name}, CheapResult, run)


def run(units, folder, **options):
    return run_units(units, SETTINGS, folder.parent, folder, progress=False, **options)


CLEAN = {"git_revision": "a" * 40, "dirty": False, "changes": None}


@pytest.fixture(autouse=True)
def code(monkeypatch):
    """The code version the runner sees, pinned (a commit elsewhere during a test must not
    count as a code change); ``code.now = {...}`` changes it."""

    class Pinned:
        now = CLEAN

    monkeypatch.setattr(runner, "code_version", lambda: Pinned.now)
    return Pinned


@pytest.fixture
def folder(tmp_path):
    return tmp_path / "exp_x"


def test_every_unit_runs_once_and_is_saved(folder):
    calls = []
    results = run([cheap_unit("one", calls), cheap_unit("three", calls, n=1)], folder)
    assert calls == ["one", "three"]
    assert results["three"].value.tolist() == [5.0]
    assert results["one"].occupants.tolist() == [2] and results["three"].occupants.tolist() == [1]
    assert sorted(p.name for p in (folder / "units").iterdir()) == ["one.npz", "three.npz"]


def test_resume_reuses_a_finished_unit_and_recomputes_one_whose_record_changed(folder):
    calls = []
    run([cheap_unit("same", calls), cheap_unit("changed", calls)], folder)
    saved = (folder / "units" / "same.npz").stat().st_mtime_ns
    calls.clear()
    printed = []
    units = [cheap_unit("same", calls), cheap_unit("changed", calls, record={"episodes": 21})]
    results = run(units, folder, resume=True, echo=printed.append)
    assert calls == ["changed"]
    assert (folder / "units" / "same.npz").stat().st_mtime_ns == saved
    assert results["same"].value.tolist() == [4.0]
    assert printed == ["resuming: reusing finished unit(s) same"]


def test_without_resume_every_selected_unit_is_recomputed(folder):
    calls = []
    run([cheap_unit("a", calls), cheap_unit("b", calls)], folder)
    calls.clear()
    results = run([cheap_unit("a", calls), cheap_unit("b", calls)], folder, selected=["b"])
    assert calls == ["b"]
    assert set(results) == {"a", "b"}  # the unselected unit is read for the summary


def test_unknown_unit_names_are_rejected(folder):
    with pytest.raises(ValueError, match=r"units=\['c'\]: allowed \['a'\]"):
        run([cheap_unit("a", [])], folder, selected=["c"])


def test_worker_threads_give_the_results_of_one_worker(tmp_path):
    names = ["w", "xx", "yyy", "zzzz"]
    one = run([cheap_unit(name, []) for name in names], tmp_path / "one")
    two = run([cheap_unit(name, []) for name in names], tmp_path / "two", workers=2)
    assert set(two) == set(names)
    for name in names:
        assert two[name] == one[name]


def test_a_failing_unit_stops_the_run_and_saves_nothing_for_it(folder):
    def broken(occupants):
        raise RuntimeError("unit failed")

    calls = []
    units = [Unit("broken", 0.25, 2, {}, CheapResult, broken), cheap_unit("later", calls)]
    with pytest.raises(RuntimeError, match="unit failed"):
        run(units, folder)
    assert not (folder / "units" / "broken.npz").exists()
    assert calls == []  # the units after it did not start


def test_run_experiment_writes_the_declared_outputs(tmp_path):
    experiment = Experiment(
        folder="exp_x",
        units=[cheap_unit("a", [])],
        summary=lambda results: {"a": float(results["a"].value[0])},
        tables=lambda summary: {"table.csv": [{"unit": "a", "value": summary["a"], "low": None}]},
        figures=lambda summary, results, folder: [],
        text=lambda summary: f"a = {summary['a']}",
    )
    printed = []
    summary = run_experiment(experiment, SETTINGS, tmp_path, progress=False, echo=printed.append)
    folder = tmp_path / "exp_x"
    assert summary == {"a": 1.0}
    assert json.loads((folder / "summary.json").read_text()) == summary
    assert (folder / "table.csv").read_text() == "unit,value,low\na,1.0,\n"
    record = json.loads((folder / "run.json").read_text())
    assert record["seeds"] == [4] and record["units"] == ["a"]
    assert record["config"]["occupant_training"]["episodes"] == 25
    assert printed == ["a = 1.0", f"wrote {folder}: summary.json, table.csv, run.json, units/"]
    assert (tmp_path / "occupants").is_dir()  # the occupant cache lies beside the experiments


def test_the_code_version_is_the_revision_run_json_records():
    version = code_version()
    recorded = run_metadata({}, [], [])["git_revision"]
    if recorded is None:  # not a git checkout: nothing to compare, every such run matches
        assert version == {"git_revision": None, "dirty": False, "changes": None}
        return
    assert re.fullmatch(r"[0-9a-f]{40}", version["git_revision"])
    assert recorded == version["git_revision"] + ("+dirty" if version["dirty"] else "")
    assert (version["changes"] is not None) == version["dirty"]


@pytest.mark.parametrize(
    "later",
    [
        {"git_revision": "b" * 40, "dirty": False, "changes": None},  # a new commit
        {"git_revision": "a" * 40, "dirty": True, "changes": "0123"},  # uncommitted edits
    ],
)
def test_resume_recomputes_a_unit_made_by_other_code(folder, code, capsys, later):
    calls = []
    run([cheap_unit("u", calls)], folder)
    code.now = later
    results = run([cheap_unit("u", calls)], folder, resume=True)
    assert calls == ["u", "u"] and results["u"].value.tolist() == [1.0]
    message = capsys.readouterr().err
    assert message.startswith(f"unit u: computed by code {'a' * 40} (clean), the code is now ")
    assert message.rstrip().endswith(": recomputing it") and message.count("\n") == 1
    run([cheap_unit("u", calls)], folder, resume=True)  # saved again by the new code: reused
    assert calls == ["u", "u"]


def test_dirty_trees_match_only_with_the_same_changes(folder, code, capsys):
    calls = []
    code.now = {"git_revision": "a" * 40, "dirty": True, "changes": "0123"}
    run([cheap_unit("u", calls)], folder)
    run([cheap_unit("u", calls)], folder, resume=True)
    assert calls == ["u"]  # the same uncommitted changes: reused
    code.now = {"git_revision": "a" * 40, "dirty": True, "changes": "4567"}
    run([cheap_unit("u", calls)], folder, resume=True)
    assert calls == ["u", "u"]
    assert "uncommitted changes 0123, the code is now " in capsys.readouterr().err


def test_a_unit_saved_without_a_code_version_is_recomputed(folder, capsys):
    (folder / "units").mkdir(parents=True)
    record = json.dumps({"name": "u"}, sort_keys=True)
    np.savez(folder / "units" / "u.npz", record=record, value=[9.0], occupants=[2])
    calls = []
    results = run([cheap_unit("u", calls)], folder, resume=True)
    assert calls == ["u"] and results["u"].value.tolist() == [1.0]
    assert "unit u: saved without a code revision" in capsys.readouterr().err


def test_an_unreadable_unit_file_is_recomputed(folder, capsys):
    (folder / "units").mkdir(parents=True)
    (folder / "units" / "u.npz").write_bytes(b"not a zip file")
    calls = []
    run([cheap_unit("u", calls)], folder, resume=True)
    assert calls == ["u"]
    assert "unit u: not a unit file (an .npz archive" in capsys.readouterr().err


def test_an_unselected_unit_of_other_code_is_left_out(folder, code, capsys):
    calls = []
    run([cheap_unit("a", calls), cheap_unit("b", calls)], folder)
    code.now = {"git_revision": "b" * 40, "dirty": False, "changes": None}
    results = run([cheap_unit("a", calls), cheap_unit("b", calls)], folder, selected=["b"])
    assert set(results) == {"b"}
    assert "unit a: computed by code" in capsys.readouterr().err


def test_a_recomputed_summary_is_identical_and_holds_no_revision(tmp_path, code):
    experiment = Experiment(
        folder="exp_x",
        units=[cheap_unit("a", [])],
        summary=lambda results: {"a": float(results["a"].value[0])},
        tables=lambda summary: {},
        figures=lambda summary, results, folder: [],
        text=lambda summary: "",
    )
    options = {"progress": False, "echo": lambda text: None}
    run_experiment(experiment, SETTINGS, tmp_path, **options)
    first = (tmp_path / "exp_x" / "summary.json").read_bytes()
    code.now = {"git_revision": "b" * 40, "dirty": True, "changes": "89ab"}
    run_experiment(experiment, SETTINGS, tmp_path, resume=True, **options)
    assert (tmp_path / "exp_x" / "summary.json").read_bytes() == first
    assert b"aaaa" not in first and b"bbbb" not in first


def test_unwritable_outputs_are_refused_before_any_unit_runs(tmp_path):
    calls = []
    experiment = Experiment("exp_x", [cheap_unit("a", calls)], dict, dict, list, str)
    (tmp_path / "exp_x" / "units" / "a.npz").mkdir(parents=True)
    with pytest.raises(
        ValueError, match=r"^--out .*units: .*a\.npz is a folder; it must be a file"
    ):
        run_experiment(experiment, SETTINGS, tmp_path, progress=False)
    (tmp_path / "exp_x" / "units" / "a.npz").rmdir()
    (tmp_path / "exp_x" / "summary.json").mkdir()
    with pytest.raises(ValueError, match=r"summary\.json is a folder"):
        run_experiment(experiment, SETTINGS, tmp_path, progress=False)
    assert calls == [] and not (tmp_path / "occupants").exists()  # nothing trained either


# -- the occupant model (occupant_model, clothing_spread) -------------------------------------


def _record_before_the_occupant_model(config, unit_name):
    """A POSHS unit's record as the runner built it before the occupant-model settings."""
    cell = next(cell for cell in config.cells() if cell.name == unit_name)
    return {
        "band": cell.variant.band,
        "occupant_letters": list(config.letters[: cell.n_occupants]),
        "seeds": config.seed_list,
        "home": dataclasses.asdict(config.home),
        "occupant_training": dataclasses.asdict(config.occupant_training),
        "controller": "poshs",
        "train_episodes": config.train_episodes,
        "test_episodes": config.test_episodes,
        "poshs": dataclasses.asdict(cell.poshs_config(config)),
    }


@pytest.mark.parametrize("spread", [None, CLOTHING_SPREAD])  # unset, or set to the default
def test_the_default_occupant_model_keeps_the_unit_records_and_occupant_files(spread):
    config = dataclasses.replace(ExpAConfig(), clothing_spread=spread)
    for cell in config.cells():
        record = cell.unit(config).record
        assert record == _record_before_the_occupant_model(config, cell.name)
    assert runner.occupant_cache_name(config, 0.25, 5, 0) == "d0.25_n5_seed0.npz"
    before = SimulationConfig(
        home=config.home,
        occupants=tuple(OccupantSpec.paper(letter, band=0.50) for letter in "abc"),
        training=config.occupant_training,
    )
    assert occupant_simulation(config, 0.50, "abc") == before  # so are the trained occupants


def test_another_occupant_model_is_recorded_and_cached_apart():
    default = ExpAConfig()
    wide = dataclasses.replace(default, clothing_spread=0.2)
    paper = dataclasses.replace(default, occupant_model="paper")
    records = {
        name: Cell(config.variants[0], 2).unit(config).record
        for name, config in (("default", default), ("wide", wide), ("paper", paper))
    }
    assert records["wide"] == {
        **records["default"],
        "occupant_model": "default",
        "clothing_spread": 0.2,
    }
    assert (records["paper"]["occupant_model"], records["paper"]["clothing_spread"]) == ("paper", 0)
    assert records["paper"]["occupant_training"] == {
        **records["default"]["occupant_training"],
        **PAPER_OCCUPANT_TRAINING,  # the training it had, not the config's
    }
    names = {runner.occupant_cache_name(c, 0.25, 2, 0) for c in (default, wide, paper)}
    assert names == {
        "d0.25_n2_seed0.npz",
        "default_clo0.2_d0.25_n2_seed0.npz",
        "paper_clo0_d0.25_n2_seed0.npz",
    }
    mixed = dataclasses.replace(paper, clothing_spread=0.3)  # the paper's training, that clothing
    simulation = occupant_simulation(mixed, 0.25, "ab")
    assert {spec.clothing_spread for spec in simulation.occupants} == {0.3}
    assert not simulation.training.random_start


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        (
            {"occupant_model": "people"},
            r"exp_a\.occupant_model = 'people' .*\['default', 'paper'\]",
        ),
        ({"clothing_spread": -0.1}, r"exp_a\.clothing_spread = -0\.1 .*0 … 1 "),
        ({"clothing_spread": 1.5}, r"exp_a\.clothing_spread = 1\.5 "),
        ({"clothing_spread": True}, r"exp_a\.clothing_spread = True "),
    ],
)
def test_a_bad_occupant_model_is_named(changes, message):
    with pytest.raises(ValueError, match=message):
        ExpAConfig(**changes)


def test_the_occupant_model_is_read_from_the_toml(tmp_path):
    path = tmp_path / "exp_a.toml"
    path.write_text('occupant_model = "paper"\nclothing_spread = 0\n')
    config = load_exp_a_config(path)
    assert (config.occupant_model, config.clothing_spread) == ("paper", 0.0)
    assert isinstance(config.clothing_spread, float)  # TOML's 0 is a whole number


class ClothingResult(NamedTuple):
    levels: np.ndarray  # (seeds,) clothing levels of the occupants the unit was given


def test_each_unit_gets_the_occupants_of_its_own_settings(tmp_path):
    def clothing_unit(name, settings=None):
        def run(occupants):
            return ClothingResult(np.array([t.params().pmv.shape[1] for t in occupants]))

        return Unit(name, 0.25, 2, {"name": name}, ClothingResult, run, settings)

    one_outfit = dataclasses.replace(SETTINGS, clothing_spread=0.0)
    units = [clothing_unit("default"), clothing_unit("one_outfit", one_outfit)]
    results = run_units(units, SETTINGS, tmp_path, tmp_path / "exp_x", progress=False)
    assert results["default"].levels.tolist() == [3]  # clo − 0.1, clo, clo + 0.1
    assert results["one_outfit"].levels.tolist() == [1]
    cached = sorted(path.name for path in (tmp_path / "occupants").iterdir())
    assert cached == ["d0.25_n2_seed4.npz", "default_clo0_d0.25_n2_seed4.npz"]
    elsewhere = dataclasses.replace(one_outfit, first_seed=5)
    with pytest.raises(ValueError, match=r"unit other: its settings' seeds \[5\] are not"):
        run_units([clothing_unit("other", elsewhere)], SETTINGS, tmp_path, tmp_path / "exp_x")
