"""Independent batches (seeds, homes) spread over every device, on one host or many.

A batched computation whose elements do not interact (a ``vmap`` over seeds or homes) runs on
a 1-D mesh over ``jax.devices()`` with ``jax.shard_map``: the batch is padded to a multiple of
the device count (the last element repeated; at least ``MIN_PER_DEVICE`` per device), each
device runs the function on its slice, and the padding is cut off the gathered result. On one
device the function is called unchanged, so results are bit-identical to an unsharded run; on
many, each element goes through the same per-element program, and the results are those of one
device (checked in ``tests/bayes_home/test_devices.py`` and on Experiment A's summary).

Many hosts: every process runs the same command; ``initialize_distributed`` starts JAX's own
distributed runtime (``jax.distributed.initialize``) from flags or the environment variables
``JAX_COORDINATOR_ADDRESS``, ``JAX_NUM_PROCESSES`` and ``JAX_PROCESS_ID``, after which
``jax.devices()`` lists the devices of every host and the mesh spans them all.
"""

from __future__ import annotations

import functools
import math
import os
import subprocess
import sys
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

__all__ = [
    "BATCH_AXIS",
    "MIN_PER_DEVICE",
    "DISTRIBUTED_VARIABLES",
    "batch_mesh",
    "device_speedup",
    "initialize_distributed",
    "is_main_process",
    "map_over_devices",
    "pad_batch",
    "padded_size",
    "shard_batch",
    "time_sharded_rollout",
]

BATCH_AXIS = "batch"  # the one axis of the mesh: seeds or homes
# Elements per device at least. With one, XLA drops the size-1 batch axis and fuses the program
# otherwise: measured, the POSHS's beliefs of Experiment A (2 seeds on 2 devices) then differed
# from one device's in the last bit (2.4e-7); with two or more per device they are identical.
MIN_PER_DEVICE = 2
# What initialize_distributed reads when no flag is given (JAX itself reads only the first).
DISTRIBUTED_VARIABLES = ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID")


def batch_mesh(devices: Sequence[jax.Device] | None = None) -> Mesh:
    """A 1-D mesh named ``BATCH_AXIS`` over ``devices`` (default: every device of every host)."""
    return Mesh(np.asarray(jax.devices() if devices is None else devices), (BATCH_AXIS,))


def padded_size(size: int, device_count: int) -> int:
    """The batch ``size`` rounded up to a multiple of ``device_count``, at least
    ``MIN_PER_DEVICE`` elements per device."""
    return max(MIN_PER_DEVICE, math.ceil(size / device_count)) * device_count


def pad_batch(tree, size: int):
    """Every leaf of ``tree`` (batch axis first) grown to ``size`` along the batch axis by
    repeating its last element (a valid input, so the padding computes nothing undefined)."""

    def pad(leaf):
        missing = size - leaf.shape[0]
        if missing < 0:
            raise ValueError(f"a batch of {leaf.shape[0]} cannot be padded to {size}")
        if missing == 0:
            return leaf
        return jnp.concatenate([leaf, jnp.repeat(leaf[-1:], missing, axis=0)])

    return jax.tree.map(pad, tree)


@functools.cache
def _sharded(function: Callable, in_axes: tuple, devices: tuple) -> tuple[Callable, Mesh]:
    """``function`` under ``shard_map`` over a mesh of ``devices``, jitted (compiled once per
    function, batch axes and devices), and the mesh."""
    mesh = batch_mesh(devices)
    specs = tuple(PartitionSpec(BATCH_AXIS) if axis == 0 else PartitionSpec() for axis in in_axes)
    mapped = jax.shard_map(
        function, mesh=mesh, in_specs=specs, out_specs=PartitionSpec(BATCH_AXIS), check_vma=False
    )
    return jax.jit(mapped), mesh


def _placed(leaf, sharding: NamedSharding) -> jax.Array:
    """``leaf`` as a global array of ``sharding`` built from this host's copy (every process
    holds the whole input; each places the shards of its own devices)."""
    if jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key):
        data = _placed(jax.random.key_data(leaf), sharding)
        return jax.random.wrap_key_data(data, impl=jax.random.key_impl(leaf))
    host = np.asarray(leaf)
    return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])


