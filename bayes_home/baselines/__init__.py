"""The neural baselines of the paper (SPEC §7): Q-networks over feature sequences and DQN training.

- ``bayes_home.baselines.networks``: step features, the LSTM (DRQN) and Transformer Q-networks,
  parameter counts beside the paper's.
- ``bayes_home.baselines.dqn``: TD loss, Adam train step with a periodically synced target
  network, ε-greedy action choice.
- ``bayes_home.baselines.controller``: the networks as smart home systems: acting in the home,
  learning from replayed episodes, identifying the occupant by KS tests of embeddings
  (``make_neural_shs`` on the interface of ``bayes_home.shs``; ``run_neural_shs`` for
  Experiments B and C).
"""

from bayes_home.baselines.controller import (
    NETWORKS,
    NeuralEpisodeLog,
    NeuralShsConfig,
    NeuralState,
    build_network,
    make_neural_shs,
    run_neural_shs,
)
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
    "NETWORKS",
    "MAX_SEQUENCE_LENGTH",
    "PAPER_LSTM_PARAMETERS",
    "PAPER_TRANSFORMER_PARAMETERS",
    "Batch",
    "LstmQNetwork",
    "NeuralEpisodeLog",
    "NeuralShsConfig",
    "NeuralState",
    "QLearningConfig",
    "QOutput",
    "TrainState",
    "TransformerQNetwork",
    "build_network",
    "encode_step",
    "epsilon_greedy",
    "exploration_rate",
    "init_train_state",
    "make_neural_shs",
    "parameter_count",
    "run_neural_shs",
    "td_loss",
    "train_step",
]
