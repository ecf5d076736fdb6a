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
# # Neural baselines
#
# The POSHS of the earlier notebooks keeps an explicit model of each occupant: Gaussian TH
# preferences, a belief over who is home, a Q-table per occupant. The paper compares it with two
# smart home systems (SHSs) that keep no such model: a neural network reads the episode's history
# and learns by itself which button the occupant is about to press.
#
# **What you will learn**
#
# - how the paper's neural SHSs work: an LSTM (or a Transformer) Q-network over five features per
#   step, trained by deep Q-learning with a target network and replayed episodes;
# - how they tell occupants apart without a probabilistic model: an *embedding* of each episode,
#   compared with stored ones by two-sample Kolmogorov–Smirnov (KS) tests;
# - how to train a small LSTM SHS on occupants a and b with the library's public pieces, and read
#   its training curve;
# - how to look at its embeddings in two dimensions (PCA) and recompute its identification
#   decisions by hand;
# - how it compares with the POSHS on the same occupants and seeds, and what a run this small can
#   and cannot tell you.
#
# It builds on notebook 05 (the POSHS end to end: the protocol of training and test episodes,
# identification accuracy, the occupant's reward) and notebook 04 (deciding that someone new is
# home).

# %% tags=["parameters"]
SEED = 0  # experiment seed: the SHSs' random streams (experiments.seeds); occupants use seed 0
TRAIN_EPISODES = 175  # training episodes of each SHS, a random occupant each (as the paper)
TEST_EPISODES = 50  # test episodes per occupant (as the paper)
LSTM_FILTERS = 16  # Conv1D filters of the small LSTM (paper: 32)
LSTM_HIDDEN = 48  # LSTM hidden units, which is also the embedding's size (paper: 175)

# %% [markdown]
# ## 1. A smart home that learns from history
#
# An SHS sees, at each step of an episode, the current activity (0, 1 or 2) and the home's
# temperature T (°C) and humidity H (%RH), never the occupant's identity. It picks one of five
# actions, `incT`, `decT`, `incH`, `decH` or `none`, and is rewarded 0 when its action is the
# button the occupant presses at that step (`none` when they press nothing) and −1 otherwise. So
# a good SHS anticipates the occupant's presses.
#
# The neural SHSs turn each step into five numbers (`encode_step`): T and H standardised over the
# home's grid, and the activity, the occupant's previous action and the SHS's previous action,
# each scaled to [0, 1].

# %%
import warnings

warnings.filterwarnings("ignore", message="IProgress not found")  # tqdm's note on ipywidgets
import jax
import jax.numpy as jnp
import numpy as np

from bayes_home.baselines import FEATURES, encode_step
from bayes_home.home import OCCUPANT_ACTIONS, SHS_ACTIONS

print("features:", FEATURES)
print("occupant actions:", OCCUPANT_ACTIONS)
print("SHS actions:", SHS_ACTIONS)
step = encode_step(activity=1, temperature=22.0, humidity=45.0, occupant_action=2, shs_action=4)
print("activity 1 at 22 °C, 45 %RH, the occupant just pressed incT, the SHS did nothing:")
print(np.round(np.asarray(step), 3))

# %% [markdown]
# 22 °C is the middle of the temperature grid (15 … 29 °C), hence 0; 45 %RH is one grid step
# below the middle of the humidity grid (30 … 70 %RH in steps of 5), and one step is 0.387 of
# the grid's sd; activity 1 of 0 … 2 gives 0.5; `incT` is occupant action 2 of 0 … 5, hence
# 0.4; `none` is SHS action 4 of 0 … 4, hence 1.

# %% [markdown]
# The **LSTM** baseline (a "DRQN", deep recurrent Q-network) maps each step's features through a
# convolution of kernel size 1 (the same linear layer with ReLU at every step), then an LSTM cell
# that carries a hidden state from step to step, then tanh and a linear layer giving the five
# Q-values. The
# **Transformer** baseline replaces the LSTM by one causal self-attention block: every step
# attends to the steps before it. At their full size both have about as many parameters as the
# paper's networks; we check that within 1 % (`jax.eval_shape` gives the parameters' shapes
# without drawing them).

# %%
from bayes_home.baselines import (
    PAPER_LSTM_PARAMETERS,
    PAPER_TRANSFORMER_PARAMETERS,
    LstmQNetwork,
    TransformerQNetwork,
    parameter_count,
)

key = jax.random.key(SEED)
for name, network, paper in (
    ("LSTM", LstmQNetwork, PAPER_LSTM_PARAMETERS),
    ("Transformer", TransformerQNetwork, PAPER_TRANSFORMER_PARAMETERS),
):
    shapes = jax.eval_shape(network, key)  # the parameters' shapes, without computing them
    count = sum(leaf.size for leaf in jax.tree.leaves(shapes))
    print(f"{name:11s}: {count:,} parameters, paper {paper:,} ({count / paper - 1:+.2%})")
    assert abs(count / paper - 1) < 0.01  # within 1 % of the paper's count

# %% [markdown]
# Given a whole sequence of S steps, a network returns the Q-values of every step (S × 5) and an
# embedding (the LSTM's hidden state after the last step). While it acts, the SHS cannot wait
# for the whole episode: it steps the network one step at a time, keeping a *cache* (the LSTM's
# hidden and cell state; for the Transformer, the keys and values of earlier steps). Both ways
# give the same Q-values, which we check on 20 random steps of a small LSTM (float32 rounding,
# tolerance 1e-5). The networks are equinox modules, pytrees of arrays, so `jax.jit` compiles
# calls to them; we compile the two calls we make here once.