def _on_default_device(leaf, size: int | None = None):
    """An array leaf (its first ``size`` elements) as one uncommitted array on the default
    device, free to join any computation, gathered from every host (``process_allgather``) when
    some shards live on other processes; other leaves as they are."""
    if not isinstance(leaf, jax.Array):
        return leaf
    if jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key):
        data = _on_default_device(jax.random.key_data(leaf), size)
        return jax.random.wrap_key_data(data, impl=jax.random.key_impl(leaf))
    if leaf.is_fully_addressable:
        values = np.asarray(leaf)
    else:
        from jax.experimental import multihost_utils

        values = multihost_utils.process_allgather(leaf, tiled=True)
    return jnp.asarray(values[:size])


def shard_batch(function: Callable, in_axes: Sequence[int | None]) -> Callable:
    """``function(*args)`` with its batch spread over every device.

    ``function`` is batched along the first axis of the arguments whose ``in_axes`` entry is 0
    (a pytree argument: every leaf) and takes the others (``None``) whole; every output has the
    batch axis first, and the batch elements do not interact (a ``vmap``). On one device
    ``function`` is called as it is. Cache ``function`` (e.g. ``functools.cache`` around its
    maker) so that repeated calls compile once.
    """
    in_axes = tuple(in_axes)
    if not set(in_axes) <= {0, None} or 0 not in in_axes:
        raise ValueError(
            f"in_axes = {in_axes!r} is not allowed: entries 0 (batched) or None, at least one 0"
        )

    def run(*args):
        devices = tuple(jax.devices())
        if len(devices) == 1:
            return function(*args)
        if len(args) != len(in_axes):
            raise ValueError(f"{len(args)} arguments given for in_axes = {in_axes!r}")
        batched = [arg for arg, axis in zip(args, in_axes, strict=True) if axis == 0]
        size = jax.tree.leaves(batched)[0].shape[0]
        padded = padded_size(size, len(devices))
        mapped, mesh = _sharded(function, in_axes, devices)
        batch, whole = (NamedSharding(mesh, PartitionSpec(spec)) for spec in (BATCH_AXIS, None))
        placed = [
            jax.tree.map(lambda leaf: _placed(leaf, batch), pad_batch(arg, padded))
            if axis == 0
            else jax.tree.map(lambda leaf: _placed(leaf, whole), arg)
            for arg, axis in zip(args, in_axes, strict=True)
        ]
        return jax.tree.map(lambda leaf: _on_default_device(leaf, size), mapped(*placed))

    return run


def map_over_devices(function: Callable, items: Iterable) -> list:
    """``[function(item) for item in items]`` with item i computed on this host's device
    i mod D, D items at a time (threads): for independent work that is no batch axis, such as one
    call per seed. On one device it is that plain loop. The arrays of each result are brought
    back to the default device (as they would be computed there: the same program on every
    device of one kind)."""
    items, devices = list(items), jax.local_devices()
    if len(devices) == 1:
        return [function(item) for item in items]

    def run(index: int):
        with jax.default_device(devices[index % len(devices)]):
            result = function(items[index])
        return jax.tree.map(_on_default_device, result)

    with ThreadPoolExecutor(max_workers=len(devices)) as pool:
        return list(pool.map(run, range(len(items))))


def is_main_process() -> bool:
    """Whether this process writes the outputs (process 0; the only one on a single host)."""
    return jax.process_index() == 0


