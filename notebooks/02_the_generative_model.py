# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # The generative model
#
# A smart home never sees who is in it. It sees the temperature and humidity (TH) the occupant
# settles on during each activity, and from that it has to guess who is home. bayes-home writes
# this guess down as a small probabilistic program in numpyro: first a story of how the readings
# come about, then Bayes' rule run backwards from the readings to the occupant.
#
# **What you will learn**
#
# - the generative story of the occupant model: an identity `z` per episode, a Gaussian TH
#   preference per occupant and activity (the "12d" model) or per occupant (the "4d" model), and
#   readings that fall on the home's 1 °C / 5 %RH grid;
# - how to ask a numpyro model what it believes *before* any data: prior predictive draws;
# - how a simulated step log becomes the padded `EpisodeBatch` the model is conditioned on;
# - how to enumerate the identity by hand with `numpyro.handlers.condition` and `log_density`,
#   and that this equals the project's own posterior over `z`;
# - how to fit the preferences with NUTS and read the ArviZ 1.x results: `r_hat`, ESS, trace
#   plots, a posterior predictive check on the grid, and LOO of 12d against 4d.
#
# It builds on notebook 01 (the home, its grid and the occupants a and b). You need Python and
# basic probability (Bayes' rule, the normal distribution); no numpyro experience is assumed.

# %% tags=["parameters"]
SEED = 0  # seed the occupants a and b were trained with (the course's shared pair)
SIMULATION_SEED = 1  # seed of the simulated episodes (integer)
EPISODES_PER_OCCUPANT = 5  # episodes each occupant spends alone in the home (episodes)
PRIOR_DRAWS = 1000  # prior predictive draws (draws)
STRIDE = 10  # NUTS sees every STRIDE-th valid reading of an episode (readings)
NUM_CHAINS = 2  # NUTS chains (chains)
NUM_WARMUP = 500  # NUTS warm-up iterations per chain, discarded (iterations)
NUM_DRAWS = 500  # NUTS draws kept per chain (draws)
MAX_TREE_DEPTH = 10  # NUTS's deepest trajectory tree: at most 2**depth - 1 leapfrog steps a draw
NUTS_SEED = 2  # seed of the NUTS runs and of the predictive check (integer)
PPC_REPLICATES = 50  # posterior draws replicated in the predictive check (replicates)

# %% [markdown]
# ## Setting up
#
# The imports, and a few settings: trained occupants come from a shared cache folder beside the
# notebooks, and JAX keeps every compiled program on disk, so a second run starts quickly. Three
# warnings are silenced: tqdm's (no progress bars here), xarray's about JAX's 32-bit integers
# (harmless), and ArviZ's about Pareto `k` (`arviz.loo` prints the same in its report).

# %%
import tempfile
import warnings
from pathlib import Path

warnings.filterwarnings("ignore", message="IProgress not found")  # no progress bars here
warnings.filterwarnings("ignore", message="Explicitly requested dtype int64")
warnings.filterwarnings("ignore", message="Estimated shape parameter of Pareto")  # printed by loo

import arviz
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
import numpyro
import numpyro.distributions as dist
from IPython.display import display
from numpyro.contrib.render import get_model_relations
from numpyro.infer import Predictive
from numpyro.infer.util import log_density

from bayes_home.config import SimulationConfig
from bayes_home.occupants import cached_occupants
from bayes_home.simulation import log_columns, simulate
from bayes_home.steplog import read_step_log, step_log_to_episodes, write_step_log
from inference import fit_pool
from inference.diagnostic_plots import grid_ppc, plot_grid_ppc, plot_trace, ppc_coverage
from inference.diagnostics import (
    IDENTITY_VARIABLE,
    NutsConfig,
    compare_representations,
    fit_nuts,
    identity_log_posterior,
    preference_summary,
    to_datatree,
)
from models import (
    PreferencePrior,
    episode_batch,
    episode_log_likelihood,
    grid_point_log_probabilities,
    occupant_model,
)

jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)  # cache small programs too
OCCUPANT_CACHE = Path("cache")
CONFIG = SimulationConfig()  # occupants a and b, the default home and training
GRID = CONFIG.home.grid.reading_grid()  # the grid every reading lies on
print(GRID)