# %%
small_lstm = LstmQNetwork(key, filters=LSTM_FILTERS, hidden=LSTM_HIDDEN)
features = jax.random.uniform(jax.random.key(1), (20, len(FEATURES)))
apply = jax.jit(lambda network, features: network(features))  # the whole sequence at once
step_once = jax.jit(lambda network, cache, position, x: network.step(cache, position, x))
whole = apply(small_lstm, features)
print("Q-values", whole.q_values.shape, "embedding", whole.embedding.shape)

cache, stepped = small_lstm.init_cache(), []
for position, x in enumerate(features):
    cache, q_values = step_once(small_lstm, cache, position, x)
    stepped.append(q_values)
np.testing.assert_allclose(np.stack(stepped), whole.q_values, atol=1e-5)
np.testing.assert_allclose(cache[0], whole.embedding, atol=1e-5)  # embedding = last hidden state
print("stepping with a cache gives the Q-values (and the embedding) of the whole sequence")

# %% [markdown]
# **Deep Q-learning.** The network learns Q(s_t, a), the discounted sum of SHS rewards it can
# expect after taking action a at step t, from the temporal-difference (TD) target
#
# r_t + γ max_a Q_target(s_{t+1}, a), with γ = 0.98,
#
# and no bootstrap term at an episode's last step. The loss is the mean squared difference between
# Q(s_t, a_t) and this target over the real steps. Two tricks keep it stable: the target uses a
# *target network*, a copy of the network refreshed only every 7 updates, and each update fits a
# batch of whole episodes: the one just played plus 7 replayed from the memory of earlier training
# episodes (2 updates after every training episode). While training, the SHS explores: with
# probability ε it takes a random action; ε starts at 1 and decays as exp(−5 · episode /
# training episodes), never below 0.005.
#
# `td_loss` is that loss; here it is on a hand-made episode of 6 steps (the last one padding, the
# fifth one the end), recomputed with NumPy.

# %%
from bayes_home.baselines import Batch, td_loss

rng = np.random.default_rng(SEED)
batch = Batch(
    features=jnp.asarray(rng.uniform(size=(1, 6, 5)), jnp.float32),
    actions=jnp.asarray(rng.integers(0, 5, size=(1, 6)), jnp.int32),
    rewards=jnp.asarray([[0.0, -1.0, 0.0, 0.0, -1.0, 0.0]]),
    mask=jnp.asarray([[True, True, True, True, True, False]]),  # step 6 is padding
    done=jnp.asarray([[False, False, False, False, True, False]]),  # step 5 ends the episode
)
loss = jax.jit(td_loss)(small_lstm, small_lstm, batch, 0.98)

q = np.asarray(apply(small_lstm, batch.features[0]).q_values)
taken = q[np.arange(6), np.asarray(batch.actions[0])]
bootstrap = np.array([True, True, True, True, False, False])  # not after the end, not into padding
target = np.asarray(batch.rewards[0]) + 0.98 * np.where(bootstrap, np.append(q.max(1)[1:], 0), 0)
by_hand = np.mean(((taken - target) ** 2)[:5])
print(f"td_loss {float(loss):.6f}, by hand {by_hand:.6f}")
np.testing.assert_allclose(loss, by_hand, rtol=1e-5)

# %% [markdown]
# **Who is home, without a model.** The POSHS compares Gaussian preferences. The networks have no
# preferences to compare; what they have is the embedding, a vector that summarises the history
# they read. The paper's idea: episodes of the same occupant should give similar embeddings.
# At the end of each episode the SHS embeds the steps where the occupant was not changing TH
# (the *valid* steps, where TH is what they settled on), and compares that with the stored
# embedding of each known occupant by a **two-sample KS test**.
#
# The KS test asks whether two samples of numbers come from the same distribution. Its statistic
# D is the largest vertical gap between the two empirical cumulative distribution functions
# (ECDFs); the p-value is the chance of a gap at least that large if both came from one
# distribution. `inference.divergences.ks_two_sample` computes it in JAX (jit-able, with masks);
# its D equals SciPy's exactly and its p-value is SciPy's asymptotic (Kolmogorov distribution)
# one.

# %%
from scipy import stats

from inference.divergences import ks_two_sample

x, y = rng.normal(0.0, 1.0, 60), rng.normal(0.5, 1.0, 40)
statistic, p_value = ks_two_sample(jnp.asarray(x), jnp.asarray(y))
scipy_result = stats.ks_2samp(x, y)
asymptotic = stats.kstwobign.sf(np.sqrt(60 * 40 / 100) * scipy_result.statistic)
print(f"D = {float(statistic):.4f} (SciPy {scipy_result.statistic:.4f})")
print(
    f"p = {float(p_value):.4f} (SciPy asymptotic {asymptotic:.4f}, exact {scipy_result.pvalue:.4f})"
)
np.testing.assert_allclose(statistic, scipy_result.statistic, atol=1e-6)
np.testing.assert_allclose(p_value, asymptotic, atol=1e-5)

