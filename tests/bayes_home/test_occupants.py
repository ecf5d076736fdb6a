"""Occupant training: the α/ε schedules, per-episode metrics, determinism, trained behaviour and
save/load."""

import dataclasses
import io
import math

import jax
import numpy as np
import pytest

from bayes_home.config import SimulationConfig, TrainingConfig
from bayes_home.home import StepRecord
from bayes_home.occupants import (
    episode_metrics,
    load_occupants,
    save_occupants,
    schedule,
    train_occupants,
)
from bayes_home.simulation import log_columns, rollout_summary, simulate

# float32 evaluation of exp: relative 1e-6.
SCHEDULE_RTOL = 1e-6


@pytest.mark.parametrize("decay", [2.0, 6.0], ids=["tuned", "spec"])
@pytest.mark.parametrize("episodes", [100, 350])
@pytest.mark.parametrize("fraction", [0.0, 0.5, 1.0])
def test_schedule_equals_the_formulas(decay, episodes, fraction):
    training = TrainingConfig(episodes=episodes, learning_rate_decay=decay)
    x = episodes * fraction
    alpha, epsilon = schedule(training, x)
    # SPEC §3: α_x = α_0·exp(−decay·x/N), ε_x = max(0.001, exp(−5.5x/(N − 30))).
    np.testing.assert_allclose(alpha, 0.3 * math.exp(-decay * x / episodes), rtol=SCHEDULE_RTOL)
    expected_epsilon = max(0.001, math.exp(-5.5 * x / (episodes - 30)))
    np.testing.assert_allclose(epsilon, expected_epsilon, rtol=SCHEDULE_RTOL)


def test_schedule_starts_fully_exploring_and_ends_at_the_floor():
    alpha, epsilon = schedule(TrainingConfig(), 0)
    assert float(alpha) == pytest.approx(0.3) and float(epsilon) == 1.0
    # After N = 350 episodes exp(−5.5·350/320) ≈ 0.0024 > 0.001; at 2N it is on the floor.
    assert float(schedule(TrainingConfig(), 700)[1]) == pytest.approx(0.001)


def test_schedule_with_fewer_episodes_than_the_offset_stays_finite():
    # N − 30 ≤ 0 is clamped to a horizon of one episode.
    alpha, epsilon = schedule(TrainingConfig(episodes=20), 1)
    np.testing.assert_allclose(epsilon, math.exp(-5.5), rtol=SCHEDULE_RTOL)
    assert np.isfinite(alpha)


def test_episode_metrics_count_reward_th_steps_and_length():
    active = np.array([[True] * 5 + [False] * 3, [True] * 8])
    valid = np.array([[1, 0, 0, 1, 1, 0, 0, 0], [0, 1, 1, 1, 1, 1, 1, 0]], bool)
    reward = np.array([[2.0, -1, -1, 3, 0, 0, 0, 0], [-1, 5, 0, 0, 0, 0, 0, -2]])
    records = StepRecord(
        active=active, occupant=None, activity=None, temperature=None, humidity=None,
        temperature_index=None, humidity_index=None, occupant_action=None, shs_action=None,
        valid=valid, reward=reward, shs_reward=None,
    )  # fmt: skip
    metrics = episode_metrics(records)
    np.testing.assert_array_equal(metrics.reward, [3.0, 2.0])
    np.testing.assert_array_equal(metrics.th_steps, [2, 2])
    np.testing.assert_array_equal(metrics.length, [5, 8])


def test_training_reports_progress_per_chunk_and_curves(small_config):
    done = []
    trained = train_occupants(0, small_config, progress=done.append)
    assert done == [25, 50]
    assert trained.names == ("a", "b") and trained.seed == 0
    for curve in trained.training_metrics:
        assert curve.shape == (2, 50)
    assert (np.asarray(trained.training_metrics.length) <= 140).all()


def same_tables(one, other) -> bool:
    return all(np.array_equal(a, b) for a, b in zip(one.tables, other.tables, strict=True))


def test_same_seed_same_occupants_and_log(small_config, small_trained):
    again = train_occupants(0, small_config)
    assert same_tables(again, small_trained)
    logs = [log_columns(simulate(t, 3, seed=1), t.names) for t in (small_trained, again)]
    for name in logs[0]:
        np.testing.assert_array_equal(logs[0][name], logs[1][name], err_msg=name)


