"""The markdown report: tables beside the paper, notable differences, figures, missing inputs.

Most tests write synthetic summaries in the documented format: ours are the paper's values moved
by a small offset (so ours and the paper's print differently, and nothing is notable), and single
cells are then pushed far from the paper. One test reads a real tiny Experiment A run.
"""

import json
import shutil

import numpy as np
import pytest

from experiments import report
from experiments.figures import grouped_bars_figure
from experiments.intervals import format_interval
from experiments.report import REPORT_NAME, TH_STEPS_FIGURE, write_report

OCCUPANTS = (2, 3, 4, 5)
INTERVAL_TEXT = "mean over seeds with a 95% Student-t interval, mean ± t(n−1) · s / √n"
SEEDS = [0, 1, 2, 3, 4]
# SPEC §8: the paper's Table 1 (mean accuracy, mean F1) and Table 2 (mean occupant reward).
PAPER_TABLE1 = {
    "poshs": {2: (0.98, 0.96), 3: (0.90, 0.90), 4: (0.76, 0.76), 5: (0.67, 0.68)},
    "lstm": {2: (0.94, 0.94), 3: (0.88, 0.88), 4: (0.70, 0.71), 5: (0.62, 0.63)},
    "transformer": {2: (0.95, 0.95), 3: (0.91, 0.87), 4: (0.76, 0.71), 5: (0.69, 0.67)},
}
PAPER_TABLE2 = {
    "without_shs": (284, 283, 283, 283),
    "poshs": (291, 291, 287, 286),
    "lstm": (290, 286, 284, 283),
    "transformer": (293, 291, 289, 283),
}
PAPER_PARAMETERS = {"lstm": 146256, "transformer": 193832, "poshs_5_occupants": 10125}
SCORE_OFFSET, SCORE_HALF = 0.01, 0.03  # ours = paper + 0.01 ± 0.03: printed apart, not notable
# Rewards: ours = paper + 0.5 ± 1.5, and without SHS 1 point below the paper so that every SHS
# stays above it (the paper's LSTM and Transformer only tie it at N = 5). The oracle SHS (not in
# the paper) gets the most, and each SHS a share of its gain (POSHS 0.85, the network 0.75).
REWARD_OFFSET, WITHOUT_SHS_OFFSET, REWARD_HALF = 0.5, -1.0, 1.5
ORACLE_REWARD, ORACLE_HALF = 294.0, 0.5
SHARES = {"poshs": 0.85, "network": 0.75}


def interval(mean, half):
    """A summary interval; ``half=None`` is a one-seed interval (no bounds)."""
    bounds = [None, None] if half is None else [mean - half, mean + half]
    return {"mean": mean, "ci95": bounds}


def identification(accuracy, f1, half=SCORE_HALF):
    return {
        "mean_accuracy": interval(accuracy, half),
        "mean_f1": interval(f1, half),
        "per_occupant": {},
        "declared_new_at_test": interval(0.02, 0.01),
    }


def paper_table1(method):
    return {
        str(n): {"mean_accuracy": a, "mean_f1": f} for n, (a, f) in PAPER_TABLE1[method].items()
    }


def near_paper(method):
    """Identification cells of ``method`` at the paper's values plus the small offset."""
    return {
        str(n): identification(a + SCORE_OFFSET, f + SCORE_OFFSET)
        for n, (a, f) in PAPER_TABLE1[method].items()
    }


def exp_a_summary():
    return {
        "interval": INTERVAL_TEXT,
        "seeds": SEEDS,
        "poshs": near_paper("poshs"),
        "oracle": {str(n): identification(0.99, 0.97) for n in OCCUPANTS},
        "poshs_d050": {"2": identification(0.93, 0.92)},
        "oracle_d050": {"2": identification(0.96, 0.95)},
        "paper": {
            "table1_poshs": paper_table1("poshs"),
            "parameters": {"poshs_5_occupants": 10125},
        },
        "parameters": {"poshs_2_occupants": 4050, "poshs_5_occupants": 10125},
        "roc_new_occupant": {
            "units": ["poshs_n2"],
            "jsd": {"auc_pooled": 0.9425, "auc_per_unit": {"poshs_n2": 0.9425}},
            "bayes": {"auc_pooled": 0.9399, "auc_per_unit": {"poshs_n2": 0.9399}},
        },
    }


