"""Occupant training: the α/ε schedules, per-episode metrics, the random TH pushes, one learner
per clothing level, determinism, trained behaviour (today's and the paper's occupant model) and
save/load."""

import dataclasses
import io
import math
import os
import subprocess
import sys
import threading

import jax
import numpy as np
import pytest

from bayes_home.config import N_ACTIVITIES, OccupantSpec, SimulationConfig, TrainingConfig
from bayes_home.home import SHS_NONE, StepRecord, home_params
from bayes_home.occupants import (
    Learners,
    cached_occupants,
    dispatch_threads,
    episode_metrics,
    join_learners,
    learner_groups,
    learner_tables,
    load_occupants,
    make_train_chunk,
    save_occupants,
    schedule,
    split_learners,
    train_chunk_of_each,
    train_occupants,
    training_disturbance,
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
        active=active, occupant=None, clothing=None, activity=None, temperature=None, humidity=None,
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
    # One learner per occupant and clothing level (clo 0.4, 0.5, 0.6): curves (n, C, episodes).
    assert small_config.clothing_levels == 3
    for curve in trained.training_metrics:
        assert curve.shape == (2, 3, 50)
    assert (np.asarray(trained.training_metrics.length) <= 140).all()
    for table in trained.tables:
        assert table.shape[:2] == (2, 3)
    # The three learners of an occupant are three learners: their own keys and comfort.
    reward = np.asarray(trained.training_metrics.reward)
    assert not np.array_equal(reward[0, 0], reward[0, 1])
    assert not np.array_equal(reward[0, 1], reward[0, 2])


N_PUSH_KEYS = 20_000


def binomial_atol(n: int, p: float) -> float:
    """5 binomial sd of a count of ``n`` draws at probability ``p``: a 0.05 rate drawn as 0.04 or
    0.06 is 6 sd out, a button never or twice as often pressed far beyond."""
    return 5 * math.sqrt(n * p * (1 - p))


def pushes(rate: float) -> np.ndarray:
    keys = jax.random.split(jax.random.key(5), N_PUSH_KEYS)
    return np.asarray(jax.jit(jax.vmap(lambda key: training_disturbance(key, rate)[1]))(keys))


def test_no_disturbance_draws_nothing():
    key = jax.random.key(5)
    same, action = training_disturbance(key, 0.0)
    assert same is key and action == SHS_NONE  # the key stream of the paper's training


def test_disturbance_at_rate_one_always_pushes_a_random_button():
    counts = np.bincount(pushes(1.0), minlength=5)
    assert counts[SHS_NONE] == 0
    np.testing.assert_allclose(counts[:4], N_PUSH_KEYS / 4, atol=binomial_atol(N_PUSH_KEYS, 0.25))


def test_disturbance_pushes_at_its_rate():
    rate = TrainingConfig().disturbance_rate
    pushed = (pushes(rate) != SHS_NONE).sum()
    assert abs(pushed - rate * N_PUSH_KEYS) <= binomial_atol(N_PUSH_KEYS, rate)
    key = jax.random.key(5)
    assert not np.array_equal(  # a push draws: the key the step goes on with is a new one
        jax.random.key_data(training_disturbance(key, rate)[0]), jax.random.key_data(key)
    )


def same_tables(one, other) -> bool:
    return all(np.array_equal(a, b) for a, b in zip(one.tables, other.tables, strict=True))


def test_learners_trained_together_equal_each_trained_alone():
    # The chunk vmaps every (occupant, clothing level) learner: that is safe only if a learner's
    # tables and curves are bit for bit those of training it alone (its own keys and tables).
    config = SimulationConfig(
        occupants=(OccupantSpec.paper("a"), OccupantSpec.paper("e", band=0.5)),
        training=TrainingConfig(episodes=6, chunk_episodes=3),
    )
    params = home_params(config.occupants, config.home, training=config.training)
    lead = params.pmv.shape[:2]
    assert lead == (2, 3)  # two occupants, three outfits each: six learners
    keys = jax.random.split(jax.random.key(4), 6).reshape(lead)
    chunk = make_train_chunk(config)

    def learners(index):
        return jax.tree.map(lambda a: a[index], (keys, params.tables, params.pmv, params.penalty))

    together = chunk(keys, learner_tables(params.tables), params, 3)
    cut = (slice(0, 1), slice(2, 3)), (slice(1, 2), slice(0, 1)), (slice(1, 2), slice(1, 2))
    for index in cut:
        one_keys, tables, pmv, penalty = learners(index)
        alone = chunk(
            one_keys, learner_tables(tables), params._replace(pmv=pmv, penalty=penalty), 3
        )
        for part, other in zip(jax.tree.leaves(alone), jax.tree.leaves(together), strict=True):
            np.testing.assert_array_equal(part, other[index], err_msg=str(index))


_BOTH_WAYS = """
import sys
import numpy as np
import jax
import bayes_home.occupants as occupants
from bayes_home.compilation_cache import use_for_jax
from bayes_home.config import OccupantSpec, SimulationConfig, TrainingConfig

use_for_jax(prune_first=False)  # the suite's cache: a warm run compiles nothing here

config = SimulationConfig(
    occupants=(OccupantSpec.paper("b"), OccupantSpec.paper("d", band=0.5)),
    training=TrainingConfig(episodes=5, chunk_episodes=3),
)
assert occupants.one_learner_per_call()  # on the CPU
one_by_one = jax.tree.leaves(occupants.train_occupants(2, config))
occupants.one_learner_per_call = lambda: False
together = jax.tree.leaves(occupants.train_occupants(2, config))
for mine, theirs in zip(one_by_one, together, strict=True):
    np.testing.assert_array_equal(mine, theirs)
"""


def test_training_one_learner_per_call_equals_all_in_one_call():
    # train_occupants calls the chunk once per learner on the CPU; vmapped all at once (what it
    # does on accelerators) must give the same tables and curves, bit for bit: 2 occupants × 3
    # outfits over 2 chunks, the second cut short. In a subprocess at XLA's default optimisation,
    # as the command runs: under the suite's --xla_backend_optimization_level=0 the two programs
    # round 2 of these 1.2 million entries differently (one fused multiply-add the other lacks).
    unoptimised = "--xla_backend_optimization_level=0"
    flags = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split() if f != unoptimised)
    run = subprocess.run(
        [sys.executable, "-c", _BOTH_WAYS],
        env={**os.environ, "XLA_FLAGS": flags},
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr[-3000:]


def test_learners_called_from_several_threads_equal_one_thread():
    # train_chunk_of_each shares the groups out over threads (one per core by default); each
    # group's tables, keys and curves must be those of calling every group in one thread, in
    # the groups' order: 6 learners over 4 threads (shares of 2, 2, 1, 1).
    config = SimulationConfig(
        occupants=(OccupantSpec.paper("a"), OccupantSpec.paper("c", band=0.5)),
        training=TrainingConfig(episodes=3, chunk_episodes=3),
    )
    params = home_params(config.occupants, config.home, training=config.training)
    chunk = make_train_chunk(config)
    results = {}
    for threads in (1, 4):
        # Each thread's first call waits until `threads` threads have called: the calls must be
        # made from that many threads at once (else the barrier's 60 s timeout breaks it).
        callers, barrier = set(), threading.Barrier(threads, timeout=60)

        def recorded_chunk(*args, callers=callers, barrier=barrier):
            if threading.get_ident() not in callers:
                callers.add(threading.get_ident())
                barrier.wait()
            return chunk(*args)

        groups = learner_groups(5, params, one_per_call=True)
        trained, metrics = train_chunk_of_each(recorded_chunk, groups, params, 0, threads)
        assert len(callers) == threads
        keys = [jax.random.key_data(group.keys) for group in trained]
        results[threads] = jax.tree.leaves((keys, [group.tables for group in trained], metrics))
    for one, many in zip(results[1], results[4], strict=True):
        np.testing.assert_array_equal(one, many)


@pytest.mark.parametrize("threads", [0, -1, 1.5, True])
def test_a_thread_count_below_one_or_not_a_whole_number_is_refused(threads):
    with pytest.raises(ValueError, match=f"threads = {threads!r} is not allowed"):
        train_chunk_of_each(None, [], None, 0, threads)


def test_dispatch_threads_are_the_cores_this_process_may_use(monkeypatch):
    assert dispatch_threads() == len(os.sched_getaffinity(0)) >= 1
    monkeypatch.delattr(os, "sched_getaffinity")  # a system without affinity masks
    assert dispatch_threads() == (os.cpu_count() or 1)


def test_split_learners_then_join_gives_them_back():
    lead = (3, 2)
    values = np.arange(6 * 4).reshape(*lead, 4)
    learners = Learners(values, values + 1, values + 2, values + 3)
    groups = split_learners(learners, one_per_call=True)
    assert len(groups) == 6 and groups[1].keys.shape == (1, 1, 4)
    np.testing.assert_array_equal(groups[1].keys[0, 0], values[0, 1])  # occupants, then outfits
    joined = join_learners(groups, lead)
    for got, expected in zip(joined, learners, strict=True):
        np.testing.assert_array_equal(got, expected)
    assert split_learners(learners, one_per_call=False) == [learners]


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
    # Training improved every learner of the occupant (one per clothing level): its last 50
    # episodes beat its first 50 (ε ≈ 1 there).
    curve = np.asarray(paper_trained.training_metrics.reward[0])
    assert curve.shape == (3, 350)
    assert (curve[:, -50:].mean(-1) > curve[:, :50].mean(-1)).all()


def preferred_temperature(records, occupant: int, episodes) -> np.ndarray:
    """Mean T at valid steps per activity over the chosen episodes of one occupant."""
    valid = records.valid[occupant][episodes]
    activity = records.activity[occupant][episodes]
    temperature = records.temperature[occupant][episodes]
    return np.array([temperature[valid & (activity == k)].mean() for k in range(N_ACTIVITIES)])


def test_a_trained_occupant_dresses_differently_from_day_to_day(paper_trained):
    records = jax.tree.map(np.asarray, simulate(paper_trained, 50, seed=1))
    for occupant in range(2):
        clothing = records.clothing[occupant, :, 0]
        np.testing.assert_array_equal(records.clothing[occupant], clothing[:, None].repeat(140, 1))
        assert set(clothing) == {0, 1, 2}  # 50 draws of 3 levels: each drawn
        # A frozen occupant's episode is fixed by its clothing (greedy, one reset point) …
        for level in range(3):
            same = records.temperature[occupant][clothing == level]
            np.testing.assert_array_equal(same, same[:1].repeat(len(same), 0))
        # … and comfortable at each level: the SPEC §3 calibration holds for every outfit.
        for level in range(3):
            reward = records.reward[occupant][clothing == level].sum(-1)
            assert 275 <= reward.mean() <= 294, (occupant, level)
        # Lighter clothing, warmer air (PMV rises with clo: a lower neutral T at 0.6 than 0.4).
        lightest, warmest = (
            preferred_temperature(records, occupant, clothing == c) for c in (0, 2)
        )
        assert (lightest > warmest).all(), (occupant, lightest, warmest)


def test_the_papers_occupant_model_is_the_same_every_day(paper_model_trained):
    # One learner per occupant (one outfit), and its frozen episodes are all alike.
    assert paper_model_trained.config.clothing_levels == 1
    for curve in paper_model_trained.training_metrics:
        assert curve.shape == (2, 1, 350)
    records = jax.tree.map(np.asarray, simulate(paper_model_trained, 5, seed=1))
    assert not records.clothing.any()
    for name, values in records._asdict().items():
        np.testing.assert_array_equal(values, values[:, :1].repeat(5, 1), err_msg=name)
    row = rollout_summary(records, paper_model_trained.names)["occupants"]["a"]
    assert 275 <= row["mean_reward"] <= 294  # SPEC §3 calibration (paper 283–284)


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


def test_cached_occupants_train_once_per_seed_and_config(tmp_path, small_trained, small_config):
    seed = small_trained.seed
    first = cached_occupants(seed, small_config, tmp_path / "cache")
    assert same_tables(first, small_trained)  # training from the seed, as train_occupants does
    (saved,) = (tmp_path / "cache").iterdir()
    assert saved.name.startswith(f"occupants_seed{seed}_")
    stamp = saved.stat().st_mtime_ns
    again = cached_occupants(seed, small_config, tmp_path / "cache")
    assert saved.stat().st_mtime_ns == stamp  # read, not trained and written again
    assert same_tables(again, small_trained) and again.config == small_config
    cached_occupants(seed + 1, small_config, tmp_path / "cache")
    assert len(list((tmp_path / "cache").iterdir())) == 2  # another seed, another file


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
