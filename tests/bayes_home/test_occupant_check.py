"""The occupant check: recovery of occupants whose tables are forced (against a brute-force walk
on the grid), the settled spread and comfortable share of handmade records (against loops),
ordered-by-met cases, the check's rollout against the simulator's, and the policy map against
the tables' argmax."""

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayes_home.config import ACTIVITY_LENGTH, N_ACTIVITIES
from bayes_home.home import home_params
from bayes_home.occupant_check import (
    check_occupants,
    comfort_targets,
    ordered_by_met,
    policy_map,
    recovery,
    settled_comfortable,
    settled_spread,
)
from bayes_home.occupants import EpisodeMetrics, TrainedOccupants, make_batched_rollout
from bayes_home.policy import CONTINUE, LEAVE, SET_TH, OccupantTables

INC_T, DEC_T, INC_H, DEC_H = range(4)  # the TH option's buttons
MOVES = {INC_T: (1, 0), DEC_T: (-1, 0), INC_H: (0, 1), DEC_H: (0, -1)}  # (ΔT, ΔH) grid steps
SLACK = 2  # SLACK_PRESSES of the module, restated: the test's reference is independent of it
# Button preferences of the forced pressing occupants, best first. "incH, then incT" climbs to
# the top humidity before warming: its path can be longer than the distance + 2 presses allowed.
PREFERENCES = {"incT": (INC_T, DEC_T, INC_H, DEC_H), "incH then incT": (INC_H, INC_T, DEC_T, DEC_H)}


def _targets(config) -> np.ndarray:
    params = home_params(config.occupants, config.home, training=config.training)
    return np.asarray(comfort_targets(params))  # (n, C, 3, nT, nH)


def _forced(config, preference: tuple[int, ...] | None) -> TrainedOccupants:
    """Occupants whose tables are forced. With a button ``preference`` (best first): continue
    inside the comfort target, else set TH with the most preferred button. Without: always
    continue, never press. Leave is never best; the root's table is flat (first unfinished)."""
    targets = _targets(config)
    n, n_levels, _, n_t, n_h = targets.shape
    activity = np.zeros((n, n_levels, N_ACTIVITIES, ACTIVITY_LENGTH, n_t, n_h, 3), np.float32)
    activity[..., LEAVE] = -1.0
    setting = np.zeros((n, n_levels, N_ACTIVITIES, n_t, n_h, 4), np.float32)
    if preference is None:
        activity[..., CONTINUE] = 1.0
    else:
        activity[..., CONTINUE] = targets[:, :, :, None]
        activity[..., SET_TH] = ~targets[:, :, :, None]
        for rank, button in enumerate(preference):
            setting[..., button] = len(preference) - rank
    levels = ACTIVITY_LENGTH + 1
    root = np.zeros((n, n_levels, levels, levels, levels, N_ACTIVITIES), np.float32)
    tables = OccupantTables(jnp.asarray(root), jnp.asarray(activity), jnp.asarray(setting))
    curves = EpisodeMetrics(*(jnp.zeros((n, n_levels, 1)) for _ in range(3)))
    return TrainedOccupants(config=config, seed=0, tables=tables, training_metrics=curves)


def _distance(target: np.ndarray, t: int, h: int) -> int:
    """Brute force: the L1 grid distance from (t, h) to the nearest target point."""
    return min(abs(t - tt) + abs(h - hh) for tt, hh in zip(*np.nonzero(target), strict=True))


def _walk_recovers(target: np.ndarray, t: int, h: int, allowed, preference) -> bool:
    """The forced pressing occupant walked by hand: in the target it settles (and, continuing
    there, completes the activity); outside it presses its most preferred button that is not
    clamped at the grid's end (a frozen occupant skips those)."""
    n_t, n_h = target.shape
    for _ in range(allowed + 1):
        if target[t, h]:
            return True
        for button in preference:
            dt, dh = MOVES[button]
            if 0 <= t + dt < n_t and 0 <= h + dh < n_h:
                t, h = t + dt, h + dh
                break
    return False


def _expected_recovery(targets: np.ndarray, preference, slack) -> np.ndarray:
    expected = np.zeros(targets.shape, bool)
    for index in np.ndindex(*targets.shape[:3]):
        target = targets[index]
        for t, h in np.ndindex(*target.shape):
            allowed = _distance(target, t, h) + slack
            expected[(*index, t, h)] = _walk_recovers(target, t, h, allowed, preference)
    return expected


@pytest.fixture(scope="module")
def pressing(small_config):
    return _forced(small_config, PREFERENCES["incT"])


@pytest.fixture(scope="module")
def never_pressing(small_config):
    return _forced(small_config, None)


