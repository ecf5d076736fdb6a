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
# # Is this someone new?
#
# At the end of every day (an *episode*) the smart home has to decide whether the person it
# served was one of the occupants it knows or somebody it has never seen. If it is someone new,
# it opens a fresh entry in its pool of occupants; if not, it refines the entry of the person it
# recognised. This notebook looks at the two rules bayes-home offers for that decision and at
# how to judge them.
#
# **What you will learn**
#
# - what the Jensen–Shannon (JS) divergence between two preferences is, how the paper's
#   Algorithm 1 computes it, and how to check it against an independent integral;
# - what changes when readings are points of the home's grid rather than real numbers;
# - the paper's rule (a threshold τ on the divergence) and the Bayesian rule (the evidence for
#   "a known occupant" against "a fresh occupant drawn from the prior");
# - how to score a detector over all its thresholds: ROC curves and their area (AUC);
# - how to choose τ from the cost of each kind of mistake in your own household.
#
# It builds on notebook 03 (the online belief over known occupants, and the preferences a pool
# stores); notebook 01 introduced the home and its grid.

# %% tags=["parameters"]
SEED = 0  # seed the occupants were trained with (the course's shared, cached occupants)
N_OCCUPANTS = 5  # occupants trained: the paper's a, b, c, d, e (the first N letters)
KNOWN = "abc"  # occupants whose entries are in the pool (letters)
LEFT_OUT = "e"  # the newcomer: an occupant the pool has never seen (a letter)
EPISODE_SEED = 1  # seed of the simulated episodes (days)
POOL_EPISODES = 40  # episodes per occupant the pool is fitted on (days)
TEST_EPISODES = 40  # episodes per occupant that the rules are scored on (days)
WHIM_RATE = 0.005  # probability that one of an occupant's choices is random (its ε), per choice
STREAM_EPISODES = 60  # exercise 2: episodes streamed through a pool that grows (days)

# %%
import warnings

warnings.filterwarnings("ignore", message="IProgress not found")  # numpyro's progress bars

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
from jax.scipy.special import logsumexp
from scipy import integrate, special, stats

from bayes_home.config import OccupantSpec, SimulationConfig
from bayes_home.home import SHS_NONE, make_home
from bayes_home.occupants import cached_occupants
from inference import (
    TAU_MANY_OCCUPANTS,
    TAU_TWO_OCCUPANTS,
    FilterConfig,
    FilterParams,
    bayes_rule,
    episode_log_evidence,
    filter_params,
    fit_preferences,
    jsd_algorithm1,
    jsd_gaussian,
    jsd_on_grid,
    jsd_rule,
    moments_from_observations,
    moments_to_preferences,
    moving_average_update,
    preference_divergence,
)
from models import N_ACTIVITIES, EpisodeBatch, NormalInverseGamma, Preferences

OCCUPANT_CACHE = Path("cache")  # trained occupants shared by the notebooks
LN2 = np.log(2.0)  # the largest JS divergence (natural log): two distributions with no overlap

# %% [markdown]
# ## 1. How different are two preferences?
#
# The pool stores each occupant's preference as a Gaussian per activity and variable: a mean
# and a standard deviation (sd) of the temperature, and the same for humidity. At the end of an
# episode the home estimates the same numbers from the day's readings. To compare the two it
# needs a measure of how far apart two Gaussians $P$ and $Q$ are.
#
# The Jensen–Shannon divergence compares each with their average $M = (P + Q)/2$:
#
# $$\mathrm{JS}(P, Q) = \tfrac12\,\mathrm{KL}(P\,\|\,M) + \tfrac12\,\mathrm{KL}(Q\,\|\,M),
# \qquad \mathrm{KL}(P\,\|\,M) = \int p(x) \log\frac{p(x)}{m(x)}\,dx .$$
#
# Unlike the KL divergence it is symmetric and never infinite: it is 0 for identical
# distributions and $\ln 2 \approx 0.693$ for two that do not overlap at all. The paper's
# Algorithm 1 evaluates both densities on a fine grid, normalises them to sum to one, computes
# the discrete JS divergence and returns its **square root** times an amplification factor
# (1 here). The square root of JS is a proper distance; its largest value is
# $\sqrt{\ln 2} \approx 0.833$.
#
# As an independent check we integrate the definition with SciPy's adaptive quadrature.


# %%
def js_quadrature(mean_a, std_a, mean_b, std_b):
    """JS divergence of two Gaussians (natural log) by scipy's adaptive quadrature."""

    def log_pdf(x, mean, std):
        return -0.5 * ((x - mean) / std) ** 2 - np.log(std) - 0.5 * np.log(2 * np.pi)

    def integrand(x):
        log_a, log_b = log_pdf(x, mean_a, std_a), log_pdf(x, mean_b, std_b)
        log_m = np.logaddexp(log_a, log_b) - LN2
        return 0.5 * (np.exp(log_a) * (log_a - log_m) + np.exp(log_b) * (log_b - log_m))

    low = min(mean_a - 12 * std_a, mean_b - 12 * std_b)  # the tails beyond are below 1e-30
    high = max(mean_a + 12 * std_a, mean_b + 12 * std_b)
    breaks = sorted({mean_a, mean_b})  # where the integrand has its features
    value, _ = integrate.quad(integrand, low, high, points=breaks, limit=200, epsabs=1e-12)
    return value