# %% [markdown]
# The rule (`inference.novelty.ks_rule`) turns the tests into a decision with a significance
# level α (0.18 for the LSTM, 0.11 for the Transformer, the paper's values): a stored occupant
# whose test gives p ≤ α is "someone else"; when every stored occupant is someone else, the
# episode's occupant is **new** and gets a pool entry of their own; otherwise it is the stored
# occupant with the smallest D.
#
# What are the two samples? The paper compares the components of the final embedding (175
# numbers) with those of the stored one, as two bags of numbers. That ignores which component is
# which, and this project measured that it hardly ever tells occupants apart (README, "Neural
# baselines"). The library's default, `embedding_samples = "steps"`, runs one KS test per
# embedding component, comparing that component's values over the episode's valid steps with its
# values over the stored episode's valid steps, and takes the median D and the median p over
# components. We will recompute that by hand in section 3.

# %% [markdown]
# ## 2. Training a small LSTM SHS
#
# We use the two occupants a and b that every notebook shares (trained alone once, seed 0, then
# read from the cache folder) and Experiment B's configuration of the LSTM SHS
# (`experiments/configs/exp_b.toml`). Occupants change outfits from day to day, so each has a few
# slightly different habits, one per outfit (the number of outfit levels is printed below).

# %%
from pathlib import Path

from bayes_home.config import SimulationConfig
from bayes_home.occupants import cached_occupants
from experiments.exp_bc import default_config

OCCUPANT_CACHE = Path("cache")
occupants = cached_occupants(0, SimulationConfig(), OCCUPANT_CACHE)
home = occupants.config.home
neural = default_config("lstm").neural  # Experiment B's settings
names = occupants.names
print("occupants:", names, f"with {occupants.config.clothing_levels} outfit levels each")
print(
    f"network {neural.network}, KS α = {neural.significance}, samples = {neural.embedding_samples}"
)
print(
    f"replay: {neural.updates_per_episode} updates per episode on {neural.batch_episodes} episodes;"
    f" trained {'in shadow mode' if neural.shadow_training else 'with its actions applied'};"
    f" pool of {neural.capacity} slots"
)

# %% [markdown]
# `make_neural_shs` builds the SHS on the common interface of `bayes_home.shs` (the same
# interface as the POSHS): `init`, `begin`, `act`, `observe`, `end_episode`. Its network always
# has the paper's size (`NeuralShsConfig` has no setting for it), which is slow on a laptop CPU.
# The SHS is a NamedTuple of functions, so we swap its `init` for one that starts from our small
# LSTM (`LSTM_FILTERS` filters, `LSTM_HIDDEN` hidden units); the other functions read the network
# from the state and work unchanged.
#
# When its actions are applied, the SHS does not press every button it proposes: it presses one
# for the occupant only when its estimated chance that the occupant would press it is above 1/2,
# read from its Q-values and calibrated on its own training (README, "Smart homes that act").
#
# `run_protocol` then runs the experiments' protocol: `TRAIN_EPISODES` training episodes with a
# random occupant each (the SHS acting, exploring, learning after each episode), then
# `TEST_EPISODES` per occupant with the network and the pool frozen and the SHS acting greedily.
# Its key is Experiment B's stream for this seed.

# %%
from bayes_home.baselines import init_train_state, make_neural_shs
from bayes_home.shs import run_protocol
from experiments.seeds import stream_key

paper_sized = make_neural_shs(neural, home, TRAIN_EPISODES)


def small_init(key):
    """The SHS's starting state with the small LSTM in place of the paper-sized one."""
    state = paper_sized.init(key)
    network = lambda k: LstmQNetwork(k, filters=LSTM_FILTERS, hidden=LSTM_HIDDEN)  # noqa: E731
    return state._replace(train_state=init_train_state(key, network, neural.q_learning))


lstm_shs = paper_sized._replace(init=small_init)
run = jax.jit(run_protocol, static_argnums=(0, 3, 4, 5))
lstm_key = stream_key("network", SEED)
lstm_result = run(lstm_shs, lstm_key, occupants.params(), home, TRAIN_EPISODES, TEST_EPISODES)
lstm_log = jax.tree.map(np.asarray, lstm_result.log)
lstm_state = lstm_result.state
print(f"trained network: {parameter_count(lstm_state.train_state.online):,} parameters")
training, testing = lstm_log.phase == 0, lstm_log.phase == 1
print(f"{training.sum()} training and {testing.sum()} test episodes")

# %% [markdown]
# The training curve: the TD loss of each training episode's updates, and the SHS's own reward
# per episode (−1 for every step where it did not match the occupant's press), with the
# exploration rate ε.

# %%
import matplotlib.pyplot as plt

from bayes_home.baselines import exploration_rate


def moving_average(values, width=10):
    """Mean of the last ``width`` values at each episode (fewer at the start)."""
    return np.array([values[max(0, i + 1 - width) : i + 1].mean() for i in range(len(values))])


