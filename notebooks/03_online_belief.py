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
# # Online belief: who is home, one reading at a time
#
# A smart home never sees who is in it. What it does see is where the occupant leaves the
# temperature and humidity (TH) once they stop pressing buttons. This notebook turns those
# readings into a *belief*: a probability for each known occupant, updated after every reading.
#
# **What you will learn**
#
# - how a simulated step log becomes a pool of known occupants (`fit_pool`) and a belief over
#   them, updated reading by reading (`init_belief`, `update_belief`);
# - that this belief is exactly Bayes' rule in the numpyro model of notebook 02, checked
#   against the model's own log density with the identity conditioned on each value;
# - why readings taken as continuous numbers need a floor on σ, and why readings scored as grid
#   cells do not;
# - how the plug-in likelihood (trust the pool) differs from the conjugate one (the pool is
#   uncertain, the episode teaches it);
# - how fast the belief settles over many episodes, how often it names the right occupant
#   (`identify_episodes`), and why the clothes of the day matter.
#
# It builds on notebook 01 (the home, comfort and the occupants) and notebook 02 (the
# generative model of preferences and identity).

# %% tags=["parameters"]
EPISODES = 30  # episodes per occupant in each simulated step log (one log to fit, one to test)
SIMULATION_SEED = 1  # seed of the fitting log (the test log: +1); the text reads seeds 1 and 2
PRIOR_A = 0.25  # prior probability of occupant a in the numpyro check (b gets 1 - PRIOR_A)
WIDE_FLOOR = 1.5  # °C, a generous floor on the temperature σ, beside the default 0.5 °C
SURE = 0.9  # belief in the true occupant counted as "sure" (exercise 3)

# %%
import tempfile
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
import numpyro.handlers as handlers
from jax.scipy.special import logsumexp
from numpyro.infer.util import log_density

from bayes_home.config import SimulationConfig
from bayes_home.occupants import cached_occupants
from bayes_home.simulation import log_columns, simulate
from bayes_home.steplog import read_step_log, step_log_to_episodes, write_step_log
from inference import (
    FilterConfig,
    belief_probabilities,
    episode_log_evidence,
    filter_episode,
    filter_params,
    fit_pool,
    fit_preferences,
    identify_episodes,
    init_belief,
    load_pool,
    save_pool,
    update_belief,
)
from models import (
    STD_FLOOR,
    EpisodeBatch,
    discretised_normal_log_prob,
    episode_batch,
    occupant_model,
)

OCCUPANT_CACHE = Path("cache")  # trained occupants shared by the course's notebooks
OCCUPANT_SEED = 0  # the course's seed for occupants a and b
WORK = Path(tempfile.mkdtemp(prefix="online_belief_"))  # this notebook's step logs and pool

# %% [markdown]
# ## 1. From a step log to a belief
#
# ### Two occupants and their step logs
#
# Occupants a and b are the paper's first two simulated people: they differ in how much
# energy they spend on each of their three activities (their metabolic rate), so they feel
# comfortable at different temperatures. Training them takes about 25 s the first time; after
# that `cached_occupants` reads them from the course's cache.

# %%
trained = cached_occupants(OCCUPANT_SEED, SimulationConfig(), OCCUPANT_CACHE)
for spec in trained.config.occupants:
    print(f"occupant {spec.name}: met per activity {spec.met}, clothing {spec.clothing_levels} clo")

# %% [markdown]
# Each occupant dresses a little differently every day (one of three clothing levels), which
# will matter in section 4.
#
# `simulate` runs every occupant alone in the home (no smart home acting) for `EPISODES`
# episodes. `log_columns` flattens the result into the columns of the project's **step log**,
# one CSV row per step, which `write_step_log` writes. We make two logs with different seeds:
# one to learn the occupants from, one to test the belief on.

# %%
records = {}
for part, seed in (("fit", SIMULATION_SEED), ("test", SIMULATION_SEED + 1)):
    records[part] = simulate(trained, EPISODES, seed)
    write_step_log(WORK / f"steps_{part}.csv", log_columns(records[part], trained.names))
print("\n".join((WORK / "steps_test.csv").read_text().splitlines()[:8]))

# %% [markdown]
# Read the rows above: the episode starts at 18 °C, the occupant presses `incT` until it is
# warm enough, then `continue`s its activity. A row with `valid = 1` is a **settled reading**:
# the occupant is not changing TH, so the TH it sits in says something about what it likes.
# Rows with `valid = 0` (a button press) say nothing about the preference.
#
# `read_step_log` reads a log back; `step_log_to_episodes` keeps the settled readings of each
# episode and pads them into one batch (an `EpisodeBatch`: activity, temperature, humidity and
# a mask, each of shape (episodes, readings)), with the occupant of each episode as a label.

# %%
logs = {part: read_step_log(WORK / f"steps_{part}.csv") for part in ("fit", "test")}
episodes, labels = {}, {}
for part, log in logs.items():
    episodes[part], _, labels[part] = step_log_to_episodes(log)
    settled = int(np.asarray(episodes[part].mask).sum())
    print(
        f"{part}: {log.n_rows} rows, {episodes[part].mask.shape[0]} episodes, "
        f"{settled} settled readings ({settled / log.n_rows:.0%} of the rows)"
    )