pairs = [(22.0, 1.0, 23.0, 1.0), (22.0, 0.3, 23.0, 2.0), (20.0, 0.5, 26.0, 0.5)]
for pair in pairs:
    print(
        f"N({pair[0]}, {pair[1]}) vs N({pair[2]}, {pair[3]}):"
        f"  quadrature {js_quadrature(*pair):.6f}"
        f"  jsd_gaussian {float(jsd_gaussian(*pair)):.6f}"
        f"  Algorithm 1 squared {float(jsd_algorithm1(*pair)) ** 2:.6f}"
    )

# %% [markdown]
# The three agree to about six decimals (float32 rounding can move the last one):
# `jsd_gaussian` is the exact divergence (a fine quadrature in JAX), `jsd_algorithm1` is the
# paper's discretised version, and the last pair, twelve sds apart, is at the ceiling ln 2.
# Now the same over a range of distances, for three sds, with the agreement asserted (JAX
# computes in float32, hence the tolerance of 1e-5).

# %%
shifts = np.linspace(0.0, 6.0, 13)  # distance between the two means, °C
sds = [0.5, 1.0, 2.0]  # sd of both Gaussians, °C
quadrature = np.array([[js_quadrature(22.0, s, 22.0 + d, s) for d in shifts] for s in sds])
sd_grid = np.array(sds)[:, None] * np.ones_like(shifts)
algorithm1 = np.asarray(jsd_algorithm1(22.0, sd_grid, 22.0 + shifts, sd_grid))
exact = np.asarray(jsd_gaussian(22.0, sd_grid, 22.0 + shifts, sd_grid))
np.testing.assert_allclose(algorithm1**2, quadrature, atol=1e-5)
np.testing.assert_allclose(exact, quadrature, atol=1e-5)

fine = np.linspace(0.0, 6.0, 121)
fine_sds = np.array(sds)[:, None]  # one row per sd: the functions broadcast
curves_algorithm1 = np.asarray(jsd_algorithm1(22.0, fine_sds, 22.0 + fine, fine_sds))
fig, ax = plt.subplots(figsize=(7, 4))
for i, (s, color) in enumerate(zip(sds, ["C0", "C1", "C2"], strict=True)):
    ax.plot(fine, curves_algorithm1[i], color=color, label=f"Algorithm 1, sd {s} °C")
    ax.plot(
        shifts,
        np.sqrt(quadrature[i]),
        "o",
        color=color,
        mfc="none",
        label=f"√JS by quadrature, sd {s} °C",
    )
ax.axhline(np.sqrt(LN2), color="grey", ls=":", label="√ln 2 (no overlap)")
ax.set(
    xlabel="distance between the means |μ_a − μ_b| (°C)",
    ylabel="divergence √JS (amplification 1)",
    title="Algorithm 1 against the integral, two Gaussians of equal sd",
)
ax.legend(fontsize=8, ncol=2)
plt.show()

# %% [markdown]
# What to see: the divergence grows with the distance between the means *measured in sds*: the
# curve for sd 2 °C is the curve for sd 1 °C stretched twice as wide. Once the means are
# about five sds apart the two preferences barely overlap and the divergence sits at its
# ceiling, however much farther apart they move.

# %% [markdown]
# ### Readings on a grid
#
# The home only sets temperatures in whole degrees (15 … 29 °C) and humidities in steps of
# 5 %RH, so a reading is always a grid point. What the home can tell apart is therefore not two
# densities but two distributions *over grid points*: a Gaussian preference gives each point
# the probability of its cell (the interval of width one step around it; the end points take
# all the mass beyond them). `jsd_on_grid` compares those two lists of probabilities.
#
# Two things follow. Preferences whose means fall in the same cell and whose sds are small
# produce the same readings, so their divergence is 0. And an sd of 0 is no problem: it is a
# point mass on one cell, and two point masses on different cells are as far apart as anything
# can be (√ln 2). Merging cells can only lose information, so the grid divergence is never
# larger than the continuous one (the data-processing inequality); we assert that too.

# %%
TEMPERATURE_GRID = {"low": 15.0, "high": 29.0, "step": 1.0}  # the home's temperature grid, °C
temperature_jsd = jax.jit(lambda *args: jsd_on_grid(*args, **TEMPERATURE_GRID))
fine_shifts = np.linspace(0.0, 4.0, 161)  # mean of the second preference minus 22 °C
narrow_sds = np.array([0.05, 0.3, 1.0])[:, None]  # °C, one row each
on_grid = np.asarray(temperature_jsd(22.0, narrow_sds, 22.0 + fine_shifts, narrow_sds))
continuous = np.asarray(jsd_algorithm1(22.0, narrow_sds, 22.0 + fine_shifts, narrow_sds))
assert np.all(on_grid <= continuous + 1e-5), "coarser readings cannot tell more apart"
fig, ax = plt.subplots(figsize=(7, 4))
for i, color in enumerate(["C3", "C4", "C0"]):
    s = narrow_sds[i, 0]
    ax.plot(fine_shifts, continuous[i], color=color, ls="--", label=f"continuous, sd {s} °C")
    ax.plot(fine_shifts, on_grid[i], color=color, label=f"on the 1 °C grid, sd {s} °C")