episodes = np.arange(1, TRAIN_EPISODES + 1)
epsilon = exploration_rate(neural.q_learning, episodes - 1, TRAIN_EPISODES)
fig, (ax_loss, ax_reward) = plt.subplots(1, 2, figsize=(11, 3.8))
ax_loss.plot(episodes, lstm_log.loss[training], ".", alpha=0.4, label="per episode")
ax_loss.plot(episodes, moving_average(lstm_log.loss[training]), label="mean of 10")
ax_loss.set(xlabel="training episode", ylabel="TD loss (reward²)", title="TD loss of the updates")
ax_loss.legend()
ax_reward.plot(episodes, lstm_log.shs_reward[training], ".", alpha=0.4, label="per episode")
ax_reward.plot(episodes, moving_average(lstm_log.shs_reward[training]), label="mean of 10")
ax_reward.set(
    xlabel="training episode", ylabel="SHS reward per episode", title="SHS reward while training"
)
ax_epsilon = ax_reward.twinx()
ax_epsilon.plot(episodes, epsilon, "k--", lw=1, label="ε (right axis)")
ax_epsilon.set_ylabel("exploration rate ε")
lines = ax_reward.get_legend_handles_labels()
more = ax_epsilon.get_legend_handles_labels()
ax_reward.legend(lines[0] + more[0], lines[1] + more[1], loc="lower right")
fig.tight_layout()
plt.show()
few = min(10, TRAIN_EPISODES // 2)  # episodes at each end of training, not overlapping
print(
    f"SHS reward per episode: first {few} episodes"
    f" {lstm_log.shs_reward[training][:few].mean():.1f},"
    f" last {few} {lstm_log.shs_reward[training][-few:].mean():.1f};"
    f" at test {lstm_log.shs_reward[testing].mean():.1f};"
    f" the occupant's TH-setting steps at test: {lstm_log.th_steps[testing].mean():.1f}"
)

# %% [markdown]
# Read the right panel first. ε is how often the network *proposes* a random action, but an SHS
# trained with its actions applied carries out a proposal only when its calibrated chance that the
# occupant would press that button is above 1/2 (section 2). At the start it has no such evidence,
# so its random proposals are held back and it does nothing; at most steps `none` is right anyway.
# It still learns from them: the replay memory keeps a held-back proposal with the reward it
# would have scored unapplied (0 if the occupant pressed that button, else −1), as in shadow
# mode, so its Q-values learn which buttons the occupant presses where
# (`NeuralShsConfig.learn_held_back`; without it they learn only from the rare moves it makes).
# While it does nothing, an episode's reward is minus the occupant's TH-setting steps that day,
# which is why the dots fall on a few whole numbers. The reward rises towards 0 only as the SHS
# learns to press ahead of the occupant (a press it anticipates scores 0), and after a few training
# episodes (the test suite's small run) the curve may well stay flat: compare the test reward
# printed above with the occupant's TH-setting steps. The TD loss is small because rewards are
# rarely −1, and it need not fall steadily: the targets move with the network (the target copy
# changes every 7 updates) and, trained applied, the SHS's own moves change what the occupants do.
# The loss tells you how consistent the Q-values are, not whether the SHS knows who is home.

# %% [markdown]
# ## 3. What the embeddings show
#
# The log holds each episode's decision but not its steps. To look inside, we replay the test
# episodes: `plan_protocol` gives the same keys and occupants `run_protocol` used, and
# `play_episode` plays one episode with the trained (frozen) SHS. The replay must give exactly
# the occupant rewards the protocol logged.

# %%
from bayes_home.shs import plan_protocol, play_episode

plan = plan_protocol(lstm_shs, lstm_key, len(names), TRAIN_EPISODES, TEST_EPISODES)
play = jax.jit(
    jax.vmap(play_episode(lstm_shs, home, applied=True), in_axes=(0, None, None, 0, None))
)
_, test_steps, _ = play(
    plan.test_keys, lstm_state, occupants.params(), plan.test_occupants, lstm_shs.test_epsilon
)
record = jax.tree.map(np.asarray, test_steps.record)
np.testing.assert_array_equal(np.asarray(plan.test_occupants), lstm_log.occupant[testing])
np.testing.assert_array_equal(record.reward.sum(1), lstm_log.occupant_reward[testing])
print(f"replayed {len(record.reward)} test episodes: the same rewards as the protocol's log")

# %% [markdown]
# Now embed each test episode as the SHS does: `settled_features` encodes the steps with the
# SHS's action set to `none` (so that its own moves do not make episodes look different), the
# valid steps are the real steps where the occupant continued or left, and the trained network
# returns the embedding after every step. The pool holds, per known occupant, the steps of the
# latest training episode matched to it; we embed those too.

# %%
from bayes_home.baselines.controller import settled_features

network = lstm_state.train_state.online
pool = lstm_state.pool
embed = jax.jit(jax.vmap(lambda network, features, mask: network(features, mask), (None, 0, 0)))
settled = settled_features(home, test_steps.record)  # (episodes, steps, 5)
valid = test_steps.record.valid & test_steps.record.active
test_embedded = embed(network, settled, valid)
pool_embedded = embed(network, pool.features, pool.valid)
active = np.asarray(pool.active)
print("test embeddings (episodes, embedding size):", test_embedded.embedding.shape)
print("step embeddings (episodes, steps, embedding size):", test_embedded.step_embeddings.shape)
print(f"valid steps per test episode: {np.asarray(valid).sum(1).mean():.0f} on average")
print(f"pool: {active.sum()} of {len(active)} slots in use")

# %% [markdown]
# Each entry was created by some training episode declared new. Like the experiments, we map
# each entry to the occupant whose training episodes it matched most
# (`experiments.metrics.map_entries_to_occupants`).

# %%
from experiments.metrics import NEW, map_entries_to_occupants, mapped_labels

entry_owner = map_entries_to_occupants(
    lstm_log.updated_entry[training], lstm_log.occupant[training], neural.capacity, len(names)
)
for entry in np.flatnonzero(active):
    matched = lstm_log.updated_entry[training] == entry
    who = np.bincount(lstm_log.occupant[training][matched], minlength=len(names))
    print(
        f"entry {entry}: matched {matched.sum():3d} training episodes"
        f" ({', '.join(f'{n}: {c}' for n, c in zip(names, who, strict=True))})"
        f" -> occupant {names[entry_owner[entry]]}"
    )

# %% [markdown]
# A 2-D picture of the embeddings. The KS test compares how each embedding component is spread over
# an episode's valid steps, so we summarise each episode by its **mean step embedding** (the average
# over its valid steps, a vector of `LSTM_HIDDEN` numbers) and project these vectors on the two
# directions along which they vary most (PCA, from NumPy's SVD of the centred vectors of the test
# episodes and the pool together). Filled markers are test episodes, coloured by who was really
# home, the marker's shape the outfit of the day; hollow stars are the pool's stored episodes,
# coloured by the occupant their entry maps to.

# %%
final = np.asarray(test_embedded.embedding)  # the paper's embedding: after the last valid step


def mean_step_embedding(step_embeddings, mask):
    """Each episode's step embeddings (E, S, H) averaged over its valid steps (E, S): (E, H)."""
    mask = np.asarray(mask, float)[..., None]
    return (np.asarray(step_embeddings) * mask).sum(1) / mask.sum(1)


test_means = mean_step_embedding(test_embedded.step_embeddings, valid)
pool_means = mean_step_embedding(pool_embedded.step_embeddings[active], pool.valid[active])
both = np.concatenate([test_means, pool_means])
centre = both.mean(0)
_, singular, directions = np.linalg.svd(both - centre, full_matrices=False)
explained = singular**2 / np.sum(singular**2)
points, stored = (test_means - centre) @ directions[:2].T, (pool_means - centre) @ directions[:2].T

colours = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple"]
markers = ["o", "s", "^"]
clothing = record.clothing[:, 0]  # the outfit of each test episode (ground truth)
fig, ax = plt.subplots(figsize=(7, 5))
for point, entry in zip(stored, np.flatnonzero(active), strict=True):
    owner = entry_owner[entry]
    colour = colours[owner] if owner != NEW else "grey"
    ax.scatter(*point, marker="*", s=450, facecolors="none", edgecolors=colour, linewidths=1.5)
    ax.annotate(f"entry {entry}", point, textcoords="offset points", xytext=(9, 6), fontsize=8)
for i, name in enumerate(names):
    for level in np.unique(clothing):
        chosen = (lstm_log.occupant[testing] == i) & (clothing == level)
        if chosen.any():
            ax.scatter(
                *points[chosen].T,
                s=50,
                c=colours[i],
                marker=markers[level % 3],
                alpha=0.7,
                label=f"{name}, outfit {level}: {chosen.sum()} test episode(s)",
            )
ax.set(
    xlabel=f"PC 1 ({explained[0]:.0%} of the variance)",
    ylabel=f"PC 2 ({explained[1]:.0%} of the variance)",
    title="Mean step embeddings: test episodes, and the pool's entries (stars)",
)
ax.legend(fontsize=8, title="test episodes (stars: pool entries)", title_fontsize=8)
plt.show()
distinct = len(np.unique(np.round(test_means, 5), axis=0))
print(f"{len(test_means)} test episodes, {distinct} distinct mean step embeddings")
print(f"distinct final embeddings (the paper's): {len(np.unique(np.round(final, 5), axis=0))}")
assert distinct <= len(names) * occupants.config.clothing_levels  # one history per outfit

# %% [markdown]
# The dots pile up: at test both the frozen occupant and the SHS act greedily, and in this home,
# once the day's outfit is drawn, the whole episode comes out the same every time. So each
# (occupant, outfit) pair gives one history and one point (the counts printed above; the last line
# of the cell checks it). Look for two things. Do the colours
# separate (does the network's summary of an episode say who was home)? And does a star sit on
# each group of dots? A group with no star nearby has no stored episode that looks like it: its
# test episodes will be declared new, or matched to whichever entry is least unlike them, perhaps
# another occupant's. The stars are *training* episodes, played while the network was still
# changing and exploring, so they need not resemble the test episodes at all.
#
# The paper's embedding, the hidden state after the last valid step, can have even fewer distinct
# values (the second count printed above): after a long stretch of the same activity at the same TH
# the LSTM's state settles, so it mostly remembers how the episode ended.

# %% [markdown]
# **The KS decisions.** `identify_episode` embeds an episode and the pool with the same network
# and applies `ks_rule`. Recomputed on the replayed test episodes, it must give the decisions
# the protocol logged.

# %%
import functools

from bayes_home.baselines.controller import identify_episode


@functools.partial(jax.jit, static_argnums=0)
def decide(config, network, pool, settled, valid):
    """``identify_episode`` of each episode (leading axis) against the same pool."""
    return jax.vmap(lambda s, v: identify_episode(config, network, pool, s, v))(settled, valid)


decisions = decide(neural, network, pool, settled, valid)
identified = np.where(np.asarray(decisions.is_new), NEW, np.asarray(decisions.closest))
np.testing.assert_array_equal(identified, lstm_log.identified[testing])
np.testing.assert_allclose(decisions.score, lstm_log.novelty_score[testing], rtol=1e-5)

true_test = lstm_log.occupant[testing]
lstm_predicted = mapped_labels(identified, entry_owner)
lstm_accuracy = np.mean(lstm_predicted == true_test)
print(f"LSTM test identification accuracy: {lstm_accuracy:.2f}")
for i, name in enumerate(names):
    mine = true_test == i
    counts = {other: np.sum(lstm_predicted[mine] == j) for j, other in enumerate(names)}
    print(
        f"  occupant {name}: {mine.sum()} test episodes -> "
        + ", ".join(f"called {other}: {c}" for other, c in counts.items())
        + f", declared new: {np.sum(lstm_predicted[mine] == NEW)}"
    )

# %% [markdown]
# **What the test compares**, on one test episode of occupant a. For every embedding component,
# the values it takes over the episode's valid steps form one sample; the same component over a
# stored episode's valid steps forms the other. The figure shows, for the component whose D
# differs most between the entries, the episode's ECDF (dashed) over those of the stored entries
# (colour: the occupant an entry maps to; line style: which of that occupant's entries). Before it
# we redo the rule by hand, with `ks_two_sample` per component and medians, and check it against
# `ks_rule`'s decision.

# %%
episode = int(np.flatnonzero(true_test == 0)[0])
kept = np.asarray(valid[episode])
steps_of = np.asarray(test_embedded.step_embeddings[episode])
# one KS test per embedding component (vmap over the components' axis, 1), for every entry
per_component = jax.vmap(ks_two_sample, in_axes=(1, 1, None, None))
per_entry_and_component = jax.jit(jax.vmap(per_component, in_axes=(None, 0, None, 0)))
entries = np.flatnonzero(active)
d_all, p_all = per_entry_and_component(
    test_embedded.step_embeddings[episode],
    pool_embedded.step_embeddings[entries],
    valid[episode],
    pool.valid[entries],
)
per_entry = {
    entry: (np.asarray(d), np.asarray(p)) for entry, d, p in zip(entries, d_all, p_all, strict=True)
}
median_d = {entry: np.median(d) for entry, (d, _) in per_entry.items()}
median_p = {entry: np.median(p) for entry, (_, p) in per_entry.items()}
for entry in per_entry:
    print(
        f"entry {entry} (occupant {names[entry_owner[entry]]}): median D {median_d[entry]:.3f},"
        f" median p {median_p[entry]:.2g}"
    )
closest = min(median_d, key=median_d.get)
is_new = all(p <= neural.significance for p in median_p.values())
print(f"by hand: closest entry {closest}, new: {is_new}")
print(
    f"ks_rule: closest entry {int(decisions.closest[episode])}, new: "
    f"{bool(decisions.is_new[episode])}"
)
assert closest == int(decisions.closest[episode]) and is_new == bool(decisions.is_new[episode])

component = int(np.argmax(np.std([d for d, _ in per_entry.values()], axis=0)))
fig, ax = plt.subplots(figsize=(6.5, 4))


def plot_ecdf(values, **style):
    ordered = np.sort(values)
    ax.step(ordered, np.arange(1, len(ordered) + 1) / len(ordered), where="post", **style)


styles = ["-", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1, 1, 1))]  # one per entry of an occupant
for entry in per_entry:
    stored_steps = np.asarray(pool_embedded.step_embeddings[entry])[np.asarray(pool.valid[entry])]
    rank = int(np.sum(entry_owner[entries[entries < entry]] == entry_owner[entry]))
    plot_ecdf(
        stored_steps[:, component],
        color=colours[entry_owner[entry]],
        ls=styles[rank % len(styles)],
        lw=1.6,
        alpha=0.8,
        label=f"entry {entry} ({names[entry_owner[entry]]}), "
        f"D = {per_entry[entry][0][component]:.2f}",
    )
