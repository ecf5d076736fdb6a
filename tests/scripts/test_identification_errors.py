"""scripts/identification_errors.py: its shares recomputed by hand on a hand-made unit, its
score step against the library's divergence, its listing and its errors."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from bayes_home.config import HomeConfig
from inference.divergences import preference_divergence
from models import Preferences

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "identification_errors.py"
SPEC = importlib.util.spec_from_file_location("identification_errors", SCRIPT)
identification_errors = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(identification_errors)

STEP_12D = identification_errors.score_step(3)


def test_one_pair_on_another_cell_scores_one_step():
    """The POSHS's divergence on the home's grid (Algorithm 1 on its cells, mean over the six
    observed pairs) between point masses that differ in one pair by one cell is one step."""
    grid = HomeConfig().grid.reading_grid()
    entry = np.array([[25.0, 50.0], [22.0, 50.0], [22.0, 50.0]])
    episode = entry.copy()
    episode[1, 0] = 23.0  # activity 1's temperature a cell up
    zeros = np.zeros_like(entry)
    score = preference_divergence(
        Preferences(mean=episode, std=zeros),
        Preferences(mean=entry, std=zeros),
        np.array([20, 20, 20]),
        grid=grid,
    )
    assert float(score) == pytest.approx(STEP_12D, abs=1e-5)  # float32 arithmetic
    assert STEP_12D == pytest.approx(np.sqrt(np.log(2.0)) / 6)


def test_score_levels_count_each_multiple_and_the_rest():
    scores = np.array([0.0, STEP_12D, 2 * STEP_12D, 0.05, STEP_12D + 1e-4])
    levels = identification_errors.score_levels(scores, STEP_12D)
    assert levels == {"0": 1, "1": 2, "2": 1, "other": 1}


def hand_unit():
    """Two seeds, each 2 training and 4 test episodes (test: occupants 0, 1, 0, 1)."""
    phase = np.array([[0, 0, 1, 1, 1, 1]] * 2)
    occupant = np.array([[0, 1, 0, 1, 0, 1]] * 2)
    predicted = np.array(
        [
            [0, 1, 0, -1, 1, 1],  # test: right, new, wrong (as 1), right
            [1, 1, 0, 1, 0, 0],  # test: right, right, right, wrong (as 0)
        ]
    )
    oracle = np.array([[0, 0, 0, 1], [0, 1, 1, 1]])  # test only: right, wrong, right, right …
    scores = np.array([[0.0, STEP_12D, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]], np.float32)
    return {
        "occupant": occupant,
        "phase": phase,
        "identified": np.where(predicted == -1, -1, predicted + 3),  # entries 3, 4: occupants 0, 1
        "predicted": predicted,
        "oracle_predicted": oracle,
        "jsd_known": scores,
    }


def test_shares_per_seed_by_hand():
    errors = identification_errors.identification_errors(hand_unit())
    np.testing.assert_allclose(errors["accuracy"], [0.5, 0.75])
    np.testing.assert_allclose(errors["oracle_accuracy"], [0.75, 0.75])
    np.testing.assert_allclose(errors["declared_new"], [0.25, 0.0])
    np.testing.assert_allclose(errors["wrong_known"], [0.25, 0.25])
    np.testing.assert_array_equal(errors["wrong_known_count"], [1, 1])
    # seed 0's wrong episode (occupant 0 as 1): the oracle says 0; seed 1's (1 as 0): it says 1
    np.testing.assert_array_equal(errors["oracle_right_on_wrong_known_count"], [1, 1])
    np.testing.assert_allclose(errors["gap"], [0.25, 0.0])
    np.testing.assert_allclose(errors["gap_if_new_were_right"], [0.0, 0.0])


RECORD = {
    "occupant_letters": ["a", "b"],
    "poshs": {"readings": "grid", "representation": "12d", "filter": {"grid": None}},
}


def saved(tmp_path, unit, record=RECORD, name="poshs_n2.npz"):
    path = tmp_path / name
    np.savez(path, record=json.dumps(record), code=json.dumps({}), **unit)
    return path


def test_the_listing_of_a_saved_unit(tmp_path, capsys):
    assert identification_errors.main([str(saved(tmp_path, hand_unit()))]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "poshs_n2 (N = 2, 2 seeds, 8 test episodes)"
    assert lines[1] == "  accuracy 0.625, oracle 0.750, gap +0.125"
    assert lines[2] == "  declared new 0.125; the gap were they identified right +0.000"
    assert lines[3].endswith("the oracle gets 2 of these 2 right")
    assert lines[4] == "  per seed: gap +0.250 / +0.000; declared new 0.250 / 0.000"
    assert lines[5].endswith("0 → 7, 1 → 1, other → 0; of those declared new: 1 → 1, other → 0")


def test_continuous_readings_list_no_score_steps(tmp_path, capsys):
    continuous = {**RECORD, "poshs": {**RECORD["poshs"], "readings": "continuous"}}
    assert identification_errors.main([str(saved(tmp_path, hand_unit(), continuous))]) == 0
    assert "JSD scores" not in capsys.readouterr().out


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda tmp: tmp / "missing.npz", "cannot be read"),
        (lambda tmp: (tmp / "log.csv").write_text("a,b\n") and tmp / "log.csv", "not a unit file"),
        (
            lambda tmp: saved(tmp, {"phase": np.zeros((1, 2))}, name="other.npz"),
            "not a POSHS unit (it has no occupant, identified, predicted",
        ),
    ],
    ids=["missing", "not an archive", "other arrays"],
)
def test_a_file_that_is_not_a_unit_is_named(tmp_path, capsys, make, message):
    path = make(tmp_path)
    assert identification_errors.main([str(path)]) == 2
    error = capsys.readouterr().err
    assert str(path) in error and message in error


def test_help_says_what_a_unit_is(capsys):
    with pytest.raises(SystemExit) as done:
        identification_errors.main(["--help"])
    assert done.value.code == 0
    assert "exp_a/units/" in capsys.readouterr().out


def test_settled_cells_per_activity_and_their_text():
    activity = np.array([0, 0, 1, 1, 1])
    temperature = np.array([19.0, 20.0, 22.0, 22.0, 23.0])
    humidity = np.full(5, 50.0)
    valid = np.array([False, True, True, False, True])
    cells = identification_errors.settled_cells(activity, temperature, humidity, valid)
    assert cells == (((20.0, 50.0),), ((22.0, 50.0), (23.0, 50.0)), ())
    assert identification_errors.cells_text(cells) == "20/50 | 22/50 + 23/50 | —"


def test_the_th_the_shs_saw_is_the_occupants_last_move_on():
    # incT then continue: the SHS saw index 4 (its own first move undone: none), then the
    # occupant's incT → 5, then 5 (it pressed incT there, logged 6), then 6
    grid = HomeConfig().grid  # 15 temperatures, 9 humidities
    before_t, before_h = identification_errors.th_before_shs(
        np.array([4, 5, 6, 6]), np.array([2, 2, 2, 2]),
        np.array([4, 4, 0, 4]), np.array([2, 0, 0, 0]), grid,
    )  # fmt: skip
    np.testing.assert_array_equal(before_t, [4, 5, 5, 6])
    np.testing.assert_array_equal(before_h, [2, 2, 2, 2])
    # a first step where the SHS pressed decH: the TH it saw is the logged one, one step up
    before_t, before_h = identification_errors.th_before_shs(
        np.array([4, 4]), np.array([2, 2]), np.array([3, 4]), np.array([0, 0]), grid
    )
    np.testing.assert_array_equal(before_h, [3, 2])
    np.testing.assert_array_equal(before_t, [4, 4])


def test_trace_of_a_declared_new_episode():
    """Two training episodes settle at 20 °C in activities 0 and 1; the test episode, declared
    new, settles at 21 °C in activity 1 after an SHS incT at 20 °C. Its press probability:
    belief ½ / ½ on entries that pressed incT there 3 and 7 times of 3 and 7 (prior 5):
    ½ (4 / 8) + ½ (8 / 12) = 0.5833."""
    from types import SimpleNamespace

    grid = HomeConfig().grid  # 15…29 °C by 1, 30…70 %RH by 5
    steps = 4
    log = SimpleNamespace(
        phase=np.array([0, 0, 1]),
        occupant=np.zeros(3, int),
        clothing=np.ones(3, int),
        declared_new=np.array([False, False, True]),
        activity=np.tile([0, 0, 1, 1], (3, 1)),
        temperature=np.array([[19, 20, 20, 20], [19, 20, 20, 20], [19, 20, 21, 21]], float),
        humidity=np.full((3, steps), 50.0),
        valid=np.tile([False, True, True, True], (3, 1)),
        shs_action=np.array([[4, 4, 4, 4], [4, 4, 4, 4], [4, 4, 0, 4]]),
        occupant_action=np.tile([2, 0, 0, 0], (3, 1)),
        belief=np.full((3, steps, 2), 0.5),
    )
    presses = np.zeros((2, 3, 15, 9, 5))
    presses[0, 1, 5, 4, 0] = 3.0  # entry 0 at activity 1, 20 °C, 50 %RH: incT 3 times
    presses[1, 1, 5, 4, 0] = 7.0
    pool = SimpleNamespace(active=np.array([True, True]), presses=presses)
    lines = identification_errors.trace_lines(3, log, pool, ("a",), grid, 5.0)
    assert lines == [
        "seed 3: test episode 0 (first of 1 declared new): occupant a, clothing level 1, "
        "settles at 20/50 | 21/50 | — (°C/%RH per activity)",
        "  its 2 training episodes in that outfit settle at 20/50 | 20/50 | — ×2",
        "  activity 1 differs; the SHS's moves there: incT at 20 °C / 50 %RH (p 0.5833, belief "
        "at most 0.50)",
    ]
    log.declared_new[:] = False
    assert identification_errors.trace_lines(3, log, pool, ("a",), grid, 5.0) == [
        "seed 3: no test episode declared new"
    ]


def test_an_unknown_cell_is_named_before_anything_runs(tmp_path):
    with pytest.raises(ValueError, match="poshs_n9: not a cell of the packaged Experiment A"):
        identification_errors.rerun_cell("poshs_n9", 1, tmp_path)


@pytest.mark.parametrize("flag", ["--trace", "--press-evidence"])
def test_a_cell_run_again_that_identifies_otherwise_is_refused(monkeypatch, capsys, tmp_path, flag):
    """--trace and --press-evidence run the cell again; if it does not identify as the saved
    unit did (other code, config or occupants), they say so and print nothing of the run."""
    from types import SimpleNamespace

    unit = hand_unit()
    otherwise = SimpleNamespace(log=SimpleNamespace(identified=unit["identified"] + 1))
    ran = []

    def rerun(name, n_seeds, folder):
        ran.append((name, n_seeds, folder))
        return identification_errors.Rerun(None, None, ("a", "b"), [0, 1], otherwise)

    monkeypatch.setattr(identification_errors, "rerun_cell", rerun)
    path = saved(tmp_path, unit)
    assert identification_errors.main([flag, "--occupants", str(tmp_path), str(path)]) == 2
    assert ran == [("poshs_n2", 2, tmp_path)]
    captured = capsys.readouterr()
    assert "poshs_n2: run again, the cell identifies otherwise than the saved unit" in captured.err
    assert "identifies as the saved unit" not in captured.out and "seed 0" not in captured.out
    assert "log evidence" not in captured.out


def test_press_evidence_reads_each_seeds_active_entries():
    """Per seed, the evidence of the active entries' counts only (a free slot's counts would
    change it), as differences from the configured prior's, and the weight they favour. The
    evidence itself is checked against scipy in tests/bayes_home/test_shs.py."""
    from types import SimpleNamespace

    from bayes_home.shs import press_log_evidence

    presses = np.zeros((2, 3, 2, 5))
    presses[0, 0, 0, 0], presses[0, 1, 1, 4] = 6.0, 9.0  # seed 0: one button per state
    presses[1, 0] = [[2, 2, 2, 2, 2], [1, 2, 1, 2, 1]]  # seed 1: mixed
    presses[1, 1, 0] = 40.0  # a free slot's leftovers
    active = np.array([[True, True, False], [True, False, False]])
    result = SimpleNamespace(state=SimpleNamespace(presses=presses, active=active))
    rerun = identification_errors.Rerun(
        SimpleNamespace(press_prior=1.0), None, "ab", [3, 4], result
    )
    weights = (0.2, 1.0, 5.0)
    lines = identification_errors.press_evidence_lines(rerun, weights)
    assert lines[0].startswith("press counts' log evidence (nats) against press_prior 1")
    for line, seed, counts in ((lines[1], 3, presses[0, :2]), (lines[2], 4, presses[1, :1])):
        own = float(press_log_evidence(counts, 1.0))
        differences = [float(press_log_evidence(counts, w)) - own for w in weights]
        best = weights[int(np.argmax(differences))]
        expected = " / ".join(f"{d:+.1f}" for d in differences)
        assert line == f"  seed {seed}: {expected}; most probable {best:g}"
    assert lines[1].endswith("most probable 0.2") and lines[2].endswith("most probable 5")