ax.set(
    xlabel="distance between the means (°C), first mean at the grid point 22 °C",
    ylabel="divergence √JS",
    title="The same preferences compared through the home's readings",
)
ax.legend(fontsize=8)
plt.show()

# %% [markdown]
# With a wide preference (sd 1 °C) the grid hardly matters. With narrow ones it matters a lot:
# at sd 0.05 °C the grid divergence stays 0 until the second mean nears 22.5 °C, the edge of
# the 22 °C cell (until then both preferences put every reading on 22 °C), then jumps to the
# ceiling once the second one's readings land on 23 °C. The two extreme cases, asserted:

# %%
same_cell, next_cell = np.asarray(temperature_jsd(22.0, 0.0, np.array([22.3, 23.0]), 0.0))
print(f"point masses at 22.0 and 22.3 °C: {same_cell:.4f};  at 22 and 23 °C: {next_cell:.4f}")
np.testing.assert_allclose([same_cell, next_cell], [0.0, np.sqrt(LN2)], atol=1e-6)

# %% [markdown]
# A whole preference has 3 activities × 2 variables = 6 such comparisons, and bayes-home
# combines them by their **mean** (a choice the paper leaves open). So between an episode and a
# pool entry that each put all readings of an activity on one grid point, the divergence counts
# the (activity, variable) pairs whose points differ: each adds √ln 2 / 6 ≈ 0.139.

# %%
config = SimulationConfig(occupants=tuple(OccupantSpec.paper(x) for x in "abcde")[:N_OCCUPANTS])
GRID = config.home.grid.reading_grid()  # the home's grid (°C, %RH), both variables
habit = Preferences(
    mean=jnp.array([[24.0, 50.0], [23.0, 50.0], [22.0, 50.0]]), std=jnp.zeros((3, 2))
)
observed = jnp.full((N_ACTIVITIES,), 40)  # readings per activity in the episode
one_step = 1.0 * (np.arange(6).reshape(3, 2) < 1)  # one degree warmer in the first activity
two_steps = 1.0 * (np.arange(6).reshape(3, 2) < 2) * np.array([1.0, 5.0])  # ... and +5 %RH
for name, change in (("one pair differs", one_step), ("two pairs differ", two_steps)):
    other = Preferences(mean=habit.mean + change, std=habit.std)
    divergence = float(preference_divergence(habit, other, observed, grid=GRID))
    print(f"{name}: divergence {divergence:.4f}")
    np.testing.assert_allclose(divergence, np.sqrt(LN2) * change.astype(bool).sum() / 6, atol=1e-5)
print(
    f"the paper's thresholds: τ = {TAU_TWO_OCCUPANTS} (two occupants), {TAU_MANY_OCCUPANTS} (more)"
)

# %% [markdown]
# Keep these numbers in mind for section 4: with τ = 0.13, one (activity, variable) pair on a
# different grid point is enough to call such an episode new; with τ = 0.20 it takes two.

# %% [markdown]
# ## 2. Two rules for "someone new"
#
# ### The occupants, and days that are not all alike
#
# We load the course's trained occupants (trained once, about a minute and a half for five, then
# read from `cache/`). The frozen occupants of the earlier notebooks always take their best
# choice, so an occupant wearing a given outfit settles on exactly the same temperatures and
# humidities every day. Real people are less regular: here each choice an occupant makes
# (which activity next, keep going, leave, which button) is random with probability
# `WHIM_RATE`, the ε of its ε-greedy policy, which the home's `step` takes as an argument. We
# simulate `POOL_EPISODES + TEST_EPISODES` days of each occupant alone in the home, without a
# smart home acting.

# %%
trained = cached_occupants(SEED, config, OCCUPANT_CACHE)
home = make_home(config.home, config.training)
DAYS = POOL_EPISODES + TEST_EPISODES


@jax.jit
def simulate_days(key, params, occupants, whim_rate):
    """One episode per entry of ``occupants`` (indices), each with a key of its own; the step
    records have shape (episodes, max_steps)."""

    def day(key, occupant):
        key_reset, key_steps = jax.random.split(key)
        _, state = home.reset(key_reset, params, occupant, whim_rate)

        def step(state, key_step):
            _, state, _, _, record = home.step(key_step, state, SHS_NONE, params, whim_rate)
            return state, record

        steps = jax.random.split(key_steps, config.home.max_steps)
        return jax.lax.scan(step, state, steps)[1]

    return jax.vmap(day)(jax.random.split(key, occupants.shape[0]), occupants)