plot_ecdf(
    steps_of[kept, component], color="k", ls="--", lw=2, label="this test episode (occupant a)"
)
ax.set(
    xlabel=f"value of embedding component {component} (an LSTM hidden unit, unitless)",
    ylabel="share of valid steps ≤ value",
    title="ECDFs of one embedding component over valid steps",
)
ax.legend(fontsize=8)
plt.show()

# %% [markdown]
# The KS distance D of an entry is the largest vertical gap between its curve and the dashed one
# (its value is in the legend). The entry the rule picks traces a curve close to the dashed one (at
# D = 0 it lies right under it); entries of other habits are shifted. The decision rests on the
# median over all components, not on this one alone.

# %% [markdown]
# ## 4. Beside the POSHS
#
# The same occupants, the same number of training and test episodes, the same protocol: the
# POSHS of the experiments (`experiments.settings.experiment_poshs_config()`: readings on the
# home's grid, 24 pool slots, trained with its actions applied) with Experiment A's random stream
# for this seed. As the baseline, each occupant alone (no SHS) for `TEST_EPISODES` episodes, with
# Table 2's random stream. Both SHSs are scored as the experiments score them
# (`experiments.scores.identification_fields`), which we check against our own scoring.

# %%
from bayes_home.occupants import episode_metrics
from bayes_home.poshs import run_poshs
from bayes_home.simulation import simulate
from experiments.seeds import stream_seed
from experiments.settings import experiment_poshs_config

