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
# # The POSHS end to end
#
# The POSHS (partially observable smart home system) is the paper's controller. It never sees
# who is home, yet it sets temperature and humidity (TH) for them. This notebook puts its parts
# together, runs a small Experiment A from Python, and looks at what the trained controller
# holds.
#
# **What you will learn**
#
# - the POSHS's parts: the pool of known occupants, the belief over the pool during an
#   episode, new-occupant detection when the episode ends, and the per-entry Q-tables that
#   Algorithm 3 updates with rewards weighted by the belief;
# - the expected-gain acting rule: press a button for the occupant when the belief-weighted
#   chance that they would press it is above 1/2, and why the line sits at 1/2;
# - how to run Experiment A's protocol (training episodes, then test episodes) with the public
#   functions `run_poshs` and `run_protocol`, for N = 2 and N = 3 occupants;
# - how to score identification beside the identification oracle, and reward beside the home
#   without an SHS and the oracle SHS that knows who is home (the gain share);
# - how to look inside the trained pool: its entries, who each one serves, and where an entry
#   would press a button.
#
# It builds on notebook 01 (the home, PMV comfort and the occupants), 03 (the online belief
# filter) and 04 (new-occupant detection). Here they are parts of one controller.

# %% tags=["parameters"]
SEED = 0  # experiment seed (integer): trains the occupants; seeds the POSHS, oracle, no-SHS draws
OCCUPANT_COUNTS = (2, 3)  # numbers of occupants N to run (occupants): a, b; then a, b, c
TRAIN_EPISODES = 150  # POSHS training episodes, a random occupant each (episodes; paper: 150)
TEST_EPISODES = 50  # test episodes per occupant, also without SHS and for the oracle (episodes)
EXTRA_SEED = 1  # exercise 3: another seed for the POSHS's own draws (integer)

# %%
import warnings
from pathlib import Path

warnings.filterwarnings("ignore", message="IProgress not found")  # tqdm's note on ipywidgets
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from bayes_home.config import HomeConfig
from bayes_home.home import SHS_ACTIONS, SHS_NONE

# Keep even JAX's small compiled programs in its disk cache, when the runner gives one
# (notebooks/execute.py does), so that a second run of this notebook skips compiling them.
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
OCCUPANT_CACHE = Path("cache")  # trained occupants shared by the course's notebooks
LETTERS = "abcde"
home = HomeConfig()
grid = home.grid

# %% [markdown]
# ## 1. The parts of the POSHS
#
# The POSHS keeps a **pool**: one entry per occupant it believes it has met. An entry holds
#
# - a TH preference: the mean and standard deviation of the temperature and humidity the
#   occupant settles on, for each of the three activities (12 numbers, the "12d" preference);
# - a Q-table over (activity, T, H) × 5 SHS actions (`incT`, `decT`, `incH`, `decH`, `none`);
# - counts of which button its occupant pressed at each (activity, T, H).
#
# One episode of the POSHS goes like this:
#
# 1. **Belief.** At the start the belief is uniform over the known entries. After each step
#    where the occupant keeps the TH (`continue` or `leave`), the reading updates the belief by
#    Bayes' rule (notebook 03). While the occupant is pressing buttons, the belief stays put.
# 2. **Acting.** At each step, before the occupant moves, the POSHS may press a button for
#    them (the rule below).
# 3. **New occupant?** When the episode ends, the episode's own preference is compared with
#    every entry by the Jensen–Shannon divergence (notebook 04). Above the threshold
#    τ = 0.13 the episode gets a new entry; otherwise it is blended into the closest entry.
# 4. **Learning.** Every entry's Q-table is updated from the episode's steps, with the reward
#    scaled by the belief that entry had at that step (the paper's Algorithm 3), and the
#    occupant's presses are added to the counts of the entry the episode was matched to.
#
# The SHS's reward is 0 when it pressed the button the occupant pressed (or `none` when they
# pressed nothing) and −1 otherwise. Algorithm 3's update of entry i at a step with belief
# b(i) is
#
# $$Q_i(o_t, a_t) \leftarrow (1-\alpha)\,Q_i(o_t, a_t) + \alpha\,[\,r_t\, b_t(i) + \gamma \max_{a'}
# Q_i(o_{t+1}, a')\,],\qquad \alpha = 0.05,\ \gamma = 0.98.$$
#
# `q_update` does it for every entry at once. Two entries, a belief of 0.75 / 0.25, and a
# wrong press (reward −1) at activity 0, T index 3, H index 4. The first visit of a table cell
# takes the target whole (a choice of this project: an untried action has no value yet):

# %%
from bayes_home.poshs import q_update

tables = (2, 3, grid.n_temperatures, grid.n_humidities, 5)
q, visits = jnp.zeros(tables), jnp.zeros(tables, jnp.int32)
here, there = (0, 3, 4), (0, 4, 4)  # (activity, T index, H index) before and after the step
belief = jnp.array([0.75, 0.25])
incT = SHS_ACTIONS.index("incT")
q, visits = q_update(q, visits, here, incT, -1.0, belief, there, False, 0.05, 0.98)
print("after a wrong press:", np.asarray(q[:, 0, 3, 4, incT]))
q, visits = q_update(q, visits, here, incT, 0.0, belief, there, False, 0.05, 0.98)
print("after a right press:", np.asarray(q[:, 0, 3, 4, incT]))
np.testing.assert_allclose(q[:, 0, 3, 4, incT], 0.95 * -np.array([0.75, 0.25]), rtol=1e-6)