def days_of(whim_rate, seed=EPISODE_SEED):
    """DAYS episodes of every occupant: records with shape (occupant, day, step), NumPy."""
    occupants = jnp.repeat(jnp.arange(N_OCCUPANTS), DAYS)
    records = simulate_days(jax.random.key(seed), trained.params(), occupants, whim_rate)
    return jax.tree.map(lambda x: np.asarray(x).reshape(N_OCCUPANTS, DAYS, -1), records)


records = days_of(WHIM_RATE)
print("occupants:", trained.names, " records of shape", records.temperature.shape)

# %% [markdown]
# ### The pool of known occupants
#
# Each occupant dresses a little differently from day to day (three outfits, ±0.1 clo), and
# each outfit has its own habits. The POSHS ends up with one pool entry per occupant and outfit
# (README), so we fit the pool that way: a Gaussian per activity and variable from the first
# `POOL_EPISODES` days of every known occupant and outfit, using the simulator's ground truth
# (who it was, what they wore) as labels. On the grid no sd floor is needed, so an entry may
# have sd 0. The remaining `TEST_EPISODES` days are what the rules get to judge.

# %%
letters = "abcde"[:N_OCCUPANTS]
known = [letters.index(x) for x in KNOWN]
outfit = records.clothing[:, :, 0]  # outfit of each day, (occupant, day)


def episodes(occupants, days):
    """The EpisodeBatch of the given occupants' given days, flattened occupant by occupant."""
    pick = np.ix_(occupants, days)
    mask = records.valid[pick] & records.active[pick]  # readings the occupant settled on
    fields = (records.activity[pick], records.temperature[pick], records.humidity[pick], mask)
    steps = records.temperature.shape[-1]
    return EpisodeBatch(*(jnp.asarray(field.reshape(-1, steps)) for field in fields))


pool_days = np.arange(POOL_EPISODES)
test_days = np.arange(POOL_EPISODES, DAYS)
entries = sorted({(i, int(c)) for i in known for c in outfit[i, pool_days]})  # (occupant, outfit)
labels = [entries.index((i, int(c))) for i in known for c in outfit[i, pool_days]]
pool = fit_preferences(
    episodes(known, pool_days), np.array(labels), len(entries), std_floor=(0.0, 0.0)
)
entry_names = [f"{letters[i]}{c}" for i, c in entries]  # occupant letter, outfit 0 / 1 / 2
print(f"{len(entries)} pool entries:", ", ".join(entry_names))
for v, (variable, unit) in enumerate((("temperature", "°C"), ("humidity", "%RH"))):
    mean, sd = np.asarray(pool.mean[0, :, v]), np.asarray(pool.std[0, :, v])
    print(
        f"entry {entry_names[0]}, {variable} ({unit}) per activity: mean",
        mean.round(2),
        "sd",
        sd.round(2),
    )

# %% [markdown]
# ### The JSD rule
#
# The paper's rule estimates the episode's own preference (mean and sd of its readings per
# activity), computes its divergence to every pool entry, and declares the episode **new** when
# even the smallest divergence exceeds τ. The rule's `score` is that smallest divergence:
# larger means "more likely new".
#
# ### The Bayesian rule
#
# The Bayesian rule asks which explanation of the day's readings is more probable:
#
# - *a known entry i*: the readings' probability under entry i's preference (the product of
#   every reading's grid-cell probability: the likelihood of notebook 03's belief filter on
#   the home's grid), or
# - *a fresh occupant*: someone whose preferences are unknown and drawn from the prior. Their
#   probability of the readings is the likelihood averaged over the prior, the *evidence*. With
#   a Normal–Inverse-Gamma prior over each mean and sd it is what the conjugate filter computes
#   when its only entry is the prior itself.
#
# A Chinese-restaurant prior says how likely a newcomer is before looking: with n entries seen
# once each and weight α = 1, each entry has prior probability 1 / (n + α) and a newcomer
# α / (n + α). Bayes' rule then gives the posterior log odds of "new" against "known",
#
# $$\log\frac{P(\text{new} \mid \text{day})}{P(\text{known} \mid \text{day})}
# = \log\alpha + \log E_\text{fresh} - \log \sum_i E_i ,$$
#
# with $E$ the evidence of the day under each hypothesis. The rule's score is
# P(new | day); it calls the day new when that exceeds 1/2 (log odds above 0). In float32 the
# probability rounds to exactly 0 or 1 on most days, so we compute the log odds ourselves from
# `episode_log_evidence` (for the entries, and for the fresh occupant with the conjugate
# likelihood) and check them against `bayes_rule`.

# %%
FILTER = FilterConfig(grid=GRID)  # plug-in likelihood on the home's grid, no sd floor
prior = FILTER.prior.nig()  # the fresh occupant's prior, (temperature, humidity)
shape = (1, N_ACTIVITIES, 2)
FRESH = FilterParams(  # one "entry" holding only the prior: the conjugate filter reads its NIG
    preferences=Preferences(mean=jnp.broadcast_to(prior.loc, shape), std=jnp.ones(shape)),
    nig=NormalInverseGamma(*(jnp.broadcast_to(part, shape) for part in prior)),
)
CONJUGATE = dataclasses.replace(FILTER, likelihood="conjugate")
CONCENTRATION = 1.0  # the Chinese-restaurant weight α of a newcomer (bayes_rule's default)


