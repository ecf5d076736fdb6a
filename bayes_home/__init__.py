"""bayes-home: personalised thermal comfort for smart homes that cannot see who is home.

Subpackages and modules:
- ``bayes_home.comfort``: Fanger PMV/PPD (ISO 7730) in JAX and the comfort penalty.
- ``bayes_home.config``: frozen, validated configurations of the home and its occupants.
- ``bayes_home.home``: the functional home environment (reset/step) with the occupant inside.
- ``bayes_home.occupants``: hierarchical Q-learning occupants, their training and storage.
- ``bayes_home.schedules``: reward and leave-cost schedules of the three activities.
- ``bayes_home.simulation``: frozen occupants alone in the home, their summary and step log.
- ``bayes_home.poshs``: the POSHS controller (belief-weighted Q-tables, occupant pool).
- ``bayes_home.baselines``: LSTM and Transformer Q-networks, their DQN training, and the neural
  SHS controllers of Experiments B and C (acting, replayed learning, KS identification).
- ``bayes_home.steplog``: the per-step log written by simulations and read by inference tools.
- ``bayes_home.provenance``: config, seeds, versions and git revision written beside outputs.
- ``bayes_home.cli``: the ``bayes-home`` command.
"""

__version__ = "0.1.0"