# %% [markdown]
# The entry the belief trusted more took most of the blame: −0.75 against −0.25. The second
# update, a right press (reward 0), moved each value 5 % of the way back to 0. That is how
# every entry learns from every episode, in proportion to how much the POSHS thought the
# occupant was that entry's.
#
# ### When to press: the expected gain
#
# The paper's POSHS acts on the belief-weighted Q-values. This project's default POSHS still
# learns them, but acts on a quantity it can read more directly: the chance that the occupant
# would press a button here (exercise 1 compares the two). For entry i, `press_probabilities`
# turns the counts of what its occupant pressed at this (activity, T, H) into probabilities,
# with a fifth of an imaginary press of each of the 5 actions (a Dirichlet prior of total
# weight 1, so an unseen state gives 1/5 each). The belief mixes the entries:
# p(a) = Σ_i b(i) P_i(a).
#
# Pressing button a for the occupant pays off when they would have pressed it: it saves them
# one press (their effort costs 1 reward). When they would not have, it costs them about a
# press: they undo it, or they live with a TH they did not choose. So the expected gain is
# p · 1 − (1 − p) · 1, positive exactly when p > 1/2. With a dearer wrong move the line moves up:
# p > cost / (saving + cost).

# %%
from bayes_home.shs import press_threshold

print("threshold, saving 1 and cost 1:", press_threshold(1.0, 1.0))
print("threshold, saving 1 and cost 2:", press_threshold(1.0, 2.0))
assert press_threshold(1.0, 1.0) == 0.5
np.testing.assert_allclose(press_threshold(1.0, 2.0), 2 / 3)

p = np.linspace(0, 1, 101)
fig, ax = plt.subplots(figsize=(6, 3.2), layout="constrained")
for cost in (1.0, 2.0):
    ax.plot(p, p * 1.0 - (1 - p) * cost, label=f"wrong move costs {cost:g}")
    ax.axvline(press_threshold(1.0, cost), color="grey", lw=0.8, ls=":")
ax.axhline(0, color="black", lw=0.8)
ax.set_xlabel("p: chance the occupant would press this button")
ax.set_ylabel("expected gain of pressing\n(occupant reward)")
ax.set_title("Pressing for the occupant pays past the dotted line")
ax.legend()
plt.show()

# %% [markdown]
# The gain line crosses zero at p = 1/2 when a wrong move costs as much as a press saves,
# and at 2/3 when it costs twice as much.
#
# How many sightings does an entry need before it presses? Its press probabilities start from
# a prior of total weight 1: a fifth of an imaginary press per button. Trained occupants do one
# thing in a state, and their counts are far more probable under this sparse prior than under
# Laplace's one imaginary press per button (weight 5). One press of `incT` gives
# p = (1 + 0.2) / (1 + 1) = 0.6: enough. Had the occupant also once left TH alone there,
# p = 1.2 / 3 = 0.4: it waits. Under Laplace's prior it would take four presses, 5/9:

# %%
from bayes_home.shs import press_probabilities
from experiments.settings import experiment_poshs_config

prior = experiment_poshs_config().press_prior  # total weight of the imaginary presses: 1
threshold = press_threshold(1.0, 1.0)
once = jnp.zeros(5).at[incT].set(1)
seen = {"incT once": once, "incT once, TH left alone once": once.at[SHS_NONE].set(1)}
for name, counts in seen.items():
    p_incT = press_probabilities(counts, prior)[incT]
    print(f"{name}: p(incT) = {p_incT:.3f}, press? {p_incT > threshold}")
for times in (3, 4):
    p_incT = press_probabilities(jnp.zeros(5).at[incT].set(times), 5.0)[incT]
    print(
        f"Laplace's prior, incT {times} times: p(incT) = {p_incT:.3f}, press? {p_incT > threshold}"
    )
assert press_probabilities(seen["incT once"], prior)[incT] > threshold
assert not press_probabilities(seen["incT once, TH left alone once"], prior)[incT] > threshold
assert not press_probabilities(jnp.zeros(5).at[incT].set(3), 5.0)[incT] > threshold

# %% [markdown]
# Mixing by the belief has a useful side. At an episode's start, at 18 °C, every occupant in
# this home is cold and presses `incT`. Then the POSHS can press while its belief is still
# split 50 / 50. Where the entries disagree, the mixed chance drops and it waits:

# %%
from bayes_home.shs import gain_expected

decT = SHS_ACTIONS.index("decT")
wants_incT = press_probabilities(jnp.zeros(5).at[incT].set(20), prior)
wants_decT = press_probabilities(jnp.zeros(5).at[decT].set(20), prior)
split = jnp.array([0.5, 0.5])
for name, entries in (("agree", [wants_incT, wants_incT]), ("disagree", [wants_incT, wants_decT])):
    mixed = split @ jnp.stack(entries)
    best = int(jnp.argmax(mixed.at[SHS_NONE].set(-1.0)))
    print(
        f"entries {name}: p({SHS_ACTIONS[best]}) = {mixed[best]:.2f}, press: "
        f"{bool(gain_expected(mixed[best], best, threshold))}"
    )
assert gain_expected((split @ jnp.stack([wants_incT, wants_incT]))[incT], incT, threshold)
assert not gain_expected((split @ jnp.stack([wants_incT, wants_decT]))[incT], incT, threshold)