@pytest.mark.parametrize("name", list(PREFERENCES))
def test_a_pressing_occupant_recovers_where_its_walk_reaches_the_target_in_time(small_config, name):
    preference = PREFERENCES[name]
    occupants = _forced(small_config, preference)
    targets = _targets(small_config)
    recovered = recovery(occupants, seed=0)
    assert recovered.shape == targets.shape
    np.testing.assert_array_equal(recovered, _expected_recovery(targets, preference, SLACK))
    assert 0 < recovered.mean() < 1  # neither trivially all nor none
    if name == "incH then incT":  # the premise: the press limit decides some starts
        unlimited = _expected_recovery(targets, preference, slack=100)
        assert (unlimited & ~recovered).any()


def test_an_occupant_that_presses_only_inc_t_recovers_from_the_cold_side(pressing):
    targets = _targets(pressing.config)
    recovered = recovery(pressing, seed=0)
    # No start warmer than the whole of its row's target recovers, except next to the top of the
    # grid, where the skipped clamped incT makes the occupant press decT once.
    n_t = targets.shape[-2]
    for index in zip(*np.nonzero(recovered), strict=True):
        *cell, t, h = index
        row = np.nonzero(targets[(*cell, slice(None), h)])[0]
        assert row.size and (t <= row.max() or (t == n_t - 1 and row.max() == n_t - 2))
    # … and every start on the cold side recovers: a's and b's targets shift little from one
    # humidity to the next, so walking along T takes no more than the distance + 2 presses.
    for index in np.ndindex(*targets.shape[:3]):
        for h in range(targets.shape[-1]):
            row = np.nonzero(targets[(*index, slice(None), h)])[0]
            assert recovered[(*index, slice(0, row.min() + 1), h)].all()


def test_an_occupant_that_never_presses_recovers_only_from_its_target(never_pressing):
    targets = _targets(never_pressing.config)
    np.testing.assert_array_equal(recovery(never_pressing, seed=0), targets)


def test_check_of_forced_occupants(pressing, never_pressing):
    targets = _targets(pressing.config)
    reset_t, reset_h = pressing.config.home.grid.reset_index
    assert not targets[..., reset_t, reset_h].any()  # the premise: 18 °C is cold for a and b
    for check in check_occupants(never_pressing, episodes=6, seed=1):
        # It settles where it starts, outside the target, every day.
        assert check.settled_comfortable == (0.0,) * N_ACTIVITIES
        assert check.mean_th_steps == 0
    recovered = recovery(pressing, seed=1)
    for i, check in enumerate(check_occupants(pressing, episodes=6, seed=1)):
        assert check.recovery_rate == recovered[i].mean()
        # It only ever continues inside the target of its day's clothing level: a share below 1
        # would mean the steps were looked up at another level.
        shares = np.array(check.settled_comfortable)
        assert np.isfinite(shares).any()
        np.testing.assert_array_equal(shares[np.isfinite(shares)], 1.0)


def test_records_carry_each_episodes_clothing_level(small_trained):
    config, params = small_trained.config, small_trained.params()
    keys = jax.random.split(jax.random.key(3), 8)
    records = make_batched_rollout(config.home, config.training)(keys, params, jnp.arange(8) % 2)
    clothing = np.asarray(records.clothing)
    assert np.all(clothing == clothing[:, :1]) and set(clothing[:, 0]) <= {0, 1, 2}


# Three episodes of four steps; activity 2 is never settled (its one step is not valid).
HANDMADE = SimpleNamespace(
    valid=np.array([[1, 1, 0, 1], [1, 0, 1, 1], [0, 1, 1, 0]], bool),
    activity=np.array([[0, 0, 1, 1], [0, 1, 1, 1], [2, 0, 1, 1]]),
    temperature=np.array(
        [[20.0, 21.0, 30.0, 23.0], [22.0, 9.0, 24.0, 25.0], [9.0, 26.0, 27.0, 9.0]]
    ),
    humidity=np.array([[40.0, 50.0, 99.0, 45.0], [55.0, 9.0, 60.0, 65.0], [9.0, 70.0, 30.0, 9.0]]),
    temperature_index=np.array([[0, 1, 0, 1], [1, 0, 0, 1], [0, 1, 1, 0]]),
    humidity_index=np.array([[0, 0, 1, 1], [1, 1, 0, 0], [0, 1, 1, 0]]),
)


