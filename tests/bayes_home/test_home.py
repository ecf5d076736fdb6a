"""The functional home: grid invariants, timer, rewards on hand-built policies, SHS order and
scoring, padding, vmap, and the Q-learning fixed points of ``learn``."""

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayes_home.comfort import pmv_grid, pmv_ppd
from bayes_home.config import HomeConfig, OccupantSpec, TrainingConfig
from bayes_home.home import (
    OCCUPANT_ACTIONS,
    SHS_ACTIONS,
    SHS_NONE,
    home_params,
    make_home,
    step_draws,
)
from bayes_home.policy import Experience, OccupantTables, initial_tables
from bayes_home.schedules import leave_costs

HOME = HomeConfig()
SHADOW_HOME = HomeConfig(shs_applied=False)
TRAINING = TrainingConfig()
N_STEPS = 160  # longer than the 140-step timer (SPEC §1), so padding steps are exercised
TEMPERATURES = np.arange(15.0, 30.0)  # SPEC §1 grid
HUMIDITIES = np.arange(30.0, 71.0, 5.0)
CONTINUE, LEAVE, SET_TH = 0, 1, 2  # activity-level actions
INC_T, DEC_T, INC_H, DEC_H = 0, 1, 2, 3  # TH-option actions, same codes as the SHS's
# A band so wide that no grid point is uncomfortable: rewards are the schedules alone.
UNFUSSY = OccupantSpec("unfussy", met=(1.2, 1.2, 1.2), band=3.0)  # |PMV| ≤ 1.8 on the grid
LEVELS = len(UNFUSSY.clothing_levels)  # 3: clothing varies from day to day by default
TEMPERATURE_MOVE = {0: 1, 1: -1}  # SHS/TH action code -> grid steps
HUMIDITY_MOVE = {2: 1, 3: -1}


def forced_tables(choices=None, th_action=INC_T, home=HOME, levels=LEVELS) -> OccupantTables:
    """Q-tables of one occupant whose greedy policy is fixed by hand, the same at each of its
    ``levels`` clothing levels.

    ``choices`` (3, 40) is the activity-level action at each (activity, progress) whatever the
    TH (default: always continue); the TH option always picks ``th_action``; the root is all
    zeros (ties broken at random).
    """
    choices = np.zeros((3, 40), int) if choices is None else np.asarray(choices)
    n_t, n_h = home.grid.n_temperatures, home.grid.n_humidities
    activity = np.eye(3, dtype=np.float32)[choices][None, None, :, :, None, None, :]
    setting = np.eye(4, dtype=np.float32)[th_action]
    return OccupantTables(
        root=jnp.zeros((1, levels, 41, 41, 41, 3)),
        activity=jnp.asarray(np.broadcast_to(activity, (1, levels, 3, 40, n_t, n_h, 3))),
        setting=jnp.asarray(np.broadcast_to(setting, (1, levels, 3, n_t, n_h, 4))),
    )


@functools.cache
def episode_runner(home: HomeConfig):
    """jit(run(key, params, occupant, shs_actions, epsilon, clothing, shs_applied)) -> (first
    state, per-step outputs); ``clothing`` None draws the clothing level at reset;
    ``shs_applied`` (None: the home's) goes to every step."""
    env = make_home(home, TRAINING)

    def run(key, params, occupant, shs_actions, epsilon, clothing=None, shs_applied=None):
        key_reset, key_steps = jax.random.split(key)
        _, state = env.reset(key_reset, params, occupant, epsilon, clothing=clothing)

        def one_step(state, inputs):
            key_step, shs_action = inputs
            obs, new_state, shs_reward, done, record = env.step(
                key_step, state, shs_action, params, epsilon, shs_applied
            )
            return new_state, (record, done, new_state, obs, shs_reward)

        steps = (jax.random.split(key_steps, shs_actions.shape[0]), shs_actions)
        _, outputs = jax.lax.scan(one_step, state, steps)
        return state, outputs

    return jax.jit(run)


def run_episode(tables, occupant_spec=UNFUSSY, home=HOME, shs_actions=None, seed=0, clothing=None,
                shs_applied=None):  # fmt: skip
    params = home_params((occupant_spec,), home, tables)
    shs = jnp.full(N_STEPS, SHS_NONE, jnp.int32) if shs_actions is None else shs_actions
    clothing = None if clothing is None else jnp.int32(clothing)
    first, (record, done, states, obs, shs_reward) = episode_runner(home)(
        jax.random.key(seed), params, 0, jnp.asarray(shs, jnp.int32), 0.0, clothing, shs_applied
    )
    to_numpy = functools.partial(jax.tree.map, np.asarray)
    return to_numpy(first), to_numpy(record), np.asarray(done), to_numpy(states), to_numpy(obs)