# %% [markdown]
# One more rule keeps it polite: once the occupant undoes one of the SHS's presses in an
# episode, the SHS stops pressing until the episode ends.
#
# ## 2. A small Experiment A from Python
#
# Experiment A has three stages, per number of occupants N:
#
# 1. train the occupants alone (350 episodes each), then freeze them;
# 2. train the POSHS for `TRAIN_EPISODES` episodes, a random occupant home each time;
# 3. test it on `TEST_EPISODES` episodes per occupant, its pool and Q-tables frozen.
#
# The experiments' POSHS (`experiment_poshs_config`) reads TH as points of the home's grid. It
# has 24 pool slots and acts by the expected gain, also during training: its entries then
# learn the TH their occupants settle on while it is acting. Its settings:

# %%
poshs_config = experiment_poshs_config()
for name in ("capacity", "rule", "tau", "acting", "shadow_training", "readings", "press_prior"):
    print(f"{name:16} {getattr(poshs_config, name)}")

# %% [markdown]
# The occupants come from the course's cache in `cache/` beside the notebooks (trained on first
# use, about 25 s for a pair), with the experiment seed. `run_poshs` is the whole protocol. It
# is one pure JAX function, compiled once per shape with `jax.jit`. The home's config, the
# POSHS's config and the episode counts are static arguments. Each random stream is drawn
# from the seed as `reproduce exp-a` draws it (`experiments.seeds`).

# %%
from bayes_home.config import OccupantSpec, SimulationConfig
from bayes_home.occupants import cached_occupants
from bayes_home.poshs import run_poshs
from experiments.seeds import stream_key

run = jax.jit(run_poshs, static_argnums=(2, 3, 4, 5))


def household(n):
    """The first n of the paper's occupants a…e, trained from SEED (shared through the cache)."""
    config = SimulationConfig(occupants=tuple(OccupantSpec.paper(x) for x in LETTERS)[:n])
    return cached_occupants(SEED, config, OCCUPANT_CACHE)


occupants, results = {}, {}
for n in OCCUPANT_COUNTS:
    occupants[n] = household(n)
    results[n] = run(
        stream_key("poshs", SEED),
        occupants[n].params(),
        home,
        poshs_config,
        TRAIN_EPISODES,
        TEST_EPISODES,
    )
    log = results[n].log
    print(
        f"N = {n}: {log.phase.shape[0]} episodes ({TRAIN_EPISODES} training, "
        f"{int((log.phase == 1).sum())} test), {int(results[n].state.active.sum())} pool entries"
    )

# %% [markdown]
# The result is a `ProtocolResult`. Its `log` is an `EpisodeLog` with one row per episode,
# training first. Each row holds who was home (ground truth, for scoring only), the entry
# identified, whether the episode was declared new, the belief after every step, the TH and
# the actions. Its `state` is the final pool.
#
# `run_poshs` is `run_protocol` with the POSHS built by `make_poshs`. Any controller on the
# `bayes_home.shs.Shs` interface runs through the same protocol (the README's "Add your own
# controller").
#
# ## 3. Who is home? Identification at test
#
# The pool's entries are discovered in order and carry no names. Each entry is therefore
# mapped to the true occupant whose *training* episodes it matched most. A test episode is
# right when its identified entry maps to the occupant who was home. Declared new, it counts
# as wrong. `identification_fields` does that mapping as the experiments do.
#
# The yardstick is the **identification oracle** (`experiments.oracle`). It knows each
# occupant's true TH distribution under each of their outfits, fitted on the same test
# episodes, and picks the occupant with the highest exact posterior. Its errors come only from
# occupants whose habits overlap.


# %%
import pandas as pd
from IPython.display import display

from experiments.metrics import NEW, accuracy_per_occupant
from experiments.oracle import oracle_identify, oracle_preferences
from experiments.scores import identification_fields
from models import EpisodeBatch


def numpy_log(result):
    return jax.tree.map(np.asarray, result.log)


def oracle_on_test(log, n, n_levels):
    """The identification oracle on the test episodes: (predicted occupant, beliefs per step)."""
    test = log.phase == 1
    episodes = EpisodeBatch(
        activity=log.activity[test],
        temperature=log.temperature[test],
        humidity=log.humidity[test],
        mask=log.valid[test],
    )
    personas = log.occupant[test] * n_levels + log.clothing[test]  # one row per outfit
    filter_config = poshs_config.for_home(home).filter  # the POSHS's own readings on the grid
    preferences = oracle_preferences(episodes, personas, n * n_levels, config=filter_config)
    return oracle_identify(preferences, episodes, filter_config, n_levels)


def identification(log, n):
    """(mean test accuracy over occupants, entry -> occupant mapping) of one POSHS run."""
    seeded = jax.tree.map(lambda a: a[None], log)  # the scoring functions take a seed axis
    fields = identification_fields(seeded, poshs_config.capacity, n)
    test = log.phase == 1
    accuracy = accuracy_per_occupant(log.occupant[test], fields["predicted"][0][test], n)
    return accuracy.mean(), fields["entry_to_occupant"][0]


scores = {}
for n in OCCUPANT_COUNTS:
    log = numpy_log(results[n])
    test = log.phase == 1
    accuracy, mapping = identification(log, n)
    oracle_predicted, oracle_beliefs = oracle_on_test(log, n, occupants[n].config.clothing_levels)
    scores[n] = {
        "mapping": mapping,
        "accuracy": accuracy,
        "oracle accuracy": accuracy_per_occupant(log.occupant[test], oracle_predicted, n).mean(),
        "declared new": (log.identified[test] == NEW).mean(),
        "oracle beliefs": oracle_beliefs,
    }
