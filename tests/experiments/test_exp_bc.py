"""Experiments B and C's runner: configs, a tiny end-to-end run, its outputs, and resuming;
Table 2's gains over the home without an SHS on hand-made arrays."""

import csv
import dataclasses
import json
import shutil

import numpy as np
import pytest

from bayes_home.baselines.controller import NeuralShsConfig
from bayes_home.cli import main
from experiments.acting_rules import FOLDER, RULES, acting_rules_experiment, selected_rules
from experiments.acting_rules import main as acting_rules_main
from experiments.exp_a import load_exp_a_config
from experiments.exp_bc import (
    DEFAULT_CONFIGS,
    NeuralExperimentConfig,
    default_config,
    load_neural_experiment_config,
    run_neural_experiment,
    units,
)
from experiments.exp_bc_outputs import gain_shares, reward_gains, worst_occupant_cell
from experiments.intervals import format_interval, interval_summary
from experiments.paper import PAPER_TABLE1, PAPER_TABLE2
from experiments.report import write_report
from experiments.runner import run_experiment
from experiments.settings import experiment_poshs_config
from tests.experiments.hand_scores import SAME_SUM, hand_mean, hand_scores, unit_arrays

TINY_TRAIN_EPISODES = 8  # network training episodes: enough to exercise learning and the pool
TINY_TEST_EPISODES = 10  # per occupant; with 20 POSHS episodes the POSHS compile is Exp A's tiny


@pytest.fixture(scope="module")
def tiny_bc_config() -> NeuralExperimentConfig:
    return NeuralExperimentConfig(
        seeds=1,
        train_episodes=TINY_TRAIN_EPISODES,
        test_episodes=TINY_TEST_EPISODES,
        poshs_train_episodes=20,
        occupant_counts=(2,),
        neural=NeuralShsConfig(network="lstm"),
    )


@pytest.fixture(scope="module")
def tiny_bc_run(tiny_bc_config, tmp_path_factory):
    """(output root, summary, printed lines) of one tiny Experiment B."""
    out = tmp_path_factory.mktemp("exp_b")
    printed = []
    summary = run_neural_experiment(tiny_bc_config, out, progress=False, echo=printed.append)
    return out, summary, printed


def test_the_packaged_tomls_are_the_papers_protocol():
    for network, letter_folder in (("lstm", "exp_b"), ("transformer", "exp_c")):
        config = default_config(network)
        assert config.network == network and config.folder == letter_folder
        assert (config.train_episodes, config.test_episodes) == (175, 50)  # SPEC §7
        assert config.occupant_counts == (2, 3, 4, 5)
        assert config.neural.q_learning.learning_rate == 0.0013  # SPEC §7
        assert config.neural.q_learning.target_sync_period == 7  # SPEC §7
        assert config.neural.significance == {"lstm": 0.18, "transformer": 0.11}[network]
        assert config.occupant_training.episodes == 350
    assert load_neural_experiment_config(DEFAULT_CONFIGS["lstm"]) == default_config("lstm")