@jax.jit
def novelty(pool, batch):
    """Per episode: both rules' decisions and scores, the divergence to every entry, the
    Bayesian rule's log odds of "new" against "known", and the episode's own preference."""
    params = filter_params(pool, FILTER)

    def one(activity, temperature, humidity, valid):
        moments = moments_from_observations(activity, temperature, humidity, valid, N_ACTIVITIES)
        own = moments_to_preferences(moments, FILTER.floor)
        jsd = jsd_rule(own, moments.count, pool, TAU_TWO_OCCUPANTS, grid=GRID)
        bayes = bayes_rule(activity, temperature, humidity, valid, pool, config=FILTER)
        divergences = preference_divergence(own, pool, moments.count, grid=GRID)
        log_known = episode_log_evidence(params, activity, temperature, humidity, valid, FILTER)
        fresh = episode_log_evidence(FRESH, activity, temperature, humidity, valid, CONJUGATE)
        log_fresh = fresh[0]
        n = log_known.shape[0]  # entries, each seen once: prior P(known) = n / (n + α)
        log_odds = jnp.log(CONCENTRATION) + log_fresh - logsumexp(log_known)
        return dict(
            jsd_new=jsd.is_new, jsd_score=jsd.score, divergences=divergences,
            bayes_new=bayes.is_new, bayes_score=bayes.score, log_odds=log_odds,
            log_known=log_known, log_fresh=log_fresh, log_prior_odds=jnp.log(CONCENTRATION / n),
            own_mean=own.mean, own_std=own.std, counts=moments.count,
        )  # fmt: skip

    return jax.vmap(one)(*batch)


everybody = list(range(N_OCCUPANTS))  # score every occupant's test days in one call
all_scores = {k: np.asarray(v) for k, v in novelty(pool, episodes(everybody, test_days)).items()}


def scores_of(occupants):
    """The scores of the test days of the given occupants, occupant by occupant."""
    rows = np.concatenate([np.arange(TEST_EPISODES) + i * TEST_EPISODES for i in occupants])
    return {k: v[rows] for k, v in all_scores.items()}


newcomer = letters.index(LEFT_OUT)
known_scores, new_scores = scores_of(known), scores_of([newcomer])
p_new = special.expit(all_scores["log_odds"])  # 1 / (1 + exp(-log odds))
np.testing.assert_allclose(p_new, all_scores["bayes_score"], atol=1e-5)
saturated = np.isin(all_scores["bayes_score"], [0.0, 1.0]).mean()
print("P(new) from the log odds equals bayes_rule's score (to 1e-5) on every test day")
print(f"bayes_rule's P(new) is exactly 0 or 1 (float32) on {saturated:.0%} of the test days")

# %% [markdown]
# Now one known and one new day side by side: the first test day of occupant `KNOWN[0]` that
# both rules call known, and the first day of the newcomer that both call new (section 3 counts
# how often the rules get a day right).

# %%
both_known = ~known_scores["jsd_new"][:TEST_EPISODES] & ~known_scores["bayes_new"][:TEST_EPISODES]
both_new = new_scores["jsd_new"] & new_scores["bayes_new"]
known_day, new_day = int(np.flatnonzero(both_known)[0]), int(np.flatnonzero(both_new)[0])
cases = {
    f"{KNOWN[0]}, test day {known_day} (known)": {k: v[known_day] for k, v in known_scores.items()},
    f"{LEFT_OUT}, test day {new_day} (new)": {k: v[new_day] for k, v in new_scores.items()},
}
fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
for ax, (title, case) in zip(axes, cases.items(), strict=True):
    ax.bar(entry_names, case["divergences"], color="C0")
    ax.axhline(TAU_TWO_OCCUPANTS, color="C3", ls="--", label=f"τ = {TAU_TWO_OCCUPANTS}")
    ax.set(title=title, xlabel="pool entry (occupant and outfit)")
    ax.legend()
axes[0].set_ylabel("divergence to the entry (√JS, mean of 6)")
plt.show()
closest = entry_names[int(np.argmin(cases[list(cases)[0]]["divergences"]))]
print(f"the known day's closest entry: {closest}")
assert closest[0] == KNOWN[0], "the known day is closest to one of its own occupant's entries"

# %% [markdown]
# The known day is below the dashed line for one of its own occupant's entries (an entry at
# divergence 0, where the day's readings match it exactly, shows no bar); the new day is
# above it for every entry (a newcomer whose readings sit one grid point away from a known
# habit in a single (activity, variable) pair scores 0.139, just above τ). The Bayesian rule's
# pieces for the same two days, as log probabilities (nats):

