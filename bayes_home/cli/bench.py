"""``bayes-home bench``: throughput of the simulation and of the belief filter.

Every figure is a median over repeats of a compiled call, timed with ``block_until_ready``;
compile time is measured apart, on the first call.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Sequence

# device_speedup's benchmark for training: this module's function, in a fresh process per count
TRAINING_OVER_DEVICES = "bayes_home.cli.bench:training_seconds_over_devices"

DESCRIPTION = """\
Print throughput figures measured on this machine:
  - occupant training episodes per second (independent learners: on the CPU one compiled call
    per learner, from one thread per core, as train_occupants runs them), for 1, 64, 1024 homes;
  - frozen-occupant episodes per second (no SHS, vmapped homes), for 1, 64, 1024 homes;
  - for both, nanoseconds per live home-step, beside a plain NumPy loop of the same step on one
    home (the reference for what one core does);
  - belief-filter updates per second, vmapped over 10,000 homes, continuous and grid readings;
  - the frozen run of the largest --homes sharded over 1 and over 2 forced host devices (a fresh
    process each) and the speed-up (bayes_home.devices.device_speedup); likewise the training
    of that many learners, one call per learner, spread over the devices;
  - the home as an RL environment, steps per second: the Gymnasium environment (one home), the
    vector environment and the functional API in one compiled scan, for each --homes.