# %% [markdown]
# ## 1. The story the model tells
#
# Read the model as a recipe that *makes* data. For a home with `N` known occupants:
#
# 1. **Preferences.** For every occupant `i`, activity `k` (0, 1, 2) and variable `v`
#    (temperature in °C, humidity in %RH) draw a preferred value and a spread:
#    `mu[i, k, v] ~ Normal(mean_loc[v], mean_scale[v])` and
#    `sigma[i, k, v] ~ floor[v] + HalfNormal(std_scale[v])`. That is 2 × 2 × 3 = 12 numbers per
#    occupant: the **12d** model. The **4d** model keeps one row per occupant (2 × 2 = 4 numbers)
#    and ignores the activity.
# 2. **Identity.** Every episode (one occupant doing its three activities once) has one occupant
#    `z ~ Categorical(1/N, …, 1/N)`. It is never observed.
# 3. **Readings.** At every *valid* step (the occupant pressed `continue` or `leave`, so the TH
#    is one it accepts) of activity `k`, the temperature and the humidity are drawn independently
#    from `Normal(mu[z, k, v], sigma[z, k, v])`.
#
# One refinement: the home can only be at grid points, so a reading is the Gaussian draw
# *rounded to the grid* (and clipped at the grid's ends). Its probability is the Gaussian mass of
# its grid cell, `Phi((g + step/2 - mu) / sigma) - Phi((g - step/2 - mu) / sigma)`, where `Phi`
# is the standard normal distribution function and `step` the grid spacing. Here are
# those probabilities for a preferred temperature of 23.3 °C at four spreads, beside the
# Gaussian *density* at 23.3 °C:

# %%
spreads = np.array([1.0, 0.3, 0.05, 0.0])  # °C; a sigma of 0 is allowed on the grid
means = np.stack([np.full(4, 23.3), np.full(4, 50.0)], axis=-1)  # (spread, variable)
stds = np.stack([spreads, np.ones(4)], axis=-1)
log_p_temperature, _ = grid_point_log_probabilities(means, stds, GRID)  # (spread, grid point)
cell_probability = np.exp(np.asarray(log_p_temperature))
np.testing.assert_allclose(cell_probability.sum(-1), 1.0, atol=1e-5)  # a proper distribution
shown = (GRID.points(0) >= 21) & (GRID.points(0) <= 26)
print("reading (°C)     " + "".join(f"{t:8g}" for t in GRID.points(0)[shown]) + "   density at mu")
for spread, row in zip(spreads, cell_probability, strict=True):
    density = 1 / (spread * np.sqrt(2 * np.pi)) if spread > 0 else np.inf
    print(
        f"sigma = {spread:4g} °C " + "".join(f"{p:8.3f}" for p in row[shown]) + f"{density:12.2f}"
    )

# %% [markdown]
# For every spread the cell probabilities over the whole grid sum to 1 (the `assert` checks it
# to 1e-5), and as `sigma` shrinks all the mass goes to the cell holding `mu`, 23 °C. The
# density instead grows without bound: a model that scores readings by their density can make
# repeated readings arbitrarily likely by shrinking `sigma`, which is why the paper's continuous
# model needs a floor under `sigma`. On the grid a `sigma` of 0 is just a sure reading, and we
# can set the floor to 0.
#
# The whole recipe is one function, `models.occupant_model`. Its call says which variant we want:
#
# ```python
# occupant_model(episodes, n_occupants=2, n_activities=3, prior=PreferencePrior(...), grid=GRID)
# ```
#
# `n_activities=1` is the 4d model, `grid=None` the paper's continuous readings. Running it once
# under numpyro's `seed` and `trace` handlers lists every random variable ("site") it creates.
# We give it a template of one 120-step episode, 40 valid steps per activity:

# %%
PRIOR = PreferencePrior(std_floor=(0.0, 0.0))  # no floor under sigma: readings are on the grid
activity = np.repeat([0, 1, 2], 40)[None, :]  # (1 episode, 120 steps)
template = episode_batch(activity, np.zeros(activity.shape), np.zeros(activity.shape))
model_kwargs = dict(n_occupants=2, n_activities=3, prior=PRIOR, grid=GRID, observed=False)
wrappers = (dist.ExpandedDistribution, dist.Independent, dist.MaskedDistribution)


def distribution_name(fn):
    """The distribution inside numpyro's plate, event and mask wrappers."""
    while isinstance(fn, wrappers):
        fn = fn.base_dist
    return type(fn).__name__


trace = numpyro.handlers.trace(numpyro.handlers.seed(occupant_model, jax.random.key(0)))
for name, site in trace.get_trace(template, **model_kwargs).items():
    if site["type"] == "sample":
        kind = "observed" if site["is_observed"] else "latent"
        print(
            f"{name:17s} {kind:7s} {distribution_name(site['fn']):26s} shape {site['value'].shape}"
        )

# %% [markdown]
# Four preference arrays of shape (occupants, activities), the spreads drawn from a Normal
# truncated at the floor (`LeftTruncatedDistribution`), one identity per episode, and two
# reading sites of shape (episodes, steps). The readings are latent here because we asked the
# model to draw them (`observed=False`); section 3 conditions on real ones. numpyro can also
# report which site depends on which. Its `render_model` would draw this as a graph but needs
# the `graphviz` package, which is not installed here, so we print the relations it is drawn
# from:

# %%
relations = get_model_relations(occupant_model, (template,), model_kwargs)
for site in ("temperature", "humidity"):
    print(f"{site} <- {', '.join(relations['sample_sample'][site])}")