# %% [markdown]
# ### A pool of known occupants
#
# The smart home's knowledge of an occupant is a **pool entry**: for each activity, a Gaussian
# preference for temperature (mean, sd in °C) and one for humidity (mean, sd in %RH): twelve
# numbers (the "12d" representation). `fit_pool` estimates them from labelled episodes: it
# pools every settled reading of an occupant per activity and takes their mean and sd, the sd
# raised to at least a floor of 0.5 °C and 1 %RH (section 3 says why). The command
# `bayes-home fit-pool steps.csv -o pool.json` does the same from a file.

# %%
pool = fit_pool(episodes["fit"], labels["fit"])
mean, std = np.asarray(pool.preferences.mean), np.asarray(pool.preferences.std)
for i, name in enumerate(pool.names):
    for k in range(3):
        print(
            f"{name}, activity {k}: T {mean[i, k, 0]:5.2f} ± {std[i, k, 0]:.2f} °C, "
            f"H {mean[i, k, 1]:4.1f} ± {std[i, k, 1]:.2f} %RH"
        )
save_pool(pool, WORK / "pool.json")  # the JSON file `bayes-home identify --pool` reads
reloaded = load_pool(WORK / "pool.json")
assert reloaded.names == pool.names
np.testing.assert_allclose(reloaded.preferences.mean, pool.preferences.mean, rtol=1e-6)

# the statements below, checked
gap = np.abs(mean[0, :, 0] - mean[1, :, 0])  # °C between a and b, per activity
assert gap[0] > 1.5 and np.all(gap[1:] < np.maximum(std[0, 1:, 0], std[1, 1:, 0]))
assert all(np.all(log.humidity == 50.0) for log in logs.values())

# %% [markdown]
# What to see: in activity 0 occupant a likes it about 2 °C warmer than b; in activities 1
# and 2 the two are about a degree apart or less, closer than the sd of either (checked in the
# cell). Humidity is 50 %RH in every reading of both (the occupants hardly feel a 5 %RH change,
# so they never touch it): its sd sits on the 1 %RH floor, and it cannot tell them apart.
#
# ### The filter, one reading at a time
#
# Bayes' rule over a finite set of occupants is a running product. Start from a prior belief
# $b_0(i)$ (uniform here), and for every settled reading $x_t$ in activity $k_t$ multiply by how
# likely that reading is under occupant $i$'s preference, then normalise:
#
# $$b_t(i) \propto b_{t-1}(i)\, \mathcal N(T_t \mid \mu_{i,k_t,T}, \sigma_{i,k_t,T})\,
#   \mathcal N(H_t \mid \mu_{i,k_t,H}, \sigma_{i,k_t,H}).$$
#
# The project keeps $\log b_t$ (sums of logs do not underflow after a hundred readings):
#
# - `FilterConfig()` holds the static choices (here the paper's: Gaussian densities, the
#   pool's sds floored at 0.5 °C / 1 %RH);
# - `filter_params(preferences, config)` prepares the pool for it;
# - `init_belief(n)` is the uniform prior, `update_belief(state, params, activity, T, H,
#   valid, config)` one step of Bayes' rule, `belief_probabilities(state)` the probabilities.
#
# We feed it every row of the first test episode (an episode of occupant a), button presses
# included: a row with `valid = 0` must leave the belief as it was.

# %%
config = FilterConfig()
params = filter_params(pool.preferences, config)
step = jax.jit(update_belief, static_argnames="config")

test_log = logs["test"]
rows = np.flatnonzero(test_log.episode == 0)
state = init_belief(len(pool.names))
history = []  # the belief after each row
for row in rows:
    before = state
    state = step(
        state,
        params,
        test_log.activity[row],
        test_log.temperature[row],
        test_log.humidity[row],
        test_log.valid[row],
        config=config,
    )
    if not test_log.valid[row]:  # a button press: the belief does not move
        np.testing.assert_array_equal(state.log_belief, before.log_belief)
    history.append(np.asarray(belief_probabilities(state)))
history = np.asarray(history)
settled_rows = rows[test_log.valid[rows]]
settled_beliefs = history[test_log.valid[rows]]
print(f"episode 0 (occupant {labels['test'][0]}): {len(rows)} steps, {len(settled_rows)} settled")
print(" reading  step  activity   T °C   H %RH   P(a)    P(b)")
for n, (row, belief) in enumerate(zip(settled_rows, settled_beliefs, strict=True), start=1):
    if n <= 10 or n % 10 == 0:
        print(
            f"{n:8d}  {test_log.step[row]:4d}  {test_log.activity[row]:8d}  "
            f"{test_log.temperature[row]:5.1f}  {test_log.humidity[row]:6.1f}  "
            f"{belief[0]:.4f}  {belief[1]:.4f}"
        )