poshs = experiment_poshs_config()
run_poshs_jit = jax.jit(run_poshs, static_argnums=(2, 3, 4, 5))
poshs_result = run_poshs_jit(
    stream_key("poshs", SEED), occupants.params(), home, poshs, TRAIN_EPISODES, TEST_EPISODES
)
poshs_log = jax.tree.map(np.asarray, poshs_result.log)
poshs_training, poshs_testing = poshs_log.phase == 0, poshs_log.phase == 1
poshs_owner = map_entries_to_occupants(
    poshs_log.updated_entry[poshs_training],
    poshs_log.occupant[poshs_training],
    poshs.capacity,
    len(names),
)
poshs_predicted = mapped_labels(poshs_log.identified[poshs_testing], poshs_owner)
poshs_accuracy = np.mean(poshs_predicted == poshs_log.occupant[poshs_testing])

from experiments.scores import identification_fields


def experiments_prediction(log, capacity):
    """The test predictions of ``log`` as the experiments compute them (a batch of one seed)."""
    one_seed = jax.tree.map(lambda values: np.asarray(values)[None], log)
    fields = identification_fields(one_seed, capacity, len(names))
    return fields["predicted"][0][log.phase == 1]


np.testing.assert_array_equal(experiments_prediction(poshs_log, poshs.capacity), poshs_predicted)
np.testing.assert_array_equal(experiments_prediction(lstm_log, neural.capacity), lstm_predicted)