for plate, sites in relations["plate_sample"].items():
    print(f"plate {plate!r}: {', '.join(sites)}")

# %% [markdown]
# The plates are the model's "for every" loops: `occupants` × `activities` for the preferences,
# `episodes` for `z` and the readings (the steps are an event dimension inside each episode).
# The tracer follows the code's data flow: the model stacks temperature and humidity preferences
# into one array before it indexes it by `z`, so each reading *appears* to depend on all four
# preference sites; the distributions use only their own variable's.
#
# ## 2. What the prior allows: prior predictive draws
#
# Before fitting anything, run the recipe forward many times with `numpyro.infer.Predictive`: it
# draws preferences from the prior and readings from those preferences. This shows whether the
# prior describes homes like ours. The defaults are `mu_T ~ Normal(22, 5)` °C and
# `mu_H ~ Normal(50, 15)` %RH:

# %%
print(PRIOR)
prior_draws = Predictive(occupant_model, num_samples=PRIOR_DRAWS)(
    jax.random.key(SIMULATION_SEED), template, **model_kwargs
)
print({name: value.shape for name, value in prior_draws.items()})


# %%
def end_shares(readings, variable):
    """Share of the readings at the lowest and at the highest grid point of ``variable``."""
    points = GRID.points(variable)
    return float(np.mean(readings == points[0])), float(np.mean(readings == points[-1]))


def plot_prior_predictive(draws, title):
    """Prior preference means and prior predictive readings, against the home's grid."""
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.5), layout="constrained")
    axes[0].hist(np.ravel(draws["temperature_mean"]), bins=60, color="tab:gray")
    axes[0].axvspan(GRID.low[0], GRID.high[0], color="tab:green", alpha=0.15, label="home's range")
    axes[0].set(xlabel="preferred temperature mu_T (°C)", ylabel="prior draws", title="mu_T")
    axes[0].legend()
    for axis, variable, name, unit in (
        (axes[1], 0, "temperature", "°C"),
        (axes[2], 1, "humidity", "%RH"),
    ):
        points = GRID.points(variable)
        readings = np.asarray(draws[name])
        shares = [(readings == point).mean() for point in points]
        axis.bar(points, shares, width=0.8 * GRID.step[variable], color="tab:blue")
        axis.set(
            xlabel=f"{name} reading ({unit})",
            ylabel="share of readings",
            title=f"prior predictive {name}",
        )
    fig.suptitle(title)
    plt.show()


plot_prior_predictive(prior_draws, f"Prior predictive, {PRIOR_DRAWS} draws")
temperature_ends = end_shares(np.asarray(prior_draws["temperature"]), 0)
humidity_ends = end_shares(np.asarray(prior_draws["humidity"]), 1)
print(
    f"temperature readings at 15 °C / 29 °C: {temperature_ends[0]:.2f} / {temperature_ends[1]:.2f}"
)
print(f"humidity readings at 30 %RH / 70 %RH: {humidity_ends[0]:.2f} / {humidity_ends[1]:.2f}")

# %% [markdown]
# The left panel: preferred temperatures range over about 12–32 °C, wider than the home's
# 15–29 °C (green). Readings cannot leave the grid, so the mass beyond it piles up on the end
# points: the tall bars at 15 and 29 °C (and at 30 and 70 %RH) in the middle and right panels.
# That is a deliberately vague prior: it commits to little, so the data will decide. Every
# reading the model makes is a grid point, which we check:

# %%
for variable, name in enumerate(("temperature", "humidity")):
    readings = np.asarray(prior_draws[name])
    assert np.isin(readings, GRID.points(variable)).all(), f"{name}: a reading off the grid"
print("every prior predictive reading is a grid point")

# %% [markdown]
# ## 3. Conditioning on a step log
#
# Now real (simulated) data. We take the course's trained occupants a and b (seed 0; trained
# once, then read from the cache) and let each live `EPISODES_PER_OCCUPANT` episodes alone in the
# home. `simulate` returns step records; `log_columns` turns them into the columns of the step
# log, the CSV file that `bayes-home simulate --log` writes and `identify` / `diagnose` read.

# %%
occupants = cached_occupants(SEED, CONFIG, OCCUPANT_CACHE)
records = simulate(occupants, EPISODES_PER_OCCUPANT, SIMULATION_SEED)
columns = log_columns(records, occupants.names)
with tempfile.TemporaryDirectory() as folder:
    log_path = Path(folder) / "steps.csv"
    write_step_log(log_path, columns)
    print("".join(log_path.read_text().splitlines(keepends=True)[:10]))
    log = read_step_log(log_path)
print(f"{log.n_rows} rows, {int(log.valid.sum())} valid")

