"""The neural baselines of the paper (SPEC §7): Q-networks over feature sequences and DQN training.

- ``bayes_home.baselines.networks``: step features, the LSTM (DRQN) and Transformer Q-networks,
  parameter counts beside the paper's.
- ``bayes_home.baselines.dqn``: TD loss, Adam train step with a periodically synced target
  network, ε-greedy action choice.
"""

from bayes_home.baselines.dqn import (
    Batch,
    QLearningConfig,
    TrainState,
    epsilon_greedy,
    exploration_rate,
    init_train_state,
    td_loss,
    train_step,
)
from bayes_home.baselines.networks import (
    FEATURES,
    MAX_SEQUENCE_LENGTH,
    PAPER_LSTM_PARAMETERS,
    PAPER_TRANSFORMER_PARAMETERS,
    LstmQNetwork,
    QOutput,
    TransformerQNetwork,
    encode_step,
    parameter_count,
)

__all__ = [
    "FEATURES",
    "MAX_SEQUENCE_LENGTH",
    "PAPER_LSTM_PARAMETERS",
    "PAPER_TRANSFORMER_PARAMETERS",
    "Batch",
    "LstmQNetwork",
    "QLearningConfig",
    "QOutput",
    "TrainState",
    "TransformerQNetwork",
    "encode_step",
    "epsilon_greedy",
    "exploration_rate",
    "init_train_state",
    "parameter_count",
    "td_loss",
    "train_step",
]
