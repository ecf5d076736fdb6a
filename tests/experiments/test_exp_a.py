"""Experiment A's runner: configs, a small end-to-end run, outputs, and resuming."""

import csv
import dataclasses
import json

import jax
import numpy as np
import pytest

from bayes_home.config import OccupantSpec, SimulationConfig, TrainingConfig
from bayes_home.occupants import train_occupants
from experiments import exp_a_outputs
from experiments.exp_a import (
    DEFAULT_CONFIG,
    Cell,
    ExpAConfig,
    Variant,
    load_exp_a_config,
    run_exp_a,
)
from experiments.metrics import NEW
from experiments.paper import PAPER_TABLE1
from experiments.poshs_cell import PoshsUnitResult
from experiments.runner import first_occupants, load_unit, save_unit
from tests.experiments.hand_scores import SAME_SUM, hand_auc, hand_scores, unit_arrays

CHANCE_TWO_OCCUPANTS = 0.5


def test_the_packaged_toml_is_the_papers_protocol():
    config = load_exp_a_config(DEFAULT_CONFIG)
    assert config == ExpAConfig()
    assert [cell.name for cell in config.cells()] == [
        "poshs_n2",
        "poshs_n3",
        "poshs_n4",
        "poshs_n5",
        "poshs_d050_n2",
        "poshs_4d_n2",
        "poshs_d050_4d_n2",
    ]
    assert (config.train_episodes, config.test_episodes, config.seeds) == (150, 50, 10)
    assert config.occupant_training.episodes == 350


def test_each_cell_gets_its_threshold_and_representation():
    config = ExpAConfig(tau_two_occupants=0.13, tau_many_occupants=0.20)  # the paper's pair
    two, five = Cell(config.variants[0], 2), Cell(config.variants[0], 5)
    assert two.poshs_config(config).tau == 0.13 and five.poshs_config(config).tau == 0.20
    default = ExpAConfig()  # the project's choice: 0.13 for every N (configs/exp_a.toml)
    assert Cell(default.variants[0], 5).poshs_config(default).tau == 0.13
    four_d = Cell(config.variants[2], 2).poshs_config(config)
    assert four_d.representation == "4d" and four_d.tau == 0.13