def neural_summary(network, parameters):
    """Experiment B (``"lstm"``) or C (``"transformer"``) in the runners' format."""
    shs = ("without_shs", "poshs", network, "oracle_shs")
    offsets = {"without_shs": WITHOUT_SHS_OFFSET, "poshs": REWARD_OFFSET, network: REWARD_OFFSET}
    return {
        "interval": INTERVAL_TEXT,
        "seeds": SEEDS,
        "network": network,
        network: near_paper(network),
        "poshs": near_paper("poshs"),
        "rewards": {
            str(n): {
                **{s: interval(PAPER_TABLE2[s][i] + offsets[s], REWARD_HALF) for s in shs[:3]},
                "oracle_shs": interval(ORACLE_REWARD, ORACLE_HALF),
            }
            for i, n in enumerate(OCCUPANTS)
        },
        "gain_share": {
            str(n): {
                "poshs": interval(SHARES["poshs"], 0.05),
                network: interval(SHARES["network"], 0.05),
            }
            for n in OCCUPANTS
        },
        "th_steps": {
            str(n): {s: interval(6.0 + j + 0.1 * n, 0.4) for j, s in enumerate(shs)}
            for n in OCCUPANTS
        },
        "loss": {},
        "parameters": {network: parameters, "poshs_5_occupants": 10125},
        "paper": {
            "table1": {network: paper_table1(network)},
            "table2": {
                str(n): {s: values[i] for s, values in PAPER_TABLE2.items()}
                for i, n in enumerate(OCCUPANTS)
            },
            "parameters": PAPER_PARAMETERS,
        },
    }


def write_summaries(folder, **summaries):
    for experiment, summary in summaries.items():
        (folder / experiment).mkdir(parents=True, exist_ok=True)
        (folder / experiment / "summary.json").write_text(json.dumps(summary))


def all_three():
    return {
        "exp_a": exp_a_summary(),
        "exp_b": neural_summary("lstm", 146672),
        "exp_c": neural_summary("transformer", 190000),
    }


def report_of(folder, **summaries):
    write_summaries(folder, **summaries)
    path = write_report(folder)
    assert path == folder / REPORT_NAME
    return path.read_text()


def section(text, title):
    """The lines of the section headed ``## title``, up to the next section."""
    lines = text.split("\n## " + title + "\n", 1)[1].split("\n## ", 1)[0].splitlines()
    return [line for line in lines if line]


def bullets(text, title):
    return [line.removeprefix("- ") for line in section(text, title) if line.startswith("- ")]


# -- formatting ------------------------------------------------------------------------------


def test_an_interval_prints_its_mean_and_bounds():
    assert format_interval({"mean": 0.861, "ci95": [0.7423, 0.9781]}, 2) == "0.86 [0.74, 0.98]"
    assert format_interval({"mean": 283.66, "ci95": [279.51, 287.92]}, 1) == "283.7 [279.5, 287.9]"


def test_one_seed_prints_the_mean_alone_and_a_missing_cell_a_dash():
    assert format_interval(interval(0.5, None), 2) == "0.50"
    assert format_interval(None, 2) == "—"


# -- tables ----------------------------------------------------------------------------------


def test_table1_puts_every_method_beside_the_paper(tmp_path):
    text = report_of(tmp_path, **all_three())
    table = section(text, "Table 1: identification")
    assert "| N | POSHS | LSTM | Transformer | oracle |" in table
    accuracy_rows, f1_rows = (
        [line for line in table[table.index(name) :] if line.startswith("| 2 ")][0]
        for name in ("Mean accuracy:", "Mean F1:")
    )
    assert accuracy_rows == (
        "| 2 | 0.99 [0.96, 1.02] (paper 0.98) | 0.95 [0.92, 0.98] (paper 0.94) "
        "| 0.96 [0.93, 0.99] (paper 0.95) | 0.99 [0.96, 1.02] |"
    )
    assert f1_rows == (
        "| 2 | 0.97 [0.94, 1.00] (paper 0.96) | 0.95 [0.92, 0.98] (paper 0.94) "
        "| 0.96 [0.93, 0.99] (paper 0.95) | 0.97 [0.94, 1.00] |"
    )
    assert "| 5 | 0.68 [0.65, 0.71] (paper 0.67) | 0.63 [0.60, 0.66] (paper 0.62) " in text