# %% [markdown]
# (The first ten settled readings, then every tenth.) What to see: while the occupant sits at
# the same TH, every reading multiplies the odds between a and b by the same factor, so the
# belief drifts steadily one way within an activity; when the activity changes, the factor
# changes with it and can reverse the drift. Compare the end with the log's `occupant` column,
# the truth the home never sees: the two need not agree, and section 4 finds out when they do
# not.
#
# The same filter over a whole episode at once is `filter_episode`, a `jax.lax.scan` of
# `update_belief`; it can start from any prior (`state=init_belief(log_prior)`). We compile it
# once per configuration with `jax.jit` (the configuration is static: it decides which code
# runs). Given only the settled readings (the padded batch), it must end where the row-by-row
# loop ended:


# %%
@partial(jax.jit, static_argnames="config")
def final_log_belief(preferences, episode, log_prior, config):
    """The filter's log belief at the end of one episode, from the prior exp(log_prior)."""
    params = filter_params(preferences, config)
    state = init_belief(log_prior)
    final, _ = filter_episode(params, *episode, config, state=state)
    return final.log_belief


first = EpisodeBatch(*(np.asarray(x)[0] for x in episodes["test"]))  # test episode 0
uniform = jnp.log(jnp.full(len(pool.names), 1.0 / len(pool.names)))
whole = final_log_belief(pool.preferences, first, uniform, config)
# float32 log beliefs from the same sums taken in another program: rounding only
np.testing.assert_allclose(whole, state.log_belief, rtol=1e-5, atol=1e-5)
print("filter_episode's final belief:", np.exp(np.asarray(whole)).round(4))

# %% [markdown]
# ## 2. Checked against numpyro's enumeration
#
# Notebook 02 wrote the generative story as the numpyro model `occupant_model`: an identity
# $z \sim \text{Categorical}(\pi)$ per episode, then every settled reading drawn from occupant
# $z$'s Gaussian. Given fixed preferences (the pool), the posterior over $z$ is
#
# $$p(z = i \mid x) = \frac{\pi_i\, p(x \mid z = i)}{\sum_j \pi_j\, p(x \mid z = j)}.$$
#
# numpyro can give us the numerator directly. `handlers.condition(model, {"z": i})` fixes the
# identity to $i$, and `log_density` returns the log joint density of everything in the model,
# $\log \pi_i + \log p(x \mid z=i)$. One call per occupant and a `logsumexp` give the exact
# posterior. (numpyro's automatic enumeration needs the `funsor` package, not installed here;
# with two occupants, enumerating by hand is two calls.)


# %%
@partial(jax.jit, static_argnames="grid")
def numpyro_log_posterior(preferences, batch, identity_probs, grid=None):
    """log p(z = i | readings) of a batch of one episode under occupant_model, with fixed
    preferences (the plug-in model), by conditioning z on each value in turn."""
    n = preferences.mean.shape[0]
    model_kwargs = dict(preferences=preferences, identity_probs=identity_probs, grid=grid)
    joint = []
    for i in range(n):
        conditioned = handlers.condition(occupant_model, data={"z": jnp.array([i])})
        log_joint, _ = log_density(conditioned, (batch, n), model_kwargs, {})
        joint.append(log_joint)
    joint = jnp.stack(joint)
    return joint - logsumexp(joint)


# %% [markdown]
# We compare it with the filter on the same episode, now with a prior that is not uniform
# ($\pi_a$ = `PRIOR_A`), after the first few readings and after the whole episode (a prefix is
# the episode with the later readings masked out, so every call has the same shapes). The model
# gets the pool's sds *after* the filter's floor (`params.preferences`): both must see the same
# Gaussians.

# %%
identity_probs = jnp.array([PRIOR_A, 1.0 - PRIOR_A])
n_settled = int(np.asarray(first.mask).sum())


def first_readings(episode, n):
    """The episode with only its first n settled readings left unmasked."""
    return episode._replace(mask=np.asarray(episode.mask) & (np.cumsum(episode.mask) <= n))


print("readings   filter log b(a), log b(b)    numpyro log p(a|x), log p(b|x)")
for n in sorted({1, 2, 5, 40, n_settled}):
    prefix = first_readings(first, n)
    filtered = final_log_belief(params.preferences, prefix, jnp.log(identity_probs), config)
    one_episode = episode_batch(*(np.asarray(x)[None] for x in prefix))  # a batch of one
    expected = numpyro_log_posterior(params.preferences, one_episode, identity_probs)
    print(f"{n:8d}   {np.asarray(filtered).round(4)}    {np.asarray(expected).round(4)}")
    # float32 sums of up to ~240 log densities in two programs: relative rounding ~1e-6
    np.testing.assert_allclose(filtered, expected, rtol=1e-5, atol=1e-4)