# %% [markdown]
# In the rows printed, occupant a presses `incT` from the reset point (18 °C) until the room is
# warm enough; those rows have `valid = 0` (the occupant is changing TH, not accepting it). From
# then on it presses `continue`, and every such row is a reading of its preference.
# `step_log_to_episodes` keeps the valid rows of each episode and pads them into one
# `EpisodeBatch`: arrays of shape (episodes, steps) with a `mask` that is True at real readings.

# %%
episodes, episode_ids, labels = step_log_to_episodes(log)
print("shape", episodes.temperature.shape, "| readings per episode", episodes.mask.sum(1))
print("occupant of each episode (the truth, which the model never sees):", labels)
print("humidity values seen:", np.unique(np.asarray(episodes.humidity)[episodes.mask]))

# %%
mask, activity = np.asarray(episodes.mask), np.asarray(episodes.activity)
temperature = np.asarray(episodes.temperature)
print("episode occupant | temperature readings (°C) x count, per activity 0 | 1 | 2")
for row, (episode, label) in enumerate(zip(episode_ids, labels, strict=True)):
    cells = []
    for k in range(3):
        values = temperature[row][mask[row] & (activity[row] == k)]
        points, counts = np.unique(values, return_counts=True)
        cells.append(" ".join(f"{p:g}x{c}" for p, c in zip(points, counts, strict=True)))
    print(f"{episode:7d} {label:8s} | {' | '.join(cells)}")
settled = []  # the one temperature of each (episode, activity)
for row in range(len(episode_ids)):
    values = [temperature[row][mask[row] & (activity[row] == k)] for k in range(3)]
    assert all(v.size == 40 and np.unique(v).size == 1 for v in values), "a change mid-activity"
    settled.append([v[0] for v in values])
assert all(t[0] > max(t[1], t[2]) for t in settled), "activity 0 is not the warmest"
assert np.all(np.asarray(episodes.humidity)[mask] == 50.0)

# %% [markdown]
# In each activity an occupant settles on one temperature and stays there for all 40 of the
# activity's valid steps, and activity 0 is the warmest (the asserts check both). Which
# temperature it settles on changes a little from day to day, because its clothing does
# (notebook 01). Humidity is always 50 %RH, the reset value: these occupants hardly feel it and
# leave it alone.
#
# *Conditioning* the model on the log means running the same function with these episodes and
# `observed=True` (the default): the reading sites are then no longer drawn but fixed to the
# log's values, and they contribute their probability to the joint density.

# %%
conditioned_kwargs = dict(n_occupants=2, n_activities=3, prior=PRIOR, grid=GRID)
trace = numpyro.handlers.trace(numpyro.handlers.seed(occupant_model, jax.random.key(0)))
sites = trace.get_trace(episodes, **conditioned_kwargs)
for name in ("temperature", "humidity"):
    assert sites[name]["is_observed"]
    np.testing.assert_array_equal(
        np.asarray(sites[name]["value"])[mask], np.asarray(getattr(episodes, name))[mask]
    )
print("the reading sites are observed and hold the log's readings")

# %% [markdown]
# ## 4. Who was home? The identity, enumerated
#
# Fix the preferences for a moment: take the per-occupant sample means and spreads of the
# labelled episodes, as `bayes-home fit-pool` does (the spreads floored at 0.5 °C and 1 %RH).
# Then the only unknown of an episode is `z`, which takes one of two values, so Bayes' rule can be
# done by listing them: for each value `i`, condition `z = i` with `numpyro.handlers.condition`
# and ask `numpyro.infer.util.log_density` for the joint log probability
# `log p(z = i) + log p(readings | z = i)`; normalising over `i` gives `p(z = i | readings)`.
#
# We do it for the first `n` readings of one episode, for every `n` (readings beyond `n` are
# masked out), so we see the answer form. The function is jitted and vmapped: one compile for
# all of them.

# %%
pool = fit_pool(episodes, labels)  # names ('a', 'b'), preferences (2, 3, 2)
plug_in = dict(n_occupants=2, preferences=pool.preferences, grid=GRID)


def first_readings(episode, n):
    """The batch of one episode with only its first ``n`` valid readings kept."""
    keep = episode.mask & (jnp.arange(episode.mask.shape[-1]) < n)
    return episode._replace(mask=keep)


@jax.jit
def joint_log_probability(episode, n):
    """log p(z = i, first n readings) for i = 0, 1: numpyro's own density, z conditioned."""

    def for_identity(i):
        model = numpyro.handlers.condition(occupant_model, {"z": jnp.array([i])})
        return log_density(model, (first_readings(episode, n),), plug_in, {})[0]

    return jax.vmap(for_identity)(jnp.arange(2))


def enumerated_posterior(index):
    """p(z | first n readings) of episode ``index`` for n = 0 … all, by enumeration."""
    episode = jax.tree.map(lambda x: x[index : index + 1], episodes)
    counts = jnp.arange(int(episode.mask.sum()) + 1)
    joint = jax.vmap(joint_log_probability, in_axes=(None, 0))(episode, counts)
    return episode, counts, joint, jax.nn.softmax(joint, axis=-1)


