"""The paper's experiments as code and TOML configs: runners, scores, the oracle, figures.

- ``experiments.exp_a``: Experiment A, occupant identification (Table 1 POSHS, Figs. 2 and 3,
  new-occupant ROC), resumable, run by ``bayes-home reproduce exp-a``.
- ``experiments.exp_bc``: Experiments B (LSTM) and C (Transformer) beside the POSHS and no SHS
  (Table 1 baseline columns, Table 2, Figs. 4 and 5), run by ``reproduce exp-b`` / ``exp-c``.
- ``experiments.report``: ``report.md`` setting every table and figure beside the paper's.
- ``experiments.common``: what the runners share (cached occupants, unit files, scores).
- ``experiments.metrics``: pool-to-occupant mapping, accuracy, F1, intervals over seeds, ROC.
- ``experiments.oracle``: the Bayes-optimal identifier that knows the true TH distributions.
- ``experiments.figures``: the figures, from plain arrays.
"""

from experiments.metrics import (
    CONFIDENCE,
    NEW,
    RocCurve,
    SeedInterval,
    accuracy_per_occupant,
    f1_per_occupant,
    interval_over_seeds,
    map_entries_to_occupants,
    mapped_labels,
    roc_curve,
)
from experiments.oracle import oracle_identify, oracle_preferences

__all__ = [
    "CONFIDENCE",
    "NEW",
    "RocCurve",
    "SeedInterval",
    "accuracy_per_occupant",
    "f1_per_occupant",
    "interval_over_seeds",
    "map_entries_to_occupants",
    "mapped_labels",
    "oracle_identify",
    "oracle_preferences",
    "roc_curve",
]