def progress_at_each_step(record) -> np.ndarray:
    """t_k before each step, counted from the records (continue/leave advance the activity)."""
    counts, progress = np.zeros(3, int), []
    for activity, action in zip(record.activity, record.occupant_action, strict=True):
        progress.append(counts[activity])
        counts[activity] += action in (CONTINUE, LEAVE)
    return np.array(progress)


def test_unfussy_occupant_is_comfortable_everywhere():
    # Precondition of the hand-built episodes below: no comfort penalty anywhere on the grid.
    params = home_params((UNFUSSY,), HOME)
    np.testing.assert_array_equal(np.asarray(params.penalty), 0.0)


def test_always_continue_comfortably_earns_the_maximum():
    _, record, done, _, _ = run_episode(forced_tables())
    assert record.active.sum() == 120  # 3 activities × 40 continues
    assert record.reward.sum() == 294  # SPEC §3 maximum; small integers add exactly in float32
    assert done[119] and not done[:119].any()
    assert np.all(record.occupant_action[:120] == CONTINUE) and record.valid[:120].all()
    # Each activity runs 0 … 39 once (the root may order them at random).
    np.testing.assert_array_equal(np.bincount(record.activity[:120], minlength=3), [40, 40, 40])


# (activity, progress, r_k(t), c_k(t)) read off SPEC §3 by hand.
LEAVES = [(0, 10, 10, 3), (0, 6, 0, 0), (1, 2, 25, 10), (1, 12, 0, 8), (2, 37, 24, 2)]


@pytest.mark.parametrize(("activity", "progress", "reward", "cost"), LEAVES)
def test_leave_at_a_known_progress_costs_c_k(activity, progress, reward, cost):
    choices = np.zeros((3, 40), int)
    choices[activity, progress] = LEAVE
    _, record, _, _, _ = run_episode(forced_tables(choices))
    active = record.active
    leaves = np.flatnonzero(record.occupant_action[active] == LEAVE)
    assert leaves.size == 1
    step = leaves[0]
    assert record.activity[step] == activity and progress_at_each_step(record)[step] == progress
    assert record.reward[step] == -cost and record.valid[step]
    # leave advances t_k like continue: the episode is as long, the reward r_k(t) is lost.
    assert active.sum() == 120
    assert record.reward.sum() == 294 - reward - cost


def spec_penalty(pmv: float, band: float) -> float:
    """SPEC §2 comfort penalty tiers."""
    size = abs(pmv)
    return 0.0 if size <= band else -1.0 if size <= 1 else -2.0 if size <= 1.5 else -3.0


@pytest.mark.parametrize("clothing", range(LEVELS))
def test_continue_at_an_uncomfortable_th_adds_the_comfort_penalty(clothing):
    occupant = OccupantSpec.paper("a")
    _, record, _, _, _ = run_episode(forced_tables(), occupant_spec=occupant, clothing=clothing)
    # The occupant never moves TH, so every step is at the reset point 18 °C, 50 %RH …
    assert np.all(record.temperature[record.active] == 18.0)
    # … dressed in the day's clothing: clo 0.4, 0.5 or 0.6 (SPEC §2 ± clothing_spread 0.1).
    assert np.all(record.clothing == clothing)
    clo = (0.4, 0.5, 0.6)[clothing]
    pmv = pmv_ppd(18.0, 25.0, 0.0, 50.0, np.array(occupant.met), clo, limit_inputs=False).pmv
    penalties = np.array([spec_penalty(p, occupant.band) for p in np.asarray(pmv)])
    assert penalties.min() < 0  # the reset point is uncomfortable for at least one activity
    active = record.active
    activities = record.activity[active]
    base = spec_rewards(activities, progress_at_each_step(record)[active])
    expected_steps = np.array(base) + penalties[activities]
    np.testing.assert_array_equal(record.reward[active], expected_steps)
    assert record.reward.sum() == 294 + 40 * penalties.sum()


def spec_rewards(activities, progress):
    """r_k(t) of SPEC §3 at each (k, t)."""
    peaks = {
        1: {1: 25, 2: 25, 16: 15, 17: 15, 37: 5, 38: 5},
        2: {5: 8, 6: 8, 12: 16, 13: 16, 20: 10, 21: 10, 25: 4, 26: 4, 37: 24, 38: 24},
    }
    return [
        (min(t, 40 - t) if t % 5 == 0 else 0) if k == 0 else peaks[k].get(t, 0)
        for k, t in zip(activities, progress, strict=True)
    ]