def test_table2_and_th_steps_take_each_shs_from_its_experiment(tmp_path):
    text = report_of(tmp_path, **all_three())
    table = section(text, "Table 2: mean occupant reward")
    assert "| N | without SHS | POSHS | LSTM | Transformer | oracle SHS |" in table
    assert (
        "| 2 | 283.0 [281.5, 284.5] (paper 284) "
        "| 291.5 [290.0, 293.0] (paper 291); share 0.85 [0.80, 0.90] "
        "| 290.5 [289.0, 292.0] (paper 290); share 0.75 [0.70, 0.80] "
        "| 293.5 [292.0, 295.0] (paper 293); share 0.75 [0.70, 0.80] "
        "| 294.0 [293.5, 294.5] |"
    ) in table
    # exp_b gives without SHS 6.2, POSHS 7.2, LSTM 8.2, the oracle 9.2 at N = 2; exp_c the
    # Transformer's 8.2
    assert (
        "| 2 | 6.2 [5.8, 6.6] | 7.2 [6.8, 7.6] | 8.2 [7.8, 8.6] | 8.2 [7.8, 8.6] | 9.2 [8.8, 9.6] |"
    ) in section(text, "TH-setting steps (Fig. 4)")


def test_the_oracle_comes_from_exp_b_and_each_share_from_its_own_experiment(tmp_path):
    summaries = all_three()
    exp_c = summaries["exp_c"]
    exp_c["rewards"]["2"]["oracle_shs"] = interval(292.2, 0.1)
    exp_c["gain_share"]["2"]["poshs"] = interval(0.44, 0.01)
    exp_c["gain_share"]["2"]["transformer"] = interval(0.65, 0.05)
    table = section(report_of(tmp_path, **summaries), "Table 2: mean occupant reward")
    row = next(line for line in table if line.startswith("| 2 "))
    assert row.endswith("(paper 293); share 0.65 [0.60, 0.70] | 294.0 [293.5, 294.5] |")
    assert "share 0.85 [0.80, 0.90]" in row and "0.44" not in row and "292.2" not in row


def test_summaries_from_before_the_oracle_leave_its_column_and_the_shares_empty(
    tmp_path, monkeypatch
):
    """Old run folders: their summaries have no ``oracle_shs`` and no ``gain_share``."""
    summaries = all_three()
    for name in ("exp_b", "exp_c"):
        del summaries[name]["gain_share"]
        for block in ("rewards", "th_steps"):
            for row in summaries[name][block].values():
                del row["oracle_shs"]
    drawn = []
    monkeypatch.setattr(report, "save_figure", lambda figure, path: drawn.append(figure))
    table = section(report_of(tmp_path, **summaries), "Table 2: mean occupant reward")
    assert (
        "| 2 | 283.0 [281.5, 284.5] (paper 284) | 291.5 [290.0, 293.0] (paper 291) "
        "| 290.5 [289.0, 292.0] (paper 290) | 293.5 [292.0, 295.0] (paper 293) | — |"
    ) in table
    assert not any("share" in line for line in table if line.startswith("| "))
    (figure,) = drawn
    legend = [t.get_text() for t in figure.legends[0].get_texts()]
    assert legend == ["without SHS", "POSHS", "LSTM", "Transformer"]


def test_fig4_of_every_shs_draws_the_oracle_beside_the_others(tmp_path, monkeypatch):
    drawn = []
    monkeypatch.setattr(report, "save_figure", lambda figure, path: drawn.append(figure))
    report_of(tmp_path, **all_three())
    (figure,) = drawn
    legend = [t.get_text() for t in figure.legends[0].get_texts()]
    assert legend == ["without SHS", "POSHS", "LSTM", "Transformer", "oracle SHS"]
    heights = [patch.get_height() for patch in figure.axes[0].patches]
    # bars by SHS, then N: the oracle's last, 9 + 0.1 N; exact up to the float sum 9.0 + 0.1 N
    np.testing.assert_allclose(heights[-4:], [9.2, 9.3, 9.4, 9.5], rtol=1e-15)