Compile time is reported apart from run time. Medians over --repeats runs.
"""


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "bench",
        help="print simulation and belief-filter throughput",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--homes", type=int, nargs="+", default=[1, 64, 1024], help="parallel homes to measure"
    )
    parser.add_argument(
        "--filter-homes", type=int, default=10_000, help="homes for the belief-filter benchmark"
    )
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per figure (median)")
    parser.add_argument("--skip-training", action="store_true", help="measure frozen runs only")
    parser.add_argument("--skip-devices", action="store_true", help="no 1 vs 2 device figure")
    parser.add_argument("--skip-envs", action="store_true", help="no RL-environment figures")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.set_defaults(run=run, compilation_cache=False)  # it times compiling


def _timed(function, repeats: int) -> tuple[float, float]:
    """(first-call seconds including compile, median seconds of the next ``repeats`` calls)."""
    import jax

    start = time.perf_counter()
    jax.block_until_ready(function())
    first = time.perf_counter() - start
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(function())
        times.append(time.perf_counter() - start)
    median = statistics.median(times)
    return first - median, median


def _live_step_ns(run_s: float, live_steps) -> float:
    """Nanoseconds per live home-step (padding after an episode's end not counted)."""
    return run_s * 1e9 / max(int(live_steps), 1)


def frozen_throughput(homes: int, repeats: int) -> dict:
    """Frozen (greedy) rollouts of ``homes`` homes at once: episodes/s, ns per home-step."""
    import jax
    import jax.numpy as jnp

    from bayes_home.config import OccupantSpec, SimulationConfig
    from bayes_home.home import home_params
    from bayes_home.occupants import make_batched_rollout

    config = SimulationConfig(occupants=tuple(OccupantSpec.paper(n) for n in "abcde"))
    params = home_params(config.occupants, config.home, training=config.training)
    rollout = make_batched_rollout(config.home, config.training)
    keys = jax.random.split(jax.random.key(0), homes)
    occupants = jnp.arange(homes) % len(config.occupants)
    compile_s, run_s = _timed(lambda: rollout(keys, params, occupants).reward, repeats)
    live = rollout(keys, params, occupants).active.sum()
    return {
        "homes": homes,
        "compile_s": compile_s,
        "episodes_per_s": homes / run_s,
        "ns_per_home_step": _live_step_ns(run_s, live),
    }


def _one_outfit_learners(homes: int):
    """(config, params, tables) of ``homes`` copies of occupant a in one outfit: one learner
    per home, tables and comfort with a clothing axis of 1."""
    import jax
    import jax.numpy as jnp

    from bayes_home.config import OccupantSpec, SimulationConfig
    from bayes_home.home import home_params

    config = SimulationConfig(occupants=(OccupantSpec.paper("a", clothing_spread=0.0),))
    single = home_params(config.occupants, config.home, training=config.training)
    params = single._replace(
        pmv=jnp.repeat(single.pmv, homes, 0), penalty=jnp.repeat(single.penalty, homes, 0)
    )
    tables = jax.tree.map(lambda table: jnp.repeat(table, homes, 0), single.tables)
    return config, params, tables


def training_throughput(
    homes: int, repeats: int, one_per_call: bool | None = None, devices: Sequence = ()
) -> dict:
    """Occupant training with ``homes`` learners, batched as ``train_occupants`` batches them
    (``one_per_call`` None: ``one_learner_per_call()``), their groups spread over ``devices``
    (none: the default device): episodes/s, ns per home-step."""
    from bayes_home.occupants import (
        learner_groups,
        make_train_chunk,
        one_learner_per_call,
        train_chunk_of_each,
    )

    one_per_call = one_learner_per_call() if one_per_call is None else one_per_call
    config, params, tables = _one_outfit_learners(homes)
    chunk = make_train_chunk(config)
    params = params._replace(tables=tables)
    state = {"groups": learner_groups(0, params, one_per_call, devices)}
    episodes = config.training.chunk_episodes

    def train():  # each call trains every learner on from the last call's tables
        state["groups"], state["metrics"] = train_chunk_of_each(chunk, state["groups"], params, 0)
        return [group.reward for group in state["metrics"]]

    compile_s, run_s = _timed(train, repeats)
    live_steps = sum(int(group.length.sum()) for group in state["metrics"])
    return {
        "homes": homes,
        "one_per_call": one_per_call,
        "compile_s": compile_s,
        "run_s": run_s,
        "episodes": episodes,
        "episodes_per_s": homes * episodes / run_s,
        "ns_per_home_step": _live_step_ns(run_s, live_steps),
    }


def training_seconds_over_devices(homes: int, repeats: int) -> float:
    """Median seconds of one training chunk of ``homes`` learners, one per call, spread over
    every device (``device_speedup``'s benchmark for training)."""
    import jax

    return training_throughput(homes, repeats, one_per_call=True, devices=jax.devices())["run_s"]


def _numpy_reference(repeats: int, episodes: int = 20) -> dict:
    """ns per live home-step of the plain NumPy loop on one home: frozen and training."""
    import numpy as np

    from bayes_home.numpy_reference import numpy_episode
    from bayes_home.occupants import schedule

    config, params, tables = _one_outfit_learners(1)
    one = {
        name: np.array(value[0, 0])
        for name, value in (("pmv", params.pmv), ("penalty", params.penalty))
    }
    schedules = np.asarray(params.activity_reward), np.asarray(params.leave_cost)
    home, training = config.home, config.training

    rates = [tuple(float(v) for v in schedule(training, episode)) for episode in range(episodes)]
    n_t, n_h = home.grid.n_temperatures, home.grid.n_humidities

    def run(learning: bool) -> float:
        rng = np.random.default_rng(0)
        learner = type(tables)(*(np.array(table[0, 0]) for table in tables))
        start, steps = time.perf_counter(), 0
        for alpha, epsilon in rates:
            th = (int(rng.integers(n_t)), int(rng.integers(n_h)))
            episode = numpy_episode(
                rng, home, training, learner, *schedules, one["penalty"], one["pmv"],
                epsilon if learning else 0.0, alpha if learning else None,
                th if learning and training.random_start else None,
            )  # fmt: skip
            steps += len(episode)
        return (time.perf_counter() - start) * 1e9 / steps

    return {
        "episodes": episodes,
        "frozen_ns_per_home_step": statistics.median(run(False) for _ in range(repeats)),
        "training_ns_per_home_step": statistics.median(run(True) for _ in range(repeats)),
    }


def filter_throughput(homes: int, repeats: int, grid: bool = False) -> dict:
    """Plug-in filter updates per second; ``grid``: readings on the home's grid (the POSHS's
    default, a table lookup per reading) instead of continuous ones (Gaussian densities)."""
    import jax
    import jax.numpy as jnp

    from bayes_home.config import GridConfig
    from inference.filter import FilterConfig, filter_params, init_belief, update_belief
    from models.preferences import Preferences

    n_occupants, steps = 5, 100
    key_mean, key_obs = jax.random.split(jax.random.key(0))
    mean = jnp.stack(
        [
            22.0 + 3.0 * jax.random.normal(key_mean, (n_occupants, 3)),
            jnp.full((n_occupants, 3), 50.0),
        ],
        axis=-1,
    )
    config = FilterConfig(grid=GridConfig().reading_grid() if grid else None)
    params = filter_params(Preferences(mean=mean, std=jnp.ones_like(mean)), config)
    activity = jax.random.randint(key_obs, (steps, homes), 0, 3)
    temperature = 22.0 + jax.random.normal(key_obs, (steps, homes))
    humidity = 50.0 + jax.random.normal(jax.random.fold_in(key_obs, 1), (steps, homes))
    if grid:  # readings as the home makes them: grid points
        temperature, humidity = jnp.round(temperature), 5.0 * jnp.round(humidity / 5.0)
    valid = jnp.ones((steps, homes), bool)
    update = jax.vmap(lambda s, a, t, h, v: update_belief(s, params, a, t, h, v, config))
    states = jax.vmap(lambda _: init_belief(n_occupants))(jnp.arange(homes))

    @jax.jit
    def run_steps(states):
        def body(states, inputs):
            return update(states, *inputs), None

        return jax.lax.scan(body, states, (activity, temperature, humidity, valid))[0].log_belief

    compile_s, run_s = _timed(lambda: run_steps(states), repeats)
    return {"homes": homes, "compile_s": compile_s, "updates_per_s": homes * steps / run_s}


def _print_rows(title: str, rows: list[dict], first_homes: int) -> None:
    print(title)
    for row in rows:
        ratio = (
            f" (×{row['ratio_to_first']:.1f} vs {first_homes} home)"
            if "ratio_to_first" in row
            else ""
        )
        print(
            f"  {row['homes']:>6} homes: {row['episodes_per_s']:>12,.0f} episodes/s{ratio}, "
            f"{row['ns_per_home_step']:,.0f} ns per home-step, compile {row['compile_s']:.1f} s"
        )


def run(args: argparse.Namespace) -> int:
    if args.repeats < 1 or min(args.homes) < 1 or args.filter_homes < 1:
        raise ValueError("--repeats, --homes and --filter-homes must be whole numbers ≥ 1")
    results = {"frozen": [], "training": [], "belief_filter": None, "numpy_one_home": None}
    for homes in args.homes:
        results["frozen"].append(frozen_throughput(homes, args.repeats))
        if not args.skip_training:
            results["training"].append(training_throughput(homes, args.repeats))
    results["belief_filter"] = filter_throughput(args.filter_homes, args.repeats)
    results["belief_filter_grid"] = filter_throughput(args.filter_homes, args.repeats, grid=True)
    results["numpy_one_home"] = _numpy_reference(args.repeats)
    if not args.skip_devices:
        from bayes_home.devices import device_speedup

        results["devices"] = device_speedup(max(args.homes), args.repeats)
        if not args.skip_training:
            row = device_speedup(max(args.homes), args.repeats, benchmark=TRAINING_OVER_DEVICES)
            episodes = row["homes"] * results["training"][-1]["episodes"]  # per learner: one chunk
            row["episodes_per_s"] = {n: episodes / s for n, s in row["seconds"].items()}
            results["training_devices"] = row
    if not args.skip_envs:
        from bayes_home.envs.throughput import environment_throughput

        results["environments"] = environment_throughput(args.homes, repeats=args.repeats)
    base = results["frozen"][0]["episodes_per_s"]
    for row in results["frozen"]:
        row["ratio_to_first"] = row["episodes_per_s"] / base
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    _print_rows("frozen occupants, no SHS (episodes of up to 140 steps)", results["frozen"],
                args.homes[0])  # fmt: skip
    if results["training"]:
        _print_rows(
            "occupant training (independent learners; steps include the backward replay)",
            results["training"],
            args.homes[0],
        )
    row = results["numpy_one_home"]
    print(
        f"plain NumPy loop, one home: frozen {row['frozen_ns_per_home_step']:,.0f} ns, "
        f"training {row['training_ns_per_home_step']:,.0f} ns per home-step"
    )
    for name, readings in (("belief_filter", "continuous"), ("belief_filter_grid", "grid")):
        row = results[name]
        print(
            f"belief filter, {readings} readings: {row['updates_per_s']:,.0f} updates/s over "
            f"{row['homes']:,} homes, compile {row['compile_s']:.1f} s"
        )
    if "devices" in results:
        row = results["devices"]
        print(
            f"sharded frozen run of {row['homes']:,} homes: "
            + ", ".join(f"{n} host device(s) {s:.3f} s" for n, s in row["seconds"].items())
            + f"; speed-up ×{row['speedup'][2]:.2f} with 2"
        )
    if "training_devices" in results:
        row = results["training_devices"]
        print(
            f"occupant training of {row['homes']:,} learners, one per call spread over the "
            "devices: "
            + ", ".join(
                f"{n} host device(s) {rate:,.0f} episodes/s"
                for n, rate in row["episodes_per_s"].items()
            )
            + f"; speed-up ×{row['speedup'][2]:.2f} with 2"
        )
    for kind, rows in results.get("environments", {}).items():
        print(f"RL environment, {kind} (bayes_home.envs): steps/s over all homes")
        for row in rows:
            print(
                f"  {row['homes']:>6} homes: {row['steps_per_s']:>12,.0f} steps/s, "
                f"compile {row['compile_s']:.1f} s"
            )
    return 0