def test_timer_ends_an_episode_that_never_finishes():
    always_set = np.full((3, 40), SET_TH)
    home = dataclasses.replace(HOME, skip_clamped_buttons="never")
    _, record, done, states, _ = run_episode(forced_tables(always_set, INC_T, home), home=home)
    # SPEC §1: 140 steps and the episode is over, exactly at the 140th.
    assert not done[:139].any() and done[139:].all()
    assert record.active[:140].all() and not record.active[140:].any()
    assert np.all(record.occupant_action[:140] == OCCUPANT_ACTIONS.index("incT"))
    assert record.reward.sum() == -140  # SPEC §3: each TH primitive costs 1
    # incT from 18 °C climbs one step a primitive and then stays clamped at 29 °C.
    np.testing.assert_array_equal(record.temperature[:140], np.minimum(18 + np.arange(140), 29))
    assert np.all(states.progress == 0)


@pytest.mark.parametrize("rule", ["frozen", "always"])
def test_an_occupant_that_skips_clamped_buttons_never_presses_one(rule):
    always_set = np.full((3, 40), SET_TH)
    home = dataclasses.replace(HOME, skip_clamped_buttons=rule)  # frozen: run_episode is frozen
    _, record, _, _, _ = run_episode(forced_tables(always_set, INC_T, home), home=home)
    # Up to 29 °C it presses incT; there incT would change nothing, so it presses another button.
    assert np.all(record.occupant_action[:11] == OCCUPANT_ACTIONS.index("incT"))
    np.testing.assert_array_equal(record.temperature[:12], 18 + np.arange(12))
    at_top = record.active & (record.temperature == 29)
    assert at_top.sum() > 40  # it comes back up after each step down
    assert not np.any(record.occupant_action[at_top] == OCCUPANT_ACTIONS.index("incT"))


def test_an_episodes_draws_made_at_once_are_each_steps_own():
    # Training makes every step's draws before the episode (vmapped over the steps' keys); each
    # must be what the step alone draws from its key, bit for bit.
    keys = jax.random.split(jax.random.key(3), 140)
    together = jax.jit(jax.vmap(lambda key: step_draws(key, 0.2)))(keys)
    alone = jax.jit(lambda key: step_draws(key, 0.2))
    for step in (0, 1, 77, 139):
        for batched, single in zip(
            jax.tree.leaves(together), jax.tree.leaves(alone(keys[step])), strict=True
        ):
            np.testing.assert_array_equal(batched[step], single)


def test_a_frozen_occupant_draws_nothing():
    assert jax.tree.leaves(step_draws(jax.random.key(0), 0.0)) == []
    assert jax.tree.leaves(step_draws(None, 0)) == []


@pytest.mark.parametrize(("rule", "presses_clamped"), [("frozen", True), ("always", False)])
def test_a_learning_occupant_skips_clamped_buttons_only_when_always(rule, presses_clamped):
    home = dataclasses.replace(HOME, skip_clamped_buttons=rule)
    params = home_params((UNFUSSY,), home, forced_tables(np.full((3, 40), SET_TH), INC_T, home))
    env = make_home(home)
    _, state = env.reset(jax.random.key(0), params, 0)
    state = state._replace(temperature_index=jnp.int32(home.grid.n_temperatures - 1))
    _, _, record, _ = env.transition(step_draws(None, 0.0), state, SHS_NONE, params, 0.0, 0.1, True)
    assert (int(record.occupant_action) == OCCUPANT_ACTIONS.index("incT")) == presses_clamped


def test_clamped_button_rule_is_checked():
    with pytest.raises(ValueError, match="skip_clamped_buttons.*'never', 'frozen', 'always'"):
        dataclasses.replace(HOME, skip_clamped_buttons=True)


def test_padding_after_done_is_inactive_and_changes_nothing():
    shs = jax.random.randint(jax.random.key(3), (N_STEPS,), 0, 4)  # never "none"
    _, record, done, states, _ = run_episode(forced_tables(), shs_actions=shs)
    end = int(np.flatnonzero(done)[0]) + 1
    assert end < 140  # the occupant completes before the timer, as SHS moves do not hurt it
    padding = slice(end, None)
    assert not record.active[padding].any() and not record.valid[padding].any()
    np.testing.assert_array_equal(record.reward[padding], 0.0)
    np.testing.assert_array_equal(record.shs_reward[padding], 0.0)
    for name, values in states._asdict().items():
        np.testing.assert_array_equal(
            values[padding], values[end - 1][None].repeat(N_STEPS - end, 0), err_msg=name
        )