def test_without_shs_and_poshs_come_from_exp_b_when_both_neural_runs_exist(tmp_path):
    summaries = all_three()
    summaries["exp_c"]["rewards"]["2"]["without_shs"] = interval(250.0, 1.0)
    text = report_of(tmp_path, **summaries)
    assert "| 2 | 283.0 [281.5, 284.5] (paper 284) |" in text
    assert "250.0" not in text


def test_only_exp_c_fills_without_shs_poshs_and_the_transformer(tmp_path):
    text = report_of(tmp_path, exp_a=exp_a_summary(), exp_c=neural_summary("transformer", 190000))
    assert (
        "| 2 | 283.0 [281.5, 284.5] (paper 284) "
        "| 291.5 [290.0, 293.0] (paper 291); share 0.85 [0.80, 0.90] | — (paper 290) "
        "| 293.5 [292.0, 295.0] (paper 293); share 0.75 [0.70, 0.80] | 294.0 [293.5, 294.5] |"
    ) in text  # exp_c's paper block holds all of Table 2, so the LSTM's paper value shows
    assert "| 2 | 0.99 [0.96, 1.02] (paper 0.98) | — | 0.96 [0.93, 0.99] (paper 0.95) |" in text
    assert "Not found (their cells are empty): exp_b/summary.json." in text


def test_without_neural_runs_table2_says_not_run_and_no_fig4_is_drawn(tmp_path):
    text = report_of(tmp_path, exp_a=exp_a_summary())
    expected = "Not run: neither exp_b/summary.json nor exp_c/summary.json was found."
    assert section(text, "Table 2: mean occupant reward")[-1] == expected
    assert section(text, "TH-setting steps (Fig. 4)")[-1] == expected
    assert "| 3 | 0.91 [0.88, 0.94] (paper 0.90) | — | — | 0.99 [0.96, 1.02] |" in text
    assert not (tmp_path / TH_STEPS_FIGURE).exists()
    assert TH_STEPS_FIGURE not in text


def test_variants_roc_and_parameters(tmp_path):
    text = report_of(tmp_path, **all_three())
    assert section(text, "Experiment A variants")[-1] == (
        "| `poshs_d050` | 2 | 0.93 [0.90, 0.96] | 0.92 [0.89, 0.95] | 0.96 [0.93, 0.99] "
        "| 0.95 [0.92, 0.98] | 0.02 [0.01, 0.03] |"
    )
    roc = section(text, "New-occupant detection (ROC AUC)")
    assert roc[-2:] == ["| `poshs_n2` | 0.943 | 0.940 |", "| pooled | 0.943 | 0.940 |"]
    assert section(text, "Parameters")[2:] == [
        "| POSHS, 2 occupants | 4,050 | — |",
        "| POSHS, 5 occupants | 10,125 | 10,125 |",
        "| LSTM | 146,672 | 146,256 |",
        "| Transformer | 190,000 | 193,832 |",
    ]


def test_the_header_names_seeds_interval_and_what_was_read(tmp_path):
    summaries = all_three()
    summaries["exp_c"]["seeds"] = [0, 2]
    text = report_of(tmp_path, **summaries)
    assert "Seeds: exp_a, exp_b: 0–4 (5 seeds); exp_c: 0, 2 (2 seeds)." in text
    assert f"Our values: {INTERVAL_TEXT}, written `mean [low, high]`" in text
    assert "Summaries read: exp_a/summary.json, exp_b/summary.json, exp_c/summary.json." in text
    assert "Not found" not in text


def test_the_header_names_the_occupant_model_of_each_experiment(tmp_path):
    summaries = all_three()
    for name in ("exp_a", "exp_b"):
        summaries[name]["occupant_model"] = {"model": "default", "clothing_spread": 0.1}
    summaries["exp_c"]["occupant_model"] = {"model": "paper", "clothing_spread": 0.0}
    text = report_of(tmp_path, **summaries)
    assert (
        "Occupant model: exp_a, exp_b: default, clothing ± 0.1 clo per day; "
        "exp_c: paper, the same clothing every day." in text
    )
    del summaries["exp_c"]["occupant_model"]
    assert "exp_c: not recorded." in report_of(tmp_path, **summaries)


