"""Session-scoped occupants shared by the tests of the home, the occupants and ``simulate``.

Training compiles once per configuration shape, so every test that needs a small trained pair uses
``small_config`` (occupants a and b, 50 training episodes in chunks of 25) and the CLI tests ask for
the same configuration (``--occupants a b --training-episodes 50``) to reuse the compiled code.
"""

import pytest

from bayes_home.config import OccupantSpec, SimulationConfig, TrainingConfig, paper_occupant_model
from bayes_home.occupants import train_occupants

SMALL_TRAINING_EPISODES = 50  # small enough to train in seconds, two chunks of 25
TRAINING_SEED = 0


@pytest.fixture(scope="session")
def small_config() -> SimulationConfig:
    """Occupants a and b of the paper, trained briefly."""
    return SimulationConfig(
        occupants=(OccupantSpec.paper("a"), OccupantSpec.paper("b")),
        training=TrainingConfig(episodes=SMALL_TRAINING_EPISODES, chunk_episodes=25),
    )


@pytest.fixture(scope="session")
def small_trained(small_config):
    """The small pair trained with seed 0 (poorly trained: for plumbing, not behaviour)."""
    return train_occupants(TRAINING_SEED, small_config)


@pytest.fixture(scope="session")
def paper_trained():
    """Occupants a and b trained for the paper's 350 episodes (SPEC §3), seed 0, with today's
    occupant model (day-to-day clothing, felt-comfort start, exploring starts, TH pushes)."""
    return train_occupants(TRAINING_SEED, SimulationConfig())


@pytest.fixture(scope="session")
def paper_model_trained():
    """Occupants a and c with the paper's occupant model (one outfit, reset-only training from
    the optimistic start; ``paper_occupant_model``), 350 episodes, seed 0: a frozen occupant's
    episode is then the same every day."""
    config = SimulationConfig(occupants=(OccupantSpec.paper("a"), OccupantSpec.paper("c")))
    return train_occupants(TRAINING_SEED, paper_occupant_model(config))
