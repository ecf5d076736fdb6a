"""The home as an RL environment: Gymnasium's own checker, the vector environment against
Gymnasium's SyncVectorEnv of single environments, the functional API against the home's step,
the imitation reward against its rule, seeding, and the error paths.

Every environment here holds the session's small trained pair (``small_trained``: occupants a
and b, 50 training episodes), passed as ``trained``, so nothing trains in this file.
"""

import re
import warnings

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from bayes_home.config import ACTIVITY_LENGTH, OccupantSpec
from bayes_home.envs import (
    ENV_ID,
    NO_OCCUPANT_ACTION_YET,
    OBSERVATION_FIELDS,
    SmartHomeEnv,
    SmartHomeVectorEnv,
    environment_throughput,
    household,
    household_config,
    make_functional_env,
)
from bayes_home.home import OCCUPANT_ACTIONS, SHS_ACTIONS, SHS_NONE, make_home
from bayes_home.occupants import save_occupants

EPISODE_STEPS = 140  # the home's timer (SPEC §1): every episode ends within it


def _random_actions(seed: int, shape) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, len(SHS_ACTIONS), shape)


# -- the Gymnasium environment ------------------------------------------------------------------


@pytest.mark.parametrize("reward", ["imitation", "occupant"])
def test_check_env_passes_without_a_warning(small_trained, reward):
    env = gymnasium.make(ENV_ID, trained=small_trained, reward=reward)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker reports API doubts as warnings
        check_env(env.unwrapped)
    assert env.spec.id == ENV_ID


def test_the_id_also_resolves_with_the_module_prefix(small_trained):
    env = gymnasium.make(f"bayes_home.envs:{ENV_ID}", trained=small_trained)
    assert isinstance(env.unwrapped, SmartHomeEnv)


def test_spaces_are_what_an_shs_sees_and_does(small_trained):
    env = SmartHomeEnv(trained=small_trained)
    assert OBSERVATION_FIELDS == (
        "activity",
        "temperature_index",
        "humidity_index",
        "last_occupant_action",
    )
    # 3 activities, 15 temperatures, 9 humidities (SPEC §1), 6 occupant primitives + "none yet"
    assert env.observation_space.nvec.tolist() == [3, 15, 9, len(OCCUPANT_ACTIONS) + 1]
    assert env.action_space == gymnasium.spaces.Discrete(5)
    assert env.occupant_names == ("a", "b")


def _episode(env, actions, **reset):
    """Observations, rewards, flags and infos of one episode with the given actions."""
    observation, info = env.reset(**reset)
    steps = [(observation, None, False, False, info)]
    for action in actions:
        observation, reward, terminated, truncated, info = env.step(int(action))
        steps.append((observation, reward, terminated, truncated, info))
        if terminated or truncated:
            return steps
    raise AssertionError(f"the episode outlasted {len(actions)} steps")


def test_observation_carries_activity_th_and_the_occupants_last_action(small_trained):
    env = SmartHomeEnv(trained=small_trained)
    steps = _episode(env, _random_actions(0, EPISODE_STEPS), seed=0)
    grid = small_trained.config.home.grid
    first_observation, _, _, _, first_info = steps[0]
    assert first_observation[3] == NO_OCCUPANT_ACTION_YET
    assert grid.temperatures[first_observation[1]] == first_info["temperature"]
    assert grid.humidities[first_observation[2]] == first_info["humidity"]
    for observation, _, _, _, info in steps[1:]:
        assert observation[3] == info["occupant_action"]  # what the occupant just did
        assert info["occupant"] == first_info["occupant"]  # one occupant for the whole episode
        assert observation in env.observation_space


@pytest.mark.parametrize("seed", [0, 1])
def test_the_imitation_reward_follows_the_paper_rule(small_trained, seed):
    """SPEC §4: 0 if the SHS pressed the occupant's TH primitive (or `none` when the occupant did
    not set TH), else −1; the occupant's reward is carried in info either way."""
    env = SmartHomeEnv(trained=small_trained, reward="imitation")
    actions = _random_actions(seed, EPISODE_STEPS)
    steps = _episode(env, actions, seed=seed)
    for action, (_, reward, _, _, info) in zip(actions, steps[1:], strict=False):
        pressed = OCCUPANT_ACTIONS[info["occupant_action"]]
        wanted = pressed if pressed in SHS_ACTIONS else "none"
        assert reward == (0.0 if SHS_ACTIONS[action] == wanted else -1.0)
        assert reward == info["imitation_reward"]