# -- notable differences ---------------------------------------------------------------------


def test_nothing_is_notable_when_every_cell_is_near_the_paper(tmp_path):
    text = report_of(tmp_path, **all_three())
    assert bullets(text, "Notable differences") == []
    assert section(text, "Notable differences")[-1] == "None."


def test_notable_differences_name_each_far_cell_and_only_those(tmp_path):
    summaries = all_three()
    exp_a, exp_b, exp_c = summaries["exp_a"], summaries["exp_b"], summaries["exp_c"]
    exp_b["lstm"]["3"]["mean_accuracy"] = interval(0.70, 0.05)  # paper 0.88, outside
    exp_c["transformer"]["4"]["mean_f1"] = interval(0.80, 0.15)  # paper 0.71, inside
    exp_a["poshs"]["4"]["mean_accuracy"] = interval(0.81, 0.03)  # exactly 0.05 away: not notable
    exp_a["poshs"]["5"]["mean_accuracy"] = interval(0.86, None)  # one seed
    exp_a["oracle"]["2"]["mean_accuracy"] = interval(0.50, 0.03)  # the oracle has no paper value
    exp_b["rewards"]["2"]["lstm"] = interval(286.0, 1.0)  # paper 290, outside
    exp_b["rewards"]["3"]["without_shs"] = interval(286.5, 4.0)  # paper 283, inside
    exp_b["rewards"]["3"]["lstm"] = interval(286.5, 1.5)  # ties without SHS: not above it
    text = report_of(tmp_path, **summaries)
    assert bullets(text, "Notable differences") == [
        "Table 1, POSHS, N = 5, accuracy: ours 0.86 is 0.19 above the paper's 0.67; "
        "one seed, so no interval to hold the paper's value.",
        "Table 1, LSTM, N = 3, accuracy: ours 0.70 [0.65, 0.75] is 0.18 below the paper's "
        "0.88; the paper's value lies outside our 95% interval.",
        "Table 1, Transformer, N = 4, F1: ours 0.80 [0.65, 0.95] is 0.09 above the paper's "
        "0.71; the paper's value lies inside our 95% interval.",
        "Table 2, LSTM, N = 2, mean occupant reward: ours 286.0 [285.0, 287.0] is 4.0 below "
        "the paper's 290; the paper's value lies outside our 95% interval.",
        "Table 2, without SHS, N = 3, mean occupant reward: ours 286.5 [282.5, 290.5] is 3.5 "
        "above the paper's 283; the paper's value lies inside our 95% interval.",
        "Table 2, N = 3: LSTM's mean reward 286.5 [285.0, 288.0] is not above without SHS's "
        "286.5 [282.5, 290.5] (difference +0.0).",
    ]


def test_an_shs_below_the_home_without_one_is_listed(tmp_path):
    summaries = all_three()
    summaries["exp_c"]["rewards"]["5"]["transformer"] = interval(281.5, 1.5)  # 1.5 from paper
    text = report_of(tmp_path, **summaries)
    assert bullets(text, "Notable differences") == [
        "Table 2, N = 5: Transformer's mean reward 281.5 [280.0, 283.0] is not above "
        "without SHS's 282.0 [280.5, 283.5] (difference -0.5)."
    ]


# -- figures ---------------------------------------------------------------------------------


def test_figures_that_exist_are_linked_relative_to_the_report(tmp_path):
    write_summaries(tmp_path, **all_three())
    for name in ("exp_a/fig2_training_accuracy.png", "exp_b/fig5_loss.png"):
        (tmp_path / name).write_bytes(b"png")
    text = write_report(tmp_path).read_text()
    assert bullets(text, "Figures") == [
        "Fig. 2: identification accuracy per training episode: "
        "[exp_a/fig2_training_accuracy.png](exp_a/fig2_training_accuracy.png)",
        "Fig. 5a: LSTM training loss: [exp_b/fig5_loss.png](exp_b/fig5_loss.png)",
        f"Fig. 4, every SHS (drawn by this report): [{TH_STEPS_FIGURE}]({TH_STEPS_FIGURE})",
    ]
    assert f"![Fig. 4, every SHS]({TH_STEPS_FIGURE})" in text
    assert (tmp_path / TH_STEPS_FIGURE).read_bytes().startswith(b"\x89PNG")
    assert str(tmp_path) not in text  # links are relative, so the folder can move


