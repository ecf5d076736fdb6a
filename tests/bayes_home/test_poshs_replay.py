"""The POSHS's wiring, replayed: its end of episode against a plain NumPy reference, and the 4d
and Bayesian-rule POSHS end to end.

Episodes are played through the public interface (``play_episode`` of ``make_poshs``), ended
by the controller, and the same steps are replayed through ``tests/bayes_home/reference_poshs``
(the paper's Algorithms 3 and 4 written as loops). The occupants and the short home are those of
``test_poshs.py`` (occupants a and c of the paper's occupant model, 60-step timer).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayes_home.config import HomeConfig
from bayes_home.home import SHS_NONE
from bayes_home.poshs import PoshsConfig, init_pool, make_poshs, run_poshs
from bayes_home.shs import PlayedEpisode, play_episode
from experiments.metrics import map_entries_to_occupants
from inference.filter import FilterConfig, filter_episode, filter_params, init_belief
from models import Preferences
from tests.bayes_home import reference_poshs as reference

HOME = HomeConfig(max_steps=60)
# The paper's occupants know only their own path: the expected-gain rule's moves leave them at a
# TH they keep, so their test readings are few (README, "Smart homes that act"); the end-to-end
# runs below act with the gated rule they were built for.
CONFIGS = {
    "12d_jsd": PoshsConfig(capacity=3, acting="gates"),
    "4d_jsd": PoshsConfig(capacity=3, representation="4d", acting="gates"),
    "12d_bayes": PoshsConfig(capacity=3, rule="bayes", acting="gates"),
    # The conjugate filter keeps the episode's moments per preference row: its re-filter must
    # start from a belief with the 4d pool's one row (plug-in beliefs do not read the moments).
    "4d_conjugate": PoshsConfig(
        capacity=3, representation="4d", acting="gates", filter=FilterConfig(likelihood="conjugate")
    ),
}
REPLAYED_EPISODES = 8
SEED = 0
# Moments: float32 Welford against float64 NumPy on readings of order 10-60 (as test_poshs.py).
MOMENT_ATOL = 1e-4
# Q-tables: float32 sums of a few hundred terms of order 1 against float64: ~1e-6; a wrong
# weight, a shifted belief or a missed terminal step moves an entry by ≥ 1e-3.
Q_ATOL = 1e-5


@pytest.fixture(scope="module")
def params(paper_model_trained):
    return paper_model_trained.params()


def _episode_functions(config: PoshsConfig, home: HomeConfig):
    """Compiled ``play(key, pool, params, occupant, epsilon) -> (episode, steps, traces)`` in
    shadow mode and ``end(pool, episode, steps, traces, occupant) -> (pool, log)``, learning."""
    shs = make_poshs(config, home)
    play = jax.jit(play_episode(shs, home, applied=False))

    def end(pool, episode, steps, traces, occupant):
        played = PlayedEpisode(jnp.int32(0), occupant, steps, traces)
        return shs.end_episode(None, pool, episode, played, True)

    return play, jax.jit(end)


def _memory(steps) -> reference.EpisodeMemory:
    record = jax.tree.map(np.asarray, steps.record)
    return reference.EpisodeMemory(
        observation=np.stack([np.asarray(part) for part in steps.observation], -1),
        action=np.asarray(steps.action),
        shs_reward=np.asarray(steps.shs_reward, np.float64),
        next_observation=np.stack([np.asarray(part) for part in steps.next_observation], -1),
        done=np.asarray(steps.done),
        active=record.active,
        activity=record.activity,
        temperature=record.temperature,
        humidity=record.humidity,
        valid=record.valid & record.active,
        temperature_index=record.temperature_index,
        humidity_index=record.humidity_index,
        occupant_action=record.occupant_action,
    )


@jax.jit
def _probabilities(log_belief):
    return jnp.exp(log_belief)


def _beliefs_before(pool, memory: reference.EpisodeMemory, config: PoshsConfig) -> np.ndarray:
    """b_t of every step (S, capacity): uniform over the pool's known entries at t = 0, then the
    public filter's posterior after step t − 1, under ``pool``'s preferences."""
    active = np.asarray(pool.active)
    start = active / active.sum()
    reading = config.for_home(HOME).filter  # as the controller reads: its home's grid
    params = filter_params(Preferences(jnp.asarray(pool.mean), jnp.asarray(pool.std)), reading)
    state = init_belief(jnp.log(jnp.asarray(start, jnp.float32)), config.n_activities)
    _, after = filter_episode(
        params, memory.activity, memory.temperature, memory.humidity, memory.valid, reading,
        state=state,
    )  # fmt: skip
    return np.concatenate([start[None], np.asarray(after, np.float64)[:-1]])


def _check_against_reference(config, before, after, log, memory):
    """The controller's pool after an episode against the reference's, from the same pool."""
    reading = config.for_home(HOME).filter
    prior = reading.prior
    expected, entry = reference.pool_step(
        reference.copy_pool(before), memory, bool(log.declared_new), int(log.updated_entry),
        config.moving_average, prior.mean_loc, prior.mean_scale, reading.floor,
    )  # fmt: skip
    assert int(log.updated_entry) == entry
    # Identified: the known entry the final belief trusts most, none (−1) when declared new.
    final = np.where(np.asarray(before.active), np.asarray(log.belief)[-1], -1.0)
    assert int(log.identified) == (-1 if log.declared_new else int(np.argmax(final)))
    expected = reference.count_presses(expected, memory, entry)
    np.testing.assert_array_equal(np.asarray(after.presses), expected.presses)
    np.testing.assert_array_equal(np.asarray(after.active), expected.active)
    np.testing.assert_array_equal(np.asarray(after.seen), expected.seen)
    np.testing.assert_allclose(np.asarray(after.mean), expected.mean, atol=MOMENT_ATOL)
    np.testing.assert_allclose(np.asarray(after.std), expected.std, atol=MOMENT_ATOL)
    # b_t under the updated pool: the controller's preferences, checked just above, so that the
    # reference's Q update sees the same float32 beliefs.
    beliefs = _beliefs_before(after, memory, config)
    expected = reference.q_learning(
        expected, memory, beliefs, config.learning_rate, config.discount
    )
    np.testing.assert_array_equal(np.asarray(after.visits), expected.visits)
    np.testing.assert_allclose(np.asarray(after.q), expected.q, atol=Q_ATOL)
    return beliefs


def _replay(config, params, pool, episodes, home=HOME):
    """Play and end each (key, occupant, ε); return [(pool before, pool after, log, memory)]."""
    play, end = _episode_functions(config, home)
    played = []
    for key, occupant, epsilon in episodes:
        episode, steps, traces = play(key, pool, params, occupant, epsilon)
        after, log = end(pool, episode, steps, traces, jnp.int32(occupant))
        played.append((pool, after, jax.tree.map(np.asarray, log), _memory(steps)))
        pool = after
    return played


def _schedule(config):
    """The protocol's first episodes: alternating occupants, ε decaying from 1."""
    keys = jax.random.split(jax.random.key(SEED), REPLAYED_EPISODES)
    return [
        (keys[x], x % 2, max(config.epsilon_min, float(np.exp(-config.epsilon_decay * x / 30))))
        for x in range(REPLAYED_EPISODES)
    ]


