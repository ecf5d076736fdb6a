"""``simulate``, ``rollout_summary``, ``log_columns``: shapes, vmap against a loop, hand records;
``simulate_chunks``: the same keys, records, log and summary in bounded chunks (issue 12 case 6)."""

import jax
import numpy as np
import pytest

from bayes_home.home import StepRecord
from bayes_home.occupants import make_rollout
from bayes_home.simulation import (
    SummaryAccumulator,
    chunk_log_columns,
    home_keys,
    log_columns,
    rollout_summary,
    simulate,
    simulate_chunks,
)
from bayes_home.steplog import STEP_LOG_COLUMNS

EPISODES = 3


@pytest.fixture(scope="module")
def small_records(small_trained):
    return simulate(small_trained, EPISODES, seed=5)


def test_simulate_shapes_and_episode_bounds(small_records, small_trained):
    max_steps = small_trained.config.home.max_steps
    assert small_records.active.shape == (2, EPISODES, max_steps)
    np.testing.assert_array_equal(small_records.occupant[:, :, 0], [[0] * EPISODES, [1] * EPISODES])
    assert (small_records.reward.sum(-1) <= 294).all()  # SPEC §3 maximum


def test_simulate_equals_a_loop_of_rollouts(small_records, small_trained):
    # simulate vmaps one rollout per (occupant, episode), keys split from the seed in that order.
    rollout = jax.jit(make_rollout(small_trained.config.home, small_trained.config.training))
    keys = jax.random.split(jax.random.key(5), 2 * EPISODES)
    params = small_trained.params()
    for home, key in enumerate(keys):
        occupant, episode = divmod(home, EPISODES)
        single = rollout(key, params, occupant)
        for name, values in single._asdict().items():
            np.testing.assert_array_equal(
                values, getattr(small_records, name)[occupant, episode], err_msg=name
            )


@pytest.mark.parametrize("episodes", [0, -1, 2.0])
def test_simulate_rejects_bad_episode_counts(small_trained, episodes):
    with pytest.raises(ValueError, match=f"episodes = {episodes!r}"):
        simulate(small_trained, episodes, seed=0)


def hand_records() -> StepRecord:
    """Two occupants × one episode × four steps, the last step of occupant 1 padding."""
    return StepRecord(
        active=np.array([[[1, 1, 1, 1]], [[1, 1, 1, 0]]], bool),
        occupant=np.array([[[0] * 4], [[1] * 4]]),
        clothing=np.array([[[2] * 4], [[0] * 4]]),  # ground truth: neither summarised nor logged
        activity=np.array([[[0, 0, 2, 2]], [[1, 1, 1, 1]]]),
        temperature=np.array([[[20.0, 21.0, 24.0, 22.0]], [[18.0, 19.0, 19.0, 19.0]]]),
        humidity=np.array([[[50.0, 50.0, 40.0, 60.0]], [[50.0, 50.0, 55.0, 55.0]]]),
        temperature_index=np.array([[[5, 6, 9, 7]], [[3, 4, 4, 4]]]),  # 15 °C + index
        humidity_index=np.array([[[4, 4, 2, 6]], [[4, 4, 5, 5]]]),  # 30 %RH + 5 · index
        occupant_action=np.array([[[2, 0, 1, 0]], [[2, 0, 0, 0]]]),
        shs_action=np.array([[[4, 4, 0, 4]], [[4, 4, 4, 4]]]),
        valid=np.array([[[0, 1, 1, 1]], [[0, 1, 1, 0]]], bool),
        reward=np.array([[[-1.0, 5.0, -2.0, 0.0]], [[-1.0, 25.0, 25.0, 0.0]]]),
        shs_reward=np.zeros((2, 1, 4)),
    )