def test_the_occupant_reward_is_the_occupants_own(small_trained):
    actions = _random_actions(2, EPISODE_STEPS)
    imitation = _episode(SmartHomeEnv(trained=small_trained), actions, seed=2)
    occupant = _episode(SmartHomeEnv(trained=small_trained, reward="occupant"), actions, seed=2)
    assert len(imitation) == len(occupant)  # same seed and actions: the same episode
    for (_, reward, _, _, info), (_, _, _, _, same) in zip(
        occupant[1:], imitation[1:], strict=True
    ):
        assert reward == info["occupant_reward"] == same["occupant_reward"]


def test_episodes_end_by_completion_or_by_the_timer(small_trained):
    env = SmartHomeEnv(trained=small_trained)
    for seed in range(3):
        steps = _episode(env, _random_actions(seed, EPISODE_STEPS), seed=seed)
        _, _, terminated, truncated, _ = steps[-1]
        assert terminated != truncated
        # truncated only by the timer; a completed episode is shorter than it
        assert (len(steps) - 1 == EPISODE_STEPS) == truncated
        assert not any(t or u for _, _, t, u, _ in steps[:-1])


def test_a_seeded_reset_fixes_every_later_episode(small_trained):
    env = SmartHomeEnv(trained=small_trained)
    actions = _random_actions(3, EPISODE_STEPS)

    def two_episodes(seed):
        return [_episode(env, actions, seed=seed), _episode(env, actions)]

    def same(a, b):
        return all(np.array_equal(x[0], y[0]) and x[1:] == y[1:] for x, y in zip(a, b, strict=True))

    first, again = two_episodes(5), two_episodes(5)
    assert all(same(a, b) for a, b in zip(first, again, strict=True))
    starts = {tuple(env.reset(seed=s)[1].values()) for s in range(10)}
    assert len(starts) > 1  # who is home and dressed how is drawn per seed


def test_in_shadow_mode_the_agent_is_scored_not_applied(small_trained):
    """The TH the occupant meets is the same whatever the agent presses; its imitation reward
    still follows what it pressed."""
    shadow = SmartHomeEnv(trained=small_trained, shadow=True)
    actions = _random_actions(6, EPISODE_STEPS)
    pressing = _episode(shadow, actions, seed=6)
    quiet = _episode(shadow, np.full(EPISODE_STEPS, SHS_NONE), seed=6)
    assert len(pressing) == len(quiet)
    for a, b in zip(pressing, quiet, strict=True):
        np.testing.assert_array_equal(a[0], b[0])  # the same observations, step by step
    for a, b in zip(pressing[1:], quiet[1:], strict=True):
        assert a[4]["occupant_reward"] == b[4]["occupant_reward"]
    assert [step[1] for step in pressing[1:]] != [step[1] for step in quiet[1:]]  # scored
    with pytest.raises(ValueError, match="shadow = 'yes' is not allowed: True or False"):
        SmartHomeEnv(trained=small_trained, shadow="yes")


@pytest.mark.parametrize(("occupant", "index"), [("b", 1), (0, 0), (np.int64(1), 1)])
def test_reset_can_choose_who_is_home(small_trained, occupant, index):
    env = SmartHomeEnv(trained=small_trained)
    _, info = env.reset(seed=0, options={"occupant": occupant})
    assert info["occupant"] == index


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"occupant": "z"}, "options['occupant'] = 'z' is not allowed"),
        ({"occupant": 2}, "index 0 … 1"),
        ({"occupant": True}, "is not allowed"),
        ({"who": 0}, "unknown key(s) ['who']"),
    ],
)
def test_reset_refuses_bad_options(small_trained, options, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        SmartHomeEnv(trained=small_trained).reset(seed=0, options=options)


def test_step_refuses_bad_use(small_trained):
    env = SmartHomeEnv(trained=small_trained)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(0)
    env.reset(seed=0)
    for action in (5, -1, 1.5):
        with pytest.raises(ValueError, match="action = .* is not allowed: 0 … 4"):
            env.step(action)


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"reward": "comfort"}, "reward = 'comfort' is not allowed: one of"),
        ({"band": 0.5}, "band given with trained occupants"),
        ({"occupants": ("a",), "clothing_spread": 0.0}, "occupants, clothing_spread given"),
    ],
)
def test_the_environment_refuses_bad_arguments(small_trained, arguments, message):
    with pytest.raises(ValueError, match=message):
        gymnasium.make(ENV_ID, trained=small_trained, **arguments)