# %% [markdown]
# The two columns agree to rounding: the online filter *is* the posterior of the model, with
# no approximation. The filter costs one small update per reading and never looks back, which
# is what a home that decides every step needs.
#
# ## 3. What the σ floor changes, and plug-in vs conjugate
#
# ### Densities grow without bound; cell probabilities do not
#
# The home moves temperature in 1 °C steps and humidity in 5 %RH steps, so every reading is a grid
# point, and an occupant that settles sits on *one* point for a whole activity (forty equal
# readings). A Gaussian fitted to forty equal numbers has sd 0 (so, before the floor, does the
# humidity of our whole pool), and its density at that point, $1/(\sigma\sqrt{2\pi})$, is infinite.
# That is why the continuous filter raises every sd to a floor: it caps how much one matching
# reading can count.
#
# The alternative (README, "Readings on a grid") is to say what a reading is: the Gaussian
# draw rounded to the grid. A reading $g$ then has the probability of its cell,
# $P(g) = \Phi\big(\tfrac{g + \Delta/2 - \mu}{\sigma}\big) - \Phi\big(\tfrac{g - \Delta/2 -
# \mu}{\sigma}\big)$, a probability, so never above 1, and well defined even at $\sigma = 0$
# (all the mass in one cell). The figure draws both log-likelihoods for a preference centred
# on 23 °C, for a reading at 23 °C and one a step away, as σ shrinks.

# %%
sigma = np.geomspace(0.01, 3.0, 200)  # °C
grid = trained.config.home.grid.reading_grid()  # the home's grid (a ReadingGrid)
T_LOW, T_HIGH, T_STEP = grid.low[0], grid.high[0], grid.step[0]  # 15, 29, 1 °C
cell_log_prob = jax.jit(discretised_normal_log_prob, static_argnums=(3, 4, 5))  # grid static
fig, ax = plt.subplots(figsize=(7, 4))
for reading, style in ((23.0, "-"), (24.0, "--")):
    density = -0.5 * ((reading - 23.0) / sigma) ** 2 - np.log(sigma * np.sqrt(2 * np.pi))
    cell = np.asarray(cell_log_prob(reading, 23.0, sigma, T_LOW, T_HIGH, T_STEP))
    ax.plot(sigma, density, "C0" + style, label=f"Gaussian density, reading {reading:.0f} °C")
    ax.plot(sigma, cell, "C1" + style, label=f"grid cell probability, reading {reading:.0f} °C")
ax.axvline(STD_FLOOR[0], color="grey", lw=0.8)
ax.text(STD_FLOOR[0] * 1.05, -9, "default floor 0.5 °C", color="grey")
ax.set(
    xscale="log",
    ylim=(-12, 5),
    xlabel="preference sd σ (°C)",
    ylabel="log-likelihood of the reading (nats)",
    title="One reading under a preference N(23 °C, σ)",
)
ax.legend(fontsize=8, loc="lower left")
plt.show()

cell_at_mean = np.asarray(cell_log_prob(23.0, 23.0, sigma, T_LOW, T_HIGH, T_STEP))
assert np.all(cell_at_mean <= 0.0)  # a probability: at most 1
np.testing.assert_allclose(cell_at_mean[0], 0.0, atol=1e-6)  # σ → 0: the whole mass in the cell
assert -np.log(0.01 * np.sqrt(2 * np.pi)) > 3.6  # the density at the mean, σ = 0.01 °C

# %% [markdown]
# What to see: as σ shrinks, the density of the matching reading (solid blue) climbs without
# limit while the cell probability (solid orange) rises to log 1 = 0 and stops. For a reading
# one step off (dashed) both fall off the bottom of the plot. From about 0.5 °C up the two
# nearly agree: the floor keeps the continuous filter where a density behaves like a cell
# probability.
#
# ### Six filters on the same episodes
#
# The floor is `FilterConfig(std_floor=(°C, %RH))`; left as `None` it is the likelihood's own:
# 0.5 °C / 1 %RH for continuous readings, none on a grid (`FilterConfig(grid=grid)`). For the
# grid we refit the pool without any floor, `fit_preferences(..., std_floor=(0, 0))`: the
# humidity sds are then exactly 0, a point mass on 50 %RH, which the cell probability handles.
#
# The second choice is the likelihood:
#
# - **plug-in** (the paper's): the pool entry *is* the occupant's true preference;
# - **conjugate**: the entry is only an estimate. Each (occupant, activity, variable) gets a
#   Normal-Inverse-Gamma (NIG) distribution over its mean and variance, built from a broad
#   prior (`FilterConfig.prior`) and the pool entry counted as 40 earlier readings
#   (`FilterConfig.pseudo_count`, about one activity). A reading is scored by the NIG's
#   predictive, a Student-t with heavier tails than the Gaussian, and then updates that NIG:
#   the filter also learns, within the episode, where this occupant sits today.

# %%
names = pool.names
fit_index = np.array([names.index(label) for label in labels["fit"]])
no_floor = fit_preferences(episodes["fit"], fit_index, len(names), std_floor=(0.0, 0.0))
print("grid pool sds without a floor, occupant a (rows: activities; °C, %RH):")
print(np.asarray(no_floor.std[0]).round(2))

variants = {  # panel title: (preferences, filter config)
    "continuous, plug-in, floor 0.5 °C": (pool.preferences, FilterConfig()),
    f"continuous, plug-in, floor {WIDE_FLOOR} °C": (
        pool.preferences,
        FilterConfig(std_floor=(WIDE_FLOOR, STD_FLOOR[1])),
    ),
    "continuous, conjugate, floor 0.5 °C": (pool.preferences, FilterConfig(likelihood="conjugate")),
    "grid, plug-in, no floor": (no_floor, FilterConfig(grid=grid)),
    f"grid, plug-in, floor {WIDE_FLOOR} °C": (
        no_floor,
        FilterConfig(grid=grid, std_floor=(WIDE_FLOOR, 0.0)),
    ),
    "grid, conjugate, no floor": (no_floor, FilterConfig(grid=grid, likelihood="conjugate")),
}