def test_every_packaged_toml_runs_the_poshs_of_the_settings():
    """Table 2's POSHS is written in four places: ``experiment_poshs_config`` (which
    ``experiments.acting_rules`` runs) and ``[poshs]`` of exp_a/b/c.toml (which ``reproduce``
    runs); a slot count or prior changed in one and not the others would split them."""
    expected = experiment_poshs_config()
    assert load_exp_a_config().poshs == expected
    for network in ("lstm", "transformer"):
        assert default_config(network).poshs == expected


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"seeds": 0}, r"experiment\.seeds = 0 .* whole number ≥ 1"),
        ({"occupant_counts": (2, 2)}, r"experiment\.occupant_counts = \(2, 2\).* distinct"),
        ({"occupant_counts": (9,)}, r"experiment\.occupant_counts = \(9,\).* in 1\.\.5"),
        ({"letters": ("a", "z")}, "unknown occupant 'z'"),
        ({"tau": 0.0}, r"experiment\.tau = 0\.0"),
        ({"workers": 0}, r"experiment\.workers = 0"),
    ],
)
def test_invalid_settings_name_the_field(change, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(NeuralExperimentConfig(), **change)


def test_restrict_and_unknown_keys(tmp_path):
    config = NeuralExperimentConfig().restrict(occupant_counts=[2, 4], seeds=2)
    assert config.occupant_counts == (2, 4) and config.seeds == 2
    # the slowest units first, so that two workers finish together
    assert [unit.name for unit in units(config)] == [
        "lstm_n4",
        "lstm_n2",
        "without_shs_n4",
        "poshs_n4",
        "oracle_shs_n4",
        "without_shs_n2",
        "poshs_n2",
        "oracle_shs_n2",
    ]
    with pytest.raises(ValueError, match=r"experiment\.occupant_counts = \[7\].*some of"):
        NeuralExperimentConfig().restrict([7])
    path = tmp_path / "bad.toml"
    path.write_text("seeds = 2\n[neural]\nnetwrk = 'lstm'\n")
    with pytest.raises(ValueError, match=r"neural: unknown key\(s\) \['netwrk'\]"):
        load_neural_experiment_config(path)


def test_summary_has_the_issue_layout(tiny_bc_run):
    _, summary, _ = tiny_bc_run
    cell = summary["lstm"]["2"]["mean_accuracy"]
    assert set(cell) == {"mean", "ci95"}
    assert set(summary["rewards"]["2"]) == {"without_shs", "poshs", "lstm", "oracle_shs"}
    assert set(summary["th_steps"]["2"]) == {"without_shs", "poshs", "lstm", "oracle_shs"}
    assert set(summary["reward_gain"]["2"]) == {"poshs", "lstm", "oracle_shs"}
    assert set(summary["gain_share"]["2"]) == {"poshs", "lstm"}
    assert set(summary["worst_occupant_cell"]["2"]) == {"poshs", "lstm", "oracle_shs"}
    assert set(summary["worst_occupant_cell"]["2"]["poshs"]) == {
        "reward_difference",
        "seed",
        "occupant",
    }
    assert set(summary["poshs"]["2"]["mean_accuracy"]) == {"mean", "ci95"}
    assert len(summary["loss"]["2"]["mean"]) == TINY_TRAIN_EPISODES
    assert summary["parameters"]["lstm"] == 146_672  # tests/bayes_home/test_baselines.py
    assert summary["paper"]["table1"]["lstm"]["2"]["mean_accuracy"] == PAPER_TABLE1["lstm"][2][0]
    assert summary["paper"]["table2"]["3"] == PAPER_TABLE2[3]


def test_the_occupant_reward_without_shs_is_a_trained_occupants(tiny_bc_run):
    _, summary, _ = tiny_bc_run
    # Calibration (SPEC §3): trained occupants earn a little below the 294 maximum alone.
    assert 250 < summary["rewards"]["2"]["without_shs"]["mean"] <= 294
    assert summary["th_steps"]["2"]["without_shs"]["mean"] > 0


def test_outputs_are_written(tiny_bc_run):
    out, summary, printed = tiny_bc_run
    folder = out / "exp_b"
    for name in ("summary.json", "table1_lstm.csv", "table2_rewards.csv", "fig4_th_steps.png",
                 "fig5_loss.png", "run.json"):  # fmt: skip
        assert (folder / name).stat().st_size > 0, name
    assert json.loads((folder / "summary.json").read_text()) == summary
    with open(folder / "table2_rewards.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [row["shs"] for row in rows] == ["without_shs", "poshs", "lstm", "oracle_shs"]
    assert list(rows[0]) == [
        "occupants",
        "shs",
        "reward",
        "reward_ci95_low",
        "reward_ci95_high",
        "paper_reward",
        "reward_gain",
        "reward_gain_ci95_low",
        "reward_gain_ci95_high",
        "gain_share",
        "gain_share_ci95_low",
        "gain_share_ci95_high",
        "worst_occupant_difference",
        "worst_occupant_seed",
        "worst_occupant",
        "th_steps",
        "th_steps_ci95_low",
        "th_steps_ci95_high",
        "seeds",
    ]
    paper = {row["shs"]: float(row["paper_reward"]) for row in rows if row["paper_reward"]}
    assert paper == {k: v for k, v in PAPER_TABLE2[2].items() if k != "transformer"}
    for row in rows:
        share = summary["gain_share"]["2"].get(row["shs"])
        assert row["gain_share"] == ("" if share is None else str(share["mean"]))
        worst = summary["worst_occupant_cell"]["2"].get(row["shs"], {})
        assert row["worst_occupant"] == worst.get("occupant", "")
    text = "\n".join(printed)
    assert "gain share (95% CI)" in text and "worst occupant (seed)" in text
    oracle_line = next(line for line in text.splitlines() if " oracle_shs " in line)
    assert format_interval(summary["rewards"]["2"]["oracle_shs"], 1) in oracle_line
    assert (out / "occupants").is_dir()  # trained occupants kept for the other experiments
    assert any("wrote" in line for line in printed)


def test_resuming_reuses_every_unit(tiny_bc_config, tiny_bc_run):
    out, summary, _ = tiny_bc_run
    printed = []
    resumed = run_neural_experiment(
        tiny_bc_config, out, resume=True, progress=False, echo=printed.append
    )
    assert resumed == summary
    reused = "reusing finished unit(s) lstm_n2, oracle_shs_n2, poshs_n2, without_shs_n2"
    assert any(reused in p for p in printed)


def test_an_interrupted_run_resumed_gives_the_same_summary(tiny_bc_config, tiny_bc_run, tmp_path):
    """Interrupted between units: the LSTM, POSHS and oracle units finished, the one without an
    SHS not (unit files are written whole, so an interruption leaves each finished or absent; the
    cheapest unit is the one left to redo)."""
    out, summary, _ = tiny_bc_run
    shutil.copytree(out, tmp_path, dirs_exist_ok=True)  # with the trained occupants' cache
    (tmp_path / "exp_b" / "units" / "without_shs_n2.npz").unlink()
    (tmp_path / "exp_b" / "summary.json").unlink()
    printed = []
    resumed = run_neural_experiment(
        tiny_bc_config, tmp_path, resume=True, progress=False, echo=printed.append
    )
    assert resumed == summary
    assert any("reusing finished unit(s) lstm_n2, oracle_shs_n2, poshs_n2" in p for p in printed)
    assert (tmp_path / "exp_b" / "units" / "without_shs_n2.npz").exists()  # recomputed


def test_the_summary_is_recomputed_from_the_unit_arrays(tiny_bc_run):
    out, summary, _ = tiny_bc_run
    folder = out / "exp_b"
    for shs in ("lstm", "poshs"):
        unit = unit_arrays(folder, f"{shs}_n2")
        test = unit["phase"][0] == 1
        scores = [
            hand_scores(unit["occupant"][s, test].tolist(), unit["predicted"][s, test].tolist(), 2)
            for s in range(unit["occupant"].shape[0])
        ]
        accuracy, f1 = (np.array([seed[i] for seed in scores]) for i in (0, 1))
        cell = summary[shs]["2"]
        assert cell["mean_accuracy"]["mean"] == pytest.approx(accuracy.mean(), rel=SAME_SUM)
        assert cell["mean_f1"]["mean"] == pytest.approx(f1.mean(), rel=SAME_SUM)
    for shs in ("lstm", "poshs", "oracle_shs"):
        unit = unit_arrays(folder, f"{shs}_n2")
        test = unit["phase"][0] == 1
        for block, name in (("rewards", "occupant_reward"), ("th_steps", "th_steps")):
            expected = unit[name][:, test].astype(np.float64).mean()
            assert summary[block]["2"][shs]["mean"] == pytest.approx(expected, rel=SAME_SUM)
    alone = unit_arrays(folder, "without_shs_n2")
    expected = alone["occupant_reward"].astype(np.float64).mean()
    assert summary["rewards"]["2"]["without_shs"]["mean"] == pytest.approx(expected, rel=SAME_SUM)
    lstm = unit_arrays(folder, "lstm_n2")
    training_loss = lstm["loss"][:, lstm["phase"][0] == 0]
    expected_loss = np.round(training_loss.astype(np.float64).mean(0), 5)  # as curves are stored
    np.testing.assert_array_equal(summary["loss"]["2"]["mean"], expected_loss)


def test_the_oracle_is_the_ceiling_of_the_poshs_on_every_seed(tiny_bc_config, tiny_bc_run):
    """The oracle of the POSHS unit (true TH distributions, exact posterior) against the POSHS on
    the same test episodes: the ceiling in expectation, not on each finite sample, so the POSHS
    may lead by luck by one test episode (1 / (N · episodes)). Not against the LSTM: an applied
    SHS shapes its own test episodes (where it moves TH the occupant settles), so the LSTM's are
    other episodes."""
    out, _, _ = tiny_bc_run
    one_episode = 1 / (2 * tiny_bc_config.test_episodes)
    oracle_unit = unit_arrays(out / "exp_b", "poshs_n2")
    test = oracle_unit["phase"][0] == 1
    for shs in ("poshs",):
        unit = unit_arrays(out / "exp_b", f"{shs}_n2")
        shs_test = unit["phase"][0] == 1
        for s in range(unit["occupant"].shape[0]):
            true = oracle_unit["occupant"][s, test].tolist()
            oracle, _ = hand_scores(true, oracle_unit["oracle_predicted"][s].tolist(), 2)
            ours, _ = hand_scores(
                unit["occupant"][s, shs_test].tolist(), unit["predicted"][s, shs_test].tolist(), 2
            )
            assert np.mean(oracle) >= np.mean(ours) - one_episode, (shs, s)


def test_the_report_of_a_tiny_run_has_the_oracle_column_and_the_shares(tiny_bc_run, tmp_path):
    out, summary, _ = tiny_bc_run
    shutil.copytree(out / "exp_b", tmp_path / "exp_b", ignore=shutil.ignore_patterns("units"))
    text = write_report(tmp_path).read_text()
    row = next(line for line in text.splitlines() if line.startswith("| 2 | ") and "284)" in line)
    oracle = format_interval(summary["rewards"]["2"]["oracle_shs"], 1)
    for shs in ("poshs", "lstm"):
        assert f"; share {format_interval(summary['gain_share']['2'][shs], 2)} |" in row
    assert row.endswith(f"| — (paper 293) | {oracle} |")  # no Transformer: no exp_c


def test_the_cli_refuses_a_config_of_the_other_network(capsys):
    code = main(["reproduce", "exp-c", "--config", str(DEFAULT_CONFIGS["lstm"]), "--seeds", "1"])
    assert code == 2
    assert "neural.network = 'lstm'" in capsys.readouterr().err


def test_the_cli_help_lists_the_outputs(capsys):
    with pytest.raises(SystemExit):
        main(["reproduce", "exp-b", "--help"])
    text = capsys.readouterr().out
    for name in ("summary.json", "table1_lstm.csv", "fig4_th_steps.png", "fig5_loss.png"):
        assert name in text


@pytest.mark.slow
def test_experiment_c_interrupted_before_its_network_resumes_to_the_same_summary(tmp_path):
    """Experiment C (Transformer) interrupted after its other units: the Transformer's
    unit, recomputed on resume, gives the same summary as the uninterrupted run."""
    config = NeuralExperimentConfig(
        seeds=1,
        train_episodes=TINY_TRAIN_EPISODES,
        test_episodes=TINY_TEST_EPISODES,
        poshs_train_episodes=20,
        occupant_counts=(2,),
        neural=NeuralShsConfig(network="transformer"),
    )
    quiet = {"progress": False, "echo": lambda _: None}
    uninterrupted = run_neural_experiment(config, tmp_path / "full", **quiet)
    shutil.copytree(tmp_path / "full", tmp_path / "resumed")
    (tmp_path / "resumed" / "exp_c" / "units" / "transformer_n2.npz").unlink()
    (tmp_path / "resumed" / "exp_c" / "summary.json").unlink()
    printed = []
    resumed = run_neural_experiment(
        config, tmp_path / "resumed", resume=True, progress=False, echo=printed.append
    )
    assert resumed == uninterrupted
    reused = "reusing finished unit(s) oracle_shs_n2, poshs_n2, without_shs_n2"
    assert any(reused in p for p in printed)


def test_gains_shares_and_worst_cells_are_recomputed_from_the_unit_arrays(
    tiny_bc_config, tiny_bc_run
):
    """Episode by episode from the saved units (one seed: the intervals' means are the seed's)."""
    out, summary, _ = tiny_bc_run
    folder, letters = out / "exp_b", tiny_bc_config.letters[:2]
    alone = unit_arrays(folder, "without_shs_n2")["occupant_reward"][0]  # (occupant, episode)
    without = hand_mean(alone.ravel())
    units = {shs: unit_arrays(folder, f"{shs}_n2") for shs in ("poshs", "lstm", "oracle_shs")}
    gains = {}
    for shs, unit in units.items():
        test = unit["phase"][0] == 1
        rewards, occupants = unit["occupant_reward"][0, test], unit["occupant"][0, test]
        gains[shs] = hand_mean(rewards) - without
        assert summary["reward_gain"]["2"][shs]["mean"] == pytest.approx(gains[shs], rel=SAME_SUM)
        cells = {
            letters[i]: hand_mean([r for r, o in zip(rewards, occupants, strict=True) if o == i])
            - hand_mean(alone[i])
            for i in range(2)
        }
        worst = min(cells, key=cells.get)
        cell = summary["worst_occupant_cell"]["2"][shs]
        assert (cell["occupant"], cell["seed"]) == (worst, 0)
        assert cell["reward_difference"] == pytest.approx(cells[worst], rel=SAME_SUM)
    assert gains["oracle_shs"] > 0  # the oracle helps: every share below is defined
    for shs in ("poshs", "lstm"):
        share = gains[shs] / gains["oracle_shs"]
        assert summary["gain_share"]["2"][shs]["mean"] == pytest.approx(share, rel=SAME_SUM)


# -- Table 2's gains on hand-made arrays -----------------------------------------------------

# Two seeds (3 and 7), occupants a and b. Test rewards with an SHS, 4 episodes per seed, and who
# was home; the same occupants alone, 2 episodes each (seed, occupant, episode).
REWARD = np.array([[290.0, 288.0, 292.0, 286.0], [285.0, 289.0, 291.0, 287.0]])
OCCUPANT = np.array([[0, 1, 0, 1], [1, 0, 1, 0]])
ALONE = np.array([[[286.0, 288.0], [288.0, 288.0]], [[290.0, 290.0], [284.0, 286.0]]])
# With the SHS: seed 3, a (290 + 292) / 2 = 291, b 287; seed 7, a (289 + 287) / 2 = 288, b 288.
# Alone: seed 3, a 287, b 288; seed 7, a 290, b 285. Differences: seed 3 a +4, b −1; seed 7 a −2,
# b +3: the worst cell is seed 7, occupant a, −2.


def test_the_worst_occupant_cell_is_the_smallest_paired_difference():
    cell = worst_occupant_cell(REWARD, OCCUPANT, ALONE, [3, 7], ("a", "b"))
    assert cell == {"reward_difference": -2.0, "seed": 7, "occupant": "a"}  # exact: integers
    flat = worst_occupant_cell(REWARD, OCCUPANT, ALONE.reshape(2, 4), [3, 7], ("a", "b"))
    assert flat == cell  # occupant-major (seeds, n · episodes) reads the same


def test_gains_and_shares_are_paired_by_seed():
    rewards = {
        "without_shs": np.array([286.0, 284.0]),
        "poshs": np.array([289.0, 285.0]),
        "lstm": np.array([286.0, 286.0]),
        "oracle_shs": np.array([290.0, 286.0]),
    }
    gains = reward_gains(rewards)  # exact below: whole numbers, halves and quarters
    assert {shs: g.tolist() for shs, g in gains.items()} == {
        "poshs": [3.0, 1.0],
        "lstm": [0.0, 2.0],
        "oracle_shs": [4.0, 2.0],
    }
    shares = gain_shares(gains)
    assert {shs: g.tolist() for shs, g in shares.items()} == {
        "poshs": [0.75, 0.5],
        "lstm": [0.0, 1.0],
    }
    # the mean of the seeds' shares, not the share of the mean gains (2 / 3 and 1 / 3)
    assert interval_summary(shares["poshs"])["mean"] == 0.625
    assert interval_summary(shares["lstm"])["mean"] == 0.5


def test_no_share_without_the_oracle_or_where_it_gains_nothing():
    rewards = {"without_shs": np.array([286.0, 284.0]), "poshs": np.array([289.0, 285.0])}
    assert gain_shares(reward_gains(rewards)) == {}
    assert reward_gains({"poshs": np.array([289.0, 285.0])}) == {}
    rewards["oracle_shs"] = np.array([290.0, 284.0])  # no gain on the second seed
    assert gain_shares(reward_gains(rewards)) == {}


# ----------------------------------------------------------------------------------------------
# The acting-rules comparison (experiments.acting_rules) on the tiny Experiment B


# Two of the rules (each rule is a POSHS compiled apart): the earlier gates and the default.
SOME_RULES = selected_rules([0, 4])


@pytest.fixture(scope="module")
def acting_rules_run(tiny_bc_config, tiny_bc_run):
    """(its folder, summary) of the acting-rules experiment beside the tiny Experiment B."""
    out, _, _ = tiny_bc_run
    config = dataclasses.replace(tiny_bc_config, workers=1)
    experiment = acting_rules_experiment(config, SOME_RULES)
    summary = run_experiment(experiment, config, out, progress=False, echo=lambda line: None)
    return out / FOLDER, summary


def test_rules_are_chosen_by_number_in_the_tables_order():
    assert SOME_RULES == ("gates, shadow training (before)", "expected gain (default)")
    assert selected_rules([4, 0]) == SOME_RULES
    assert selected_rules(None) == tuple(RULES)
    for numbers in ([], [5], [1, 1], [-1]):
        with pytest.raises(ValueError, match=r"acting rules .*: distinct numbers among 0 = "):
            selected_rules(numbers)
    with pytest.raises(ValueError, match=r"acting rules \['no such rule'\]: some of"):
        acting_rules_experiment(NeuralExperimentConfig(), ["no such rule"])


def test_the_command_line_refuses_a_rule_number_before_running(capsys):
    with pytest.raises(SystemExit) as done:
        acting_rules_main(["--rules", "7", "--seeds", "1"])
    assert done.value.code == 2
    error = capsys.readouterr().err
    assert "acting rules [7]: distinct numbers among 0 = 'gates, shadow training (before)'" in error


def test_the_default_rule_is_table_2s_poshs_and_shares_are_recomputed(
    tiny_bc_run, acting_rules_run
):
    """The default row's unit is Experiment B's POSHS cell, draw for draw; each rule's gain share
    is recomputed by hand from the unit arrays (one seed: no interval, the share itself)."""
    out, _, _ = tiny_bc_run
    folder, summary = acting_rules_run
    assert list(summary["rules"]) == list(SOME_RULES)
    table2 = unit_arrays(out / "exp_b", "poshs_n2")
    default = unit_arrays(folder, f"poshs_rule{list(RULES).index('expected gain (default)')}_n2")
    for name in ("occupant", "phase", "occupant_reward", "th_steps", "predicted"):
        np.testing.assert_array_equal(default[name], table2[name], err_msg=name)
    test = table2["phase"][0] == 1
    alone = hand_mean(unit_arrays(folder, "without_shs_n2")["occupant_reward"][0].ravel())
    oracle_unit = unit_arrays(folder, "oracle_shs_n2")
    oracle = hand_mean(oracle_unit["occupant_reward"][0, oracle_unit["phase"][0] == 1])
    for rule in SOME_RULES:  # a unit is named by its rule's number in RULES
        unit = unit_arrays(folder, f"poshs_rule{list(RULES).index(rule)}_n2")
        reward = hand_mean(unit["occupant_reward"][0, test])
        cell = summary["rules"][rule]["2"]
        assert cell["reward"]["mean"] == pytest.approx(reward, abs=1e-9)
        assert cell["gain_share"]["mean"] == pytest.approx((reward - alone) / (oracle - alone))
    gated = unit_arrays(folder, "poshs_rule0_n2")
    assert (gated["occupant_reward"] != default["occupant_reward"]).any()  # the rules differ
    rows = list(csv.DictReader((folder / "acting_rules.csv").open()))
    assert [row["rule"] for row in rows] == list(SOME_RULES)
