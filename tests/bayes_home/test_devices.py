"""Batches spread over devices: one device calls the function as it is; two forced host devices
(a subprocess, ``XLA_FLAGS`` set before JAX starts) give the one-device results bit for bit, for
occupant training (a seed per device; learners one per call, spread), ``simulate`` (homes) and
the POSHS protocol (seeds), with batches that need padding; two processes joined by JAX's
distributed runtime give one's."""

import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayes_home.devices import (
    BATCH_AXIS,
    MIN_PER_DEVICE,
    batch_mesh,
    initialize_distributed,
    is_main_process,
    map_over_devices,
    pad_batch,
    padded_size,
    shard_batch,
)
from bayes_home.home import home_params
from bayes_home.occupants import (
    Learners,
    learner_groups,
    make_train_chunk,
    save_occupants,
    train_chunk_of_each,
    train_occupants,
)
from bayes_home.poshs import run_poshs
from bayes_home.simulation import simulate_chunks
from experiments.exp_a import ExpAConfig
from experiments.runner import run_shs_on_seeds
from experiments.settings import experiment_poshs_config

EPISODES, CHUNK, SEED = 7, 5, 3  # 2 occupants × 7 episodes in chunks of 5: odd chunks, padded
POSHS_SEEDS, POSHS_TRAIN, POSHS_TEST = 3, 4, 2  # 3 seeds on 2 devices: one padding seed
TRAINING_SEEDS = (0, 1)  # one per device

ROOT = Path(__file__).resolve().parents[2]  # the repository: the subprocess imports compute


def compute(trained) -> dict[str, np.ndarray]:
    """Occupant training of two seeds (``map_over_devices``), ``simulate`` in chunks and the
    experiments' POSHS (trained applied) on three seeds (``run_shs_on_seeds``): every array, by
    name. ``trained`` is the test process's, so simulate and the POSHS get the same occupants on
    both sides."""
    arrays = {}
    runs = map_over_devices(lambda seed: train_occupants(seed, trained.config), TRAINING_SEEDS)
    for seed, run in zip(TRAINING_SEEDS, runs, strict=True):
        for name, values in run.tables._asdict().items():
            arrays[f"training_{seed}_{name}"] = np.asarray(values)
    for j, group in enumerate(spread_learners(trained.config)):
        for name, values in group.tables._asdict().items():
            arrays[f"spread_{j}_{name}"] = np.asarray(values)
    for first, records in simulate_chunks(trained, EPISODES, SEED, chunk=CHUNK):
        for name, values in records._asdict().items():
            arrays[f"simulate_{first}_{name}"] = np.asarray(values)
    settings = ExpAConfig(seeds=POSHS_SEEDS, train_episodes=POSHS_TRAIN)
    result = run_shs_on_seeds(
        run_poshs,
        "poshs",
        settings,
        experiment_poshs_config(),
        POSHS_TRAIN,
        POSHS_TEST,
        [trained] * 3,
    )
    for i, leaf in enumerate(jax.tree.leaves(result)):
        arrays[f"poshs_{i}"] = np.asarray(leaf)
    return arrays


def spread_learners(config) -> list[Learners]:
    """One training chunk of ``config``'s learners, one call each, spread over every device (as
    ``bench`` measures training over host devices); asserts that every device got learners."""
    params = home_params(config.occupants, config.home, training=config.training)
    groups = learner_groups(SEED, params, one_per_call=True, devices=jax.devices())
    groups, _ = train_chunk_of_each(make_train_chunk(config), groups, params, 0)
    assert {device for group in groups for device in group.tables.root.devices()} == set(
        jax.devices()
    )
    return groups


def stays_on_the_last_device(config) -> None:
    """One training chunk started under ``jax.default_device`` of the last device (as
    ``map_over_devices`` starts a seed's training there), its learners called from 2 threads:
    asserts that every learner's keys, tables and curves stay on that device. Run in the
    two-device subprocess only: with one device it cannot fail."""
    device = jax.devices()[-1]
    with jax.default_device(device):
        params = home_params(config.occupants, config.home, training=config.training)
        groups = learner_groups(SEED, params, one_per_call=True)
        groups, metrics = train_chunk_of_each(make_train_chunk(config), groups, params, 0, 2)
    leaves = jax.tree.leaves((groups, metrics))
    assert {place for leaf in leaves for place in leaf.devices()} == {device}