# -- the household -------------------------------------------------------------------------------


def test_household_config_sets_band_and_variability_of_every_occupant():
    own = OccupantSpec(name="x", met=(1.0, 1.1, 1.2), band=0.5)
    config = household_config(("a", own), band=0.25, clothing_spread=0.2, training_episodes=7)
    assert [(o.name, o.band, o.clothing_spread) for o in config.occupants] == [
        ("a", 0.25, 0.2),
        ("x", 0.25, 0.2),
    ]
    assert config.training.episodes == 7
    kept = household_config(("a", own))
    assert [(o.band, o.clothing_spread) for o in kept.occupants] == [(0.25, 0.1), (0.5, 0.1)]


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"occupants": "ab"}, "occupants = 'ab' is not allowed"),
        ({"occupants": ()}, "non-empty list"),
        ({"occupants": ("a", 3)}, "occupants: 3 is not allowed"),
        ({"occupants": ("q",)}, "unknown occupant 'q'"),
        ({"band": 4.0}, r"occupant 'a'.band = 4.0 is not allowed"),
        ({"clothing_spread": -0.1}, r"clothing_spread = -0.1 is not allowed"),
        ({"training_episodes": 0}, r"training.episodes = 0 is not allowed"),
    ],
)
def test_household_config_refuses_bad_households(arguments, message):
    with pytest.raises(ValueError, match=message):
        household_config(**arguments)


def test_a_household_file_holding_the_household_is_read_not_retrained(
    small_trained, small_config, tmp_path
):
    path = tmp_path / "household.npz"
    save_occupants(path, small_trained)
    written = path.stat().st_mtime_ns
    loaded = household(small_config, small_trained.seed, occupants_file=path)
    assert path.stat().st_mtime_ns == written
    assert loaded.config == small_config and loaded.seed == small_trained.seed
    for read, trained in zip(loaded.tables, small_trained.tables, strict=True):
        np.testing.assert_array_equal(read, trained)


# -- the vector environment ----------------------------------------------------------------------


def _assert_same_info(ours: dict, reference: dict, where: str):
    assert sorted(ours) == sorted(reference), where
    for name, value in reference.items():
        if isinstance(value, dict):
            _assert_same_info(ours[name], value, f"{where}[{name}]")
        elif value.dtype == object:  # final_obs: one array per home that ended, else None
            for mine, theirs in zip(ours[name], value, strict=True):
                assert (mine is None) == (theirs is None), where
                if theirs is not None:
                    np.testing.assert_array_equal(mine, theirs, err_msg=where)
        else:
            np.testing.assert_array_equal(ours[name], value, err_msg=f"{where} {name}")


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_the_vector_env_is_gymnasiums_sync_vector_of_single_envs(small_trained, mode):
    """Home i seeded with seed + i; each autoreset as Gymnasium's own SyncVectorEnv does it."""
    homes, steps, seed = 3, 2 * EPISODE_STEPS + 20, 11  # every home ends at least two episodes
    ours = SmartHomeVectorEnv(homes, trained=small_trained, autoreset_mode=mode)
    reference = SyncVectorEnv(
        [lambda: SmartHomeEnv(trained=small_trained)] * homes, autoreset_mode=mode
    )
    assert ours.metadata["autoreset_mode"] == mode
    assert ours.single_observation_space == reference.single_observation_space
    assert ours.observation_space == reference.observation_space
    assert ours.action_space == reference.action_space
    (mine, my_info), (theirs, their_info) = ours.reset(seed=seed), reference.reset(seed=seed)
    np.testing.assert_array_equal(mine, theirs)
    _assert_same_info(my_info, their_info, "reset")
    ended = 0
    for t, actions in enumerate(_random_actions(4, (steps, homes))):
        *mine, my_info = ours.step(actions)
        *theirs, their_info = reference.step(actions)
        names = ("obs", "reward", "terminated", "truncated")
        for name, a, b in zip(names, mine, theirs, strict=True):
            np.testing.assert_array_equal(a, b, err_msg=f"step {t} {name}")
        _assert_same_info(my_info, their_info, f"step {t}")
        ended += int(np.sum(mine[2] | mine[3]))
    assert ended >= 2 * homes