alone = episode_metrics(simulate(occupants, TEST_EPISODES, stream_seed("without_shs", SEED)))

rows = {
    "without SHS": (
        np.nan,
        np.nan,
        np.asarray(alone.reward).ravel(),
        np.asarray(alone.th_steps).ravel(),
    ),
    "POSHS": (
        poshs_accuracy,
        np.mean(poshs_predicted == NEW),
        poshs_log.occupant_reward[poshs_testing],
        poshs_log.th_steps[poshs_testing],
    ),
    "small LSTM": (
        lstm_accuracy,
        np.mean(lstm_predicted == NEW),
        lstm_log.occupant_reward[testing],
        lstm_log.th_steps[testing],
    ),
}
print(
    f"{'SHS':12s} {'accuracy':>8s} {'new':>6s} {'occupant reward':>22s} {'TH-setting steps':>16s}"
)
for name, (accuracy, new, reward, th_steps) in rows.items():
    spread = 1.96 * reward.std(ddof=1) / np.sqrt(len(reward))
    shares = ("—", "—") if np.isnan(accuracy) else (f"{accuracy:.2f}", f"{new:.2f}")
    print(
        f"{name:12s} {shares[0]:>8s} {shares[1]:>6s} {reward.mean():12.1f} ± {spread:4.1f} (95 %)"
        f" {th_steps.mean():16.1f}"
    )

# %% [markdown]
# Accuracy: the share of test episodes identified as the right occupant (through the entry
# mapping); "new": the share declared someone new, which counts as wrong. The occupant's reward
# per test episode (its comfort minus its effort of pressing buttons, over 140 steps) and the steps
# it spends setting TH say how much an SHS actually helps.

# %%
fig, (ax_accuracy, ax_gain) = plt.subplots(1, 2, figsize=(10, 3.8))
shs_names = ["POSHS", "small LSTM"]
ax_accuracy.bar(shs_names, [rows[n][0] for n in shs_names], color=["tab:green", "tab:purple"])
ax_accuracy.axhline(0.5, color="grey", ls=":", label="chance with 2 occupants")
ax_accuracy.set(
    ylim=(0, 1.05), ylabel="test identification accuracy", title="Who is home? (test episodes)"
)
ax_accuracy.legend(loc="lower right")
rewards = [rows[n][2] for n in rows]
ax_gain.bar(
    list(rows),
    [r.mean() for r in rewards],
    yerr=[1.96 * r.std(ddof=1) / np.sqrt(len(r)) for r in rewards],
    capsize=6,
    color=["grey", "tab:green", "tab:purple"],
)
low = min(r.mean() for r in rewards)
ax_gain.set(
    ylim=(low - 4, max(r.mean() for r in rewards) + 2),
    ylabel="occupant reward per test episode",
    title="Occupant's reward (95 % intervals)",
)
fig.tight_layout()
plt.show()

# %% [markdown]
# The left panel asks who is home, the right what the SHS is worth to the occupant: each SHS's
# gain is the gap between its bar and the grey one. An SHS can help the occupant while
# identifying poorly (it acts on its Q-values, not on its identification), and the reward gaps
# are a few points out of about 290, because an SHS can save at most the occupant's few presses
# per episode.

# %% [markdown]
# What this run can show: the whole machinery working end to end on a laptop, a training curve,
# embeddings you can look at, KS decisions you can recompute, and a first comparison on one
# seed. What it cannot: a network of `LSTM_HIDDEN` hidden units is not the paper's 175, the
# test suite's small run trains for a few episodes where the paper trains for 175, and one seed
# says little. Because every test episode of an (occupant,
# outfit) pair is the same history, the test accuracy moves in large jumps: a whole outfit's
# episodes are right or wrong together. Rerun this notebook with another `SEED` or another
# `TRAIN_EPISODES` and the network's accuracy can change a lot; the POSHS's changes far less.
# The experiments therefore report means over 5 seeds with 95 % intervals. For the real
# comparison run Experiment B (LSTM) and Experiment C (Transformer):
#
# ```
# bayes-home reproduce exp-b --seeds 5      # Table 1's LSTM columns, Table 2, Figs. 4 and 5a
# bayes-home reproduce exp-c --seeds 5      # the same for the Transformer
# ```
#
# The README's "Experiments B and C results" lists what they measured with the paper-sized
# networks: with two occupants the LSTM's test accuracy was 0.92 (the POSHS's 1.00 in Experiment
# A), falling to 0.54 with five. The LSTM gained the occupant 60–66 % of what an SHS that knows
# who is home gains, the Transformer 79–84 % and the POSHS 80–90 %.