def test_grouped_bars_draw_one_bar_per_label_and_group_with_its_interval():
    bars = {
        "POSHS": np.array([[6.0, 5.5, 6.5], [7.0, np.nan, np.nan]]),
        "LSTM": np.array([[8.0, 7.0, 9.0], [np.nan] * 3]),
    }
    figure = grouped_bars_figure(["N = 2", "N = 3"], bars, xlabel="occupants", ylabel="steps")
    axes = figure.axes[0]
    heights = [patch.get_height() for patch in axes.patches]
    np.testing.assert_array_equal(heights, [6.0, 7.0, 8.0, np.nan])  # exact: copied values
    assert [t.get_text() for t in axes.get_xticklabels()] == ["N = 2", "N = 3"]
    assert [t.get_text() for t in figure.legends[0].get_texts()] == ["POSHS", "LSTM"]


def test_grouped_bars_reject_a_wrong_shape():
    with pytest.raises(ValueError, match=r"bars\['POSHS'\] of shape \(2,\): expected \(2, 3\)"):
        grouped_bars_figure(["2", "3"], {"POSHS": np.array([1.0, 2.0])}, xlabel="", ylabel="")


# -- errors ----------------------------------------------------------------------------------


@pytest.mark.parametrize("make", [lambda path: None, lambda path: path.mkdir()])
def test_a_folder_without_summaries_is_an_error_naming_it(tmp_path, make):
    folder = tmp_path / "runs"
    make(folder)
    with pytest.raises(ValueError, match=rf"{folder}: no experiment summary found"):
        write_report(folder)
    assert not (folder / REPORT_NAME).exists()


@pytest.mark.parametrize(
    ("content", "message"),
    [("{not json", "not a valid JSON summary"), ("[1, 2]", "expected a JSON object, found list")],
)
def test_a_malformed_summary_is_an_error_naming_the_file(tmp_path, content, message):
    write_summaries(tmp_path, exp_a=exp_a_summary())
    (tmp_path / "exp_b").mkdir()
    (tmp_path / "exp_b" / "summary.json").write_text(content)
    with pytest.raises(ValueError, match=rf"{tmp_path / 'exp_b' / 'summary.json'}: {message}"):
        write_report(tmp_path)
    assert not (tmp_path / REPORT_NAME).exists()


# -- a real run ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("experiment", "content", "message"),
    [
        (
            "exp_a",
            {},
            "holds no results .none of poshs, oracle has entries.; rerun 'bayes-home "
            "reproduce exp-a'",
        ),
        ("exp_b", {"poshs": {}, "seeds": [0]}, "holds no results"),
        ("exp_c", {"rewards": [1]}, "'rewards' must be a JSON object, found list"),
    ],
)
def test_a_summary_without_results_is_an_error_naming_the_file(
    tmp_path, experiment, content, message
):
    """Case 8: an empty summary is refused instead of giving a report of dashes."""
    write_summaries(tmp_path, **{experiment: content})
    path = tmp_path / experiment / "summary.json"
    with pytest.raises(ValueError, match=rf"{path}: {message}"):
        write_report(tmp_path)
    assert not (tmp_path / "report.md").exists()


def test_the_report_of_a_tiny_experiment_a_run(tiny_run, tmp_path):
    folder, summary, _ = tiny_run
    shutil.copytree(folder, tmp_path / "exp_a", ignore=shutil.ignore_patterns("units"))
    text = write_report(tmp_path).read_text()
    cell = format_interval(summary["poshs"]["2"]["mean_accuracy"], 2)
    oracle = format_interval(summary["oracle"]["2"]["mean_accuracy"], 2)
    assert f"| 2 | {cell} (paper 0.98) | — | — | {oracle} |" in text
    assert "Seeds: 0 (1 seed)." in text
    assert "`poshs_d050` | 2 |" in text
    assert "[exp_a/fig3_belief.png](exp_a/fig3_belief.png)" in text