episode_0, counts, joint, posterior = enumerated_posterior(0)
print("log p(z = a, readings), log p(z = b, readings), whole episode:", joint[-1])
print("p(z | whole episode 0) =", posterior[-1], "| true occupant:", labels[0])

# %% [markdown]
# The same posterior, by the project's own functions: `models.episode_log_likelihood` (the
# log-likelihood of an episode under each occupant, the one the online filter and NUTS use) and
# `inference.diagnostics.identity_log_posterior` (softmax over occupants, uniform prior).
# The joint must be `log(1/2)` plus that likelihood, and the posteriors must agree (float32
# arithmetic: 1e-4 relative on log probabilities, 1e-5 on probabilities):


# %%
def project_log_likelihood(n):
    """The project's log p(first n readings | z = i) for i = 0, 1."""
    return episode_log_likelihood(pool.preferences, first_readings(episode_0, n), GRID)[0]


truncated = jax.jit(jax.vmap(project_log_likelihood))(counts)
np.testing.assert_allclose(joint, np.log(0.5) + truncated, rtol=1e-4, atol=1e-4)
project_posterior = jnp.exp(identity_log_posterior(truncated))
np.testing.assert_allclose(posterior, project_posterior, atol=1e-5)
print(f"enumeration == the project's posterior over z, for all {len(counts)} prefixes")

# %%
log_odds = np.asarray(joint[:, 0] - joint[:, 1])  # log p(z = a, ...) - log p(z = b, ...)
fig, (left, right) = plt.subplots(1, 2, figsize=(12, 3.4), layout="constrained")
first = counts <= 20
left.plot(counts[first], posterior[first, 0], "-", color="tab:blue", label="numpyro enumeration")
left.plot(
    counts[first],
    project_posterior[first, 0],
    "o",
    color="tab:orange",
    markersize=4,
    label="project: identity_log_posterior",
)
left.set(
    xlabel="valid readings seen",
    ylabel="p(z = a | readings)",
    ylim=(-0.05, 1.05),
    title="the first 20 readings",
)
left.legend(loc="lower right")
right.plot(counts, log_odds, color="tab:blue")
right.set(
    xlabel="valid readings seen",
    ylabel="log odds of a against b",
    title="the whole episode: log odds",
)
fig.suptitle(f"Who is home? Episode {episode_ids[0]}, truly occupant {labels[0]}")
plt.show()

# %% [markdown]
# With no reading the posterior is the prior, 1/2. Each reading adds the log of its probability
# ratio under a and under b to the log odds (right): the curve is made of straight pieces, one
# slope per activity, steep where the two occupants settle on different temperatures, flat where
# they settle on the same one. A handful of readings is enough to be nearly sure (left). The
# home's online belief filter computes exactly this, step by step (notebook 03).
#
# NUTS moves through continuous parameters only, so it cannot sample `z` (numpyro could
# enumerate it automatically with the `funsor` package, which is not installed here). For
# fitting, the model sums it out itself:
# `occupant_model(..., marginalize_identity=True)` replaces the site `z` by one factor per episode,
# `logsumexp_i(log p(z = i) + log p(episode | z = i))`: the log of the denominator we just
# normalised by. The posterior of `z` is then recovered afterwards, per posterior draw, by the
# enumeration above.
#
# ## 5. Fitting the preferences with NUTS
#
# Now nothing is fixed: NUTS (the No-U-Turn Sampler, an adaptive Hamiltonian Monte Carlo) draws
# the preferences of both occupants from their posterior given the episodes, never told who was
# home. `inference.diagnostics.fit_nuts` sets it up as `bayes-home diagnose` does: `z`
# marginalised, the occupants ordered by their activity-0 mean temperature (otherwise "occupant 0"
# and "occupant 1" could swap names between chains: label switching), and chains started from a
# data-driven guess.
#
# Two choices of this notebook.
#
# **Fewer readings.** The table in section 3 shows each occupant holding one temperature for all
# 40 valid steps of an activity. Those 40 readings are one choice made once that day, not 40
# independent draws from the preference, yet the model counts each as new evidence; the
# posterior gets sharper with every repeat, and NUTS slower. We keep every `STRIDE`-th valid
# reading, 4 per activity and episode with `STRIDE = 10`: enough to tell the occupants apart,
# quick to fit, and still four readings where the occupant made one choice. `bayes-home
# diagnose` uses every reading.
#
# **Small runs.** The test suite runs this notebook with one short chain, trees at most 5 deep
# and few episodes. That run is for speed only; do not trust its numbers. The defaults (two
# chains of 500 warm-up and 500 kept draws, trees up to 10 deep) are the ones to read.