def test_learning_on_a_padding_step_changes_no_table():
    tables = forced_tables()
    params = home_params((UNFUSSY,), HOME, tables)
    _, _, _, states, _ = run_episode(tables)
    finished = jax.tree.map(lambda values: jnp.asarray(values[-1]), states)
    assert bool(finished.done)
    learning_step = jax.jit(functools.partial(make_home(HOME, TRAINING).transition, learning=True))
    new_state, new_tables, record, experience = learning_step(
        step_draws(jax.random.key(1), 0.5), finished, INC_T, params, 0.5, 0.3
    )
    assert not bool(experience.live) and not bool(record.active)
    for before, after in zip(tables, new_tables, strict=True):
        np.testing.assert_array_equal(before, after)
    for before, after in zip(finished, new_state, strict=True):
        np.testing.assert_array_equal(before, after)


@pytest.mark.parametrize("home", [HOME, SHADOW_HOME], ids=["applied", "shadow"])
def test_shs_acts_before_the_occupant_only_when_applied(home):
    shs = jnp.array([INC_T, INC_T, DEC_H] + [SHS_NONE] * (N_STEPS - 3))
    _, record, _, states, _ = run_episode(forced_tables(), home=home, shs_actions=shs)
    if home.shs_applied:
        # The occupant acts (continue) at the TH the SHS has just set.
        np.testing.assert_array_equal(record.temperature[:4], [19, 20, 20, 20])
        np.testing.assert_array_equal(record.humidity[:4], [50, 50, 45, 45])
    else:
        assert np.all(record.temperature[record.active] == 18.0)
        assert np.all(record.humidity[record.active] == 50.0)
    # Either way the SHS is scored against the occupant's action (continue: "none" is right).
    np.testing.assert_array_equal(record.shs_reward[:4], [-1, -1, -1, 0])


def test_a_traced_shs_applied_gives_each_modes_step():
    """One program for both modes (the SHS protocol's training and test episodes): ``step`` with
    ``shs_applied`` traced gives, bit for bit, the records of the applied and the shadow home."""
    shs = jnp.array([INC_T, INC_T, DEC_H] + [SHS_NONE] * (N_STEPS - 3), jnp.int32)
    for home in (HOME, SHADOW_HOME):
        expected = run_episode(forced_tables(), home=home, shs_actions=shs)[1]
        flag = jnp.bool_(home.shs_applied)  # on the shadow home: the flag, not the config, decides
        got = run_episode(forced_tables(), home=SHADOW_HOME, shs_actions=shs, shs_applied=flag)[1]
        for name, want in expected._asdict().items():
            np.testing.assert_array_equal(getattr(got, name), want, err_msg=name)


def test_occupant_th_primitive_follows_the_applied_shs_action():
    always_set = np.full((3, 40), SET_TH)
    shs = jnp.array([INC_T] + [SHS_NONE] * (N_STEPS - 1))
    _, record, _, states, _ = run_episode(forced_tables(always_set, INC_T), shs_actions=shs)
    assert record.temperature[0] == 19.0  # SHS incT applied first …
    assert TEMPERATURES[states.temperature_index[0]] == 20.0  # … then the occupant's incT
    assert record.shs_reward[0] == 0.0  # it matched the occupant's primitive


@pytest.mark.parametrize("shs_action", range(5), ids=SHS_ACTIONS)
@pytest.mark.parametrize(
    ("choice", "th_action", "target"),
    [(CONTINUE, INC_T, SHS_NONE), (SET_TH, INC_H, INC_H), (SET_TH, DEC_T, DEC_T)],
    ids=["continue", "setTH-incH", "setTH-decT"],
)
def test_shs_reward_is_zero_only_when_it_matches_the_occupant(
    choice, th_action, target, shs_action
):
    tables = forced_tables(np.full((3, 40), choice), th_action)
    shs = jnp.full(N_STEPS, shs_action)
    _, record, _, _, _ = run_episode(tables, home=SHADOW_HOME, shs_actions=shs)
    # Until the grid's end stops the forced button (H reaches 70 %RH after 4 incH), the occupant
    # presses it; from then on its primitive, whatever it is, is the SHS's target.
    assert record.occupant_action[0] == (CONTINUE if choice == CONTINUE else 2 + th_action)
    primitive = record.occupant_action[record.active]
    targets = np.where(primitive >= 2, primitive - 2, SHS_NONE)
    assert targets[0] == target
    np.testing.assert_array_equal(
        record.shs_reward[record.active], np.where(targets == shs_action, 0.0, -1.0)
    )


# ------------------------------------------------------------------------------------------
# Day-to-day clothing: one comfort table and one policy per clothing level, the level drawn at
# reset (or given) and kept for the episode.

ONE_OUTFIT = OccupantSpec.paper("a", clothing_spread=0.0)  # the paper's occupant a