# %%
for title, case in cases.items():
    best = int(np.argmax(case["log_known"]))
    print(
        f"{title}:\n  log evidence: best known entry ({entry_names[best]}) "
        f"{case['log_known'][best]:7.1f}, fresh occupant {case['log_fresh']:7.1f}"
        f"\n  log odds new : known: prior {case['log_prior_odds']:5.2f}, "
        f"posterior {case['log_odds']:7.1f}  ->  P(new) = {case['bayes_score']:.3g}"
    )

# %% [markdown]
# The entries were fitted with sd 0, so an entry gives each reading on its own grid points
# probability 1: a day that matches it exactly has log evidence 0 (printed as −0.0), and a
# reading off its points is all but impossible under it (hence the new day's large negative
# log evidence for even its best entry).
# On the known day an entry explains the readings far better than a stranger could: the fresh
# occupant has to spread its probability over every preference the prior allows, while the
# entry puts it where this person settles. On the new day no entry puts much probability where
# the readings are, and the vaguer fresh occupant wins. The prior's tilt against a newcomer
# (log α/n, with n entries) is small beside these differences of evidence: what decides is the
# data.

# %% [markdown]
# ## 3. How good is each rule? ROC curves
#
# A rule is a score and a threshold. To judge the score itself, for every possible threshold we
# count two rates over days whose truth we know:
#
# - the **true-positive rate**: the share of the newcomer's days called new (detections);
# - the **false-positive rate**: the share of known occupants' days called new (false alarms).
#
# Drawing one against the other as the threshold moves gives the ROC curve. Its area, the AUC,
# is the probability that a random new day scores higher than a random known day (ties count
# half): 1 is a perfect score, 0.5 a coin. We compute it with NumPy and check it against the
# Mann–Whitney U statistic, which counts exactly those pairs. For the Bayesian rule we rank by
# its log odds, which orders the days as P(new) does but without the float32 ties at 0 and 1.


# %%
def roc(negative, positive):
    """ROC of a score (larger = positive): false- and true-positive rates for every threshold
    (each distinct score, "score >= threshold" is called positive), and the area under it."""
    thresholds = np.unique(np.concatenate([negative, positive]))[::-1]
    tpr = np.concatenate([[0.0], (positive[None, :] >= thresholds[:, None]).mean(1)])
    fpr = np.concatenate([[0.0], (negative[None, :] >= thresholds[:, None]).mean(1)])
    return fpr, tpr, float(np.trapezoid(tpr, fpr))


rules = {
    "JSD rule (score: smallest divergence)": "jsd_score",
    "Bayesian rule (log odds)": "log_odds",
}
curves = {}
for label, key in rules.items():
    negative, positive = known_scores[key], new_scores[key]
    curves[label] = roc(negative, positive)
    u = stats.mannwhitneyu(positive, negative).statistic
    np.testing.assert_allclose(curves[label][2], u / (positive.size * negative.size), atol=1e-9)
    print(f"{label}: AUC {curves[label][2]:.3f} (= Mann–Whitney U / (n_new n_known))")
n_known, n_new = known_scores["jsd_score"].size, new_scores["jsd_score"].size
print(f"{n_known} known days ({KNOWN}), {n_new} new days ({LEFT_OUT})")

# %%
fig, ax = plt.subplots(figsize=(5, 5))
for label, (fpr, tpr, auc) in curves.items():
    ax.step(fpr, tpr, where="post", label=f"{label}, AUC {auc:.2f}")
ax.plot([0, 1], [0, 1], color="grey", ls=":", label="a coin (AUC 0.5)")
ax.set(
    xlabel="false-positive rate (known days called new)",
    ylabel="true-positive rate (new days called new)",
    title=f"Newcomer {LEFT_OUT} against the pool of {KNOWN}",
    aspect="equal",
)
ax.legend(fontsize=8, loc="lower right")
plt.show()

# %% [markdown]
# Neither curve reaches the top-left corner (a perfect detector). Much of that is the
# occupants, not the rules: the paper's occupants differ by at most 0.15 met in any activity
# (exercise 3 prints their rates), and on a grid of whole degrees the newcomer's habits are
# often those of some known occupant in some outfit, or one grid point away. Section 1 tells
# us how to read the JSD scores: a day that puts each activity on one grid point scores
# k × 0.139 against an entry of the same kind when k of its six (activity, variable) pairs
# differ. Let us count.

# %%
one_cell = np.sqrt(LN2) / 6  # the divergence of one pair one grid point apart (section 1)
for name, scores in (("known", known_scores), ("newcomer's", new_scores)):
    cells = np.round(scores["jsd_score"] / one_cell)  # about how many pairs differ
    shares = [(cells == 0).mean(), (cells == 1).mean(), (cells >= 2).mean()]
    print(f"{name} days, closest entry about 0 / 1 / 2 or more cells away:", np.round(shares, 2))