# %%
thinned = jax.tree.map(lambda x: x[:, ::STRIDE], episodes)
print("readings per episode for NUTS:", np.asarray(thinned.mask.sum(1)))
nuts = NutsConfig(
    num_chains=NUM_CHAINS,
    num_draws=NUM_DRAWS,
    num_warmup=NUM_WARMUP,
    max_tree_depth=MAX_TREE_DEPTH,
    prior=PRIOR,
)
key_12d, key_4d, key_ppc = jax.random.split(jax.random.key(NUTS_SEED), 3)
trees = {}
for name, n_activities, key in (("12d", 3, key_12d), ("4d", 1, key_4d)):
    mcmc = fit_nuts(key, thinned, 2, n_activities, nuts, GRID)
    trees[name] = to_datatree(mcmc, thinned, episode_ids, n_activities, GRID)
    divergent = int(trees[name]["sample_stats"]["diverging"].sum())
    print(f"{name}: {NUM_CHAINS} chain(s) x {NUM_DRAWS} draws, {divergent} divergent transitions")
tree = trees["12d"]
for group, node in tree.children.items():
    print(f"{group:15s} {', '.join(node.data_vars)}")

# %% [markdown]
# `to_datatree` returns an ArviZ 1.x `DataTree` (xarray's tree of datasets; ArviZ 0.x had its
# own `InferenceData` class for this). Its groups, printed above: `posterior` (the four
# preference variables over (chain, draw, occupant, activity); the two sites the ordered
# temperature means are built from; and `identity_probability`, the enumerated posterior of each
# episode's occupant at every draw), `sample_stats` (here the divergence flags),
# `log_likelihood` (one value per episode and draw, what LOO needs) and `observed_data`.
#
# A *divergent transition* is a step where NUTS's numerical simulation of the trajectory broke
# down, typically where the posterior bends sharply. Here that is near the grid's hard edges:
# when every reading of an activity is one grid point, the likelihood drops steeply as soon as
# the Gaussian leaks into the neighbouring cells. Divergences warn that the draws may miss the
# posterior near such edges; the usual remedy is a smaller step size through a higher
# `target_accept_prob` (a field of `NutsConfig`, 0.8 by default), at the price of longer
# trajectories. The more of them (the counts are printed above), the more approximate the fit.
#
# ### Did it converge? r_hat and ESS
#
# `preference_summary` is `arviz.summary` of the preference variables. How to read it:
#
# - `r_hat` compares the spread within each chain with the spread between chains (on ranks,
#   each chain split in halves). Chains that explored the same distribution give 1.00; current
#   advice is to trust the digits of a fit only below 1.01. Well above that, the chains sit in
#   different places. With a single chain `r_hat` is NaN: it needs two to compare.
# - `ess_bulk` and `ess_tail` are effective sample sizes: how many independent draws the
#   autocorrelated chains are worth, for the centre of the distribution and for its tails (the
#   HDI ends). With fewer than about 100 the summary's digits mean little.

# %%
summary = preference_summary(tree)
display(summary[["mean", "sd", "ess_bulk", "ess_tail", "r_hat"]].round(3))
worst_r_hat, fewest_draws = summary["r_hat"].max(), summary["ess_bulk"].min()
print(f"max r_hat {worst_r_hat:.3f}, min ess_bulk {fewest_draws:.0f}")

# %% [markdown]
# The preferred temperatures have posterior sds of a few tenths of a degree, and the spreads
# `temperature_std` are mostly well below 1 °C: readings of an activity fall on one or two grid
# points, so the Gaussian must sit nearly inside one cell. Humidity means sit at 50 %RH with sd
# about 1 %RH: a humidity cell is 5 %RH wide and every reading is 50, so any mean well inside
# that cell explains them equally.
#
# The trace plot shows the draws themselves: one row per variable, one colour per element
# (occupant, activity), solid and dashed lines for the chains; left the density of the draws,
# right the draws in order, black ticks marking divergent transitions. Healthy chains look like
# stationary noise around one level. One parameter whose chains run at two different levels is
# what a large `r_hat` looks like; if the `max r_hat` printed above is far from 1, look for it
# here, and the next section shows its cause.

# %%
plot_trace(tree)
plt.show()

# %% [markdown]
# ### Who was home, according to NUTS
#
# The posterior of `identity_probability` says which occupant each episode came from, although
# NUTS was never told. The labels 0 and 1 are the model's own (ordered by activity-0
# temperature), so we compare its *grouping* of the episodes with the truth, chain by chain:

# %%
per_chain = tree["posterior"][IDENTITY_VARIABLE].mean("draw").values  # (chain, episode, 2)
assigned = per_chain.argmax(-1)  # each chain's occupant for each episode
for row, (episode, label) in enumerate(zip(episode_ids, labels, strict=True)):
    chains = per_chain[:, row, 0].round(3)
    print(f"episode {episode} (truly {label}): p(occupant 0) per chain {chains}")
