"""The paper's experiments as code and TOML configs: runners, scores, the oracle, figures.

- ``experiments.exp_a``: Experiment A, occupant identification (Table 1 POSHS, Figs. 2 and 3,
  new-occupant ROC), run by ``bayes-home reproduce exp-a``; its tables and figures in
  ``experiments.exp_a_outputs``.
- ``experiments.exp_bc``: Experiments B (LSTM) and C (Transformer) beside the POSHS, the oracle
  SHS (``bayes_home.oracle_shs``) and no SHS (Table 1 baseline columns, Table 2 with gain
  shares, Figs. 4 and 5), run by ``reproduce exp-b`` / ``exp-c``;
  their summary, tables and figures in ``experiments.exp_bc_outputs``.
- ``experiments.poshs_cell``: the POSHS cell both use (run on every seed at once, scored).
- ``experiments.runner``: what every experiment shares: units, resuming, progress, atomic
  saves, worker threads, the trained-occupant cache, ``summary.json`` and ``run.json``.
- ``experiments.settings``: the configs' shared settings, TOML tables and checks.
- ``experiments.seeds``: the named random streams of an experiment seed.
- ``experiments.scores``: identification scores of a controller's log, as summary cells.
- ``experiments.intervals``: a mean with its 95% interval over seeds, as JSON and as text.
- ``experiments.paper``: the paper's reference numbers (Tables 1 and 2, parameter counts).
- ``experiments.report`` (with ``experiments.report_cells``): ``report.md`` setting every
  table and figure beside the paper's.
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
