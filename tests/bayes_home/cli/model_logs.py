"""Step logs drawn from the occupant model itself, shared by the identify and diagnose tests."""

import jax
import numpy as np

from inference.diagnostic_plots import replicate_observations
from models import episode_batch, validated_preferences

# The brief's two occupants: T means per activity, sigma_T 0.7 degC, H about 50 %RH, sigma_H 1.2.
TRUE_MEAN = np.array(
    [
        [[26.0, 50.0], [24.0, 50.0], [22.0, 50.0]],  # a
        [[24.5, 50.0], [23.0, 50.0], [21.5, 50.0]],  # b
    ]
)
TRUE_STD = np.broadcast_to(np.array([0.7, 1.2]), TRUE_MEAN.shape)
STRANGER_MEAN = np.array([[19.0, 40.0], [18.0, 40.0], [17.0, 40.0]])  # far from a and b


def model_log_columns(
    seed: int,
    mean: np.ndarray,
    std: np.ndarray,
    labels: list[int],
    names: tuple[str, ...],
    steps_per_activity: int,
    invalid_fraction: float = 0.0,
) -> dict[str, list]:
    """Step-log columns of episodes drawn from the occupant model itself.

    Episode ``e`` is occupant ``labels[e]``; it does activities 0, 1, 2 in blocks of
    ``steps_per_activity`` steps; readings come from the model's observation sites
    (``replicate_observations``); a random ``invalid_fraction`` of steps are TH changes (incT,
    valid 0), the rest ``continue``.
    """
    rng = np.random.default_rng(seed)
    n_episodes, n_steps = len(labels), 3 * steps_per_activity
    activity = np.repeat(np.arange(3), steps_per_activity)[None].repeat(n_episodes, 0)
    template = episode_batch(activity, np.zeros(activity.shape), np.zeros(activity.shape))
    preferences = validated_preferences(mean, std)
    replicated = replicate_observations(
        jax.random.key(seed), preferences, np.asarray(labels), template
    )
    valid = rng.random((n_episodes, n_steps)) >= invalid_fraction
    return {
        "episode": np.repeat(np.arange(n_episodes), n_steps).tolist(),
        "step": np.tile(np.arange(n_steps), n_episodes).tolist(),
        "occupant": [names[label] for label in labels for _ in range(n_steps)],
        "activity": activity.ravel().tolist(),
        "temperature": np.asarray(replicated.temperature, dtype=float).ravel().tolist(),
        "humidity": np.asarray(replicated.humidity, dtype=float).ravel().tolist(),
        "occupant_action": np.where(valid, "continue", "incT").ravel().tolist(),
        "shs_action": ["none"] * (n_episodes * n_steps),
        "valid": valid.astype(int).ravel().tolist(),
        "reward": [0.0] * (n_episodes * n_steps),
    }
