"""Hierarchical Q-learning occupants: training alone in the home, frozen rollouts, storage.

Training follows SPEC §3: ``lax.scan`` over episodes (and over the steps of each), ``vmap`` over
occupants, with decaying schedules α_x = α_0·exp(−c·x/N) (the authors' c = 6; tuned default
c = 2, ``TrainingConfig.learning_rate_decay``) and ε_x = max(ε_min, exp(−5.5x/(N − 30))).
Episodes run in compiled chunks so that a progress bar can tick between them. A trained set
of occupants is frozen (greedy) and saved with the config that made it.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import io
import json
import os
import zipfile
import zlib
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from bayes_home.config import HomeConfig, SimulationConfig, TrainingConfig
from bayes_home.home import (
    SHS_NONE,
    Home,
    HomeParams,
    HomeState,
    StepRecord,
    home_params,
    make_home,
    step_draws,
)
from bayes_home.policy import OccupantTables
from inference.files import atomic_write

__all__ = [
    "EpisodeMetrics",
    "Learners",
    "TrainedOccupants",
    "cached_occupants",
    "episode_metrics",
    "join_learners",
    "load_occupants",
    "make_batched_rollout",
    "make_rollout",
    "learner_groups",
    "learner_tables",
    "make_train_chunk",
    "occupant_tables",
    "one_learner_per_call",
    "run_frozen",
    "save_occupants",
    "config_differences",
    "dispatch_threads",
    "schedule",
    "split_learners",
    "stored_or_trained",
    "train_chunk_of_each",
    "train_occupants",
    "training_disturbance",
]


class EpisodeMetrics(NamedTuple):
    """Per-episode metrics (SPEC §3): total occupant reward, TH-setting steps, episode length."""

    reward: jax.Array
    th_steps: jax.Array
    length: jax.Array


class TrainedOccupants(NamedTuple):
    """Frozen occupants with the config and seed that made them, and their training curves."""

    config: SimulationConfig
    seed: int
    tables: OccupantTables  # leading axes: occupant (config.occupants order), clothing level
    training_metrics: EpisodeMetrics  # (n_occupants, clothing levels, episodes)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(spec.name for spec in self.config.occupants)

    def params(self) -> HomeParams:
        return home_params(self.config.occupants, self.config.home, self.tables)


def schedule(training: TrainingConfig, episode) -> tuple[jax.Array, jax.Array]:
    """Learning rate α and exploration ε at episode x (0-based) of N (SPEC §3).

    For N ≤ 30 the ε denominator N − 30 would not be positive; it is clamped to 1 episode.
    """
    x = jnp.asarray(episode, jnp.float32)
    n = training.episodes
    alpha = training.learning_rate * jnp.exp(-training.learning_rate_decay * x / n)
    horizon = max(n - training.exploration_offset, 1)
    epsilon = jnp.maximum(
        training.exploration_min, jnp.exp(-training.exploration_decay * x / horizon)
    )
    return alpha, epsilon


def episode_metrics(records: StepRecord) -> EpisodeMetrics:
    """Metrics of episodes from their step records (step axis last)."""
    th_step = records.active & ~records.valid
    return EpisodeMetrics(
        reward=records.reward.sum(-1),
        th_steps=th_step.sum(-1),
        length=records.active.sum(-1),
    )


def make_train_chunk(config: SimulationConfig) -> Callable:
    """``chunk(keys, tables, params, first_episode) -> (tables, metrics)``: every learner (one
    per occupant and clothing level, vmapped) trained for one chunk of episodes, compiled.

    ``keys`` (n, C); ``tables`` in the layout of ``learner_tables``; metrics (n, C, episodes).
    """
    home, training = config.home, config.training
    if training.random_start:
        home = dataclasses.replace(home, grid=dataclasses.replace(home.grid, random_reset=True))
    if training.disturbance_rate > 0:  # the pushes act as an SHS's actions do
        home = dataclasses.replace(home, shs_applied=True)
    env = make_home(home, training)

    def train_one(key, tables, params, first_episode):
        """One occupant (tables with occupant axis 1) for chunk_episodes episodes."""

        def run_episode(tables, inputs):
            key, episode = inputs
            alpha, epsilon = schedule(training, episode)
            key_reset, key_steps = jax.random.split(key)
            local = params._replace(tables=tables)
            _, state = env.reset(key_reset, local, 0, epsilon, clothing=0)

            def draw_step(key_step):
                key_step, push = training_disturbance(key_step, training.disturbance_rate)
                return step_draws(key_step, epsilon), push

            def run_step(carry, inputs):
                state, tables = carry
                draws, push = inputs
                state, tables, record, experience = env.transition(
                    draws, state, push, params._replace(tables=tables), epsilon, alpha, True
                )
                return (state, tables), (record, experience)

            # Every step's random numbers at once, before the steps (none depends on the state)
            steps = jax.vmap(draw_step)(jax.random.split(key_steps, home.max_steps))
            (_, tables), (records, experiences) = jax.lax.scan(run_step, (state, tables), steps)
            if training.backward_replay:
                # [choice] Replay the episode last step first: penalties reach the start of an
                # activity in one episode instead of one step per visit.
                tables, _ = jax.lax.scan(
                    lambda tables, e: (env.learn(tables, e, params.pmv, alpha), None),
                    tables,
                    experiences,
                    reverse=True,
                )
            return tables, episode_metrics(records)

        episodes = first_episode + jnp.arange(training.chunk_episodes)
        keys = jax.random.split(key, training.chunk_episodes)
        return jax.lax.scan(run_episode, tables, (keys, episodes))

    def train_chunk(keys, tables, params, first_episode):
        """keys (n, C); tables (n, C, 1, 1, …) and params.pmv, params.penalty (n, C, …)."""

        # Learners, one per occupant and clothing level, are vmapped: they step together, each
        # on its own tables and keys, so each learner's result is that of training it alone.
        # Its tables keep occupant and clothing axes of 1 (what the home indexes) in and out of
        # the chunk: a reshape to or from them made XLA copy every table at each chunk.
        def train_learner(key, tables, pmv, penalty):
            local = params._replace(pmv=pmv[None, None], penalty=penalty[None, None])
            return train_one(key, tables, local, first_episode)

        batched = jax.vmap(jax.vmap(train_learner))  # over occupants, then clothing levels
        return batched(keys, tables, params.pmv, params.penalty)

    compiled = jax.jit(train_chunk, donate_argnums=1)

    def run_chunk(keys, tables, params, first_episode):
        """``(tables, metrics)`` after one chunk. ``tables`` (in ``learner_tables`` layout) is
        donated: its buffers are updated in place and must not be used again. ``params.tables``
        is ignored."""
        return compiled(keys, tables, params._replace(tables=None), first_episode)

    return run_chunk


def learner_tables(tables: OccupantTables) -> OccupantTables:
    """Tables (n, C, …) as the training chunk takes them: (n, C, 1, 1, …), each learner's own
    tables with occupant and clothing axes of 1."""
    return jax.tree.map(lambda table: table[:, :, None, None], tables)


def occupant_tables(tables: OccupantTables) -> OccupantTables:
    """The inverse of ``learner_tables``: (n, C, 1, 1, …) → (n, C, …)."""
    return jax.tree.map(lambda table: table[:, :, 0, 0], tables)


def training_disturbance(key, rate: float):
    """``(key, shs_action)``: with probability ``rate`` a random TH push (incT, decT, incH or
    decH) applied before the learner acts, as an SHS might; none at rate 0 (no key is split)."""
    if rate == 0:
        return key, SHS_NONE
    key, key_push, key_button = jax.random.split(key, 3)
    button = jax.random.randint(key_button, (), 0, 4)
    return key, jnp.where(jax.random.uniform(key_push) < rate, button, SHS_NONE)


class Learners(NamedTuple):
    """Learners as the training chunk takes them, in one or more groups (``split_learners``)."""

    keys: jax.Array  # (n, C) keys of the chunks to come
    tables: OccupantTables  # in ``learner_tables`` layout
    pmv: jax.Array  # (n, C, 3, nT, nH)
    penalty: jax.Array


def one_learner_per_call() -> bool:
    """Whether training calls the compiled chunk once per learner (on the CPU) rather than once
    for all of them, vmapped (on accelerators). A learner's result is bit for bit the same either
    way. On the CPU one learner alone compiles to one small program, which ran a learner-step in
    417–580 ns against 583–818 for 1024 vmapped learners (README "Benchmarks")."""
    return jax.default_backend() == "cpu"


def split_learners(
    learners: Learners, one_per_call: bool, devices: Sequence[jax.Device] = ()
) -> list[Learners]:
    """The groups of learners that each chunk call trains: all in one, or one each (row-major
    over occupants, then clothing levels); with ``devices``, group j is placed on device
    j mod len(devices) (its chunks then run there, beside the other devices' groups)."""
    if not one_per_call:
        groups = [learners]
    else:
        n, n_levels = learners.keys.shape[:2]
        groups = [
            jax.tree.map(lambda leaf, i=i, c=c: leaf[i : i + 1, c : c + 1], learners)
            for i in range(n)
            for c in range(n_levels)
        ]
    if devices:
        groups = [
            jax.device_put(group, devices[j % len(devices)]) for j, group in enumerate(groups)
        ]
    return groups


def join_learners(groups: list, lead: tuple[int, int]):
    """The inverse of ``split_learners`` for any tree of (n, C, …) leaves (tables, metrics):
    one concatenation per leaf, so the joined arrays are held once beside the groups'."""
    if len(groups) == 1:
        return groups[0]

    def join(*parts):  # row-major (1, 1, …) parts: along the occupants, then back to (n, C, …)
        return jnp.concatenate(parts, 0).reshape(*lead, *parts[0].shape[2:])

    return jax.tree.map(join, *groups)


def learner_groups(
    seed: int,
    params: HomeParams,
    one_per_call: bool | None = None,
    devices: Sequence[jax.Device] = (),
) -> list[Learners]:
    """Every (occupant, clothing level) learner of ``params`` at the start of training, with
    its keys from ``seed``, in the groups of ``split_learners`` (``one_per_call`` None:
    ``one_learner_per_call()``)."""
    lead = params.pmv.shape[:2]
    keys = jax.random.split(jax.random.key(seed), lead[0] * lead[1]).reshape(lead)
    learners = Learners(keys, learner_tables(params.tables), params.pmv, params.penalty)
    one_per_call = one_learner_per_call() if one_per_call is None else one_per_call
    return split_learners(learners, one_per_call, devices)


_split_keys = jax.jit(jax.vmap(jax.vmap(lambda key: tuple(jax.random.split(key)))))


def dispatch_threads() -> int:
    """Threads that call the training chunk, one per core this process may use. On the CPU a
    compiled call runs in the thread that makes it, so one thread keeps one core busy, however
    many calls it queues (README "Benchmarks")."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # no affinity mask on this system
        return os.cpu_count() or 1


def train_chunk_of_each(
    chunk: Callable,
    groups: list[Learners],
    params: HomeParams,
    first_episode: int,
    threads: int | None = None,
) -> tuple[list[Learners], list[EpisodeMetrics]]:
    """One chunk of episodes for every group; the groups' tables are donated and replaced.

    The groups are shared out over ``threads`` threads (None: ``dispatch_threads()``), group j
    to thread j mod threads (one task per thread: a task per group cost 29 ms per 1024 groups,
    3 % of a chunk), each queuing its groups' calls without waiting. Every group runs the same
    program on its own arrays, so the result does not depend on the threads."""
    if threads is not None and (
        isinstance(threads, bool) or not isinstance(threads, int) or threads < 1
    ):
        raise ValueError(f"threads = {threads!r} is not allowed: a whole number ≥ 1, or None")
    schedules = params._replace(tables=None, pmv=None, penalty=None)  # the groups bring theirs
    group_devices = [next(iter(group.pmv.devices())) for group in groups]
    placed = {device: jax.device_put(schedules, device) for device in set(group_devices)}

    def train(j: int) -> tuple[Learners, EpisodeMetrics]:
        group, device = groups[j], group_devices[j]
        with jax.default_device(device):  # a thread's own default is not the caller's
            keys, chunk_keys = _split_keys(group.keys)
            local = placed[device]._replace(pmv=group.pmv, penalty=group.penalty)
            tables, metrics = chunk(chunk_keys, group.tables, local, first_episode)
        return group._replace(keys=keys, tables=tables), metrics

    def train_share(k: int) -> list:
        return [train(j) for j in range(k, len(groups), threads)]

    threads = min(dispatch_threads() if threads is None else threads, len(groups))
    with ThreadPoolExecutor(max_workers=threads) as pool:
        shares = list(pool.map(train_share, range(threads)))
    results = (shares[j % threads][j // threads] for j in range(len(groups)))
    trained, metrics = zip(*results, strict=True)
    return list(trained), list(metrics)


def train_occupants(
    seed: int, config: SimulationConfig, progress: Callable[[int], None] | None = None
) -> TrainedOccupants:
    """Train every occupant of ``config`` alone in the home, one learner per clothing level
    (``one_learner_per_call`` says how the learners are batched; the result is the same).

    ``progress`` is called with the number of episodes finished after each compiled chunk.
    Episodes beyond the last whole chunk are run as one more chunk and their metrics cut off.
    """
    training = config.training
    params = home_params(config.occupants, config.home, training=training)
    lead = params.pmv.shape[:2]
    chunk = make_train_chunk(config)
    groups = learner_groups(seed, params)
    params = params._replace(tables=None)  # the groups hold the learners' own copies
    metrics, done = [], 0  # metrics: per chunk, per group
    while done < training.episodes:
        groups, chunk_metrics = train_chunk_of_each(chunk, groups, params, done)
        metrics.append(chunk_metrics)
        done += training.chunk_episodes
        if progress is not None:
            progress(min(done, training.episodes))
    curves = join_learners(
        [
            jax.tree.map(
                lambda *parts: jnp.concatenate(parts, axis=-1)[..., : training.episodes], *chunks
            )
            for chunks in zip(*metrics, strict=True)
        ],
        lead,
    )
    tables = join_learners([group.tables for group in groups], lead)
    return TrainedOccupants(
        config=config, seed=seed, tables=occupant_tables(tables), training_metrics=curves
    )


def make_rollout(home: HomeConfig, training: TrainingConfig | None = None) -> Callable:
    """``rollout(key, params, occupant) -> StepRecord`` of one frozen episode without an SHS.

    Records have a step axis of length ``home.max_steps``; vmap over keys and occupants to run
    many homes at once.
    """
    env = make_home(home, training)

    def rollout(key, params: HomeParams, occupant):
        key_reset, key_steps = jax.random.split(key)
        _, state = env.reset(key_reset, params, occupant)
        return run_frozen(env, home.max_steps, key_steps, state, params)[1]

    return rollout


def run_frozen(env: Home, max_steps: int, key, state: HomeState, params: HomeParams):
    """``(final state, records)`` of the frozen occupant from ``state`` on for ``max_steps``
    steps without an SHS (one key per step, split from ``key``)."""

    def run_step(state, key_step):
        _, state, _, _, record = env.step(key_step, state, SHS_NONE, params)
        return state, record

    return jax.lax.scan(run_step, state, jax.random.split(key, max_steps))


@functools.cache
def make_batched_rollout(home: HomeConfig, training: TrainingConfig | None = None) -> Callable:
    """``jit(vmap(rollout))`` over (keys, occupant indices), params shared: many homes at once.

    Cached per configuration, so repeated simulations with the same home compile once.
    """
    return jax.jit(jax.vmap(make_rollout(home, training), (0, None, 0)))


def save_occupants(path: str | Path, trained: TrainedOccupants) -> None:
    """Save trained occupants (Q-tables, training curves, config, seed) as one .npz file."""
    arrays = {f"tables_{name}": np.asarray(v) for name, v in trained.tables._asdict().items()}
    arrays |= {f"metrics_{n}": np.asarray(v) for n, v in trained.training_metrics._asdict().items()}
    meta = json.dumps({"config": trained.config.to_dict(), "seed": trained.seed})
    buffer = io.BytesIO()
    np.savez_compressed(buffer, meta=meta, **arrays)
    atomic_write(path, buffer.getvalue())


def _read_saved(path: Path) -> tuple[dict, OccupantTables, EpisodeMetrics]:
    """The metadata and arrays of a ``save_occupants`` file; ValueError naming the file if not."""
    what = "not a trained-occupants file written by bayes-home simulate"
    if path.is_dir():
        raise ValueError(f"{path}: is a folder, {what}")
    entries = ["meta", *(f"tables_{name}" for name in OccupantTables._fields)]
    entries += [f"metrics_{name}" for name in EpisodeMetrics._fields]
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [name for name in entries if name not in data.files]
            if missing:
                raise ValueError(f"{path}: has no {missing[0]!r} entry, {what}")
            meta = json.loads(str(data["meta"]))
            tables = OccupantTables(
                **{name: jnp.asarray(data[f"tables_{name}"]) for name in OccupantTables._fields}
            )
            metrics = EpisodeMetrics(
                **{name: jnp.asarray(data[f"metrics_{name}"]) for name in EpisodeMetrics._fields}
            )
    except ValueError as error:
        if str(error).startswith(f"{path}: has no"):
            raise
        raise ValueError(f"{path}: cannot be read ({type(error).__name__}), {what}") from None
    except (OSError, TypeError, AttributeError, EOFError, zipfile.BadZipFile, zlib.error) as error:
        raise ValueError(f"{path}: cannot be read ({type(error).__name__}), {what}") from None
    if not (isinstance(meta, dict) and isinstance(meta.get("seed"), int) and "config" in meta):
        raise ValueError(f"{path}: its metadata has no config and seed, {what}")
    return meta, tables, metrics


def load_occupants(path: str | Path, expected: SimulationConfig | None = None) -> TrainedOccupants:
    """Load occupants saved by ``save_occupants``; with ``expected``, refuse a different config.

    A file that is not such a file (truncated, another ``.npz``, a folder, garbage) raises a
    ValueError naming it; nothing in it is unpickled.
    """
    path = Path(path)
    meta, tables, metrics = _read_saved(path)
    try:
        config = SimulationConfig.from_dict(meta["config"])
    except ValueError as error:
        raise ValueError(f"{path}: its stored configuration is not valid: {error}") from None
    if expected is not None and expected != config:
        raise ValueError(
            f"{path}: these occupants were trained with another configuration "
            f"({config_differences(config, expected)}); "
            "train them again or pass the file that matches"
        )
    return TrainedOccupants(
        config=config, seed=meta["seed"], tables=tables, training_metrics=metrics
    )


def stored_or_trained(
    path: str | Path | None, seed: int, config: SimulationConfig, save: bool = True
) -> TrainedOccupants:
    """The occupants of ``config`` trained from ``seed``: read from ``path`` when it holds exactly
    these, else trained and, with ``save``, written there (folder created, atomically)."""
    path = None if path is None else Path(path)
    if path is not None and path.exists():
        stored = load_occupants(path)
        if stored.config == config and stored.seed == seed:
            return stored
    trained = train_occupants(seed, config)
    if path is not None and save:
        path.parent.mkdir(parents=True, exist_ok=True)
        save_occupants(path, trained)
    return trained


def cached_occupants(seed: int, config: SimulationConfig, folder: str | Path) -> TrainedOccupants:
    """The occupants of ``config`` trained from ``seed``, read from ``folder`` when trained before.

    The file name holds the seed and a digest of the config (``occupants_seed0_<12 hex>.npz``), so
    every setting has its own file; a file whose stored config or seed differs is trained again
    and overwritten (``stored_or_trained``).
    """
    digest = hashlib.sha256(json.dumps(config.to_dict(), sort_keys=True).encode()).hexdigest()
    return stored_or_trained(Path(folder) / f"occupants_seed{seed}_{digest[:12]}.npz", seed, config)


def _flatten(values, prefix: str = "") -> dict[str, object]:
    if isinstance(values, dict):
        items = values.items()
    elif isinstance(values, list | tuple) and values and isinstance(values[0], dict):
        items = ((item.get("name", str(i)), item) for i, item in enumerate(values))
    else:
        return {prefix: values}
    flat: dict[str, object] = {}
    for key, value in items:
        flat |= _flatten(value, f"{prefix}.{key}" if prefix else str(key))
    return flat


def config_differences(stored: SimulationConfig, wanted: SimulationConfig, limit: int = 4) -> str:
    """The settings two configs differ in, as ``name stored → wanted`` (the first ``limit``)."""
    old, new = _flatten(stored.to_dict()), _flatten(wanted.to_dict())
    keys = [key for key in {**old, **new} if old.get(key, "–") != new.get(key, "–")]
    if [spec.name for spec in stored.occupants] != [spec.name for spec in wanted.occupants]:
        names = [[spec.name for spec in c.occupants] for c in (stored, wanted)]
        keys = [key for key in keys if not key.startswith("occupants.")]
        shown = [f"occupants {' '.join(names[0])} → {' '.join(names[1])}"]
    else:
        shown = []
    shown += [f"{key} {old.get(key, '–')} → {new.get(key, '–')}" for key in keys]
    more = f", and {len(shown) - limit} more" if len(shown) > limit else ""
    return ", ".join(shown[:limit]) + more