@partial(jax.jit, static_argnames="config")
def log_belief_curves(preferences, batch, config):
    """log belief after every settled reading of every episode: (episodes, readings, occupants).

    The scan of filter_episode, written out to keep the log beliefs: its probabilities round to
    exactly 0 and 1 in float32 after a few dozen readings."""
    params = filter_params(preferences, config)
    start = init_belief(*preferences.mean.shape[:2])  # uniform; arguments: occupants, activities

    def one_episode(activity, temperature, humidity, mask):
        def step(state, reading):
            state = update_belief(state, params, *reading, config)
            return state, state.log_belief

        _, log_beliefs = jax.lax.scan(step, start, (activity, temperature, humidity, mask))
        return log_beliefs

    return jax.vmap(one_episode)(*batch)


# %% [markdown]
# We run every variant on all test episodes (section 4 uses them too) and draw the **log odds**
# of the true occupant, $\ln\big(b(\text{true}) / b(\text{other})\big)$, after each reading.
# Each reading *adds* its log-likelihood ratio to it, so its slope is the evidence per reading.
# Above 0 the true occupant is favoured; ±2.2 is a belief of 0.9 / 0.1, ±4.6 of 0.99 / 0.01.
# For each occupant we follow its first test episode that the paper's filter (top left) names
# correctly (solid) and its first that it names wrongly (dashed), if it has one.

# %%
test_true = np.array([names.index(label) for label in labels["test"]])
log_beliefs = {  # title: (episodes, readings, occupants)
    title: np.asarray(log_belief_curves(preferences, episodes["test"], variant))
    for title, (preferences, variant) in variants.items()
}
every = np.arange(len(test_true))
log_odds = {  # title: (episodes, readings); two occupants, so the other is 1 - true
    title: lb[every, :, test_true] - lb[every, :, 1 - test_true]
    for title, lb in log_beliefs.items()
}
paper_right = log_odds["continuous, plug-in, floor 0.5 °C"][:, -1] > 0
shown = []  # (episode, named right?)
for i in range(len(names)):
    for right in (True, False):
        found = np.flatnonzero((test_true == i) & (paper_right == right))
        if found.size:
            shown.append((int(found[0]), right))
test_activity = np.asarray(episodes["test"].activity)

fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True, sharey=True)
readings = np.arange(1, episodes["test"].mask.shape[1] + 1)
for ax, (title, odds) in zip(axes.flat, log_odds.items(), strict=True):
    for episode, right in shown:
        occupant = names[test_true[episode]]
        ax.plot(
            readings,
            odds[episode],
            color=f"C{test_true[episode]}",
            ls="-" if right else "--",
            label=f"episode {episode}, occupant {occupant}, named {'right' if right else 'wrong'}",
        )
    ax.axhline(0.0, color="grey", lw=0.8)
    for change in (40.5, 80.5):  # activity changes (checked below)
        ax.axvline(change, color="grey", lw=0.6, ls=":")
    ax.set_title(title, fontsize=10)
for ax in axes[1]:
    ax.set_xlabel("settled reading")
for ax in axes[:, 0]:
    ax.set_ylabel("log odds of the true occupant (nats)")
handles, labels_shown = axes[0, 0].get_legend_handles_labels()
fig.legend(handles, labels_shown, loc="lower center", ncol=len(shown), fontsize=8)
fig.suptitle("Evidence for the true occupant under six filters (dotted: the activity changes)")
fig.tight_layout(rect=(0, 0.05, 1, 1))  # room for the legend below the panels
plt.show()

# %% [markdown]
# What to see:
#
# - **Plug-in** (left and middle columns): straight lines. While the occupant sits on one point,
#   every reading adds the same log-likelihood ratio, so the evidence grows linearly and its slope
#   changes only when the activity does (here after readings 40 and 80: each activity gives 40
#   settled readings). One activity in which the two occupants' habits differ by a couple of degrees
#   can add a hundred nats or more.
# - **Floor.** The default floor does not bind here: every fitted temperature sd (section 1) is
#   above 0.5 °C, and humidity carries no information either way. So the continuous and the
#   grid plug-in filters look alike and name the same occupant in every test episode. The wide
#   floor (middle column) binds everywhere: it flattens every Gaussian, each reading counts for
#   less, and the episodes typically end at far less extreme odds.
# - **Conjugate** (right column): the lines bend. After a few equal readings the NIGs have
#   learnt where the occupant sits today, and each further equal reading adds less than the one
#   before. The same readings typically end at far less extreme odds than under the plug-in.
# - None of them rescues a dashed episode: what goes wrong there is not the arithmetic of the
#   filter but the pool it is given (section 4).
#
# The cell below checks these statements on every test episode, not only the ones drawn.