display(
    pd.DataFrame({n: {k: v for k, v in s.items() if np.ndim(v) == 0} for n, s in scores.items()})
    .T.rename_axis("N")
    .round(3)
)

# %% [markdown]
# Read the table against the README's Experiment A results over 5 seeds: at N = 2 both reach
# 1.00; at N = 3 both are about 0.91. Adding occupants makes identification harder for the
# oracle too. One seed and a few test episodes per occupant can easily land a few hundredths
# above or below those means.
#
# Two facts about how the POSHS identifies, checked on the log: the identified entry is the
# one with the highest final belief (unless the episode was declared new), and the belief
# stays uniform over the known entries until the first reading of a settled TH (the first
# `continue` or `leave`).

# %%
for n in OCCUPANT_COUNTS:
    log, pool = numpy_log(results[n]), results[n].state
    test = log.phase == 1
    known = ~log.declared_new[test]
    final = log.belief[test][:, -1]  # belief after the last step (unchanged after the end)
    assert (log.identified[test][known] == final[known].argmax(1)).all()
    first_reading = log.valid[test].argmax(1)  # step of each test episode's first reading
    before = np.arange(log.valid.shape[1])[None, :] < first_reading[:, None]
    uniform = np.asarray(pool.active) / np.asarray(pool.active).sum()
    waiting = log.belief[test][before]  # beliefs after the steps before the first reading
    np.testing.assert_allclose(waiting, np.broadcast_to(uniform, waiting.shape), atol=1e-6)
    print(
        f"N = {n}: the first reading comes at step {first_reading.min()}–{first_reading.max()}; "
        f"until then the belief is {uniform.max():.3f} on each of {int(pool.active.sum())} entries"
    )

# %% [markdown]
# Now the belief in the true occupant step by step, averaged over the test episodes: the sum of
# the belief over the entries mapped to the occupant who was home, for the POSHS and the
# oracle.

# %%
fig, axes = plt.subplots(
    1,
    len(OCCUPANT_COUNTS),
    figsize=(5.2 * len(OCCUPANT_COUNTS), 3.6),
    squeeze=False,
    sharey=True,
    layout="constrained",
)
for ax, n in zip(axes[0], OCCUPANT_COUNTS, strict=True):
    log = numpy_log(results[n])
    test = log.phase == 1
    owns = scores[n]["mapping"][None, :] == log.occupant[test][:, None]  # (episodes, entries)
    poshs_true = (log.belief[test] * owns[:, None, :]).sum(-1).mean(0)
    oracle_true = np.take_along_axis(
        scores[n]["oracle beliefs"], log.occupant[test][:, None, None], -1
    )[..., 0].mean(0)
    ax.plot(poshs_true, label="POSHS (entries of the true occupant)")
    ax.plot(oracle_true, ls="--", label="identification oracle")
    ax.axhline(1 / n, color="grey", lw=0.8, ls=":", label=f"chance, 1/{n}")
    ax.set_xlabel("step of the test episode")
    ax.set_title(f"N = {n} occupants")
    ax.set_ylim(0, 1.05)
    ax.legend(loc="lower right", fontsize=8)
axes[0, 0].set_ylabel("mean belief in the true occupant")
fig.suptitle("Belief in whoever is home, over the steps of test episodes")
plt.show()

# %% [markdown]
# Where the two curves coincide, the POSHS's solid line is hidden under the oracle's dashed one.
# Both curves start near 1/N. The POSHS spreads its belief evenly over its entries, and each
# occupant holds about 1/N of them (one per outfit, section 5). Nothing moves during the first
# few steps, while the occupant presses buttons from 18 °C to a comfortable TH: only settled
# readings count. Then the belief jumps towards the true occupant. It steps up again at the
# start of each new activity, around steps 40 and 80, when readings of another habit come in.
# Where a curve stays below 1, some occupants' habits overlap, and they fool the oracle too.
#
# ## 4. What the occupant gets: reward with and without the SHS
#
# Identification is a means. The point is the occupant's reward: it is higher when the SHS
# saves them presses, and lower when it pushes them off their comfort. Three homes, each with
# the same frozen occupants:
#
# - **without SHS**: each occupant alone, `TEST_EPISODES` episodes (`simulate`);
# - **POSHS**: the test episodes above;
# - **oracle SHS** (`bayes_home.oracle_shs`): it knows who is home, their outfit and their
#   frozen policy, and presses whatever they would press next. It is the ceiling of what an
#   SHS can do.
#
# The **gain share** is (POSHS − without) / (oracle − without): the part of the possible gain
# that the POSHS gets. TH-setting steps are the steps the occupant spends pressing buttons.

# %%
from bayes_home.occupants import episode_metrics
from bayes_home.oracle_shs import run_oracle_shs
from bayes_home.simulation import simulate
from experiments.seeds import stream_seed

run_oracle = jax.jit(run_oracle_shs, static_argnums=(2, 3, 4, 5))
rewards = {}


def gain_share(n, reward):
    """(reward − without SHS) / (oracle SHS − without SHS), with N = n occupants."""
    without = rewards[n]["without SHS"]["reward"]
    return (reward - without) / (rewards[n]["oracle SHS"]["reward"] - without)