def test_make_vec_builds_the_jax_vector_env(small_trained):
    env = gymnasium.make_vec(ENV_ID, num_envs=4, trained=small_trained)
    assert isinstance(env, SmartHomeVectorEnv)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    observations, info = env.reset(seed=0)
    assert observations.shape == (4, 4) and observations in env.observation_space
    assert info["occupant"].shape == (4,) and info["_occupant"].all()


@pytest.mark.parametrize("kind", ["single", "vector"])
def test_another_environment_of_a_configuration_compiles_nothing(small_trained, caplog, kind):
    """Environments of one configuration share their compiled reset and step (``gymnasium.make``
    in a loop, or one environment per worker, compiles once); the occupants are parameters."""

    def use(env):
        env.reset(seed=0)
        env.step(env.action_space.sample())

    build = {"single": SmartHomeEnv, "vector": lambda **k: SmartHomeVectorEnv(3, **k)}[kind]
    use(build(trained=small_trained))
    again = build(trained=small_trained)
    with jax.log_compiles(), caplog.at_level("WARNING"):
        use(again)
    assert not [r for r in caplog.records if "Compiling" in r.getMessage()]
    with jax.log_compiles(), caplog.at_level("WARNING"):  # the check sees a compile
        jax.jit(lambda x: x * 3)(jnp.float32(2))
    assert [r for r in caplog.records if "Compiling" in r.getMessage()]


def test_a_vector_reset_takes_one_seed_per_home(small_trained):
    ours = SmartHomeVectorEnv(2, trained=small_trained)
    single = SmartHomeEnv(trained=small_trained)
    _, info = ours.reset(seed=[7, 3])
    for home, seed in enumerate((7, 3)):
        _, expected = single.reset(seed=seed)
        assert {name: info[name][home] for name in expected} == expected


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"num_envs": 0}, "num_envs = 0 is not allowed"),
        ({"num_envs": True}, "num_envs = True is not allowed"),
        ({"autoreset_mode": "Disabled"}, "autoreset_mode = 'Disabled' is not allowed"),
        ({"reward": "comfort"}, "reward = 'comfort' is not allowed"),
    ],
)
def test_the_vector_env_refuses_bad_arguments(small_trained, arguments, message):
    with pytest.raises(ValueError, match=message):
        SmartHomeVectorEnv(**{"num_envs": 2, **arguments}, trained=small_trained)


def test_the_vector_env_refuses_bad_use(small_trained):
    env = SmartHomeVectorEnv(2, trained=small_trained)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros(2, int))
    with pytest.raises(ValueError, match="one seed per home"):
        env.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="options = .* is not allowed"):
        env.reset(seed=0, options={"occupant": 0})
    env.reset(seed=0)
    for actions in (np.array([0, 5]), np.zeros(3, int), np.array([0.5, 1.0])):
        with pytest.raises(ValueError, match="actions = .* is not allowed"):
            env.step(actions)


# -- the functional API --------------------------------------------------------------------------