# The Bayesian rule changes only the decision, which the reference takes from the log: its run
# is checked end to end below.
@pytest.fixture(scope="module", params=["12d_jsd", "4d_jsd", "4d_conjugate"])
def replayed(request, params):
    config = CONFIGS[request.param]
    return config, _replay(config, params, init_pool(config, HOME), _schedule(config))


def test_every_replayed_episode_matches_the_reference(replayed):
    config, played = replayed
    split_steps = 0
    for before, after, log, memory in played:
        beliefs = _check_against_reference(config, before, after, log, memory)
        split_steps += ((beliefs > 0.01) & (beliefs < 0.99)).any(-1)[memory.active].sum()
    logs = [log for _, _, log, _ in played]
    # The replay went through both pool branches and beliefs strictly between 0 and 1, where a
    # weight set to 1 or taken a step late changes the update.
    assert logs[0].declared_new and any(not log.declared_new for log in logs)
    assert split_steps > 0


def test_the_logged_belief_is_the_public_filters_under_the_pool(replayed):
    """During an episode the POSHS's belief is the public filter's, with the pool it started
    the episode with and the filter it reads (its home's grid; the 4d case's conjugate one)."""
    config, played = replayed
    for before, _, log, memory in played[1:]:  # the first episode starts from an empty pool
        expected = _beliefs_before(before, memory, config)[1:]
        # the same float32 filter compiled in two programs: a few ulps of each probability
        np.testing.assert_allclose(np.asarray(log.belief)[:-1], expected, atol=1e-5)