# %%
final_odds = {title: odds[:, -1] for title, odds in log_odds.items()}
plugin, wide = "continuous, plug-in, floor 0.5 °C", f"continuous, plug-in, floor {WIDE_FLOOR} °C"
changes = [np.flatnonzero(np.diff(a) != 0) + 1 for a in test_activity]
assert all(list(c) == [40, 80] for c in changes)  # 40 settled readings per activity
assert np.all(np.asarray(pool.preferences.std)[..., 0] > STD_FLOOR[0])  # the floor does not bind
assert np.all(np.sign(final_odds[plugin]) == np.sign(final_odds["grid, plug-in, no floor"]))
typical = {title: np.median(np.abs(odds)) for title, odds in final_odds.items()}
for title in (wide, "continuous, conjugate, floor 0.5 °C", "grid, conjugate, no floor"):
    assert typical[title] < typical[plugin] / 2, title  # far less extreme, typically
wrong = final_odds[plugin] < 0
for title, odds in final_odds.items():
    print(
        f"{title:36s} median |final log odds| {typical[title]:6.1f} nats, "
        f"episodes named wrongly {np.mean(odds < 0):.0%}"
    )
    assert np.all(odds[wrong] < 0), title  # the paper's mistakes are every variant's

# %% [markdown]
# Two facts stated above can be checked. The grid plug-in filter is again the exact posterior
# of the numpyro model (now `occupant_model(..., grid=grid)`, whose readings are
# `DiscretisedNormal`). numpyro's distribution insists on a scale above 0, so this check uses
# the pool of `fit_pool`, floored at 0.5 °C / 1 %RH (a point mass, σ = 0, is for the filter
# only), and gives the grid filter the same floor. And the conjugate filter's belief is the
# exact posterior of $z$ with the preferences integrated out: its final belief is the
# normalised `episode_log_evidence`, which for continuous readings is the NIG's closed-form
# marginal likelihood of the whole episode.

# %%
grid_config = FilterConfig(grid=grid, std_floor=STD_FLOOR)
assert np.all(np.asarray(pool.preferences.std) >= np.asarray(STD_FLOOR))  # already floored
filtered = final_log_belief(pool.preferences, first, jnp.log(identity_probs), grid_config)
one_episode = episode_batch(*(np.asarray(x)[None] for x in first))
expected = numpyro_log_posterior(pool.preferences, one_episode, identity_probs, grid=grid)
# float32 sums of ~240 cell log probabilities in two programs
np.testing.assert_allclose(filtered, expected, rtol=1e-5, atol=1e-4)
print("grid filter, log belief    :", np.asarray(filtered).round(4))
print("numpyro grid model         :", np.asarray(expected).round(4))


@partial(jax.jit, static_argnames="config")
def log_evidence(preferences, episode, config):
    """log p(episode | z = i) for every occupant i, as the filter's likelihood defines it."""
    return episode_log_evidence(filter_params(preferences, config), *episode, config)


sequential = log_beliefs["continuous, conjugate, floor 0.5 °C"][0, -1]  # test episode 0, the end
conjugate = FilterConfig(likelihood="conjugate")
closed_form = np.asarray(jax.nn.log_softmax(log_evidence(pool.preferences, first, conjugate)))
# the same log posterior as a float32 sum of 240 Student-t terms (a few nats each) and as one
# closed form: rounding of the order of 1e-4 nats
np.testing.assert_allclose(sequential, closed_form, atol=1e-3)
print("conjugate, reading by reading, log belief:", sequential.round(4))
print("conjugate, closed form, log posterior    :", closed_form.round(4))

# %% [markdown]
# ## 4. The belief over many episodes
#
# One episode is an anecdote. We now run the paper's filter (continuous, plug-in, default
# floor) on every test episode and average, per occupant, the belief in the true occupant after
# each settled reading. `identify_episodes(pool, episodes)`, the function behind the command
# `bayes-home identify --pool pool.json steps.csv`, runs the same filter (by default the
# paper's; `grid=grid` scores grid cells instead) and returns per episode the final belief
# (`belief`), the occupant it names (`identified`, the highest belief) and a new-occupant
# decision (`new_occupant`, notebook 04).

# %%
all_beliefs = np.exp(log_belief_curves(pool.preferences, episodes["test"], FilterConfig()))
true_belief = all_beliefs[np.arange(len(test_true)), :, test_true]  # (episodes, readings)
result = identify_episodes(pool, episodes["test"])
np.testing.assert_allclose(result.belief, all_beliefs[:, -1], atol=1e-5)  # the same filter
correct = result.identified == test_true
for i, name in enumerate(names):
    mine = test_true == i
    share = correct[mine].mean()
    print(f"occupant {name}: {mine.sum()} test episodes, identified correctly in {share:.0%}")
print(f"accuracy over both: {correct.mean():.2f}")

# %% [markdown]
# The accuracy is well short of perfect for just two people. The step log cannot say why, but
# the simulation can: its records keep each episode's clothing level, which the home never
# sees. Here is the accuracy per occupant and outfit:

# %%
# what this part explains (the text reads the default seeds; another seed may differ)
assert correct.mean() < 0.9, "this seed's pool happens to name (almost) every episode"
outfit = {part: np.asarray(records[part].clothing[:, :, 0]).reshape(-1) for part in records}
for i, name in enumerate(names):
    for level, clo in enumerate(trained.config.occupants[i].clothing_levels):
        these = (test_true == i) & (outfit["test"] == level)
        if these.any():
            print(
                f"occupant {name} in {clo:.1f} clo: {these.sum():2d} episodes, "
                f"identified correctly in {correct[these].mean():.0%}"
            )
            assert correct[these].all() or not correct[these].any()  # all or none

# %% [markdown]
# Whole outfits are missed, all their episodes or none: a frozen occupant in a given outfit
# settles on the same points every day. In light clothes a person wants it warmer, in warm
# clothes cooler, so one occupant's outfit can settle closer to where the *other* occupant
# usually sits, and a single Gaussian per occupant and activity, averaged over all outfits,
# cannot know that. The belief is exact for its model; the model is what is wrong.
#
# The fix the POSHS controller finds by itself (its pool grows an entry per habit, README,
# "Experiment A") can be tried here by hand: fit one pool entry per occupant *and* outfit, run
# the filter over the six entries, and add up the belief of each occupant's entries.

# %%
outfit_labels = tuple(
    f"{label}{level}" for label, level in zip(labels["fit"], outfit["fit"], strict=True)
)
outfit_pool = fit_pool(episodes["fit"], outfit_labels)
owner = np.array([names.index(entry[0]) for entry in outfit_pool.names])  # entry -> occupant
outfit_beliefs = np.exp(
    log_belief_curves(outfit_pool.preferences, episodes["test"], FilterConfig())
)
per_occupant = np.stack([outfit_beliefs[..., owner == i].sum(-1) for i in range(len(names))], -1)
outfit_true_belief = per_occupant[np.arange(len(test_true)), :, test_true]
outfit_correct = per_occupant[:, -1].argmax(-1) == test_true
seen = np.array(
    [
        f"{names[i]}{level}" in outfit_pool.names
        for i, level in zip(test_true, outfit["test"], strict=True)
    ]
)
print("entries:", outfit_pool.names)
print(f"accuracy with one entry per outfit: {outfit_correct.mean():.2f}")
assert outfit_correct[seen].all()  # every test episode whose outfit the fitting log showed

# %% [markdown]
# Every test episode in an outfit that the fitting log contained is now identified (an outfit
# the fitting log never showed would still be a stranger). The figure compares the belief in
# the true occupant under the two pools.

# %%
fig, axes = plt.subplots(1, 2, figsize=(12, 4), sharey=True)
readings = np.arange(1, true_belief.shape[1] + 1)
for ax, curve, title in (
    (axes[0], true_belief, "one pool entry per occupant"),
    (axes[1], outfit_true_belief, "one pool entry per occupant and outfit"),
):
    for i, name in enumerate(names):
        mine = test_true == i
        ax.plot(readings, curve[mine].T, color=f"C{i}", lw=0.6, alpha=0.4)
        ax.plot(readings, curve[mine].mean(0), color=f"C{i}", lw=2.5, label=f"occupant {name}")
    ax.set(title=title, xlabel="settled reading")
    ax.set_ylim(-0.03, 1.03)
axes[0].set_ylabel("belief in the true occupant")
axes[1].legend(loc="lower right")
fig.suptitle("Belief in the true occupant: mean over test episodes (thick), each episode (thin)")
fig.tight_layout()
plt.show()
print(f"final mean belief, per occupant pool: {true_belief[:, -1].mean():.2f}")
print(f"final mean belief, per outfit pool:   {outfit_true_belief[:, -1].mean():.2f}")

# %% [markdown]
# What to see: with one entry per occupant, the episodes come in a few bundles (one per outfit
# and order of activities), some heading to 1 and some to 0, and the mean ends near the
# accuracy. With an entry per outfit most episodes are sure within two or three readings. The
# ones that wait at 0.5 start with activities in which an entry of each occupant sits on the
# same point, an exact tie, until an activity where the two entries differ.
#
# ## Exercises
#
# 1. **No floor on continuous readings.** Try `FilterConfig(std_floor=(0.0, 0.0))`. What happens,
#    and why? Then give the per-outfit pool of section 4 (its sds are all 0 before the floor;
#    `fit_pool` has already raised them to 0.5 °C / 1 %RH, so refit it without a floor with
#    `fit_preferences` as in section 3) a tiny floor of 0.001 °C and 0.001 %RH. How much does one
#    reading count, on an entry's point and one grid step off it, beside the default floor and the
#    grid's point mass? What does the belief in the true occupant look like after the first settled
#    reading?
# 2. **A stranger.** Fit a pool on occupant a's episodes only and identify occupant b's test
#    episodes with it. What is the belief, what is identified, and what does the new-occupant
#    decision say?
# 3. **How fast?** With each of the two pools of section 4, after how many settled readings does
#    the belief in the true occupant first pass `SURE` (0.9)? Give the median per occupant and
#    count the episodes where it never does.

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 1
try:
    FilterConfig(std_floor=(0.0, 0.0))
except ValueError as error:
    print("refused:", error)

TINY = (0.001, 0.001)  # °C, %RH


def gaussian_log_density(x, mean, sd):
    return -0.5 * ((x - mean) / sd) ** 2 - np.log(sd * np.sqrt(2 * np.pi))