def test_home_params_tabulate_pmv_per_clothing_level():
    # b dresses 0.4, 0.5 or 0.6 clo; the one-outfit a repeats its 0.5 clo at each of the levels.
    params = home_params((ONE_OUTFIT, OccupantSpec.paper("b")), HOME)
    assert params.pmv.shape == params.penalty.shape == (2, 3, 3, 15, 9)
    assert params.tables.activity.shape[:2] == params.tables.setting.shape[:2] == (2, 3)
    assert params.tables.root.shape[:2] == (2, 3)
    pmv = np.asarray(params.pmv)
    for met, clo, got in [(ONE_OUTFIT.met, 0.5, pmv[0, c]) for c in range(3)] + [
        ((1.15, 1.25, 1.45), clo, pmv[1, c]) for c, clo in enumerate((0.4, 0.5, 0.6))
    ]:
        want = pmv_grid(TEMPERATURES, HUMIDITIES, np.array(met), clo, 25.0, 0.0, 0.0)
        np.testing.assert_array_equal(got, np.asarray(want, np.float32))
    # More clothing feels warmer everywhere (ISO 7730): PMV rises with clo at every point.
    assert (pmv[1, 0] < pmv[1, 1]).all() and (pmv[1, 1] < pmv[1, 2]).all()


N_RESETS = 3000
# Counts of a uniform draw of 3 levels: binomial sd = √(3000 · 1/3 · 2/3) ≈ 26, so 5 sd ≈ 129
# (a fair draw falls outside about once in 10⁶); a level never drawn is ~39 sd out, one drawn at
# half or twice its share far more. (A 30 % share instead of 33 % would pass: 3.9 sd.)
RESET_COUNT_ATOL = 5 * math.sqrt(N_RESETS * (1 / 3) * (2 / 3))


def reset_many(params, clothing=None, home=HOME, epsilon=0.0):
    env = make_home(home, TRAINING)
    keys = jax.random.split(jax.random.key(11), N_RESETS)
    reset = jax.vmap(lambda key: env.reset(key, params, 0, epsilon, clothing=clothing)[1])
    return jax.tree.map(np.asarray, jax.jit(reset)(keys))


def test_reset_draws_the_clothing_level_uniformly():
    states = reset_many(home_params((OccupantSpec.paper("a"),), HOME))
    counts = np.bincount(states.clothing, minlength=3)
    assert counts.sum() == N_RESETS and len(counts) == 3
    np.testing.assert_allclose(counts, N_RESETS / 3, atol=RESET_COUNT_ATOL)


@pytest.mark.parametrize("clothing", range(3))
def test_reset_dresses_the_occupant_as_told(clothing):
    states = reset_many(home_params((OccupantSpec.paper("a"),), HOME), clothing=clothing)
    assert np.all(states.clothing == clothing)


@pytest.mark.parametrize("clothing", [-1, 3])
def test_reset_refuses_a_clothing_level_the_occupant_does_not_have(clothing):
    params = home_params((OccupantSpec.paper("a"),), HOME)
    with pytest.raises(ValueError, match=f"clothing = {clothing} is not allowed: a level 0 … 2"):
        make_home(HOME).reset(jax.random.key(0), params, 0, clothing=clothing)


def test_one_clothing_level_draws_nothing_at_reset():
    # With one outfit the reset's keys are those it had before clothing varied: the random start
    # and the exploring root's choice are those of clothing=0 given, key for key.
    home = dataclasses.replace(HOME, grid=dataclasses.replace(HOME.grid, random_reset=True))
    params = home_params((ONE_OUTFIT,), home)
    assert params.pmv.shape[1] == 1
    drawn, given = reset_many(params, home=home, epsilon=1.0), reset_many(params, 0, home, 1.0)
    for name, value in drawn._asdict().items():
        np.testing.assert_array_equal(value, getattr(given, name), err_msg=name)
    assert np.all(drawn.clothing == 0)
    assert len(np.unique(drawn.temperature_index)) == 15 and len(np.unique(drawn.activity)) == 3


def test_the_occupant_acts_on_the_policy_of_the_days_clothing():
    # Level 0 always continues, level 1 always presses incT, level 2 always leaves.
    per_level = [forced_tables(np.full((3, 40), choice), INC_T, levels=1)
                 for choice in (CONTINUE, SET_TH, LEAVE)]  # fmt: skip
    tables = jax.tree.map(lambda *levels: jnp.concatenate(levels, 1), *per_level)
    records = [run_episode(tables, clothing=c)[1] for c in range(3)]
    for clothing, record in enumerate(records):
        assert np.all(record.clothing == clothing)  # kept for the whole episode, padding too
    assert np.all(records[0].occupant_action[records[0].active] == CONTINUE)
    assert records[1].occupant_action[0] == OCCUPANT_ACTIONS.index("incT")
    assert not np.any(records[1].valid)  # it never continues nor leaves: the timer ends it
    assert np.all(records[2].occupant_action[records[2].active] == LEAVE)
    assert records[2].reward.sum() == -leave_costs().sum()  # every c_k(t) paid, no r_k(t) earned