_TWO_DEVICE_SCRIPT = textwrap.dedent(
    f"""
    import sys
    sys.path.insert(0, {str(ROOT)!r})
    import jax, numpy as np
    from bayes_home.occupants import load_occupants
    from tests.bayes_home.test_devices import compute, stays_on_the_last_device

    assert len(jax.devices()) == 2, jax.devices()
    trained = load_occupants(sys.argv[1])
    stays_on_the_last_device(trained.config)
    np.savez(sys.argv[2], **compute(trained))
    """
)


def _subprocess_environment(**variables: str) -> dict[str, str]:
    """This environment (the suite's XLA flags and compilation cache) with ``variables``."""
    return os.environ | {
        "JAX_PLATFORMS": "cpu",
        "JAX_COMPILATION_CACHE_DIR": str(jax.config.jax_compilation_cache_dir or ""),
        **variables,
    }


def test_two_host_devices_give_the_results_of_one(small_trained, tmp_path):
    assert len(jax.devices()) == 1  # the suite's own process: one CPU device
    occupants, output = tmp_path / "occupants.npz", tmp_path / "two_devices.npz"
    save_occupants(occupants, small_trained)
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2"
    done = subprocess.run(
        [sys.executable, "-c", _TWO_DEVICE_SCRIPT, str(occupants), str(output)],
        env=_subprocess_environment(XLA_FLAGS=flags.strip()),
        capture_output=True,
        text=True,
        timeout=900,  # a cold compile on a loaded 2-core machine took over 300 s
    )
    assert done.returncode == 0, done.stderr[-3000:]
    with np.load(output) as data:
        two = {name: data[name] for name in data.files}
    one = compute(small_trained)
    assert sorted(two) == sorted(one)
    assert one["simulate_0_reward"].shape == (CHUNK, small_trained.config.home.max_steps)
    assert one["poshs_0"].shape[0] == POSHS_SEEDS
    np.testing.assert_array_equal(one["training_0_activity"], small_trained.tables.activity)
    for name in one:  # bit for bit: the same per-element program on every device
        np.testing.assert_array_equal(two[name], one[name], err_msg=name)


_TWO_PROCESS_SCRIPT = textwrap.dedent(
    """
    import sys
    import jax, jax.numpy as jnp, numpy as np
    from bayes_home.devices import initialize_distributed, is_main_process, shard_batch

    assert initialize_distributed()
    assert jax.process_count() == 2 and len(jax.devices()) == 2 and len(jax.local_devices()) == 1
    assert is_main_process() == (jax.process_index() == 0)
    function = jax.jit(jax.vmap(lambda key, x, shift: jax.random.normal(key) * x + shift,
                                (0, 0, None)))
    keys, x = jax.random.split(jax.random.key(1), 5), jnp.arange(5.0)  # 5 on 2: padded
    result = shard_batch(function, (0, 0, None))(keys, x, jnp.float32(10.0))
    np.save(sys.argv[1], np.asarray(result))
    """
)


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("localhost", 0))
        return probe.getsockname()[1]