def test_rollout_summary_by_hand():
    summary = rollout_summary(hand_records(), ("a", "guest"))
    assert list(summary) == ["occupants"] and list(summary["occupants"]) == ["a", "guest"]
    a, guest = summary["occupants"]["a"], summary["occupants"]["guest"]
    assert (a["mean_reward"], a["std_reward"], a["mean_th_steps"], a["mean_length"]) == (
        2.0, 0.0, 1.0, 4.0
    )  # fmt: skip
    # Valid steps of a: activity 0 at 21 °C; activity 2 at 24 and 22 °C (population sd 1).
    assert a["preferred_temperature"] == {"mean": [21.0, None, 23.0], "std": [0.0, None, 1.0]}
    assert a["preferred_humidity"] == {"mean": [50.0, None, 50.0], "std": [0.0, None, 10.0]}
    assert guest["mean_length"] == 3.0 and guest["mean_reward"] == 49.0
    assert guest["preferred_temperature"]["mean"] == [None, 19.0, None]
    assert guest["preferred_humidity"] == {"mean": [None, 52.5, None], "std": [None, 2.5, None]}


def test_log_columns_by_hand():
    columns = log_columns(hand_records(), ("a", "guest"))
    assert tuple(columns) == STEP_LOG_COLUMNS
    np.testing.assert_array_equal(columns["episode"], [0, 0, 0, 0, 1, 1, 1])  # padding dropped
    np.testing.assert_array_equal(columns["step"], [0, 1, 2, 3, 0, 1, 2])
    assert list(columns["occupant"]) == ["a"] * 4 + ["guest"] * 3
    np.testing.assert_array_equal(columns["valid"], [0, 1, 1, 1, 0, 1, 1])
    np.testing.assert_array_equal(columns["temperature"], [20, 21, 24, 22, 18, 19, 19])
    np.testing.assert_array_equal(columns["reward"], [-1, 5, -2, 0, -1, 25, 25])


def test_log_columns_of_a_simulation_keep_every_active_step(small_records, small_trained):
    columns = log_columns(small_records, small_trained.names)
    assert columns["episode"].size == small_records.active.sum()
    np.testing.assert_array_equal(
        np.bincount(columns["episode"]), small_records.active.sum(-1).reshape(-1)
    )


def test_home_keys_are_a_slice_of_the_one_shot_split():
    total = 11
    every = jax.random.key_data(jax.random.split(jax.random.key(5), total))
    for start, stop in [(0, total), (3, 8), (10, 11)]:
        got = jax.random.key_data(home_keys(5, total, start, stop))
        np.testing.assert_array_equal(got, every[start:stop])


@pytest.mark.parametrize("chunk", [2, 4, 100])
def test_chunks_give_the_records_log_and_summary_of_one_shot(small_records, small_trained, chunk):
    # 2 occupants × 3 episodes = 6 homes: chunks of 2 and of 4 (the last one padded and cut,
    # one straddling both occupants) against simulate's single call.
    names = small_trained.names
    pieces = list(simulate_chunks(small_trained, EPISODES, seed=5, chunk=chunk))
    assert [first for first, _ in pieces] == list(range(0, 6, min(chunk, 6)))
    whole = jax.tree.map(lambda *parts: np.concatenate(parts), *[r for _, r in pieces])
    for name, values in whole._asdict().items():
        np.testing.assert_array_equal(
            values, getattr(small_records, name).reshape(6, -1), err_msg=name
        )
    want = log_columns(small_records, names)
    logs = [chunk_log_columns(first, records, names) for first, records in pieces]
    for name in want:
        np.testing.assert_array_equal(np.concatenate([log[name] for log in logs]), want[name])
    accumulator = SummaryAccumulator(names, EPISODES)
    for first, records in pieces:
        accumulator.add(first, records)
    got, expected = accumulator.summary(), rollout_summary(small_records, names)
    if chunk >= 6:  # the whole run in one chunk: the summary of today, bit for bit
        assert got == expected
    for name in names:  # merged moments agree to float32 round-off of the one-shot numbers
        for key, value in expected["occupants"][name].items():
            if isinstance(value, dict):
                for part in ("mean", "std"):
                    for a, b in zip(got["occupants"][name][key][part], value[part], strict=True):
                        assert (a is None and b is None) or a == pytest.approx(b, rel=1e-5)
            else:
                assert got["occupants"][name][key] == pytest.approx(value, rel=1e-5)