def _edited_pool(pool, edit):
    """A copy of ``pool`` whose fields (writable NumPy arrays, by name) ``edit`` changed."""
    fields = {name: np.array(value) for name, value in pool._asdict().items()}
    edit(fields)
    return type(pool)(**{name: jnp.asarray(value) for name, value in fields.items()})


@pytest.mark.parametrize("case", ["12d_jsd", "12d_bayes"])
def test_an_inactive_slot_is_no_one_to_match(params, case):
    """Each new-occupant rule compares the episode with the known entries only: a free slot that
    holds the present occupant's preferences and a count (as a stale copy would) does not make
    it known."""
    config = CONFIGS[case]
    [(_, of_a, _, _)] = _replay(config, params, init_pool(config, HOME), _schedule(config)[:1])
    [(_, of_c, _, _)] = _replay(
        config, params, init_pool(config, HOME), [(jax.random.key(SEED + 3), 1, 0.0)]
    )

    def stale_copy_of_c(fields):
        fields["mean"][1], fields["std"][1] = np.asarray(of_c.mean)[0], np.asarray(of_c.std)[0]
        fields["seen"][1] = 1  # the Bayes rule's prior weighs a slot by its count

    pool = _edited_pool(of_a, stale_copy_of_c)
    assert np.asarray(pool.active).tolist() == [True, False, False]
    [(_, after, log, _)] = _replay(config, params, pool, [(jax.random.key(SEED + 4), 1, 0.0)])
    assert log.declared_new and int(log.updated_entry) == 1  # c is new: added in the free slot


def test_an_episode_over_learned_tables_bootstraps_and_stops_at_the_end(replayed, params, rng):
    """Random, fully visited Q-tables: max Q(o_{t+1}) is never 0 here, so the terminal step's
    bootstrap (none after the end) and the α of a revisited entry both show."""
    config, played = replayed
    _, pool, _, _ = played[-1]
    q = rng.normal(size=pool.q.shape).astype(np.float32)
    pool = pool._replace(q=jnp.asarray(q), visits=jnp.ones_like(pool.visits))
    [(before, after, log, memory)] = _replay(
        config, params, pool, [(jax.random.key(SEED + 1), 0, 0.5)]
    )
    assert (memory.done & memory.active).any()  # the episode's last real step is in the memory
    _check_against_reference(config, before, after, log, memory)


def test_the_steps_after_the_episode_ends_change_nothing(params):
    """With the home's own 140-step timer the occupant finishes its day first: the memory's
    steps after the end (padding) must leave the Q-tables and visit counts alone."""
    config, home = CONFIGS["12d_jsd"], HomeConfig()
    first, second = _replay(
        config, params, init_pool(config, home), _schedule(config)[:2], home=home
    )
    for before, after, log, memory in (first, second):
        assert not memory.active.all()  # the episode ended before the timer
        _check_against_reference(config, before, after, log, memory)