def test_two_processes_of_the_distributed_runtime_give_the_result_of_one(tmp_path):
    coordinator = f"localhost:{_free_port()}"
    processes = [
        subprocess.Popen(
            [sys.executable, "-c", _TWO_PROCESS_SCRIPT, str(tmp_path / f"process{i}.npy")],
            env=_subprocess_environment(
                JAX_COORDINATOR_ADDRESS=coordinator, JAX_NUM_PROCESSES="2", JAX_PROCESS_ID=str(i)
            ),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    for process in processes:
        _, errors = process.communicate(timeout=180)
        assert process.returncode == 0, errors[-3000:]
    keys, x = jax.random.split(jax.random.key(1), 5), jnp.arange(5.0)
    expected = np.asarray(jax.jit(jax.vmap(lambda k, v: jax.random.normal(k) * v + 10.0))(keys, x))
    for i in range(2):  # every process holds the whole result, gathered from both
        np.testing.assert_array_equal(np.load(tmp_path / f"process{i}.npy"), expected)


def test_one_device_calls_the_function_itself():
    calls = []

    def function(batch, shared):
        calls.append((batch, shared))
        return batch * shared

    batch, shared = jnp.arange(3.0), jnp.float32(2.0)
    result = shard_batch(function, (0, None))(batch, shared)
    assert calls == [(batch, shared)]  # unchanged arguments, no padding, no placement
    np.testing.assert_array_equal(result, [0.0, 2.0, 4.0])


def test_the_mesh_has_one_batch_axis_over_every_device():
    mesh = batch_mesh()
    assert mesh.axis_names == (BATCH_AXIS,)
    assert list(mesh.devices.flat) == jax.devices()


def test_pad_batch_repeats_the_last_element_of_every_leaf():
    tree = {"a": jnp.arange(6).reshape(3, 2), "b": jnp.array([True, False, True])}
    padded = pad_batch(tree, 5)
    np.testing.assert_array_equal(padded["a"], [[0, 1], [2, 3], [4, 5], [4, 5], [4, 5]])
    np.testing.assert_array_equal(padded["b"], [True, False, True, True, True])
    assert pad_batch(tree, 3) is not None and pad_batch(tree, 3)["a"] is tree["a"]
    with pytest.raises(ValueError, match="a batch of 3 cannot be padded to 2"):
        pad_batch(tree, 2)


@pytest.mark.parametrize(
    ("size", "device_count", "expected"),
    [(3, 2, 4), (5, 2, 6), (4, 2, 4), (1, 2, 4), (2, 2, 4), (9, 8, 16), (17, 8, 24)],
)
def test_the_batch_is_padded_to_whole_slices_of_at_least_two(size, device_count, expected):
    assert padded_size(size, device_count) == expected
    assert expected % device_count == 0 and expected // device_count >= MIN_PER_DEVICE


@pytest.mark.parametrize("in_axes", [(None, None), (1, 0), ()])
def test_bad_batch_axes_are_refused(in_axes):
    with pytest.raises(ValueError, match="in_axes = .* is not allowed"):
        shard_batch(lambda *args: args, in_axes)


def test_without_a_coordinator_the_runtime_is_not_started(monkeypatch):
    for variable in ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID"):
        monkeypatch.delenv(variable, raising=False)
    assert initialize_distributed() is False
    assert is_main_process()
    with pytest.raises(ValueError, match="need a coordinator"):
        initialize_distributed(process_count=2, process_id=1)


@pytest.mark.parametrize(
    ("arguments", "environment", "message"),
    [
        ({"process_count": 0}, {}, "--process-count = '0' is not allowed: a whole number ≥ 1"),
        ({}, {"JAX_NUM_PROCESSES": "two"}, "JAX_NUM_PROCESSES = 'two' is not allowed"),
        ({"process_count": 2, "process_id": 2}, {}, r"--process-id = 2 is not allowed: 0 … 1"),
        ({}, {"JAX_PROCESS_ID": "-1"}, "JAX_PROCESS_ID = '-1' is not allowed"),
    ],
)
def test_bad_process_numbers_are_named_before_the_runtime_starts(
    monkeypatch, arguments, environment, message
):
    monkeypatch.setenv("JAX_COORDINATOR_ADDRESS", "localhost:1")
    for variable in ("JAX_NUM_PROCESSES", "JAX_PROCESS_ID"):
        monkeypatch.delenv(variable, raising=False)
    for variable, value in environment.items():
        monkeypatch.setenv(variable, value)
    with pytest.raises(ValueError, match=message):
        initialize_distributed(**arguments)


def test_building_the_command_line_leaves_jax_unstarted_and_arviz_unloaded():
    """``reproduce --coordinator`` starts JAX's distributed runtime after the parser is built,
    which JAX refuses once its backend has started: no module the parser imports may make a JAX
    array at import. And ``--help`` or any command other than ``diagnose`` need not wait for
    ArviZ, pandas and pyplot (2 of the 4 s the parser took when ``diagnose`` imported them).
    Checked in a fresh interpreter (this one has long started JAX and loaded ArviZ)."""
    code = (
        "import sys; from bayes_home.cli import build_parser; build_parser(); "
        "from jax._src import xla_bridge; print(bool(xla_bridge._backends)); "
        "print(sorted({'arviz', 'pandas', 'matplotlib.pyplot'} & set(sys.modules)))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300
    )
    assert result.stdout.split("\n")[:2] == ["False", "[]"], result.stderr