def test_restrict_keeps_the_asked_numbers_of_occupants():
    config = ExpAConfig().restrict([2], seeds=3)
    assert config.seeds == 3
    assert {cell.n_occupants for cell in config.cells()} == {2}
    assert len(config.cells()) == 4
    only_five = ExpAConfig().restrict(occupant_counts=[5])
    assert [cell.name for cell in only_five.cells()] == ["poshs_n5"]
    with pytest.raises(ValueError, match=r"exp_a\.occupant_counts = \[7\].*some of \[2, 3, 4, 5\]"):
        ExpAConfig().restrict([7])
    with pytest.raises(ValueError, match=r"occupant_counts = \[2, 7\]"):
        ExpAConfig().restrict([2, 7])  # a count no variant runs is a mistake, not ignored


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"seeds": 0}, r"exp_a\.seeds = 0 .* whole number ≥ 1"),
        ({"tau_many_occupants": -1.0}, r"exp_a\.tau_many_occupants = -1\.0"),
        ({"letters": ("a", "z")}, "unknown occupant 'z'"),
        ({"variants": (Variant(occupant_counts=(6,)),)}, r"occupant_counts = \(6,\).* in 1\.\.5"),
        ({"variants": (Variant(), Variant())}, "distinct variant names"),
    ],
)
def test_invalid_settings_name_the_field(change, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(ExpAConfig(), **change)


def test_invalid_variants_name_the_field():
    with pytest.raises(ValueError, match=r"representation = '8d'"):
        Variant(representation="8d")
    with pytest.raises(ValueError, match=r"band = 0\.0"):
        Variant(band=0.0)


def test_toml_rejects_unknown_keys(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("seeds = 2\n[poshs]\ncapacty = 8\n")
    with pytest.raises(ValueError, match=r"poshs: unknown key\(s\) \['capacty'\]"):
        load_exp_a_config(path)
    path.write_text("seeds = 2\n[[variants]]\nname = 'poshs'\noccupant_counts = [2]\n")
    assert load_exp_a_config(path).variants == (Variant(occupant_counts=(2,)),)


def test_the_first_occupants_of_a_larger_set_are_those_trained_alone():
    training = TrainingConfig(episodes=25, chunk_episodes=25)
    specs = tuple(OccupantSpec.paper(letter) for letter in "abc")
    three = train_occupants(4, SimulationConfig(occupants=specs, training=training))
    two = train_occupants(4, SimulationConfig(occupants=specs[:2], training=training))
    sliced = first_occupants(three, 2)
    assert sliced.config == two.config
    for ours, alone in zip(
        jax.tree.leaves(sliced.tables), jax.tree.leaves(two.tables), strict=True
    ):
        np.testing.assert_array_equal(ours, alone)  # same keys, same arithmetic: bit-identical


def test_the_run_writes_every_output(tiny_run):
    folder, summary, printed = tiny_run
    for name in (
        "summary.json",
        "table1_poshs.csv",
        "fig2_training_accuracy.png",
        "fig3_belief.png",
        "roc_new_occupant.png",
        "run.json",
        "units/poshs_n2.npz",
        "units/poshs_d050_n2.npz",
    ):
        assert (folder / name).stat().st_size > 0, name
    assert json.loads((folder / "summary.json").read_text()) == json.loads(json.dumps(summary))
    record = json.loads((folder / "run.json").read_text())
    assert record["config"]["train_episodes"] == 20 and record["seeds"] == [0]
    assert "numpyro" in record["versions"]
    assert any(line.startswith("wrote ") for line in printed)
    assert any("0.98/0.96" in line for line in printed)  # the paper's N = 2 cell beside ours


def test_the_summary_has_the_documented_shape(tiny_run):
    _, summary, _ = tiny_run
    cell = summary["poshs"]["2"]
    assert set(cell["per_occupant"]) == {"a", "b"}
    assert cell["mean_accuracy"]["ci95"] == [None, None]  # one seed: no interval
    curve = cell["belief_in_true_occupant"]["mean"]
    assert len(curve) == ExpAConfig().home.max_steps
    assert "2" in summary["poshs_d050"] and "2" in summary["oracle_d050"]
    assert summary["paper"]["table1_poshs"]["2"] == {"mean_accuracy": 0.98, "mean_f1": 0.96}
    assert summary["parameters"]["poshs_5_occupants"] == 10_125
    roc = summary["roc_new_occupant"]
    assert roc["units"] == ["poshs_n2"]
    assert set(roc["jsd"]) == set(roc["bayes"]) == {"auc_pooled", "auc_per_unit", "auc_per_seed"}


def test_identification_is_above_chance(tiny_run):
    folder, summary, _ = tiny_run
    with np.load(folder / "units" / "poshs_n2.npz") as unit:
        training = unit["phase"][0] == 0
        predicted, occupant = unit["predicted"][:, training], unit["occupant"][:, training]
    # Two occupants whose comfortable temperatures differ by about 1 °C per activity. In
    # training an episode unlike every entry is declared new and opens one (each occupant and
    # outfit, and early on each way the SHS's first presses shaped them): fewer of them as the
    # pool learns, and an episode matched to a known entry mostly names the right occupant.
    known = predicted != NEW
    assert (predicted[known] == occupant[known]).mean() > CHANCE_TWO_OCCUPANTS
    half = predicted.shape[1] // 2
    assert (~known[:, half:]).sum() < (~known[:, :half]).sum()
    assert summary["oracle"]["2"]["mean_accuracy"]["mean"] > CHANCE_TWO_OCCUPANTS


def test_test_phase_identification_is_above_chance(tiny_run):
    _, summary, _ = tiny_run
    assert summary["poshs"]["2"]["mean_accuracy"]["mean"] > CHANCE_TWO_OCCUPANTS


def test_the_table_puts_paper_and_oracle_beside_ours(tiny_run):
    folder, summary, _ = tiny_run
    with open(folder / "table1_poshs.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    mean_rows = [r for r in rows if r["occupant"] == "mean"]
    assert [(r["variant"], r["occupants"]) for r in mean_rows] == [
        ("poshs", "2"),
        ("poshs_d050", "2"),
    ]
    main, wide = mean_rows
    assert (float(main["paper_accuracy"]), float(main["paper_f1"])) == PAPER_TABLE1["poshs"][2]
    assert wide["paper_accuracy"] == ""  # the paper reports no d_0.50 table
    expected = summary["oracle"]["2"]["mean_accuracy"]["mean"]
    assert float(main["oracle_accuracy"]) == pytest.approx(expected, rel=1e-12)
    assert {r["occupant"] for r in rows} == {"mean", "a", "b"}


def test_an_interrupted_run_resumed_gives_the_same_summary(tiny_config, tiny_run, tmp_path):
    _, uninterrupted, _ = tiny_run
    # The interruption: only the first unit finished.
    run_exp_a(tiny_config, tmp_path, units=["poshs_n2"], progress=False, echo=lambda _: None)
    unit_file = tmp_path / "exp_a" / "units" / "poshs_n2.npz"
    finished = unit_file.stat().st_mtime_ns
    assert not (tmp_path / "exp_a" / "units" / "poshs_d050_n2.npz").exists()
    printed = []
    resumed = run_exp_a(tiny_config, tmp_path, resume=True, progress=False, echo=printed.append)
    assert resumed == uninterrupted
    assert unit_file.stat().st_mtime_ns == finished  # reused, not recomputed
    assert any("reusing finished unit(s) poshs_n2" in line for line in printed)


def test_a_unit_made_with_other_settings_is_not_reused(tiny_config, tiny_run, tmp_path):
    folder, _, _ = tiny_run
    unit = tiny_config.cells()[0].unit(tiny_config)
    with np.load(folder / "units" / f"{unit.name}.npz") as data:
        result = PoshsUnitResult(**{name: data[name] for name in PoshsUnitResult._fields})
    path = tmp_path / "unit.npz"
    save_unit(path, unit.record, result)
    assert load_unit(path, unit.record, PoshsUnitResult) is not None
    other = tiny_config.cells()[0].unit(dataclasses.replace(tiny_config, train_episodes=21))
    assert load_unit(path, other.record, PoshsUnitResult) is None
    assert load_unit(tmp_path / "missing.npz", unit.record, PoshsUnitResult) is None


def test_unknown_unit_names_are_rejected(tiny_config, tmp_path):
    with pytest.raises(ValueError, match=r"units=\['poshs_n9'\]: allowed"):
        run_exp_a(tiny_config, tmp_path, units=["poshs_n9"], progress=False)


# ----------------------------------------------------------------------------------------------
# The summary recomputed from the saved unit arrays, with code of its own


@pytest.mark.parametrize(
    "variant, oracle, unit_name",
    [("poshs", "oracle", "poshs_n2"), ("poshs_d050", "oracle_d050", "poshs_d050_n2")],
)
def test_the_summary_is_recomputed_from_theunit_arrays(tiny_run, variant, oracle, unit_name):
    folder, summary, _ = tiny_run
    unit = unit_arrays(folder, unit_name)
    test = unit["phase"][0] == 1
    seeds = range(unit["occupant"].shape[0])
    per_seed = {name: [] for name in ("accuracy", "f1", "oracle_accuracy", "oracle_f1")}
    for s in seeds:
        true = unit["occupant"][s, test].tolist()
        mapping = unit["entry_to_occupant"][s]
        predicted = [-1 if entry == -1 else int(mapping[entry]) for entry in unit["identified"][s]]
        assert predicted == unit["predicted"][s].tolist()  # entries through the pool's mapping
        accuracy, f1 = hand_scores(true, [predicted[i] for i in np.flatnonzero(test)], 2)
        oracle_accuracy, oracle_f1 = hand_scores(true, unit["oracle_predicted"][s].tolist(), 2)
        per_seed["accuracy"].append(accuracy)
        per_seed["f1"].append(f1)
        per_seed["oracle_accuracy"].append(oracle_accuracy)
        per_seed["oracle_f1"].append(oracle_f1)
    cell, oracle_cell = summary[variant]["2"], summary[oracle]["2"]
    for ours, key in ((cell, ""), (oracle_cell, "oracle_")):
        accuracy = np.array(per_seed[key + "accuracy"])
        f1 = np.array(per_seed[key + "f1"])
        assert ours["mean_accuracy"]["mean"] == pytest.approx(accuracy.mean(), rel=SAME_SUM)
        assert ours["mean_f1"]["mean"] == pytest.approx(f1.mean(), rel=SAME_SUM)
        for i, letter in enumerate("ab"):
            occupant = ours["per_occupant"][letter]
            assert occupant["accuracy"]["mean"] == pytest.approx(
                accuracy[:, i].mean(), rel=SAME_SUM
            )
            assert occupant["f1"]["mean"] == pytest.approx(f1[:, i].mean(), rel=SAME_SUM)
    identified_test = unit["identified"][:, test]
    assert cell["declared_new_at_test"]["mean"] == pytest.approx((identified_test == -1).mean())
    assert cell["pool_size"]["mean"] == unit["pool_size"].mean()
    rewards = unit["occupant_reward"][:, test]
    assert cell["test_occupant_reward"]["mean"] == pytest.approx(rewards.mean(), rel=SAME_SUM)
    assert cell["test_th_steps"]["mean"] == pytest.approx(unit["th_steps"][:, test].mean())
    for ours, curve in ((cell, "belief_true"), (oracle_cell, "oracle_belief_true")):
        # float32 curves averaged over seeds in float64, stored with 5 decimals
        expected = np.round(unit[curve].astype(np.float64).mean(0), 5)
        np.testing.assert_array_equal(ours["belief_in_true_occupant"]["mean"], expected)


def test_the_roc_areas_are_the_pairwise_comparison_of_the_unit_scores(tiny_run):
    folder, summary, _ = tiny_run
    unit = unit_arrays(folder, "poshs_n2")
    roc = summary["roc_new_occupant"]
    for rule in ("jsd", "bayes"):
        expected = hand_auc(unit[f"{rule}_known"].ravel(), unit[f"{rule}_new"].ravel())
        assert roc[rule]["auc_pooled"] == pytest.approx(expected, rel=SAME_SUM)
        assert roc[rule]["auc_per_unit"]["poshs_n2"] == pytest.approx(expected, rel=SAME_SUM)
        per_seed = [
            hand_auc(known, new)
            for known, new in zip(unit[f"{rule}_known"], unit[f"{rule}_new"], strict=True)
        ]
        seeds = roc[rule]["auc_per_seed"]["poshs_n2"]
        assert seeds["mean"] == pytest.approx(np.mean(per_seed), rel=SAME_SUM)


def test_the_new_occupant_scores_leave_out_the_true_occupants_entries(tiny_run):
    """Scoring an episode against the pool without its occupant's entries can only raise its
    divergence to the nearest entry and its P(new); where the POSHS identified the occupant
    (its nearest entry is the occupant's own), the divergence rises strictly."""
    folder, _, _ = tiny_run
    unit = unit_arrays(folder, "poshs_n2")
    test = unit["phase"][0] == 1
    identified = unit["predicted"][:, test] == unit["occupant"][:, test]
    assert identified.any()  # the check below has episodes to look at
    assert np.all(unit["jsd_new"] >= unit["jsd_known"])
    assert np.all(unit["jsd_new"][identified] > unit["jsd_known"][identified])
    assert np.all(unit["bayes_new"] >= unit["bayes_known"])
    assert unit["bayes_new"].mean() > unit["bayes_known"].mean()


def test_each_occupant_has_an_entry_and_unused_slots_map_to_no_one(tiny_run):
    folder, _, _ = tiny_run
    unit = unit_arrays(folder, "poshs_n2")
    for mapping, size in zip(unit["entry_to_occupant"], unit["pool_size"], strict=True):
        assert sorted(set(mapping[mapping >= 0])) == [0, 1]
        assert (mapping >= 0).sum() <= size  # only entries that exist map to an occupant


def test_the_oracle_is_the_ceiling_on_every_seed(tiny_config, tiny_run):
    folder, _, _ = tiny_run
    # The oracle knows every occupant's true TH distributions: the ceiling in expectation, not on
    # each finite sample, so it may trail by luck by one test episode (1 / (N · episodes)).
    one_episode = 1 / (2 * tiny_config.test_episodes)
    for name in ("poshs_n2", "poshs_d050_n2"):
        unit = unit_arrays(folder, name)
        test = unit["phase"][0] == 1
        for s in range(unit["occupant"].shape[0]):
            true = unit["occupant"][s, test].tolist()
            poshs, _ = hand_scores(true, unit["predicted"][s, test].tolist(), 2)
            oracle, _ = hand_scores(true, unit["oracle_predicted"][s].tolist(), 2)
            assert np.mean(oracle) >= np.mean(poshs) - one_episode, (name, s)


def test_the_roc_pools_every_units_known_and_new_scores():
    """Two hand-made units: the ROC's negatives are all the known-occupant scores of both, its
    positives all the scores with the true occupant left out."""
    empty = {name: np.zeros(1) for name in PoshsUnitResult._fields}
    first = PoshsUnitResult(**empty)._replace(
        jsd_known=np.array([[0.1, 0.4]]), jsd_new=np.array([[0.4, 0.8]])
    )
    second = PoshsUnitResult(**empty)._replace(
        jsd_known=np.array([[0.2], [0.9]]), jsd_new=np.array([[0.5], [0.3]])
    )
    pooled = exp_a_outputs.roc([first, second], "jsd")
    # 16 pairs, positives 0.4, 0.8, 0.5, 0.3 against negatives 0.1, 0.4, 0.2, 0.9: 2.5 + 3 + 3 + 2
    assert pooled.auc == hand_auc([0.1, 0.4, 0.2, 0.9], [0.4, 0.8, 0.5, 0.3]) == 10.5 / 16
    assert exp_a_outputs.roc([first], "jsd").auc == 0.875