def test_different_seeds_give_different_occupants_and_logs(small_config, small_trained):
    other = train_occupants(1, small_config)
    assert not same_tables(other, small_trained)
    assert not np.array_equal(other.training_metrics.reward, small_trained.training_metrics.reward)
    first = log_columns(simulate(small_trained, 3, seed=1), small_trained.names)
    second = log_columns(simulate(other, 3, seed=1), other.names)
    assert any(
        first[name].shape != second[name].shape or not np.array_equal(first[name], second[name])
        for name in ("temperature", "occupant_action")
    )


def test_a_trained_occupant_behaves(paper_trained):
    records = simulate(paper_trained, 50, seed=1)
    row = rollout_summary(records, paper_trained.names)["occupants"]["a"]
    # SPEC §3 calibration: a little below the 294 maximum (paper 283–284; lead measured 283–288).
    assert 275 <= row["mean_reward"] <= 294
    assert row["mean_th_steps"] <= 15  # from 18 °C to its comfortable TH takes a handful of steps
    temperature = row["preferred_temperature"]["mean"]
    # met 1.0 (activity 0) prefers warmer air than met 1.4 (activity 2) (SPEC §3: 26–27 vs 21–23).
    assert temperature[0] > temperature[2]
    # Training improved the occupant: last 50 episodes beat the first 50 (ε ≈ 1 there).
    curve = np.asarray(paper_trained.training_metrics.reward[0])
    assert curve[-50:].mean() > curve[:50].mean()


def test_save_load_round_trip(tmp_path, small_trained, small_config):
    path = tmp_path / "occupants.npz"
    save_occupants(path, small_trained)
    assert [p.name for p in tmp_path.iterdir()] == ["occupants.npz"]  # no temp file left
    loaded = load_occupants(path, expected=small_config)
    assert loaded.config == small_config and loaded.seed == small_trained.seed
    assert same_tables(loaded, small_trained)
    for got, want in zip(loaded.training_metrics, small_trained.training_metrics, strict=True):
        np.testing.assert_array_equal(got, want)
    assert isinstance(loaded.tables.root, jax.Array)


def test_load_with_another_expected_config_fails(tmp_path, small_trained, small_config):
    path = tmp_path / "occupants.npz"
    save_occupants(path, small_trained)
    other = dataclasses.replace(
        small_config, training=dataclasses.replace(small_config.training, episodes=60)
    )
    with pytest.raises(ValueError, match="another configuration"):
        load_occupants(path, expected=other)
    with pytest.raises(ValueError, match="another configuration"):
        load_occupants(path, expected=SimulationConfig())


# Issue 12 case 7: a file that is not a saved set of occupants is a ValueError naming it, whatever
# it holds (nothing is unpickled).
def not_occupants(tmp_path, kind: str, saved: bytes):
    path = tmp_path / "occupants.npz"
    if kind == "truncated":
        path.write_bytes(saved[: len(saved) // 2])
    elif kind == "foreign":
        np.savez(path, x=np.arange(3))
    elif kind == "pickled":
        np.save(tmp_path / "object.npy", np.array([{"a": 1}], dtype=object))
        path = tmp_path / "object.npy"
    elif kind == "garbage":
        path.write_bytes(b"\x00garbage" * 100)
    elif kind == "bad meta":
        with np.load(io.BytesIO(saved)) as data:
            np.savez(path, **{name: data[name] for name in data.files} | {"meta": "{not json"})
    elif kind == "folder":
        path.mkdir()
    return path


@pytest.mark.parametrize(
    ("kind", "message"),
    [
        ("truncated", "cannot be read"),
        ("foreign", "has no 'meta' entry"),
        ("pickled", "cannot be read"),
        ("garbage", "cannot be read"),
        ("bad meta", "cannot be read"),
        ("folder", "is a folder"),
    ],
)
def test_load_of_a_file_that_is_not_occupants_names_it(tmp_path, small_trained, kind, message):
    source = tmp_path / "saved.npz"
    save_occupants(source, small_trained)
    path = not_occupants(tmp_path, kind, source.read_bytes())
    with pytest.raises(ValueError, match=f"{path}: {message}.*not a trained-occupants file"):
        load_occupants(path)


def test_another_config_message_names_the_differing_settings(tmp_path, small_trained):
    path = tmp_path / "occupants.npz"
    save_occupants(path, small_trained)
    other = dataclasses.replace(
        small_trained.config,
        training=dataclasses.replace(small_trained.config.training, episodes=60),
    )
    with pytest.raises(ValueError, match="another configuration .training.episodes 50 → 60."):
        load_occupants(path, expected=other)