for n in OCCUPANT_COUNTS:
    alone = episode_metrics(simulate(occupants[n], TEST_EPISODES, stream_seed("without_shs", SEED)))
    oracle = numpy_log(
        run_oracle(
            stream_key("oracle_shs", SEED), occupants[n].params(), home, None, 1, TEST_EPISODES
        )
    )
    log = numpy_log(results[n])
    rows = {
        "without SHS": (np.asarray(alone.reward), np.asarray(alone.th_steps)),
        "POSHS": (log.occupant_reward[log.phase == 1], log.th_steps[log.phase == 1]),
        "oracle SHS": (
            oracle.occupant_reward[oracle.phase == 1],
            oracle.th_steps[oracle.phase == 1],
        ),
    }
    rewards[n] = {
        name: {
            "reward": np.float64(r).mean(),
            "reward se": np.float64(r).std() / np.sqrt(r.size),
            "TH steps": np.float64(s).mean(),
        }
        for name, (r, s) in rows.items()
    }
    gain = rewards[n]["POSHS"]["reward"] - rewards[n]["without SHS"]["reward"]
    ceiling = rewards[n]["oracle SHS"]["reward"] - rewards[n]["without SHS"]["reward"]
    rewards[n]["gain share"] = gain / ceiling
    th_text = ", ".join(f"{name} {rewards[n][name]['TH steps']:.1f}" for name in rows)
    print(
        f"N = {n}: POSHS gain {gain:+.2f}, oracle gain {ceiling:+.2f}, share {gain / ceiling:.2f}; "
        f"TH-setting steps per episode: {th_text}"
    )

# %%
labels = ["without SHS", "POSHS", "oracle SHS"]
width = 0.26
fig, (ax_reward, ax_steps) = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
for j, name in enumerate(labels):
    x = np.arange(len(OCCUPANT_COUNTS)) + (j - 1) * width
    ax_reward.bar(
        x,
        [rewards[n][name]["reward"] for n in OCCUPANT_COUNTS],
        width,
        yerr=[rewards[n][name]["reward se"] for n in OCCUPANT_COUNTS],
        label=name,
    )
    ax_steps.bar(x, [rewards[n][name]["TH steps"] for n in OCCUPANT_COUNTS], width, label=name)
for ax in (ax_reward, ax_steps):
    ax.set_xticks(np.arange(len(OCCUPANT_COUNTS)), [f"N = {n}" for n in OCCUPANT_COUNTS])
means = [rewards[n][name]["reward"] for n in OCCUPANT_COUNTS for name in labels]
ax_reward.set_ylim(np.floor(min(means)) - 3, np.ceil(max(means)) + 2)  # not from 0: see below
ax_reward.set_ylabel("occupant reward per test episode")
ax_reward.set_title("Reward (bars: ± 1 s.e. over test episodes)")
ax_steps.set_ylabel("TH-setting steps per episode")
ax_steps.set_title("Steps the occupant spends pressing buttons")
ax_reward.legend(loc="upper left", fontsize=8)
fig.suptitle(f"One seed, {TEST_EPISODES} test episodes per occupant")
plt.show()

# %% [markdown]
# The reward axis does not start at 0: every home earns most of its reward from comfort, and an
# SHS can only change the few reward points the presses cost, so the bars' tops are what to
# compare. The oracle SHS takes over most of the pressing: the occupant is left with about three
# TH-setting steps per episode instead of seven or eight. Those three are not wasted moves: in
# one step both may press, the SHS first and then the occupant, who is still not comfortable.
# With the default settings (150 training episodes) the POSHS gets most of the way, with a gain
# share of about 0.9, as in the README's Table 2 (0.80–0.91 over 5 seeds). After only a few
# dozen training episodes (the test suite's small run) it presses less, since an entry presses
# only where it has seen its occupant press. The presses the POSHS leaves to the occupant are mostly
# the last ones before the occupant's own TH (section 5).
#
# Three facts of the figure are checked on every run: the oracle SHS raises the reward over
# the home without an SHS, and both SHSs save the occupant TH-setting steps.

# %%
for n in OCCUPANT_COUNTS:
    r = rewards[n]
    assert r["oracle SHS"]["reward"] > r["without SHS"]["reward"]
    assert r["POSHS"]["TH steps"] < r["without SHS"]["TH steps"]
    assert r["oracle SHS"]["TH steps"] < r["without SHS"]["TH steps"]

# %% [markdown]
# **What a small run can and cannot show.** One seed means one set of trained occupants and one
# sequence of who is home. The error bars above only say how much the test episodes of this
# seed vary; they say nothing of another seed, where the occupants learnt other habits. With a
# handful of test episodes even those bars are wide next to a gain of 3–5 reward. The claims of
# the README
# (Table 2's gain shares 0.80–0.90 with intervals, identification within 0.003 of the oracle at
# N = 2 and 3) come from 5 seeds with 50 test episodes each:
#
# ```sh
# bayes-home reproduce exp-a --seeds 5   # Table 1: identification, the oracle, Figs. 2–3
# bayes-home reproduce exp-b --seeds 5   # Table 2 and Fig. 4: rewards, TH steps, gain shares
# ```
#
# ## 5. Inside the pool
#
# The final pool is `results[n].state`, a `PoolState`. How many entries did training make, and
# whom does each serve? Count, per entry, the training episodes it was matched to, by occupant
# and by outfit (the occupant's clothing level that day: 0, 1, 2 = lighter, usual, warmer).

# %%
from experiments.metrics import map_entries_to_occupants

