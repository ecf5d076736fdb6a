"""scripts/neural_calibration.py: its listing of a calibration, checked on hand-made counts (the
run itself is Experiment B's or C's network cell, tested in tests/experiments)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "neural_calibration.py"
SPEC = importlib.util.spec_from_file_location("neural_calibration", SCRIPT)
neural_calibration = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(neural_calibration)


def test_rows_list_the_bins_with_proposals_and_their_probability():
    calibration = np.zeros((30, 2))
    calibration[0] = (0.0, 3.0)  # margin −1.0 … −0.9: 3 proposals, none matched
    calibration[12] = (6.0, 9.0)  # margin +0.2 … +0.3
    calibration[13] = (0.0, 0.01)  # decayed to almost nothing: left out
    probability = np.linspace(0.0, 1.0, 30)  # whatever the controller gave, listed as given
    starts = np.arange(30) * 0.1 - 1.0
    rows = neural_calibration.calibration_rows(calibration, probability, starts)
    assert [row[0] for row in rows] == pytest.approx([-1.0, 0.2])
    assert rows[0][1:] == pytest.approx((0.0, 3.0, probability[0]))
    assert rows[1][1:] == pytest.approx((6.0, 9.0, probability[12]))


def test_seed_lines_give_moves_per_phase():
    moves = np.array([0, 2, 4, 1, 3])
    phase = np.array([0, 0, 0, 1, 1])
    first, second = neural_calibration.seed_lines(3, moves, phase, [(0.2, 6.0, 9.0, 0.65)])
    assert first == "seed 3: moves per episode, training 2.00 (last 25: 2.00), test 2.00"
    assert second.endswith("[+0.2: 6.0/9.0 = 0.65]")


def test_help_names_the_occupants_folder(capsys):
    with pytest.raises(SystemExit) as done:
        neural_calibration.main(["--help"])
    assert done.value.code == 0
    assert "--occupants" in capsys.readouterr().out
