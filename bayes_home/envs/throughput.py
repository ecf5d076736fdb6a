"""Steps per second of the home as an RL environment, for ``bayes-home bench``.

Three ways an agent steps it: the Gymnasium environment (one home, one Python call per step),
the vector environment (one Python call per step of all homes) and the functional API inside one
compiled ``lax.scan`` (what a JAX agent gets). Each figure is the median over ``repeats`` timed
runs of ``steps`` steps with random SHS actions; the compile time is the first run's excess over
the median. The occupants are by default the paper's a and b with the Q-tables they start
training from: a step costs the same whatever the tables hold, so the benchmark trains nothing.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from bayes_home.config import SimulationConfig
from bayes_home.envs.functional import make_functional_env
from bayes_home.envs.gym_env import SmartHomeEnv
from bayes_home.envs.vector import SmartHomeVectorEnv
from bayes_home.home import SHS_ACTIONS, home_params
from bayes_home.occupants import EpisodeMetrics, TrainedOccupants

__all__ = ["environment_throughput", "untrained_household"]


def untrained_household(config: SimulationConfig | None = None) -> TrainedOccupants:
    """The occupants of ``config`` (default: a and b) frozen as their training starts them."""
    config = SimulationConfig() if config is None else config
    params = home_params(config.occupants, config.home, training=config.training)
    shape = params.pmv.shape[:2] + (0,)
    empty = EpisodeMetrics(*(jnp.zeros(shape) for _ in EpisodeMetrics._fields))
    return TrainedOccupants(config=config, seed=0, tables=params.tables, training_metrics=empty)


def _timed(run: Callable[[], object], repeats: int) -> tuple[float, float]:
    """(compile seconds: the first call's excess over the median, median seconds of the next
    ``repeats`` calls), each call finished with ``block_until_ready``."""
    times = []
    for _ in range(repeats + 1):
        start = time.perf_counter()
        jax.block_until_ready(run())
        times.append(time.perf_counter() - start)
    median = statistics.median(times[1:])
    return max(times[0] - median, 0.0), median


def _single(occupants: TrainedOccupants, steps: int, repeats: int) -> dict:
    env = SmartHomeEnv(trained=occupants)
    actions = np.random.default_rng(0).integers(0, len(SHS_ACTIONS), steps)
    env.reset(seed=0)

    def run():
        for action in actions:
            _, _, terminated, truncated, _ = env.step(int(action))
            if terminated or truncated:
                env.reset()

    compile_s, seconds = _timed(run, repeats)
    return {"homes": 1, "steps_per_s": steps / seconds, "compile_s": compile_s}


def _vector(occupants: TrainedOccupants, homes: int, steps: int, repeats: int) -> dict:
    env = SmartHomeVectorEnv(homes, trained=occupants)
    actions = np.random.default_rng(0).integers(0, len(SHS_ACTIONS), (steps, homes))
    env.reset(seed=0)

    def run():
        for step_actions in actions:
            env.step(step_actions)

    compile_s, seconds = _timed(run, repeats)
    return {"homes": homes, "steps_per_s": homes * steps / seconds, "compile_s": compile_s}


def _functional(occupants: TrainedOccupants, homes: int, steps: int, repeats: int) -> dict:
    env = make_functional_env(occupants)
    params = env.default_params
    key_reset, key_actions, key_steps = jax.random.split(jax.random.key(0), 3)
    _, states = jax.vmap(env.reset, (0, None))(jax.random.split(key_reset, homes), params)
    actions = jax.random.randint(key_actions, (steps, homes), 0, len(SHS_ACTIONS))
    keys = jax.random.split(key_steps, (steps, homes))
    step = jax.vmap(env.step, (0, 0, 0, None))

    @jax.jit
    def run(states, keys, actions):
        def body(states, inputs):
            keys, actions = inputs
            _, states, reward, _, _ = step(keys, states, actions, params)
            return states, reward

        return jax.lax.scan(body, states, (keys, actions))[1]

    compile_s, seconds = _timed(lambda: run(states, keys, actions), repeats)
    return {"homes": homes, "steps_per_s": homes * steps / seconds, "compile_s": compile_s}


def environment_throughput(
    homes: Sequence[int] = (1, 64, 1024),
    steps: int = 200,
    repeats: int = 5,
    occupants: TrainedOccupants | None = None,
) -> dict[str, list[dict]]:
    """Steps per second (home-steps: homes × steps) and compile seconds: ``"single"`` (the
    Gymnasium environment, one home), ``"vector"`` and ``"functional"`` (one row per number of
    ``homes``); each row ``{"homes", "steps_per_s", "compile_s"}``. ``occupants`` default to
    ``untrained_household()``."""
    if steps < 1 or repeats < 1 or not homes or min(homes) < 1:
        raise ValueError(
            f"homes = {list(homes)}, steps = {steps}, repeats = {repeats}: all must be ≥ 1"
        )
    occupants = untrained_household() if occupants is None else occupants
    return {
        "single": [_single(occupants, steps, repeats)],
        "vector": [_vector(occupants, n, steps, repeats) for n in homes],
        "functional": [_functional(occupants, n, steps, repeats) for n in homes],
    }