n = OCCUPANT_COUNTS[-1]
log, pool = numpy_log(results[n]), jax.tree.map(np.asarray, results[n].state)
training = log.phase == 0
n_levels = occupants[n].config.clothing_levels
votes = np.zeros((poshs_config.capacity, n, n_levels), int)
np.add.at(votes, (log.updated_entry[training], log.occupant[training], log.clothing[training]), 1)
entries = np.flatnonzero(pool.active)
owner = map_entries_to_occupants(
    log.updated_entry[training], log.occupant[training], poshs_config.capacity, n
)
table = pd.DataFrame(
    {
        "episodes": votes[entries].sum((1, 2)),
        "serves most": [LETTERS[owner[e]] for e in entries],
        "share": (votes[entries].sum(2).max(1) / votes[entries].sum((1, 2))).round(2),
        "outfit most": [int(votes[e, owner[e]].argmax()) for e in entries],
        **{f"T activity {k} (°C)": pool.mean[entries, k, 0].round(1) for k in range(3)},
    },
    index=pd.Index(entries, name="entry"),
)
print(f"N = {n}: {len(entries)} entries, for {n} occupants × {n_levels} outfits")
display(table)

# %% [markdown]
# Each entry holds mostly one occupant, and usually one outfit: a lighter outfit settles about
# 1 °C warmer, and on the home's 1 °C grid that is a different habit. So the pool keeps about
# one entry per occupant and outfit, and the belief starts spread over all of them. Every entry
# was created by a training episode that the rule declared new (at test the pool is frozen).
# The memory the pool spends is the Q-tables: 3 × 15 × 9 × 5 = 2,025 values per entry (3
# activities, 15 temperatures, 9 humidities, 5 actions), 10,125 for five entries as in the
# paper.

# %%
from bayes_home.poshs import parameter_count

declared_new = int(log.declared_new[training].sum())
assert len(entries) == min(poshs_config.capacity, declared_new)
assert parameter_count(5, home) == 10_125
print(
    f"{declared_new} training episodes declared new -> {len(entries)} entries; "
    f"Q-table values: {parameter_count(len(entries), home):,}"
)

# %% [markdown]
# Where would an entry press a button? Take the busiest entry of occupant a and of occupant b
# (the most training episodes). The map below shows, at activity 0 and every (T, H), the
# highest press probability over the four buttons. A label names the button wherever that
# probability is above 1/2: there the SHS would press it if all the belief were on that entry.
# The circle marks the entry's preferred temperature for the activity.

# %%
activity = 0
symbols = {"incT": "+T", "decT": "−T", "incH": "+H", "decH": "−H"}
busiest = votes.sum((1, 2))  # training episodes matched to each entry
chosen = [int(max(entries[owner[entries] == i], key=lambda e: busiest[e])) for i in range(2)]
fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True, layout="constrained")
for ax, entry in zip(axes, chosen, strict=True):
    probs = np.asarray(press_probabilities(pool.presses[entry, activity], prior))  # (T, H, 5)
    best = probs[..., :SHS_NONE].argmax(-1)
    top = probs[..., :SHS_NONE].max(-1)
    image = ax.imshow(
        top.T,
        origin="lower",
        aspect="auto",
        vmin=0,
        vmax=1,
        cmap="viridis",
        extent=(
            grid.temperatures[0] - 0.5,
            grid.temperatures[-1] + 0.5,
            grid.humidities[0] - 2.5,
            grid.humidities[-1] + 2.5,
        ),
    )
    for ti, t in enumerate(grid.temperatures):
        for hi, h in enumerate(grid.humidities):
            if top[ti, hi] > threshold:
                ax.text(
                    t,
                    h,
                    symbols[SHS_ACTIONS[best[ti, hi]]],
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="white",
                )
    preferred = pool.mean[entry, activity]  # (T °C, H %RH)
    ax.plot(*preferred, "o", mfc="none", mec="white", ms=14, label="preferred TH")
    ax.set_title(f"entry {entry} (occupant {LETTERS[owner[entry]]}), activity {activity}")
    ax.set_xlabel("temperature T (°C)")
axes[0].set_ylabel("relative humidity H (%RH)")
axes[0].legend(loc="upper left", fontsize=8, facecolor="0.35", labelcolor="white")
fig.colorbar(image, ax=axes, label="highest press probability")
plt.show()

# %% [markdown]
# An entry knows only the states where its occupant acted. Here that is a short strip at
# 50 %RH (the start humidity, which the occupants hardly touch). It runs from where the
# activity began (18 °C, or wherever the previous activity left the room) up to the preferred
# temperature. There the cell turns dark: the occupant keeps that TH, so `none` takes the
# probability. Occupant a, with the lower metabolic rate, climbs further. Everywhere else the map
# sits at the prior's 1/5, and the entry would never press.
#
# Finally, the rule of section 1 is all there is to acting at test. Replay one test episode
# with the trained pool (`plan_protocol` gives the protocol's keys, `play_episode` plays one
# episode). Then recompute every move of the SHS from the pool's press counts and the belief
# before the step: the best button if its mixed probability is above 1/2, `none` otherwise,
# and nothing after the occupant has undone a press.

# %%
from bayes_home.poshs import make_poshs
from bayes_home.shs import plan_protocol, play_episode, undoes_shs_action

shs = make_poshs(poshs_config, home)
plan = plan_protocol(shs, stream_key("poshs", SEED), n, TRAIN_EPISODES, TEST_EPISODES)
play = jax.jit(play_episode(shs, home, applied=True))
first_test = TRAIN_EPISODES  # the log's index of the first test episode
_, steps, beliefs = jax.tree.map(
    np.asarray,
    play(plan.test_keys[0], results[n].state, occupants[n].params(), plan.test_occupants[0], 0.0),
)
record = steps.record
np.testing.assert_array_equal(steps.action, log.shs_action[first_test])  # the logged episode
np.testing.assert_allclose(beliefs, log.belief[first_test], atol=1e-5)

