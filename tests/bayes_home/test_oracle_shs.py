"""The oracle SHS (``bayes_home.oracle_shs``): it presses, step by step, the button the occupant
at home would press, recomputed here in NumPy from the occupant's Q-tables; pressing it for them
earns the occupant exactly the presses it saves; and it learns nothing.

The occupants are the small trained pair (``small_trained``), frozen and greedy, and the same
pair with random Q-tables: trained occupants set TH at the same places whatever an activity's
progress and never choose a button the grid's end clamps, so only random tables check that the
oracle reads the progress and the clamped buttons as the occupant does. The home is theirs
(timer of 140 steps).
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayes_home.config import TrainingConfig
from bayes_home.home import SHS_NONE
from bayes_home.oracle_shs import make_oracle_shs, run_oracle_shs
from bayes_home.policy import SET_TH, OccupantTables
from bayes_home.shs import plan_protocol, play_episode

EPISODES = 4  # per occupant, replays and protocol tests alike (one compiled replay)
UNDOES = {0: 1, 1: 0, 2: 3, 3: 2}  # SHS button → the one that undoes it: incT ↔ decT, incH ↔ decH


@pytest.fixture(scope="module")
def home(small_trained):
    home = small_trained.config.home
    assert home.skip_clamped_buttons == "frozen"  # what greedy_press_numpy masks
    return home


def random_tables(tables: OccupantTables) -> OccupantTables:
    """Q-tables of the same shapes with standard normal entries."""
    keys = jax.random.split(jax.random.key(11), len(tables))
    return OccupantTables(
        *(jax.random.normal(k, t.shape, t.dtype) for k, t in zip(keys, tables, strict=True))
    )


@functools.partial(jax.jit, static_argnames="home")
def replay(home, params, keys, occupants):
    """The steps of an episode per key and occupant, each played twice from its key: oracle
    applied, and in shadow mode (the occupant alone; the oracle's proposals only logged)."""
    shs = make_oracle_shs(home)
    applied, shadow = play_episode(shs, home, True), play_episode(shs, home, False)

    def both(key, occupant):
        return (
            applied(key, (), params, occupant, 0.0)[1],
            shadow(key, (), params, occupant, 0.0)[1],
        )

    return jax.vmap(both)(keys, occupants)


def replays_of(home, params):
    """``replay`` of ``EPISODES`` episodes per occupant, as NumPy arrays."""
    n = params.pmv.shape[0]
    keys = jax.random.split(jax.random.key(7), n * EPISODES)
    return jax.tree.map(np.asarray, replay(home, params, keys, jnp.repeat(jnp.arange(n), EPISODES)))


@pytest.fixture(scope="module", params=["trained", "random"])
def replays(request, small_trained, home):
    """(Q-tables, applied steps, shadow steps) of the trained pair or of random Q-tables."""
    params = small_trained.params()
    if request.param == "random":
        params = params._replace(tables=random_tables(params.tables))
    return params.tables, *replays_of(home, params)


def greedy_press_numpy(tables, home, record, observation, active):
    """The button (SHS code) the frozen occupant would press at each step of one episode, from
    its Q-tables at the TH before the SHS acts: argmax of its activity level at (activity,
    progress, T, H); if that is setTH, argmax of its TH option over the buttons the grid's end
    does not clamp (``skip_clamped_buttons = "frozen"``); else none. The progress is counted
    from the episode's earlier steps (continue and leave each advance their activity by one)."""
    activity_table, setting_table = (np.asarray(t) for t in (tables.activity, tables.setting))
    n_t, n_h = home.grid.n_temperatures, home.grid.n_humidities
    progress = np.zeros(3, int)
    presses = []
    for j in range(len(active)):
        if not active[j]:
            break
        i, c, k = record.occupant[j], record.clothing[j], observation.activity[j]
        t, h = observation.temperature_index[j], observation.humidity_index[j]
        choice = np.argmax(activity_table[i, c, k, progress[k], t, h])
        movable = np.array([t < n_t - 1, t > 0, h < n_h - 1, h > 0])
        q_setting = np.where(movable, setting_table[i, c, k, t, h], -np.inf)
        presses.append(np.argmax(q_setting) if choice == SET_TH else SHS_NONE)
        if record.occupant_action[j] < 2:  # continue or leave
            progress[k] += 1
    return np.array(presses)


def episode(steps, e):
    return jax.tree.map(lambda a: a[e], steps)


def test_in_shadow_mode_every_proposal_is_the_occupants_next_press(home, replays):
    tables, _, shadow = replays
    for e in range(shadow.action.shape[0]):
        steps = episode(shadow, e)
        active = steps.record.active
        expected = greedy_press_numpy(tables, home, steps.record, steps.observation, active)
        np.testing.assert_array_equal(steps.action[active], expected)  # exact: integer codes
        pressed = steps.record.occupant_action[active]
        np.testing.assert_array_equal(np.where(pressed >= 2, pressed - 2, SHS_NONE), expected)
    assert (shadow.action[shadow.record.active] != SHS_NONE).any()  # the replay has presses


def test_applied_the_oracle_presses_the_occupants_button_until_overruled(home, replays):
    tables, applied, _ = replays
    for e in range(applied.action.shape[0]):
        steps = episode(applied, e)
        active = steps.record.active
        proposed = greedy_press_numpy(tables, home, steps.record, steps.observation, active)
        overruled = False  # SHS yield_on_override: once undone, it presses nothing more
        for j, proposal in enumerate(proposed):
            assert steps.action[j] == (SHS_NONE if overruled else proposal), (e, j)
            undo = UNDOES.get(int(steps.action[j]))
            overruled |= undo is not None and steps.record.occupant_action[j] == 2 + undo


def test_the_occupant_gains_exactly_the_presses_the_oracle_saves(small_trained, home):
    """Same key, same clothing, start and occupant: the oracle's episode is the occupant's own
    with the presses it made for them taken out, each worth the setting effort. Exact while the
    occupant's own episode ends before the timer (then the oracle's ends sooner too); every
    reward is a whole number (the schedules and comfort penalties are), summed exactly."""
    applied, shadow = replays_of(home, small_trained.params())
    effort = TrainingConfig().setting_effort  # what make_home scores a press with
    own_reward = shadow.record.reward.sum(1)
    oracle_reward = applied.record.reward.sum(1)
    moves = (applied.record.active & (applied.action != SHS_NONE)).sum(1)
    finished = shadow.record.active.sum(1) < shadow.record.active.shape[1]
    assert finished.all()  # else the identity below would not be exact
    np.testing.assert_array_equal(oracle_reward - own_reward, effort * moves)
    assert (moves > 0).all()  # so the oracle earns more on every one of these episodes


@pytest.fixture(scope="module")
def protocol_runs(small_trained, home):
    """``run_oracle_shs`` from one key after 1 and after 3 training episodes, as NumPy logs."""
    params, key = small_trained.params(), jax.random.key(3)
    runs = [run_oracle_shs(key, params, home, None, train, EPISODES) for train in (1, 3)]
    return key, runs


def test_run_oracle_shs_learns_nothing(protocol_runs):
    """Its state is empty, and its test episodes are the same whatever training came first (the
    protocol's test keys and order do not depend on the number of training episodes)."""
    _, (one, three) = protocol_runs
    assert one.state == () and three.state == ()
    for name in one.log._fields:
        a, b = np.asarray(getattr(one.log, name)), np.asarray(getattr(three.log, name))
        np.testing.assert_array_equal(a[1:], b[3:], err_msg=name)  # exact: same computation


def test_its_test_episodes_beat_the_occupant_alone_on_the_same_draws(
    protocol_runs, small_trained, home
):
    """The protocol's test episodes, replayed from their keys: the log is the applied replay's,
    and on every episode the occupant earns at least what it earns alone on the same draws (no
    tolerance: by the identity above, the difference is the oracle's presses)."""
    key, (one, _) = protocol_runs
    n = len(small_trained.names)
    log = jax.tree.map(lambda a: np.asarray(a)[1:], one.log)  # its one training episode off
    np.testing.assert_array_equal(np.asarray(one.log.phase), [0] + [1] * (n * EPISODES))
    plan = plan_protocol(make_oracle_shs(home), key, n, 1, EPISODES)
    np.testing.assert_array_equal(log.occupant, plan.test_occupants)
    applied, shadow = jax.tree.map(
        np.asarray, replay(home, small_trained.params(), plan.test_keys, plan.test_occupants)
    )
    np.testing.assert_array_equal(log.occupant_reward, applied.record.reward.sum(1))
    np.testing.assert_array_equal(
        log.shs_moves, (applied.record.active & (applied.action != SHS_NONE)).sum(1)
    )
    own_reward = shadow.record.reward.sum(1)
    assert (log.occupant_reward >= own_reward).all()
    assert log.occupant_reward.mean() > own_reward.mean()