# %% [markdown]
# Many of the newcomer's days are about one cell from their closest entry: one activity's
# temperature or humidity one grid point off a known habit, everything else the same. The
# paper's τ = 0.13 sits just below that one-cell score and 0.20 above it, so they treat these
# days in opposite ways (section 4). The newcomer's days about 0 cells away are, reading for
# reading, nearly known days: no rule that sees only temperature and humidity can call them
# new without calling many known days new too. Known days score above zero because of whims,
# on the day itself or on the days its entry was fitted on (a button pressed on a whim moves
# the humidity, and an occupant content anywhere in its comfort band leaves it there).
#
# The rules weigh such a day differently. The JSD rule sees a wider or shifted episode
# preference and has nothing to weigh it against but τ. The Bayesian rule compares the misfit
# with the price the fresh occupant pays on any day for being vague (its log evidence,
# printed in section 2), so a known entry that fits most of the day can still win.

# %% [markdown]
# ## 4. Choosing τ
#
# The ROC curve is made of thresholds; a home has to pick one. For the JSD rule, the two error
# rates against τ:
#
# - **false new**: a known occupant's day with a smallest divergence above τ. The home opens a
#   duplicate entry with an empty Q-table and must learn that person's habits again;
# - **missed new**: the newcomer's day with a smallest divergence at or below τ. The stranger's
#   readings are blended into someone's entry (moving average), blurring it, and the home
#   keeps serving the stranger someone else's temperature.

# %%
taus = np.linspace(0.0, 0.6, 601)  # thresholds τ to try (√JS units)
false_new = (known_scores["jsd_score"][None, :] > taus[:, None]).mean(1)
missed_new = (new_scores["jsd_score"][None, :] <= taus[:, None]).mean(1)
fig, ax = plt.subplots(figsize=(7, 4))
ax.plot(taus, false_new, label="false new (known days called new)")
ax.plot(taus, missed_new, label="missed new (newcomer's days called known)")
for tau, ls, name in (
    (TAU_TWO_OCCUPANTS, "--", "the paper's τ, two occupants"),
    (TAU_MANY_OCCUPANTS, ":", "the paper's τ, more occupants"),
):
    ax.axvline(tau, color="grey", ls=ls, label=f"{name} ({tau})")
ax.set(
    xlabel="threshold τ (√JS)", ylabel="share of days", title="The JSD rule's two errors against τ"
)
ax.legend(loc="center right")
plt.show()
for tau in (TAU_TWO_OCCUPANTS, TAU_MANY_OCCUPANTS):
    i = int(np.argmin(np.abs(taus - tau)))
    print(f"τ = {tau}: false new {false_new[i]:.2f}, missed new {missed_new[i]:.2f}")
bayes_false, bayes_missed = known_scores["bayes_new"].mean(), 1 - new_scores["bayes_new"].mean()
print(f"Bayesian rule, P(new) > 1/2: false new {bayes_false:.2f}, missed new {bayes_missed:.2f}")

# %% [markdown]
# Raising τ trades one error for the other: fewer false alarms, more newcomers missed. The
# missed-new rate leaps just below 0.139, the one-cell divergence: there the rule stops seeing
# the newcomers who are one grid point off a known habit. Which τ is best depends on two
# things only your household knows:
#
# - how often someone new actually turns up (a guest, a new flatmate): `newcomer_share` below;
# - what each mistake costs you. A false "new" costs a few days of an SHS relearning someone;
#   a missed newcomer corrupts a known person's entry, which may cost more.
#
# The expected cost per day is
# (1 − share) · cost_false_new · false_new(τ) + share · cost_missed · missed_new(τ),
# and we pick the τ that minimises it.

# %%
newcomer_share = 0.1  # share of days on which the person at home is new (a household's guess)
miss_costs = [1.0, 4.0, 20.0]  # cost of a missed newcomer, in units of a false "new"
fig, ax = plt.subplots(figsize=(7, 4))
chosen = []
for miss_cost in miss_costs:
    cost = (1 - newcomer_share) * false_new + newcomer_share * miss_cost * missed_new
    best = int(np.argmin(cost))  # the smallest τ of least cost
    chosen.append(taus[best])
    line = ax.plot(taus, cost, label=f"a missed newcomer costs {miss_cost:g}× a false new")[0]
    ax.plot(taus[best], cost[best], "o", color=line.get_color())
ax.set(xlabel="threshold τ (√JS)", ylabel="expected cost per day (false new = 1)",
       title=f"Choosing τ when {newcomer_share:.0%} of days bring someone new")  # fmt: skip
ax.legend(fontsize=8)
plt.show()
for miss_cost, tau in zip(miss_costs, chosen, strict=True):
    print(f"a missed newcomer costs {miss_cost:g}: least-cost τ = {tau:.3f}")
assert np.all(np.diff(chosen) <= 0), "a dearer missed newcomer never raises the chosen τ"