# ------------------------------------------------------------------------------------------
# Random occupants and a random SHS: invariants, and vmap equal to a loop.

N_RANDOM_HOMES = 24


RANDOM_BASE = home_params((OccupantSpec.paper("a"),), HOME)


def random_params(key):
    """Occupant a with Q-tables drawn at random (any policy whatsoever)."""
    key_root, key_activity, key_setting = jax.random.split(key, 3)
    base = RANDOM_BASE
    tables = OccupantTables(
        *(
            jax.random.normal(k, table.shape)
            for k, table in zip((key_root, key_activity, key_setting), base.tables, strict=True)
        )
    )
    return base._replace(tables=tables)


def run_random_home(key):
    key_params, key_shs, key_run = jax.random.split(key, 3)
    shs = jax.random.randint(key_shs, (N_STEPS,), 0, 5)
    # ε = 0.3 on top of random tables: exploration keys matter, so vmap vs loop is a real test.
    return episode_runner(HOME)(key_run, random_params(key_params), 0, shs, 0.3)


@pytest.fixture(scope="module")
def random_homes():
    keys = jax.random.split(jax.random.key(2024), N_RANDOM_HOMES)
    batched = jax.jit(jax.vmap(run_random_home))(keys)
    return keys, jax.tree.map(np.asarray, batched)


def test_th_stays_on_the_grid_whatever_anyone_does(random_homes):
    _, (first, (record, done, states, obs, _)) = random_homes
    assert np.isin(record.temperature, TEMPERATURES).all()
    assert np.isin(record.humidity, HUMIDITIES).all()
    assert ((states.temperature_index >= 0) & (states.temperature_index < 15)).all()
    assert ((states.humidity_index >= 0) & (states.humidity_index < 9)).all()
    # Some homes must reach both ends of both axes, or clamping was not exercised.
    for values, grid in ((record.temperature, TEMPERATURES), (record.humidity, HUMIDITIES)):
        assert values.min() == grid[0] and values.max() == grid[-1]


def test_th_moves_follow_shs_then_occupant(random_homes):
    _, (first, (record, _, states, _, _)) = random_homes
    before_t = np.concatenate(
        [first.temperature_index[:, None], states.temperature_index[:, :-1]], 1
    )
    before_h = np.concatenate([first.humidity_index[:, None], states.humidity_index[:, :-1]], 1)

    def moved(index, codes, moves, size):
        return np.clip(index + np.vectorize(lambda c: moves.get(int(c), 0))(codes), 0, size - 1)

    acted_t = moved(before_t, record.shs_action, TEMPERATURE_MOVE, 15)
    acted_h = moved(before_h, record.shs_action, HUMIDITY_MOVE, 9)
    live = record.active
    np.testing.assert_array_equal(TEMPERATURES[acted_t][live], record.temperature[live])
    np.testing.assert_array_equal(HUMIDITIES[acted_h][live], record.humidity[live])
    occupant_th = np.where(record.occupant_action >= 2, record.occupant_action - 2, SHS_NONE)
    after_t = moved(acted_t, occupant_th, TEMPERATURE_MOVE, 15)
    after_h = moved(acted_h, occupant_th, HUMIDITY_MOVE, 9)
    np.testing.assert_array_equal(after_t[live], states.temperature_index[live])
    np.testing.assert_array_equal(after_h[live], states.humidity_index[live])


def test_random_episode_records_are_consistent(random_homes):
    _, (_, (record, done, states, obs, shs_reward)) = random_homes
    assert (record.active.sum(1) <= 140).all() and done[:, -1].all()
    np.testing.assert_array_equal(record.valid, record.active & (record.occupant_action < 2))
    setting = record.active & (record.occupant_action >= 2)
    np.testing.assert_array_equal(record.reward[setting], -1.0)  # SPEC §3 effort
    target = np.where(record.occupant_action >= 2, record.occupant_action - 2, SHS_NONE)
    expected = np.where(record.active & (record.shs_action != target), -1.0, 0.0)
    np.testing.assert_array_equal(record.shs_reward, expected)
    np.testing.assert_array_equal(shs_reward, record.shs_reward)
    assert (states.progress <= 40).all()
    # Each home's clothing level is drawn at reset and kept: the same at every step.
    np.testing.assert_array_equal(record.clothing, states.clothing)
    np.testing.assert_array_equal(record.clothing, record.clothing[:, :1].repeat(N_STEPS, 1))
    assert set(np.unique(record.clothing)) <= {0, 1, 2}
    # The observation never carries the occupant nor its clothing; it is (activity, T, H) of
    # the new state.
    assert obs._fields == ("activity", "temperature_index", "humidity_index")
    np.testing.assert_array_equal(obs.temperature_index, states.temperature_index)