split = [int(episode_ids[e]) for e in np.flatnonzero((assigned != assigned[0]).any(0))]
print("episodes the chains assign differently:", split or "none")
if NUM_CHAINS > 1:  # r_hat sees a disagreement between chains, and only then is it large
    assert worst_r_hat > 1.01 if split else worst_r_hat < 1.1, f"r_hat {worst_r_hat:.3f}"

# %% [markdown]
# Look at which true occupants end up together. An occupant dresses a little differently every
# day (notebook 01), and on a day in a warmer outfit it settles about 1 °C lower. The model has
# one Gaussian per occupant and activity and no notion of outfits, so a day of b that looks like
# a's days can be grouped with a: the grouping NUTS finds is the one that explains the readings
# best *under this model*, not necessarily the truth.
#
# An episode that fits both groups about equally is harder still: each occupant's Gaussian is
# narrow, so moving that episode from one occupant to the other means passing through
# parameters that explain it badly, and a chain rarely makes that move. Chains then settle with
# the episode on different sides, the preferences of both occupants differ between chains, and
# `r_hat` rises far above 1.01 (the `assert` above checks that a disagreement shows in `r_hat`,
# and that chains that agree keep it below 1.1). More draws do not cure this; more chains show
# how often each grouping occurs, and a model with outfits would remove the ambiguity.
#
# What the model does guarantee: each occupant's preferred temperature sits at the average
# reading of the episodes it was given (weighted by their `identity_probability`, over all
# chains), as a Gaussian fitted to those readings would. We check it to within half a grid step
# for every occupant given at least one episode's worth of weight (one given none keeps its
# prior):

# %%
identity = per_chain.mean(0)  # (episode, 2), over all chains and draws
thinned_temperature = np.asarray(thinned.temperature)
thinned_mask, thinned_activity = np.asarray(thinned.mask), np.asarray(thinned.activity)
fitted = tree["posterior"]["temperature_mean"].mean(("chain", "draw")).values  # (2, 3)
for j in np.flatnonzero(identity.sum(0) >= 1):  # occupants given at least one episode's worth
    weighted = []
    for k in range(3):
        weight = identity[:, j, None] * (thinned_mask & (thinned_activity == k))
        weighted.append((weight * thinned_temperature).sum() / weight.sum())
    print(
        f"occupant {j}: NUTS mu_T {np.round(fitted[j], 2)}, weighted mean reading "
        f"{np.round(weighted, 2)} °C"
    )
    np.testing.assert_allclose(fitted[j], weighted, atol=0.5)

# %% [markdown]
# ### Posterior predictive check on the grid
#
# A posterior predictive check asks: if the fitted model made new data, would it look like ours?
# `grid_ppc` takes `PPC_REPLICATES` posterior draws, draws each episode's `z` from its
# posterior, makes new readings for the same steps, and counts, per activity and variable, the
# share of readings at every grid point. `plot_grid_ppc` draws the observed shares (grey bars)
# against the replicates' central 90 % band (orange). A bar outside its band is a feature of the
# data the model does not reproduce.

# %%
ppc = grid_ppc(key_ppc, tree, thinned, GRID, num_replicates=PPC_REPLICATES)
inside, total = ppc_coverage(ppc)
print(f"{inside} of {total} grid points with data lie inside the replicates' 90 % band")
display(plot_grid_ppc(ppc))

# %% [markdown]
# The title counts the grid points with data whose bar lies inside its band. Where a bar falls
# outside, look at how the model could have made it: the model draws every reading
# independently, so in the replicates the share at a grid point moves in small steps, one reading
# at a time. The occupant, though, picks its outfit for the day and then settles on one point for
# a whole activity, so the observed shares move in blocks of a whole episode's readings. Our 4
# readings per activity and episode keep those blocks small; with all 40 they dominate, and this
# model fails the check (the README gives the figures). What passes it is the model with an
# "aim of the day": `occupant_model(..., daily_aims=True)` (`models.aims`) draws, per episode and
# activity, one aim from the occupant's preference and scatters that day's readings around it by
# a spread within a day that NUTS fits too; 40 equal readings are then one choice, not 40.
# `bayes-home diagnose` fits that model on grid readings, with this one beside it for LOO.
#
# ### 12d against 4d: LOO
#
# Are activity-specific preferences (12d) worth their extra parameters over one preference per
# occupant (4d)? PSIS-LOO estimates how well each model predicts an episode it was not fitted
# on: `elpd`, the expected log predictive density summed over episodes (higher is better), with a
# standard error `se` from the spread over episodes. The unit is the episode: the model's
# per-episode factor stored in `log_likelihood`.

# %%
loo_12d = arviz.loo(tree, var_name="episode_log_likelihood", pointwise=True)
print(loo_12d)