obs = steps.observation
counts = pool.presses[:, obs.activity, obs.temperature_index, obs.humidity_index]  # (P, S, 5)
mixed_belief = np.concatenate([(pool.active / pool.active.sum())[None], beliefs[:-1]])
p_mixed = np.einsum("sp,psa->sa", mixed_belief, np.asarray(press_probabilities(counts, prior)))
rule = np.where(p_mixed[:, :SHS_NONE].max(1) > threshold, p_mixed[:, :SHS_NONE].argmax(1), SHS_NONE)
undone = np.asarray(undoes_shs_action(steps.action, record.occupant_action))
yielded = np.concatenate([[False], np.cumsum(undone)[:-1] > 0])  # after an undo, hold back
expected = np.where(yielded, SHS_NONE, rule)
assert (expected == steps.action)[record.active].all()
print(
    f"test episode 1 (occupant {LETTERS[record.occupant[0]]}): {int(record.active.sum())} "
    f"steps, {int((steps.action != SHS_NONE).sum())} SHS presses, every one recomputed"
)

# %% [markdown]
# The same episode, drawn. On top, the temperature the SHS saw before each step, with a mark
# wherever the SHS or the occupant pressed a button; the shading marks the activities. Below,
# the belief in the true occupant's entries and the best button's mixed press probability.

# %%
live = record.active
t_steps = np.arange(live.sum())
seen_t = grid.temperatures[obs.temperature_index][live]  # °C, before the SHS's move
occupant_pressed = (record.occupant_action >= 2)[live]  # incT, decT, incH or decH
shs_pressed = (steps.action != SHS_NONE)[live]
own = owner == record.occupant[0]  # the entries mapped to whoever is home
fig, (ax_t, ax_b) = plt.subplots(2, 1, figsize=(10, 5.4), sharex=True, layout="constrained")
activity_live = obs.activity[live]
changes = np.flatnonzero(np.diff(activity_live)) + 1  # steps where a new activity begins
for begin, end in zip([0, *changes], [*changes, live.sum()], strict=True):
    k = int(activity_live[begin])
    for ax in (ax_t, ax_b):
        ax.axvspan(begin - 0.5, end - 0.5, color=f"C{k + 3}", alpha=0.12, lw=0)
    ax_t.text(
        (begin + end) / 2,
        1.0,
        f"activity {k}",
        transform=ax_t.get_xaxis_transform(),
        ha="center",
        va="bottom",
        fontsize=8,
    )
ax_t.step(t_steps, seen_t, where="post", color="black", lw=1, label="T seen by the SHS")
ax_t.plot(
    t_steps[shs_pressed],
    seen_t[shs_pressed],
    "o",
    mfc="none",
    mec="tab:green",
    ms=10,
    mew=1.5,
    label="SHS pressed",
)
ax_t.plot(
    t_steps[occupant_pressed],
    seen_t[occupant_pressed],
    "x",
    color="tab:red",
    ms=7,
    label="occupant pressed",
)
ax_t.set_ylabel("temperature (°C)")
ax_t.legend(loc="lower right", fontsize=7)
ax_t.set_title(f"One test episode of occupant {LETTERS[record.occupant[0]]}, N = {n}", pad=16)
ax_b.plot(t_steps, beliefs[live][:, own].sum(1), label="belief in the true occupant")
ax_b.plot(t_steps, p_mixed[live][:, :SHS_NONE].max(1), label="best button's mixed p")
ax_b.axhline(threshold, color="grey", ls=":", lw=0.8, label="threshold 1/2")
ax_b.set_xlabel("step")
ax_b.set_ylabel("probability")
ax_b.legend(loc="center right", fontsize=7)
plt.show()

# %% [markdown]
# The first steps as a table: what the SHS saw, the chance it gave the best button, what each
# side did, and the belief after the step.

# %%
from bayes_home.home import OCCUPANT_ACTIONS

first = slice(0, 8)
display(
    pd.DataFrame(
        {
            "activity": obs.activity[first],
            "T seen (°C)": seen_t[first],
            "best button": [SHS_ACTIONS[a] for a in p_mixed[first, :SHS_NONE].argmax(1)],
            "its mixed p": p_mixed[first, :SHS_NONE].max(1).round(3),
            "SHS did": [SHS_ACTIONS[a] for a in steps.action[first]],
            "occupant did": [OCCUPANT_ACTIONS[a] for a in record.occupant_action[first]],
            "belief in true occupant": beliefs[first][:, own].sum(1).round(3),
        }
    ).rename_axis("step")
)

# %% [markdown]
# What to look for. Where every entry agrees that the occupant will press `incT` (the climb from
# 18 °C, once the entries have seen it often enough), the mixed probability passes 1/2 before
# the belief has moved, and green dots join the red crosses. Near the occupant's own TH the
# entries disagree, since occupants and outfits stop at different temperatures. There the
# probability stays at or below 1/2, and the occupant presses alone. Once the occupant settles,
# readings come in and the belief in the true occupant rises. The next activity starts from a
# belief that already knows who is home. After only a few training episodes (the small run),
# the entries have seen too few presses, and the climb is mostly the occupant's.
#
# ## Exercises
#
# 1. The paper's POSHS acts on the belief-weighted Q-values instead. This project's earlier
#    rule put two gates in front of them: a belief of at least 0.9 in one entry, and a Q-value
#    margin of 0.8 over `none` (`acting = "gates"`, a field of `poshs_config`, a dataclass).
#    Run it with the smallest N (2 by default) and compare its gain share and TH-setting steps
#    with the expected-gain POSHS's (`gain_share` of section 4 computes the share).

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 1
import dataclasses