def test_the_functional_step_is_the_homes_step(small_trained):
    """Against the home's own reset/step with the same keys: observation, both rewards and the
    two ways an episode ends."""
    env = make_functional_env(small_trained, reward="occupant")
    home = make_home(small_trained.config.home, small_trained.config.training)
    params = small_trained.params()
    key_reset, key_steps = jax.random.split(jax.random.key(0))
    observation, state = env.reset_occupant(key_reset, env.default_params, 1)
    _, home_state = home.reset(key_reset, params, 1)
    env_step, home_step = jax.jit(env.step_env), jax.jit(home.step)
    for key, action in zip(
        jax.random.split(key_steps, EPISODE_STEPS), _random_actions(5, EPISODE_STEPS), strict=True
    ):
        observation, state, reward, terminated, truncated, info = env_step(
            key, state, action, env.default_params
        )
        _, home_state, shs_reward, done, record = home_step(key, home_state, action, params)
        expected = [home_state.activity, home_state.temperature_index, home_state.humidity_index]
        assert observation.tolist() == [*map(int, expected), int(record.occupant_action)]
        assert reward == record.reward and info["imitation_reward"] == shs_reward
        complete = bool(jnp.all(home_state.progress == ACTIVITY_LENGTH))
        assert (bool(terminated), bool(truncated)) == (complete, bool(done) and not complete)
        if done:
            break
    assert done


def test_the_functional_step_resets_a_finished_home_in_the_same_step(small_trained):
    env = make_functional_env(small_trained)
    params = env.default_params
    _, state = env.reset(jax.random.key(1), params)
    step = jax.jit(env.step)
    for key in jax.random.split(jax.random.key(2), EPISODE_STEPS):
        observation, state, _, done, info = step(key, state, SHS_NONE, params)
        if done:
            break
    assert done and (info["terminated"] | info["truncated"])
    reset_observation, reset_state = env.reset(jax.random.split(key)[1], params)
    np.testing.assert_array_equal(observation, reset_observation)
    assert int(state.home.step) == 0 and int(observation[3]) == NO_OCCUPANT_ACTION_YET
    assert int(info["final_observation"][3]) == int(info["occupant_action"])


def test_the_functional_api_vmaps_over_homes_and_households(small_trained):
    """A PureJaxRL-style rollout (jit of lax.scan of vmapped steps) equals each home run alone;
    stacked params of two households run both at once."""
    env = make_functional_env(small_trained)
    assert env.action_space(env.default_params).n == len(SHS_ACTIONS)
    assert env.observation_space(env.default_params).shape == (len(OBSERVATION_FIELDS),)
    homes, steps = 3, 30

    def rollout(key, params):
        key_reset, key_steps = jax.random.split(key)
        _, state = env.reset(key_reset, params)
        actions = jax.random.randint(key_steps, (steps,), 0, len(SHS_ACTIONS))

        def body(state, inputs):
            key, action = inputs
            observation, state, reward, _, _ = env.step(key, state, action, params)
            return state, (observation, reward)

        return jax.lax.scan(body, state, (jax.random.split(key_steps, steps), actions))[1]

    keys = jax.random.split(jax.random.key(3), homes)
    batched = jax.jit(jax.vmap(rollout, (0, None)))
    observations, rewards = batched(keys, env.default_params)
    alone_rollout = jax.jit(rollout)
    for home in range(homes):
        alone = alone_rollout(keys[home], env.default_params)
        np.testing.assert_array_equal(observations[home], alone[0])
        np.testing.assert_array_equal(rewards[home], alone[1])
    other = env.default_params._replace(
        home=env.default_params.home._replace(
            tables=jax.tree.map(jnp.zeros_like, env.default_params.home.tables)
        )
    )
    both = jax.tree.map(lambda *p: jnp.stack(p), env.default_params, other)
    per_household = jax.vmap(batched, (None, 0))(keys, both)
    np.testing.assert_array_equal(per_household[0][0], observations)


def test_make_functional_env_refuses_an_unknown_reward(small_trained):
    with pytest.raises(ValueError, match="reward = 'shs' is not allowed: one of"):
        make_functional_env(small_trained, reward="shs")


# -- throughput ---------------------------------------------------------------------------------


def test_environment_throughput_reports_each_kind_and_size(small_trained):
    figures = environment_throughput(homes=(2,), steps=3, repeats=1, occupants=small_trained)
    assert [row["homes"] for row in figures["single"]] == [1]
    for kind in ("vector", "functional"):
        assert [row["homes"] for row in figures[kind]] == [2]
    for row in (row for rows in figures.values() for row in rows):
        assert row["steps_per_s"] > 0 and row["compile_s"] >= 0
    with pytest.raises(ValueError, match="all must be ≥ 1"):
        environment_throughput(homes=(), steps=3, repeats=1)