print("\nlog-likelihood of one temperature reading (nats), entry at 23 °C with sd 0:")
print("                          on the point   one step off")
for label, on, off in (
    ("continuous, floor 0.5 °C", *(gaussian_log_density(x, 23.0, 0.5) for x in (23.0, 24.0))),
    ("continuous, floor 0.001", *(gaussian_log_density(x, 23.0, TINY[0]) for x in (23.0, 24.0))),
    (
        "grid, sd 0 (point mass)",
        *(float(cell_log_prob(x, 23.0, 0.0, T_LOW, T_HIGH, T_STEP)) for x in (23, 24)),
    ),
):
    print(f"{label:25s} {on:14.2f} {off:14.1f}")

outfit_index = np.array([outfit_pool.names.index(label) for label in outfit_labels])
unfloored = fit_preferences(
    episodes["fit"], outfit_index, len(outfit_pool.names), std_floor=(0.0, 0.0)
)
print("\nlargest sd of the per-outfit pool before any floor:", float(np.max(unfloored.std)))
tiny_beliefs = np.exp(log_belief_curves(unfloored, episodes["test"], FilterConfig(std_floor=TINY)))
for label, belief in (("default floor", outfit_beliefs), (f"floor {TINY}", tiny_beliefs)):
    per = np.stack([belief[..., owner == i].sum(-1) for i in range(len(names))], -1)
    after_one = per[np.arange(len(test_true)), 0, test_true].round(3)
    values, counts = np.unique(after_one, return_counts=True)
    print(f"\n{label}: belief in the true occupant after one reading (value: episodes)")
    print("   ", ", ".join(f"{v:g}: {c}" for v, c in zip(values, counts, strict=True)))

# %% [markdown]
# A floor of 0 is refused for continuous readings: with a pool sd of 0 the density of a
# matching reading is infinite. A tiny floor is allowed, and turns the filter into a hard
# nearest-point rule: a reading on an entry's point is worth about +6 nats, one a single grid
# step away costs half a million, so after one reading the belief is 0, 1 or an exact tie
# between entries on the same point, never anything in between, and one reading off by a
# degree outweighs tens of thousands of matching ones. With the default floor one step off
# costs 2 nats more than a match and the belief grows gradually. The grid's point mass is
# nearly as decisive (about −317 nats for a step off: exactly it would be −∞, but the library
# raises a scale below 2 % of a grid step to that, which keeps float32 beliefs finite) but
# never rewards a match with more than log 1 = 0:
# on a grid the floor is no longer a numerical necessity, only a statement of how far from its
# habit an occupant may stray.

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 2
is_a = np.array([label == "a" for label in labels["fit"]])
pool_a = fit_pool(
    EpisodeBatch(*(np.asarray(x)[is_a] for x in episodes["fit"])), ("a",) * is_a.sum()
)
is_b = test_true == names.index("b")
stranger = identify_episodes(pool_a, EpisodeBatch(*(np.asarray(x)[is_b] for x in episodes["test"])))
print("pool:", pool_a.names)
print("beliefs in a:", np.unique(stranger.belief.round(6)))
print("identified:", {pool_a.names[i] for i in stranger.identified})
print(f"declared new: {stranger.new_occupant.mean():.0%} of b's episodes")
assert np.allclose(stranger.belief, 1.0)  # one known occupant: the belief has nowhere else to go
assert 0.5 < stranger.new_occupant.mean() < 1.0, "the text expects most, not all, declared new"

# %% [markdown]
# With one entry the belief is 1 for a after every reading, and every episode of b is named a:
# a belief only compares the known occupants with each other, it has no room for "none of
# them". Saying "this is someone new" is a separate decision, the new-occupant rule, which
# compares the evidence for a against that for a fresh occupant drawn from the prior
# (notebook 04). It flags most of b's episodes here, not all: in some outfits b settles close
# to a's habits.


# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 3
def readings_until_sure(curve):
    """First settled reading (1-based) at which the belief passes SURE, 0 if never."""
    passed = curve > SURE
    return np.where(passed.any(-1), passed.argmax(-1) + 1, 0)


for title, curve, named in (
    ("per occupant", true_belief, correct),
    ("per outfit", outfit_true_belief, outfit_correct),
):
    counts = readings_until_sure(curve)
    assert np.array_equal(counts == 0, ~named)  # never sure exactly where named wrongly
    for i, name in enumerate(names):
        mine = test_true == i
        reached = counts[mine & (counts > 0)]
        median = f"{np.median(reached):.0f}" if reached.size else "-"
        print(
            f"{title:12s} pool, occupant {name}: median {median} readings; never sure in "
            f"{(counts[mine] == 0).sum()} of {mine.sum()} episodes ({(~named[mine]).sum()} named "
            "wrongly)"
        )

# %% [markdown]
# With an entry per outfit two readings are usually enough. With one entry per occupant the
# answer depends on the outfit: some episodes need a couple of readings, some dozens, some wait
# for a later activity (past reading 40 or 80), so the median depends on which outfits the test
# log happened to draw; the episodes that never get there are those the filter names wrongly.