# %% [markdown]
# The dots mark the least-cost τ of each household. When newcomers are rare and missing one
# is cheap, it pays to call (almost) every day known: a τ so high that nothing is new. The
# dearer a missed newcomer, the lower the threshold. That the chosen τ never rises as missed
# newcomers get dearer is not luck of this data: the missed-new rate only grows with τ, so a
# heavier weight on it can only pull the minimum down (the assert checks it here).
#
# In practice: record a few weeks of the people you know and, if you can, a few days of a
# guest; draw these curves for your own home, and put τ where your costs say. The paper tuned
# its 0.13 and 0.20 on its own occupants; in this home they sit on either side of the one-cell
# step at 0.139, so they mean "one pair of readings off" and "two pairs off".

# %% [markdown]
# ## Exercises
#
# 1. Two Gaussians with the **same mean** and sds s and r·s. Compute their JS divergence for
#    r = 1, 2, 4, 10 with `jsd_gaussian` and with `js_quadrature`. Does it depend on s? What
#    does it approach as r grows, and why?
# 2. **Move τ and count the entries.** Stream `STREAM_EPISODES` test days of the known
#    occupants and the newcomer, in a random order, through an empty pool that learns as the
#    POSHS does: a day the JSD rule calls new becomes an entry, any other day is blended into
#    its closest entry by the paper's moving average. How many entries does each of τ = 0.05,
#    0.13, 0.20, 0.40 make? (Hints: `scores_of` returns each day's own preference, `own_mean`
#    and `own_std`, and its readings per activity, `counts`; `jsd_rule` takes the pool's slots
#    in use as `active=`, and `moving_average_update` blends a day into an entry.) The default
#    settings stream four people with three outfits each: twelve entries would be one per
#    person and outfit.
# 3. Repeat the ROC of section 3 with another newcomer (`LEFT_OUT = "d"`, the same pool).
#    How do the AUCs change? Compare the occupants' metabolic rates (`OccupantSpec.paper`).

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 1
ratios = np.array([1.0, 2.0, 4.0, 10.0])
rows = []
for s in (0.5, 2.0):  # °C
    exact = np.asarray(jsd_gaussian(22.0, s, 22.0, ratios * s))
    by_quadrature = [js_quadrature(22.0, s, 22.0, r * s) for r in ratios]
    np.testing.assert_allclose(exact, by_quadrature, atol=1e-5)
    rows.append(exact)
    print(f"s = {s} °C: JS for r = {ratios}:", np.round(exact, 4), f"(ln 2 = {LN2:.4f})")
np.testing.assert_allclose(rows[0], rows[1], atol=1e-5)  # the ratio alone matters
assert np.all(np.diff(rows[0]) > 0) and rows[0][-1] < LN2  # grows with r, below the ceiling

# %% [markdown]
# It depends on the ratio r only (the same numbers for both s), grows with r and approaches
# ln 2: a very wide Gaussian spreads its mass where the narrow one has almost none, so the two
# overlap less and less even though their means agree. A rule that compared means alone would
# call these two preferences identical.

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 2
stream = scores_of(known + [newcomer])  # each day's own preference is computed there already
order = np.random.default_rng(EPISODE_SEED).permutation(len(stream["counts"]))
order = order[:STREAM_EPISODES]
capacity = len(order)  # pool slots: enough for every day to become an entry

for tau in (0.05, 0.13, 0.20, 0.40):
    mean, std = np.zeros((capacity, N_ACTIVITIES, 2)), np.ones((capacity, N_ACTIVITIES, 2))
    active = np.zeros(capacity, bool)
    for day in order:
        own = Preferences(stream["own_mean"][day], stream["own_std"][day])
        counts = stream["counts"][day]
        decision = jsd_rule(own, counts, Preferences(mean, std), tau, active=active, grid=GRID)
        if bool(decision.is_new):
            slot = int(active.sum())
            mean[slot], std[slot], active[slot] = own.mean, own.std, True
        else:
            i = int(decision.closest)
            stored = Preferences(mean[i], std[i])
            blended = moving_average_update(stored, own, counts)
            mean[i], std[i] = blended.mean, blended.std
    print(f"τ = {tau:.2f}: {int(active.sum())} entries after {len(order)} days")

# %% [markdown]
# A small τ opens an entry whenever a day strays a little from every habit seen so far (a
# whim is enough), so the pool fills with near-copies; a large one merges different people and
# outfits into a few entries, each serving several of them. Neither pool is what the home
# needs: the count of entries is a quick check of τ that needs no labels at all.

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 3
other = "d" if LEFT_OUT != "d" else "e"
other_scores = scores_of([letters.index(other)])
for label, key in rules.items():
    auc = roc(known_scores[key], other_scores[key])[2]
    print(f"newcomer {other}: {label}: AUC {auc:.3f} (newcomer {LEFT_OUT}: {curves[label][2]:.3f})")
for x in KNOWN + LEFT_OUT + other:
    print(f"occupant {x}: met per activity {OccupantSpec.paper(x).met}")

# %% [markdown]
# Every newcomer here lives much like someone in the pool: d has b's metabolic rates in the
# first two activities and a's in the third, and e's are within 0.1 met of a's or b's in
# every activity. How noticeable a newcomer is depends on how often their settled grid points
# differ from every known habit, so the AUC is a property of the household as much as of the
# rule, and it is worth measuring for each newcomer separately.
