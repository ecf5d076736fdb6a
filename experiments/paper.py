"""The paper's reference numbers, in one place: Table 1, Table 2 and the parameter counts.

Every summary carries the numbers its tables are compared with (``summary["paper"]``), so that
the report can set ours beside the paper's without reading this module.
"""

from __future__ import annotations

from bayes_home.baselines.networks import PAPER_LSTM_PARAMETERS, PAPER_TRANSFORMER_PARAMETERS

__all__ = [
    "PAPER_PARAMETERS",
    "PAPER_POSHS_PARAMETERS_5_OCCUPANTS",
    "PAPER_TABLE1",
    "PAPER_TABLE2",
    "table1_cells",
]

# Paper, Table 1: mean accuracy and mean F1 over occupants, by method and N.
PAPER_TABLE1: dict[str, dict[int, tuple[float, float]]] = {
    "poshs": {2: (0.98, 0.96), 3: (0.90, 0.90), 4: (0.76, 0.76), 5: (0.67, 0.68)},
    "lstm": {2: (0.94, 0.94), 3: (0.88, 0.88), 4: (0.70, 0.71), 5: (0.62, 0.63)},
    "transformer": {2: (0.95, 0.95), 3: (0.91, 0.87), 4: (0.76, 0.71), 5: (0.69, 0.67)},
}
# Paper, Table 2: mean occupant reward by N and SHS.
PAPER_TABLE2: dict[int, dict[str, float]] = {
    2: {"without_shs": 284, "poshs": 291, "lstm": 290, "transformer": 293},
    3: {"without_shs": 283, "poshs": 291, "lstm": 286, "transformer": 291},
    4: {"without_shs": 283, "poshs": 287, "lstm": 284, "transformer": 289},
    5: {"without_shs": 283, "poshs": 286, "lstm": 283, "transformer": 283},
}
PAPER_POSHS_PARAMETERS_5_OCCUPANTS = 10_125  # paper, Section 5: POSHS parameters, 5 occupants
# Paper, Sections 4 and 5: parameters of each model (the networks' counts are kept beside the
# networks, bayes_home.baselines.networks, whose tests compare them with ours).
PAPER_PARAMETERS: dict[str, int] = {
    "lstm": PAPER_LSTM_PARAMETERS,
    "transformer": PAPER_TRANSFORMER_PARAMETERS,
    "poshs_5_occupants": PAPER_POSHS_PARAMETERS_5_OCCUPANTS,
}


def table1_cells(method: str) -> dict[str, dict[str, float]]:
    """The paper's Table 1 column of ``method`` as summary cells: ``{"2": {"mean_accuracy": …,
    "mean_f1": …}, …}``."""
    return {
        str(n): {"mean_accuracy": accuracy, "mean_f1": f1}
        for n, (accuracy, f1) in PAPER_TABLE1[method].items()
    }