def test_vmap_over_homes_equals_a_python_loop(random_homes):
    keys, batched = random_homes
    for home in range(4):
        single = jax.tree.map(np.asarray, run_random_home(keys[home]))
        for got, want in zip(jax.tree.leaves(single), jax.tree.leaves(batched), strict=True):
            np.testing.assert_array_equal(got, want[home])


# ------------------------------------------------------------------------------------------
# Q-learning fixed points of ``learn``, from zero tables and a repeated hand-made experience.

# Zero start tables (neither the felt-comfort nor the optimistic start): the fixed points below
# are those of ``learn`` alone.
PLAIN_TRAINING = TrainingConfig(optimistic_start=False, felt_comfort_start=False)
ALPHA = 0.3  # SPEC §3 α_0
REPEATS = 3000  # slowest case contracts by 1 − α(1 − γ) = 0.985 a step: 0.985**3000 ≈ 1e-20
T_INDEX, H_INDEX = 3, 4
# Fixed points of order 10–100 after thousands of float32 updates: relative 1e-5.
RTOL = 1e-5


def hand_experience(**changes) -> Experience:
    values = dict(
        live=True, occupant=0, clothing=0, activity=0, progress=5, temperature_index=T_INDEX,
        humidity_index=H_INDEX, choice=CONTINUE, th_action=INC_T, reward=1.0, next_progress=6,
        next_temperature_index=T_INDEX, next_humidity_index=H_INDEX, activity_over=False,
        stint_start=[0, 0, 0], stint_return=0.0, stint_discount=1.0, root_progress=[6, 0, 0],
        root_update=False,
    )  # fmt: skip
    values.update(changes)
    return Experience(**{name: jnp.asarray(value) for name, value in values.items()})


@functools.cache
def repeated_learn():
    learn = make_home(HOME, PLAIN_TRAINING).learn

    def run(tables, experience, pmv):
        return jax.lax.fori_loop(
            0, REPEATS, lambda _, tables: learn(tables, experience, pmv, ALPHA), tables
        )

    return jax.jit(run)


def learn_repeatedly(experience, tables=None, pmv=None):
    tables = initial_tables(1, HOME, PLAIN_TRAINING) if tables is None else tables
    pmv = jnp.zeros((1, 1, 3, 15, 9)) if pmv is None else pmv
    return tables, jax.tree.map(np.asarray, repeated_learn()(tables, experience, pmv))


def changed_entries(before, after):
    return {
        name: int(np.sum(np.asarray(b) != a))
        for name, b, a in zip(before._fields, before, after, strict=True)
    }


def test_self_loop_continue_converges_to_the_geometric_sum():
    # Continue from a state back to itself: Q = r / (1 − γ_activity) = 1 / 0.05.
    experience = hand_experience(next_progress=5, reward=1.0)
    before, after = learn_repeatedly(experience)
    np.testing.assert_allclose(
        after.activity[0, 0, 0, 5, T_INDEX, H_INDEX, CONTINUE], 20.0, rtol=RTOL
    )
    assert changed_entries(before, after) == {"root": 0, "activity": 1, "setting": 0}


def test_continue_converges_to_reward_plus_discounted_max_of_next_state():
    tables = initial_tables(1, HOME, PLAIN_TRAINING)
    tables = tables._replace(
        activity=tables.activity.at[0, 0, 0, 6, T_INDEX, H_INDEX].set(jnp.array([2.0, 7.0, -1.0]))
    )
    before, after = learn_repeatedly(hand_experience(reward=3.0), tables)
    # r + γ max Q' = 3 + 0.95 · 7
    np.testing.assert_allclose(
        after.activity[0, 0, 0, 5, T_INDEX, H_INDEX, CONTINUE], 9.65, rtol=RTOL
    )
    np.testing.assert_array_equal(after.activity[0, 0, 0, 6, T_INDEX, H_INDEX], [2.0, 7.0, -1.0])
    assert changed_entries(before, after)["activity"] == 1


def test_leave_is_terminal_for_the_activity_level():
    tables = initial_tables(1, HOME, PLAIN_TRAINING)
    tables = tables._replace(activity=tables.activity.at[0, 0, 0, 6].set(50.0))  # ignored: terminal
    experience = hand_experience(choice=LEAVE, reward=-3.0, activity_over=True)
    _, after = learn_repeatedly(experience, tables)
    np.testing.assert_allclose(after.activity[0, 0, 0, 5, T_INDEX, H_INDEX, LEAVE], -3.0, rtol=RTOL)