# %% [markdown]
# ## Exercises
#
# 1. **The significance level.** The logged novelty score of a test episode is −log10 of its
#    largest p-value against the pool, so the episode is declared new at level α exactly when
#    10^(−score) ≤ α. With the trained LSTM and its pool as they are, plot the share of test
#    episodes declared new and the accuracy for α from 1e-30 to 0.9 (log scale), and check that
#    α = 0.18 gives the decisions above. Why can the accuracy only fall as α grows? (The pool was
#    built in training with α = 0.18; another α there would also change the pool.)

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 1
best_p = 10.0 ** -np.asarray(decisions.score, np.float64)  # the largest p-value of each episode
alphas = np.logspace(-30, np.log10(0.9), 200)
declared = best_p[None, :] <= alphas[:, None]  # (α, episode)
np.testing.assert_array_equal(best_p <= neural.significance, np.asarray(decisions.is_new))
closest_owner = entry_owner[np.asarray(decisions.closest)]  # the answer when not declared new
accuracy_at = np.mean(~declared & (closest_owner == true_test)[None, :], axis=1)

fig, ax = plt.subplots(figsize=(6.5, 3.8))
ax.semilogx(alphas, declared.mean(1), label="share declared new")
ax.semilogx(alphas, accuracy_at, label="accuracy")
ax.axvline(neural.significance, color="grey", ls=":", label=f"α = {neural.significance}")
ax.set(
    xlabel="significance level α",
    ylabel="share of test episodes",
    title="Test decisions of the trained LSTM against α",
)
ax.legend()
plt.show()
print(f"median of the largest p-values: {np.median(best_p):.1e}")

# %% [markdown]
# A larger α rejects more easily: an episode is new as soon as *every* stored entry gives p ≤ α.
# The closest entry does not depend on α, so an episode that is not declared new gets the same
# answer at every α, and each one declared new is counted wrong: accuracy can only fall as α
# grows. The curves jump where the episodes' largest p-values lie. With over a hundred valid
# steps per sample (printed in section 3) a KS test notices small shifts, so these p-values tend
# to be either tiny or close to 1, and α matters over a narrow range only, if at all.

# %% [markdown]
# 2. **The Transformer's cache.** Swap the LSTM for the Transformer in the cache check of
#    section 1: build a small `TransformerQNetwork` (width 24, 3 heads, feed-forward 48), check
#    that stepping it through the same 20 random steps gives the Q-values of reading them all at
#    once, and count the numbers each network's cache holds. Which cache depends on how long an
#    episode can be, and what does that say about what each network can look back at?

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 2
small_transformer = TransformerQNetwork(key, width=24, heads=3, feedforward=48)
whole_transformer = apply(small_transformer, features)
transformer_cache, stepped = small_transformer.init_cache(), []
for position, x in enumerate(features):
    transformer_cache, q_values = step_once(small_transformer, transformer_cache, position, x)
    stepped.append(q_values)
np.testing.assert_allclose(np.stack(stepped), whole_transformer.q_values, atol=1e-5)
print("Transformer: stepping with a cache gives the Q-values of the whole sequence")
for name, cache in (("LSTM", small_lstm.init_cache()), ("Transformer", transformer_cache)):
    shapes = " + ".join(str(tuple(part.shape)) for part in cache)
    print(f"{name:11s} cache: {shapes} = {sum(part.size for part in cache):,} numbers")

# %% [markdown]
# The LSTM squeezes everything it has seen into its hidden and cell state (the two vectors printed
# above), whatever the episode's length. The Transformer keeps a key and a value for every step so
# far, with room for the 140 steps of the episode timer, and each new step can attend directly to
# any of them. To train the Transformer as a smart home, put this network in `small_init`'s place,
# use Experiment C's settings (`default_config("transformer").neural`, α = 0.11) and rerun section
# 2; `bayes-home reproduce exp-c` runs the paper-sized one.

# %% [markdown]
# 3. **The paper's KS test.** Recompute the test decisions with `embedding_samples =
#    "components"`: the final embedding's components as one sample against the stored one's.
#    What are the p-values between an episode and the entries of the *other* occupant, and what
#    does that do to the decisions?

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 3
import dataclasses

paper_test = dataclasses.replace(neural, embedding_samples="components")
decided = decide(paper_test, network, pool, settled, valid)
labels = np.where(np.asarray(decided.is_new), NEW, np.asarray(decided.closest))
predicted = mapped_labels(labels, entry_owner)
print(
    f"components: declared new {np.mean(labels == NEW):.2f},"
    f" accuracy {np.mean(predicted == true_test):.2f} (steps: {lstm_accuracy:.2f})"
)
for entry in np.flatnonzero(active & (entry_owner == 1)):  # the entries of occupant b
    _, p_other = ks_two_sample(final[episode], np.asarray(pool_embedded.embedding)[entry])
    print(
        f"test episode {episode} (occupant a) against entry {entry} (b): p = {float(p_other):.2f}"
    )

# %% [markdown]
# Two bags of `LSTM_HIDDEN` hidden-unit values tend to have much the same spread whoever was home,
# so the p-values against the other occupant's entries are far above α: the test hardly ever says
# "someone else", and a newcomer would be merged into a known occupant. The closest entry (the
# smallest D between the two bags) may still be the right one, as it is for some episodes here, but
# the test never looks at which component is which. Run in training, with the pool built by this
# test, the README measured both occupants merged into one entry in 4 of 5 seeds.