gated = dataclasses.replace(poshs_config, acting="gates")
n = OCCUPANT_COUNTS[0]
key = stream_key("poshs", SEED)
log = numpy_log(run(key, occupants[n].params(), home, gated, TRAIN_EPISODES, TEST_EPISODES))
test = log.phase == 1
reward = np.float64(log.occupant_reward[test]).mean()
print(
    f"gates: reward {reward:.1f}, TH steps {log.th_steps[test].mean():.1f}, "
    f"gain share {gain_share(n, reward):.2f}"
)
print(
    f"expected gain: reward {rewards[n]['POSHS']['reward']:.1f}, TH steps "
    f"{rewards[n]['POSHS']['TH steps']:.1f}, gain share {rewards[n]['gain share']:.2f}"
)

# %% [markdown]
# The gated POSHS hardly ever presses. The occupant keeps their TH-setting steps, and the share
# is about 0; it can even come out slightly negative, since an SHS that does nothing differs
# from the home without one only by the draws. (The README measured 0.01–0.10 for the gates
# trained in shadow mode.) The reason, traced in the README's "Smart homes that act": each
# Q_i learns rewards scaled by the belief b(i). That belief is uniform at an episode's start,
# exactly where pressing would help, so the margins there stay near 1/N of the press
# probability and never reach 0.8.
#
# 2. The new-occupant threshold τ = 0.13 decides when an episode gets an entry of its own. How
#    far apart are the trained entries by the rule's own divergence? For each entry of the
#    largest N, find its nearest other entry with `inference.novelty.jsd_rule` (the entry as the
#    "episode", the other entries as the pool, every activity counted as observed). The rule's
#    settings as the POSHS uses them are in `poshs_config.for_home(home)`: `tau`, `combine`,
#    `amplification`, and the home's grid as `filter.grid`. Whose entry is the nearest, and what
#    would a looser τ merge first: outfits of one occupant, or different occupants?

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 2
from inference.novelty import jsd_rule
from models import Preferences

n = OCCUPANT_COUNTS[-1]
pool_n = results[n].state
rule_config = poshs_config.for_home(home)  # the rule reads the home's grid, as in the POSHS
one_cell = np.sqrt(np.log(2)) / 6  # one reading cell apart, averaged over 3 activities × T, H
habit = {e: (LETTERS[owner[e]], int(votes[e, owner[e]].argmax())) for e in entries}
for e in entries:
    others = pool_n.active & (jnp.arange(poshs_config.capacity) != e)
    nearest = jsd_rule(
        Preferences(pool_n.mean[e], pool_n.std[e]),
        jnp.ones(3),  # every activity was observed
        Preferences(pool_n.mean, pool_n.std),
        rule_config.tau,
        active=others,
        combine=rule_config.combine,
        amplification=rule_config.amplification,
        grid=rule_config.filter.grid,
    )
    c = int(nearest.closest)
    print(
        f"entry {e} {habit[e]} -> nearest entry {c} {habit[c]}: divergence "
        f"{float(nearest.score):.3f} = {float(nearest.score) / one_cell:.2f} × √ln 2 / 6"
    )

# %% [markdown]
# Here every divergence comes out as a whole number of steps of √ln 2 / 6 ≈ 0.139. The entries'
# readings repeat exactly, so each is a point mass on a grid cell, and two different cells are
# √ln 2 apart. The rule averages over 3 activities × 2 variables, so habits that differ in one
# activity's temperature by one degree are 0.139 apart: just above τ = 0.13, which keeps them
# apart. And the nearest entry is mostly *another occupant* in the same outfit. A looser τ would
# merge people before outfits: a run with `dataclasses.replace(poshs_config, tau=0.4)` and the
# default settings made 3 entries, one per outfit, each shared by a and b, and the accuracy at
# N = 2 fell from 1.00 to 0.63.
#
# 3. Run the largest N again with another seed for the POSHS (`EXTRA_SEED`; the occupants stay
#    the same). How much do the accuracy and the gain share move? (A seed of `reproduce exp-a`
#    also retrains the occupants; the README's intervals over seeds include that too.)

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 3
n = OCCUPANT_COUNTS[-1]
log = numpy_log(
    run(
        stream_key("poshs", EXTRA_SEED),
        occupants[n].params(),
        home,
        poshs_config,
        TRAIN_EPISODES,
        TEST_EPISODES,
    )
)
test = log.phase == 1
reward = np.float64(log.occupant_reward[test]).mean()
print(
    f"N = {n}, POSHS seed {EXTRA_SEED}: accuracy {identification(log, n)[0]:.3f} "
    f"(seed {SEED}: {scores[n]['accuracy']:.3f}), gain share {gain_share(n, reward):.2f} "
    f"(seed {SEED}: {rewards[n]['gain share']:.2f})"
)

# %% [markdown]
# The occupants and their habits stay the same, so the pool ends up with much the same entries
# and the accuracy moves little, if at all. The gain share moves more: it is a ratio of small
# reward differences (a few points out of about 290), and which presses the entries have seen
# often enough to press for the occupant depends on who happened to be home in which order
# during training. That is why the README reports gain shares over 5 seeds with intervals.