def test_settled_spread_of_handmade_records():
    mean_t, sd_t, sd_h = settled_spread(HANDMADE)
    for k in range(N_ACTIVITIES):
        episode_t, episode_h = [], []
        for e in range(3):
            steps = [s for s in range(4) if HANDMADE.valid[e, s] and HANDMADE.activity[e, s] == k]
            if steps:
                episode_t.append(np.mean([HANDMADE.temperature[e, s] for s in steps]))
                episode_h.append(np.mean([HANDMADE.humidity[e, s] for s in steps]))
        if not episode_t:
            assert np.isnan(mean_t[k]) and np.isnan(sd_t[k]) and np.isnan(sd_h[k])
            continue
        # Both are float64 means of a few values, summed in different orders: 1e-12 covers it.
        np.testing.assert_allclose(mean_t[k], np.mean(episode_t), rtol=1e-12)
        np.testing.assert_allclose(sd_t[k], np.std(episode_t), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(sd_h[k], np.std(episode_h), rtol=1e-12, atol=1e-12)
    assert np.isnan(mean_t[2])  # the premise of the NaN branch


def test_settled_comfortable_of_handmade_records():
    clothing = np.array([0, 1, 1])
    targets = np.zeros((2, N_ACTIVITIES, 2, 2), bool)  # (C, 3, nT, nH)
    targets[0, 0, 0, 0] = targets[0, 1, 1, 1] = True
    targets[1, 0, 1, 1] = targets[1, 1, 0, 0] = targets[1, 1, 1, 1] = True
    shares = settled_comfortable(HANDMADE, clothing, targets)
    for k in range(N_ACTIVITIES):
        inside = [
            targets[
                clothing[e],
                k,
                HANDMADE.temperature_index[e, s],
                HANDMADE.humidity_index[e, s],
            ]
            for e in range(3)
            for s in range(4)
            if HANDMADE.valid[e, s] and HANDMADE.activity[e, s] == k
        ]
        if inside:
            assert shares[k] == sum(inside) / len(inside)  # a ratio of small counts: exact
        else:
            assert np.isnan(shares[k])
    assert 0 < shares[0] < 1 and 0 < shares[1] < 1  # the handmade case mixes in and out


MET = (1.0, 1.2, 1.4)


@pytest.mark.parametrize(
    ("preferred", "comfortable", "ordered"),
    [
        ((24.0, 23.0, 22.0), (0.0, 0.0, 0.0), True),  # strictly ordered, comfort irrelevant
        ((23.0, 23.0, 23.0), (0.0, 0.0, 0.0), True),  # ties are ordered
        ((22.0, 23.0, 21.0), (0.95, 0.9, 0.5), True),  # 0 < 1 inverted, both in band ≥ 90 %
        ((22.0, 23.0, 21.0), (0.95, 0.89, 1.0), False),  # … one of the pair below 90 %
        ((22.0, 23.0, 24.0), (1.0, 1.0, 0.2), False),  # 1 < 2 inverted, 2 rarely comfortable
        ((22.0, np.nan, 21.0), (0.0, np.nan, 0.0), True),  # an activity never settled is skipped
    ],
)
def test_ordered_by_met_where_the_band_allows_it(preferred, comfortable, ordered):
    assert ordered_by_met(MET, preferred, comfortable) is ordered


def test_ordered_by_met_ignores_activities_of_equal_met():
    assert ordered_by_met((1.2, 1.2, 1.4), (22.0, 23.0, 21.0), (0.0, 0.0, 0.0))


@pytest.mark.parametrize("clothing", [None, 0, 2])
def test_policy_map_is_the_tables_argmax(small_trained, clothing):
    rng = np.random.default_rng(0)
    tables = small_trained.tables
    shuffled = tables._replace(
        activity=jnp.asarray(rng.normal(size=tables.activity.shape), jnp.float32),
        setting=jnp.asarray(rng.normal(size=tables.setting.shape), jnp.float32),
    )
    trained = small_trained._replace(tables=shuffled)
    actions = policy_map(trained, clothing)
    level = 1 if clothing is None else clothing  # the middle of three levels by default
    activity, setting = np.asarray(shuffled.activity), np.asarray(shuffled.setting)
    n, _, n_t, n_h = actions.shape
    for i, k, t, h in np.ndindex(*actions.shape):
        choice = int(np.argmax(activity[i, level, k, 0, t, h]))
        if choice == SET_TH:  # the frozen occupant skips the buttons clamped at the grid's ends
            movable = [t < n_t - 1, t > 0, h < n_h - 1, h > 0]
            buttons = [b for b in range(4) if movable[b]]
            choice = 2 + max(buttons, key=lambda b: setting[i, level, k, t, h, b])
        assert actions[i, k, t, h] == choice, (i, k, t, h)
    assert set(np.unique(actions)) >= {0, 1, 2, 3, 4, 5}  # the random tables reach every primitive


def test_policy_map_refuses_a_level_it_does_not_have(small_trained):
    with pytest.raises(ValueError, match="clothing = 3 is not allowed"):
        policy_map(small_trained, 3)