def test_an_activity_read_once_is_observed(params):
    """A new entry takes the episode's mean for every activity with a valid reading, even a
    single one; only activities never read keep the prior. The first episode is replayed with
    all but one of an activity's valid readings dropped (the episode's belief filtered again
    from the edited record, as playing it would have), and checked against the reference."""
    config = CONFIGS["12d_jsd"]
    reading = config.for_home(HOME).filter
    shs = make_poshs(config, HOME)
    play, end = _episode_functions(config, HOME)
    pool = init_pool(config, HOME)
    key, occupant, epsilon = _schedule(config)[0]
    _, steps, traces = play(key, pool, params, occupant, epsilon)
    record = jax.tree.map(np.asarray, steps.record)
    valid = record.valid & record.active
    counts = np.bincount(record.activity[valid], minlength=config.n_activities)
    once = int(np.argmax(counts))  # the most-read activity, read ≥ 2 times
    assert counts[once] >= 2
    kept = valid & ((record.activity != once) | (np.cumsum(valid & (record.activity == once)) == 1))
    steps = steps._replace(record=steps.record._replace(valid=jnp.asarray(kept)))
    episode = shs.begin(pool)
    belief, _ = filter_episode(
        episode.params, steps.record.activity, steps.record.temperature,
        steps.record.humidity, steps.record.valid, reading, state=episode.belief,
    )  # fmt: skip
    after, log = end(pool, episode._replace(belief=belief), steps, traces, jnp.int32(occupant))
    memory = _memory(steps)
    assert np.bincount(memory.activity[memory.valid], minlength=config.n_activities)[once] == 1
    assert bool(log.declared_new) and int(log.updated_entry) == 0
    _check_against_reference(config, pool, after, jax.tree.map(np.asarray, log), memory)
    single = memory.temperature[memory.valid & (memory.activity == once)][0]
    assert np.asarray(after.mean)[0, once, 0] == pytest.approx(single, abs=MOMENT_ATOL)


def _close_pair(pool, shift_c: float):
    """``pool`` with its entry 0 copied into slot 1, the copy's temperatures ``shift_c`` warmer:
    two known occupants the readings can barely tell apart."""

    def copy_entry_0(fields):
        for name in ("seen", "q", "visits", "presses", "mean", "std"):
            fields[name][1] = fields[name][0]
        fields["active"][1] = True
        fields["mean"][1, :, 0] += shift_c

    return _edited_pool(pool, copy_entry_0)


def test_a_split_belief_weighs_the_update_by_the_pools_own_rows(params):
    """Two 4d entries 0.3 °C apart keep the belief split through a whole episode, so the
    weights of the Q update show how the re-filter reads the episode: the conjugate filter must
    pool every activity's readings in the 4d row, as the reference does (moments kept per
    activity give other weights). Beliefs of two far-apart occupants saturate within a few
    readings and cannot tell the two apart."""
    config = CONFIGS["4d_conjugate"]
    [(_, first, _, _)] = _replay(config, params, init_pool(config, HOME), _schedule(config)[:1])
    pool = _close_pair(first, shift_c=0.3)
    [(before, after, log, memory)] = _replay(
        config, params, pool, [(jax.random.key(SEED + 2), 0, 0.5)]
    )
    beliefs = _check_against_reference(config, before, after, log, memory)
    split = ((beliefs[:, :2] > 0.05) & (beliefs[:, :2] < 0.95)).all(-1)[memory.active]
    assert split.mean() > 0.5


# ----------------------------------------------------------------------------------------------
# The 4d and Bayesian-rule POSHS end to end


TRAIN_EPISODES = 30
TEST_EPISODES = 10  # per occupant


@pytest.fixture(scope="module", params=["4d_jsd", "12d_bayes"])
def protocol_run(request, params):
    config = CONFIGS[request.param]
    run = jax.jit(run_poshs, static_argnums=(2, 3, 4, 5))
    out = run(jax.random.key(SEED), params, HOME, config, TRAIN_EPISODES, TEST_EPISODES)
    return config, jax.tree.map(np.asarray, out)


def test_the_poshs_variant_learns_one_entry_per_occupant_and_identifies_them(protocol_run):
    config, (log, pool) = protocol_run
    training = log.phase == 0
    mapping = map_entries_to_occupants(
        log.updated_entry[training], log.occupant[training], config.capacity, 2
    )
    assert int(pool.active.sum()) == 2  # one entry per occupant, the spare slot unused
    assert sorted(mapping[pool.active]) == [0, 1]
    test = ~training
    predicted = np.where(log.identified[test] < 0, -1, mapping[np.maximum(log.identified[test], 0)])
    # Occupants a and c differ by ≥ 1 °C where a 60-step episode observes them; chance is 0.5.
    assert (predicted == log.occupant[test]).mean() >= 0.9
    assert (log.shs_action[test] != SHS_NONE).any()  # the applied SHS did act on its belief
