"""The plain-NumPy home step (the bench's reference) takes the JAX home's steps: a frozen episode
step for step, and the Q-updates of ``policy.learn`` for the steps of a learning episode."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayes_home.config import OccupantSpec, SimulationConfig
from bayes_home.home import home_params
from bayes_home.numpy_reference import numpy_episode
from bayes_home.occupants import make_rollout
from bayes_home.policy import Experience, OccupantTables, learn

# The reference sums stint returns in float64 where JAX uses float32; Q-values are O(100), so
# the updated tables agree to float32 rounding of such sums (relative 1e-5 leaves 100× margin).
UPDATE_RTOL, UPDATE_ATOL = 1e-5, 1e-4


@pytest.fixture(scope="module")
def one_learner():
    """Occupant a in one outfit with seeded random Q-tables (so that every level's greedy
    choice, the root's included, depends on the tables), its comfort and the NumPy copies."""
    config = SimulationConfig(occupants=(OccupantSpec.paper("a", clothing_spread=0.0),))
    params = home_params(config.occupants, config.home, training=config.training)
    rng = np.random.default_rng(11)
    tables = OccupantTables(
        *(
            (np.asarray(table) + rng.normal(0.0, 3.0, table.shape)).astype(np.float32)
            for table in params.tables
        )
    )
    return config, params._replace(tables=OccupantTables(*map(jnp.asarray, tables))), tables


def numpy_arguments(params):
    return (
        np.asarray(params.activity_reward),
        np.asarray(params.leave_cost),
        np.asarray(params.penalty[0, 0]),
        np.asarray(params.pmv[0, 0]),
    )


def learner_tables(tables: OccupantTables) -> OccupantTables:
    return OccupantTables(*(np.array(table[0, 0]) for table in tables))


@pytest.mark.parametrize("start", [None, (0, 8), (14, 2)], ids=["reset", "cold-humid", "warm-dry"])
def test_a_frozen_numpy_episode_is_the_jax_episode(one_learner, start):
    config, params, tables = one_learner
    home = config.home
    if start is not None:  # start the JAX home there: a grid whose reset point is `start`
        grid = home.grid
        home = dataclasses.replace(
            home,
            grid=dataclasses.replace(
                grid,
                reset_temperature=float(grid.temperatures[start[0]]),
                reset_humidity=float(grid.humidities[start[1]]),
            ),
        )
    records = jax.jit(make_rollout(home, config.training))(jax.random.key(0), params, 0)
    live = np.asarray(records.active)
    steps = numpy_episode(
        np.random.default_rng(0), config.home, config.training, learner_tables(tables),
        *numpy_arguments(params), start=start,
    )  # fmt: skip
    assert len(steps) == live.sum() > 0
    primitive = [2 + s.th_action if s.choice == 2 else s.choice for s in steps]
    np.testing.assert_array_equal(np.asarray(records.occupant_action)[live], primitive)
    np.testing.assert_array_equal(np.asarray(records.activity)[live], [s.activity for s in steps])
    for field in ("temperature_index", "humidity_index"):
        expected = [getattr(s, field) for s in steps]
        np.testing.assert_array_equal(np.asarray(getattr(records, field))[live], expected)
    # Rewards are float32 table entries (and their sums) on both sides.
    np.testing.assert_array_equal(np.asarray(records.reward)[live], [s.reward for s in steps])


def test_numpy_updates_are_the_jax_updates(one_learner):
    config, params, tables = one_learner
    training = config.training
    alpha = 0.3
    learned = learner_tables(tables)
    steps = numpy_episode(
        np.random.default_rng(5), config.home, training, learned, *numpy_arguments(params),
        epsilon=0.5, alpha=alpha,
    )  # fmt: skip
    assert any(s.choice == 2 for s in steps) and sum(s.root_update for s in steps) >= 3
    # The same steps through policy.learn: forward, then the backward replay.
    update = jax.jit(lambda tables, e: learn(training, tables, e, params.pmv, alpha))
    expected = params.tables
    for step in [*steps, *reversed(steps)] if training.backward_replay else steps:
        fields = step._asdict()
        fields["stint_start"], fields["root_progress"] = (
            jnp.asarray(fields[name], jnp.int32) for name in ("stint_start", "root_progress")
        )
        experience = Experience(live=True, occupant=0, clothing=0, **fields)
        expected = update(expected, jax.tree.map(jnp.asarray, experience))
    for name, table in learned._asdict().items():
        np.testing.assert_allclose(
            table, np.asarray(getattr(expected, name))[0, 0], rtol=UPDATE_RTOL, atol=UPDATE_ATOL
        )
    assert not np.array_equal(learned.root, learner_tables(tables).root)  # the root learnt