def test_th_option_converges_to_effort_shaping_and_value_change():
    here, there = (0, 0, 0, 5, T_INDEX, H_INDEX), (0, 0, 0, 5, T_INDEX + 1, H_INDEX)
    tables = initial_tables(1, HOME, PLAIN_TRAINING)
    activity = tables.activity.at[here].set(jnp.array([100.0, 0.0, 0.0]))
    tables = tables._replace(activity=activity.at[there].set(jnp.array([50.0, 0.0, 0.0])))
    pmv = jnp.zeros((1, 1, 3, 15, 9)).at[0, 0, 0, T_INDEX, H_INDEX].set(-0.8)
    pmv = pmv.at[0, 0, 0, T_INDEX + 1, H_INDEX].set(-0.5)
    experience = hand_experience(
        choice=SET_TH, th_action=INC_T, reward=-1.0, next_progress=5,
        next_temperature_index=T_INDEX + 1,
    )  # fmt: skip
    _, after = learn_repeatedly(experience, tables, pmv)
    # Activity level: setTH bootstraps from the new TH with γ = discount_activity_setting = 1.
    np.testing.assert_allclose(after.activity[(*here, SET_TH)], -1.0 + 50.0, rtol=RTOL)
    # Option: −effort + shaping·(|PMV| gain 0.3) + γ_setting (max Q there − max Q here).
    expected = -1.0 + 1.0 * 0.3 + 0.9 * (50.0 - 100.0)
    np.testing.assert_allclose(after.setting[0, 0, 0, T_INDEX, H_INDEX, INC_T], expected, rtol=RTOL)


@pytest.mark.parametrize(
    ("root_progress", "expected"),
    [([40, 5, 0], 12.5 + 0.729 * 8.0), ([40, 40, 40], 12.5)],
    ids=["best-unfinished", "all-complete"],
)
def test_root_converges_to_stint_return_plus_discounted_best_unfinished(root_progress, expected):
    tables = initial_tables(1, HOME, PLAIN_TRAINING)
    # At (40, 5, 0) activity 0 is finished: its 999 must be ignored, the best is 8.
    root = tables.root.at[0, 0, 40, 5, 0].set(jnp.array([999.0, 3.0, 8.0]))
    tables = tables._replace(root=root.at[0, 0, 40, 40, 40].set(999.0))
    experience = hand_experience(
        choice=LEAVE, activity_over=True, root_update=True, stint_return=12.5,
        stint_discount=0.9**3, root_progress=root_progress,
    )  # fmt: skip
    _, after = learn_repeatedly(experience, tables)
    np.testing.assert_allclose(after.root[0, 0, 0, 0, 0, 0], expected, rtol=RTOL)


def test_a_step_that_is_not_live_teaches_nothing():
    experience = hand_experience(
        live=False, choice=SET_TH, root_update=True, stint_return=5.0, reward=4.0
    )
    before, after = learn_repeatedly(experience)
    assert changed_entries(before, after) == {"root": 0, "activity": 0, "setting": 0}


def test_learning_at_one_clothing_level_leaves_the_other_alone():
    # The TH-option case above, learnt by level 1 of two: its own tables and its own PMV.
    here, there = (0, 1, 0, 5, T_INDEX, H_INDEX), (0, 1, 0, 5, T_INDEX + 1, H_INDEX)
    tables = initial_tables(1, HOME, PLAIN_TRAINING, clothing_levels=2)
    activity = tables.activity.at[here].set(jnp.array([100.0, 0.0, 0.0]))
    tables = tables._replace(activity=activity.at[there].set(jnp.array([50.0, 0.0, 0.0])))
    pmv = jnp.full((1, 2, 3, 15, 9), 2.0)  # level 0 feels otherwise: its PMV must not be used
    pmv = pmv.at[0, 1, 0, T_INDEX, H_INDEX].set(-0.8).at[0, 1, 0, T_INDEX + 1, H_INDEX].set(-0.5)
    experience = hand_experience(
        clothing=1, choice=SET_TH, th_action=INC_T, reward=-1.0, next_progress=5,
        next_temperature_index=T_INDEX + 1,
    )  # fmt: skip
    before, after = learn_repeatedly(experience, tables, pmv)
    np.testing.assert_allclose(after.activity[(*here, SET_TH)], -1.0 + 50.0, rtol=RTOL)
    expected = -1.0 + 1.0 * 0.3 + 0.9 * (50.0 - 100.0)
    np.testing.assert_allclose(after.setting[0, 1, 0, T_INDEX, H_INDEX, INC_T], expected, rtol=RTOL)
    assert changed_entries(before, after) == {"root": 0, "activity": 1, "setting": 1}
    for name, table in before._asdict().items():
        np.testing.assert_array_equal(getattr(after, name)[:, 0], table[:, 0], err_msg=name)