# %% [markdown]
# Besides `elpd` and `se` it reports `p_loo`, the effective number of parameters, and the Pareto
# `k` of each episode: PSIS reweights the posterior draws to mimic refitting without that
# episode, and `k` above about 0.7 means the reweighting cannot be trusted (the episode pulls the
# posterior too hard; a `p_loo` near or above the model's real parameter count, 24 for 12d, is
# the same warning). With so few episodes, each carrying a large share of an occupant's
# evidence, bad `k` values are expected here: read the elpd as rough. `compare_representations`
# (that is `arviz.compare`) puts both models side by side:

# %%
comparison = compare_representations(trees)
display(comparison[["rank", "elpd", "se", "elpd_diff", "dse", "p", "weight"]].round(1))
difference, difference_se = comparison.loc["4d", ["elpd_diff", "dse"]]
assert comparison.index[0] == "12d", "LOO no longer prefers activity-specific preferences"
print(f"12d predicts held-out episodes better by {-difference:.1f} ± {difference_se:.1f} elpd")

# %% [markdown]
# `elpd_diff` is each model's elpd minus the best one's, `dse` the standard error *of that
# difference* (from the paired per-episode differences, so usually smaller than the two `se`
# combined). A difference of several `dse` is a clear preference; within about 2 `dse` the data
# do not separate the models. Here 12d ranks first (the `assert` checks it): one Gaussian per
# occupant must cover the warm activity 0 and the cooler activities 1 and 2 at once, so its
# spread is wide and each reading less probable. `weight` is the stacking weight, how much each
# model would count in an ensemble of the two.
#
# ## Exercises
#
# 1. The 4d model is already fitted (`trees["4d"]`). Compare the posterior means of
#    `temperature_std` and `humidity_std` under 12d and 4d, for both occupants. Which spread
#    changes, and why? (Each model orders its own occupants by their activity-0 temperature, so
#    occupant 0 need not be the same group of episodes in both.)
# 2. Make the prior on the preferred values tighter: `PreferencePrior(mean_scale=(2.0, 5.0),
#    std_floor=(0.0, 0.0))`. Draw the prior predictive again (`plot_prior_predictive` draws it, if
#    you want to see it). What happens to the share of readings piled up at the grid's ends?
# 3. With the plug-in preferences of section 4, compute `p(z = b | whole episode)` by enumeration
#    for every episode of occupant b. Which are recognised as b? Compare with their rows in the
#    table of section 3.

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 1
spread = {}
for variable in ("temperature_std", "humidity_std"):
    for name in ("12d", "4d"):
        means = trees[name]["posterior"][variable].mean(("chain", "draw")).values
        spread[variable, name] = means.mean()
        print(f"{variable:16s} {name}: occupant 0 {means[0].round(2)}, 1 {means[1].round(2)}")
assert spread["temperature_std", "4d"] > spread["temperature_std", "12d"]

# %% [markdown]
# The temperature spreads of 4d are larger, on average, than 12d's (the `assert` checks it): one
# Gaussian per occupant has to reach from activity 0's temperature down to those of activities
# 1 and 2. That wider spread makes each reading less probable, which is what costs 4d its elpd.
# The humidity spreads tell little in either model: every reading is 50 %RH, and any spread up
# to about 1 %RH keeps nearly all the mass in the 50 %RH cell, so the data cannot pin it down
# and the differences you see are the width of a vague posterior.

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 2
tight = PreferencePrior(mean_scale=(2.0, 5.0), std_floor=(0.0, 0.0))
tight_draws = Predictive(occupant_model, num_samples=PRIOR_DRAWS)(
    jax.random.key(SIMULATION_SEED), template, **(model_kwargs | {"prior": tight})
)
for name, draws in (("default", prior_draws), ("tight", tight_draws)):
    ends = end_shares(np.asarray(draws["temperature"]), 0)
    print(f"{name:7s} prior: temperature readings at 15 / 29 °C: {ends[0]:.3f} / {ends[1]:.3f}")

# %% [markdown]
# With `mu_T ~ Normal(22, 2)` almost no preference lies beyond 15 or 29 °C, so the piles at the
# ends nearly vanish (the spread `sigma` can still push a few readings there). A tight prior is
# only right if you know the occupants' range in advance.

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 3
for row in np.flatnonzero(np.array(labels) == "b"):
    _, _, _, posterior_b = enumerated_posterior(int(row))
    p_b = float(posterior_b[-1, 1])
    print(f"episode {episode_ids[row]}: p(z = b | whole episode) = {p_b:.4f}")
    assert p_b < 0.01 or p_b > 0.99, "an undecided episode"

# %% [markdown]
# Each answer is all but certain (near 0 or 1): with 120 readings, and plug-in spreads of only
# 0.5 °C (the floor), one activity settled 1–2 °C away from an occupant's average weighs heavily
# against it. An episode of b is recognised when its settled temperatures are closer to b's
# averages than to a's; a day on which b settles where a usually does reads as a, with the same
# certainty. The enumeration is only as right as the preferences plugged into it.
