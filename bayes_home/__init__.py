"""bayes-home: personalised thermal comfort for smart homes that cannot see who is home.

Subpackages and modules:
- ``bayes_home.comfort``: Fanger PMV/PPD (ISO 7730) in JAX and the comfort penalty.
- ``bayes_home.config``: frozen, validated configurations of the home and its occupants.
- ``bayes_home.home``: the functional home environment (reset/step) with the occupant inside.
- ``bayes_home.occupants``: hierarchical Q-learning occupants, their training and storage.
- ``bayes_home.steplog``: the per-step log written by simulations and read by inference tools.
- ``bayes_home.cli``: the ``bayes-home`` command.
"""

__version__ = "0.1.0"