def initialize_distributed(
    coordinator: str | None = None,
    process_count: int | None = None,
    process_id: int | None = None,
) -> bool:
    """Start JAX's distributed runtime when a coordinator is given (here or in
    ``JAX_COORDINATOR_ADDRESS``), with the process count and id from the arguments or
    ``JAX_NUM_PROCESSES`` / ``JAX_PROCESS_ID`` (left out: JAX detects them on Slurm, Open MPI and
    TPU). Returns whether the runtime runs (started now or before); without a coordinator
    nothing happens (one host). Call before any JAX computation."""
    if jax.distributed.is_initialized():
        return True
    coordinator = coordinator or os.environ.get(DISTRIBUTED_VARIABLES[0])
    if not coordinator:
        if process_count is not None or process_id is not None:
            raise ValueError(
                "--process-count / --process-id need a coordinator: --coordinator HOST:PORT "
                f"or {DISTRIBUTED_VARIABLES[0]}"
            )
        return False
    count = _whole_number(process_count, DISTRIBUTED_VARIABLES[1], "--process-count", 1)
    index = _whole_number(process_id, DISTRIBUTED_VARIABLES[2], "--process-id", 0)
    if count is not None and index is not None and not index < count:
        raise ValueError(f"--process-id = {index} is not allowed: 0 … {count - 1} (process count)")
    jax.distributed.initialize(coordinator, num_processes=count, process_id=index)
    return True


def _whole_number(value: int | None, variable: str, flag: str, least: int) -> int | None:
    """``value``, else the environment variable ``variable`` as an int ≥ ``least`` (or None)."""
    text = os.environ.get(variable) if value is None else str(value)
    if text is None or text == "":
        return None
    if not (text.strip().isdigit() and int(text) >= least):
        source = flag if value is not None else variable
        raise ValueError(f"{source} = {text!r} is not allowed: a whole number ≥ {least}")
    return int(text)


# -- the bench's speed-up --------------------------------------------------------------------


def time_sharded_rollout(homes: int, repeats: int) -> float:
    """Median seconds of one sharded frozen rollout of ``homes`` homes (occupants a … e, all
    devices; compiled first, timed with ``block_until_ready``)."""
    import statistics
    import time

    from bayes_home.config import OccupantSpec, SimulationConfig
    from bayes_home.home import home_params
    from bayes_home.occupants import make_batched_rollout

    config = SimulationConfig(occupants=tuple(OccupantSpec.paper(name) for name in "abcde"))
    params = home_params(config.occupants, config.home, training=config.training)
    rollout = shard_batch(make_batched_rollout(config.home, config.training), (0, None, 0))
    keys = jax.random.split(jax.random.key(0), homes)
    occupants = jnp.arange(homes, dtype=jnp.int32) % len(config.occupants)
    jax.block_until_ready(rollout(keys, params, occupants))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(rollout(keys, params, occupants).reward)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def device_speedup(
    homes: int = 2048,
    repeats: int = 3,
    counts: Sequence[int] = (1, 2),
    benchmark: str = "bayes_home.devices:time_sharded_rollout",
) -> dict:
    """Seconds of ``benchmark(homes, repeats)`` (``"module:function"``, returning seconds;
    default ``time_sharded_rollout``) in a fresh process per forced host device count
    (``XLA_FLAGS=--xla_force_host_platform_device_count``), and the speed-up of each count over
    the first: ``{"homes", "seconds": {count: s}, "speedup": {count: ×}}``."""
    module, function = benchmark.split(":")
    seconds = {}
    for count in counts:
        flags = os.environ.get("XLA_FLAGS", "")
        environment = os.environ | {
            "JAX_PLATFORMS": "cpu",
            "XLA_FLAGS": f"{flags} --xla_force_host_platform_device_count={count}".strip(),
        }
        code = (
            f"import jax, sys; from {module} import {function}; "
            f"assert len(jax.devices()) == {count}, jax.devices(); "
            f"print({function}({homes}, {repeats}))"
        )
        done = subprocess.run(
            [sys.executable, "-c", code], env=environment, capture_output=True, text=True
        )
        if done.returncode != 0:
            raise RuntimeError(f"the {count}-device benchmark failed: {done.stderr.strip()[-500:]}")
        seconds[count] = float(done.stdout.split()[-1])
    first = seconds[counts[0]]
    return {
        "homes": homes,
        "seconds": seconds,
        "speedup": {count: first / value for count, value in seconds.items()},
    }
