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
# # Comfort and the home
#
# This is the first notebook of the course: it builds on nothing but Python and a little
# probability. It sets the scene the later notebooks work in: a simulated home, and simulated
# people who feel warm or cold in it and press buttons until they are comfortable.
#
# **What you will learn**
#
# - what Fanger's PMV (predicted mean vote) is, which of its six inputs the home sets and which
#   the occupant brings with them, and how to check the library's PMV against the ISO 7730 standard;
# - where an occupant is comfortable: the comfort band |PMV| ≤ d over the home's temperature ×
#   humidity grid, and how it moves with the activity and with the day's clothing;
# - what the home is: its grid, its buttons, its timer, and the three activities whose rewards
#   make up an episode;
# - how a trained occupant lives one episode, what its reward and its TH-setting steps are, and
#   what its *settled TH* is: the readings from which the later notebooks tell occupants apart.
#
# Words used throughout: **TH** = temperature and humidity; **occupant** = a simulated person;
# **SHS** = smart home system, the controller that notebooks 05 and 06 build (here there is none);
# **episode** = one day in which the occupant does each of its three activities once.

# %% tags=["parameters"]
OCCUPANT_SEED = 0  # seed of the occupants' training (0: the pair every notebook shares)
EPISODE_SEED = 0  # seed of the simulated episodes (which outfit each day, tie-breaks)
EPISODES = 20  # episodes simulated per occupant for the tables (count)
TRACE_EPISODE = 0  # which of those episodes the trace figure draws (index, 0-based)
TABLE_ROWS = 5  # episodes listed one by one in the tables (count)
FINE_T_STEP = 0.1  # temperature resolution of the heat maps and band edges (°C)
FINE_H_STEP = 1.0  # humidity resolution of the heat maps (%RH)

# %%
import warnings
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

# tqdm (numpyro's progress bars) warns on import when Jupyter's widgets are not installed
warnings.filterwarnings("ignore", message="IProgress not found")

OCCUPANT_CACHE = Path("cache")  # trained occupants, shared by the notebooks of the course

# %% [markdown]
# ## 1. Fanger's PMV
#
# How warm or cold does a room feel? P. O. Fanger answered with a heat balance of the body: the
# heat a person produces (their *metabolic rate*) against the heat they lose by convection,
# radiation, sweating and breathing, which depends on the room and on their clothes. The
# imbalance is mapped to the **predicted mean vote** (PMV) that a large group of people would
# give on a seven-point scale: −3 cold, −2 cool, −1 slightly cool, 0 neutral, +1 slightly warm,
# +2 warm, +3 hot. The **PPD** (predicted percentage dissatisfied) turns it into the share of
# people who would complain: never below 5 %, even at PMV = 0. ISO 7730 standardises both.
#
# The six inputs, and who decides them in this project:
#
# | input | meaning | unit | decided by |
# |---|---|---|---|
# | `tdb` | air temperature T | °C | **the home** (the buttons) |
# | `rh` | relative humidity H | %RH | **the home** (the buttons) |
# | `tr` | mean radiant temperature of the walls | °C | the building: fixed at 25 °C |
# | `vr` | air speed relative to the body | m/s | the building: fixed at 0 m/s (still air) |
# | `met` | metabolic rate; 1 met = 58.15 W/m², sitting still | met | **the occupant**: activity |
# | `clo` | clothing insulation; 1 clo = 0.155 m²K/W, a suit | clo | **the occupant**: outfit |
#
# (A seventh input, external work `wme`, is 0 here.) `bayes_home.comfort.pmv_ppd` computes PMV
# and PPD in JAX, broadcasting over every input. One value: a person at 1.2 met (light office
# work) in 0.5 clo (trousers and a short-sleeved shirt), in a room at 22 °C and 60 %RH whose
# walls are at 22 °C too, with a slight draught of 0.1 m/s (not yet the home's walls and still
# air).

# %%
from bayes_home.comfort import pmv_ppd

result = pmv_ppd(tdb=22.0, tr=22.0, vr=0.1, rh=60.0, met=1.2, clo=0.5)
print(f"PMV = {float(result.pmv):.3f}, PPD = {float(result.ppd):.1f} %")

# %% [markdown]
# Slightly cool, and about one person in six would be dissatisfied. These inputs are the first
# row of the reference table that ISO 7730:2005 publishes in its Annex D (Table D.1), to let
# implementers check their code. Below are seven rows of that table (PMV printed to two decimals,
# PPD to the nearest per cent) against the library. The tolerance is the project's: ±0.01 PMV,
# and ±0.6 % PPD (the table's rounding to whole per cent, plus a little).

# %%
# ISO 7730:2005 Annex D, Table D.1: tdb (°C), tr (°C), vr (m/s), rh (%), met, clo -> PMV, PPD (%)
ISO_7730_TABLE_D1 = np.array(
    [
        [22.0, 22.0, 0.1, 60, 1.2, 0.5, -0.75, 17],
        [27.0, 27.0, 0.1, 60, 1.2, 0.5, 0.77, 17],
        [27.0, 27.0, 0.3, 60, 1.2, 0.5, 0.44, 9],
        [23.5, 25.5, 0.1, 60, 1.2, 0.5, -0.01, 5],
        [19.0, 19.0, 0.1, 40, 1.2, 1.0, -0.60, 13],
        [23.0, 21.0, 0.1, 40, 1.2, 1.0, 0.05, 5],
        [27.0, 27.0, 0.1, 60, 1.6, 0.5, 1.17, 34],
    ]
)
tdb, tr, vr, rh, met, clo, pmv_iso, ppd_iso = ISO_7730_TABLE_D1.T
ours = pmv_ppd(tdb=tdb, tr=tr, vr=vr, rh=rh, met=met, clo=clo)
print(" tdb   tr   vr  rh  met  clo |  PMV ISO  ours |  PPD ISO  ours")
for row, p, q in zip(ISO_7730_TABLE_D1, np.asarray(ours.pmv), np.asarray(ours.ppd), strict=True):
    print("{:4.1f} {:4.1f} {:4.1f} {:3.0f} {:4.1f} {:4.1f} |".format(*row[:6]), end="")
    print(f"  {row[6]:6.2f} {p:6.2f} |  {row[7]:6.0f} {q:5.1f}")
np.testing.assert_allclose(np.asarray(ours.pmv), pmv_iso, atol=0.01)
np.testing.assert_allclose(np.asarray(ours.ppd), ppd_iso, atol=0.6)

# %% [markdown]
# Every row agrees within the tolerance. Notice rows 2 and 3: the same room feels cooler when
# the air moves (0.1 → 0.3 m/s), and rows 2 and 7: the same room feels much warmer to someone
# who is more active (1.2 → 1.6 met).
#
# In the home, only T and H change. The occupants of this course are the paper's five people
# a … e; each has a metabolic rate per activity (occupant a: 1.0, 1.2 and 1.4 met, from resting to
# moving about) and wears 0.5 clo give or take a layer. Here is PMV against the air temperature
# for occupant a's three activities, at 50 %RH in the home's still air and 25 °C walls.

# %%
from bayes_home.config import HomeConfig, OccupantSpec

home = HomeConfig()
occupant_a = OccupantSpec.paper("a")
print("occupant a:", occupant_a)

grid = home.grid
fine_t = np.arange(grid.temperature_min, grid.temperature_max + 1e-9, FINE_T_STEP)


def pmv_at_50(met, clo):
    """PMV at 50 %RH in the home, along ``fine_t``: one row per metabolic rate, (len(met), nT)."""
    return np.asarray(
        pmv_ppd(
            tdb=fine_t[None, :],  # inputs broadcast: temperatures along the columns …
            tr=home.mean_radiant_temperature,
            vr=home.air_speed,
            rh=50.0,
            met=np.asarray(met)[:, None],  # … and metabolic rates down the rows
            clo=clo,
            limit_inputs=False,
        ).pmv
    )


fig, ax = plt.subplots(figsize=(7, 4))
for k, curve in enumerate(pmv_at_50(occupant_a.met, occupant_a.clothing)):
    ax.plot(fine_t, curve, label=f"activity {k}: {occupant_a.met[k]:.1f} met")
ax.axhspan(-occupant_a.band, occupant_a.band, color="green", alpha=0.2, label="comfort band")
ax.axhline(0.0, color="grey", lw=0.8)
ax.set(xlabel="air temperature T (°C)", ylabel="PMV (−3 cold … +3 hot)")
ax.set_title(f"PMV of occupant a at 50 %RH, {occupant_a.clothing} clo")
ax.legend()
plt.show()

# %% [markdown]
# PMV rises almost linearly with temperature, by 0.12–0.25 per °C (less for the more active
# body; measured in the next section). The three activities need different rooms: the more heat
# the body makes, the cooler it wants the air. The green strip is the comfort band of the next
# section; each curve crosses it over about 2.5–3 °C. (`limit_inputs=True`, the default, refuses
# inputs outside ISO 7730's range of validity, such as met below 0.8 or a water vapour pressure
# above 2700 Pa; `False` computes anyway and only reports the check in the result's `within_limits`.
# The limits concern the inputs, not the PMV: the values below −2 at the cold end of this figure are
# computed either way. The `pmv_grid` of the next section always passes `False`, because one corner
# of the home's grid is just outside the range: checked below the heat maps.)

# %% [markdown]
# ## 2. The comfort band and the penalty
#
# A simulated occupant does not vote; it is **comfortable** when |PMV| ≤ d, its comfort band
# (d = 0.25 by default, the paper's "d_0.25"; 0.5 is the wider option "d_0.50"). Every time it
# works on an activity (the `continue` action) it pays a **comfort penalty**: 0 inside the band,
# −1 up to |PMV| = 1, −2 up to 1.5, and −3 beyond. `comfort_penalty` implements the tiers.

# %%
from bayes_home.comfort import comfort_penalty

sample_pmv = np.array([0.0, 0.2, -0.25, 0.3, -0.9, 1.2, -1.6, 2.5])
penalty = np.asarray(comfort_penalty(sample_pmv, band=occupant_a.band))
for p, c in zip(sample_pmv, penalty, strict=True):
    print(f"PMV {p:+5.2f} -> penalty {c:+.0f}")
np.testing.assert_array_equal(penalty, [0, 0, 0, -1, -1, -2, -3, -3])

# %% [markdown]
# The band's edge belongs to the band (−0.25 costs nothing), and PMV −0.9 costs as much as 0.3:
# the penalty only counts in coarse tiers, so an occupant just outside the band is pushed into it
# but not told by how much it missed.
#
# Now the whole picture: PMV over the home's whole T × H range, one panel per activity of
# occupant a in its usual 0.5 clo. `pmv_grid` tabulates PMV over activities × temperatures ×
# humidities in one call (the home does this once per occupant and outfit, then looks values up).
# The black contour is the band's edge |PMV| = d; the dots are the points the home can actually
# reach (1 °C and 5 %RH apart), filled where they lie inside the band.

# %%
from matplotlib.colors import TwoSlopeNorm

from bayes_home.comfort import pmv_grid

fine_h = np.arange(grid.humidity_min, grid.humidity_max + 1e-9, FINE_H_STEP)


def pmv_table(spec, clo, temperatures, humidities):
    """PMV of an occupant in ``clo`` at each activity, temperature and humidity: (3, nT, nH)."""
    return np.asarray(
        pmv_grid(
            temperatures,
            humidities,
            np.asarray(spec.met),
            clo,
            home.mean_radiant_temperature,
            home.air_speed,
            home.external_work,
        )
    )


fine_pmv = pmv_table(occupant_a, occupant_a.clothing, fine_t, fine_h)
grid_pmv = pmv_table(occupant_a, occupant_a.clothing, grid.temperatures, grid.humidities)
norm = TwoSlopeNorm(vcenter=0.0, vmin=-3.0, vmax=3.0)
fig, axes = plt.subplots(1, 3, figsize=(13, 4), sharey=True, layout="constrained")
for k, ax in enumerate(axes):
    mesh = ax.pcolormesh(fine_t, fine_h, fine_pmv[k].T, cmap="RdBu_r", norm=norm, shading="auto")
    ax.contour(fine_t, fine_h, np.abs(fine_pmv[k]).T, levels=[occupant_a.band], colors="k")
    gt, gh = np.meshgrid(grid.temperatures, grid.humidities, indexing="ij")
    inside = np.abs(grid_pmv[k]) <= occupant_a.band
    ax.scatter(gt[~inside], gh[~inside], s=8, facecolors="none", edgecolors="k", lw=0.5)
    ax.scatter(gt[inside], gh[inside], s=14, color="k", label="grid point in the band")
    ax.set(xlabel="air temperature T (°C)", title=f"activity {k}: {occupant_a.met[k]:.1f} met")
axes[0].set_ylabel("relative humidity H (%RH)")
axes[0].plot([], [], "k-", label=f"band edge |PMV| = {occupant_a.band}")
axes[0].scatter([], [], s=8, facecolors="none", edgecolors="k", lw=0.5, label="grid point outside")
axes[0].legend(loc="lower left", fontsize=8)
fig.colorbar(mesh, ax=axes, label="PMV")
fig.suptitle(f"Occupant a in {occupant_a.clothing} clo: where |PMV| ≤ {occupant_a.band}")
plt.show()

# which grid points lie outside ISO 7730's input ranges? (pmv_grid computes them anyway)
in_range = pmv_ppd(
    tdb=gt,
    tr=home.mean_radiant_temperature,
    vr=home.air_speed,
    rh=gh,
    met=occupant_a.met[0],
    clo=occupant_a.clothing,
    limit_inputs=False,
).within_limits
outside = ~np.asarray(in_range)
corners = zip(gt[outside], gh[outside], strict=True)
corners = ", ".join(f"{t:.0f} °C, {h:.0f} %RH" for t, h in corners)
print(f"grid points outside ISO 7730's input ranges: {corners}")
assert outside.sum() == 1 and gt[outside][0] == 29 and gh[outside][0] == 70

# %% [markdown]
# The comfortable region is a narrow, slightly tilted strip: temperature decides almost
# everything, humidity very little (moister air feels a bit warmer, so the strip leans to the
# left at the top). Going from activity 0 to activity 2 moves the strip about 4–5 °C cooler.
# (The line under the figure is the reason `pmv_grid` passes `limit_inputs=False`: at 29 °C and
# 70 %RH the water vapour pressure of the air is above ISO 7730's limit of 2700 Pa.)
#
# How little does humidity matter? Compare one grid step of each on the home's grid:

# %%
per_degree = np.diff(grid_pmv, axis=1)  # PMV change for +1 °C
per_humidity_step = np.diff(grid_pmv, axis=2)  # PMV change for +5 %RH
ratio = per_humidity_step[:, :-1, :] / per_degree[:, :, :-1]  # at the same grid point
print(f"+1 °C  changes PMV by {per_degree.min():.3f} … {per_degree.max():.3f}")
print(f"+5 %RH changes PMV by {per_humidity_step.min():.3f} … {per_humidity_step.max():.3f}")
print(f"a humidity step does {ratio.min():.2f} … {ratio.max():.2f} of a temperature step's effect")
assert np.all(per_degree > 0) and np.all(per_humidity_step > 0), "warmer or moister: warmer"
assert ratio.max() < 1 / 3

# %% [markdown]
# A humidity button moves PMV by a third or less of what a temperature button does. Keep this
# in mind: an occupant that pays for every press has little reason to touch humidity, so its
# humidity readings will say little about who it is.
#
# **Outfits.** People do not wear the same clothes every day. Each of this course's occupants
# dresses, each day, in one of `clothing − 0.1`, `clothing`, `clothing + 0.1` clo, chosen at
# random (`OccupantSpec.clothing_levels`; 0.1 clo is about one light layer, a long-sleeved
# instead of a short-sleeved shirt). Where is each activity comfortable under each outfit? Below,
# at 50 %RH: the *neutral* temperature (PMV = 0) and the band's temperature range, found on the
# fine temperature line.

# %%
print("clothing levels of occupant a (clo):", occupant_a.clothing_levels)


def band_at_50(spec, clo):
    """Per activity: (neutral temperature, band's lowest, band's highest) at 50 %RH, in °C."""
    rows = []
    for curve in pmv_at_50(spec.met, clo):
        inside = fine_t[np.abs(curve) <= spec.band]
        rows.append((np.interp(0.0, curve, fine_t), inside.min(), inside.max()))
    return np.array(rows)


bands = {clo: band_at_50(occupant_a, clo) for clo in occupant_a.clothing_levels}
print("outfit | activity | neutral T | comfortable T range (50 %RH)")
for clo, rows in bands.items():
    for k, (neutral, low, high) in enumerate(rows):
        print(f"{clo:.1f} clo |    {k}     |  {neutral:5.1f} °C | {low:5.1f} – {high:5.1f} °C")

fig, ax = plt.subplots(figsize=(8, 3.8))
colours = ["tab:blue", "tab:orange", "tab:green"]
for i, (clo, rows) in enumerate(bands.items()):
    for k, (neutral, low, high) in enumerate(rows):
        y = k + (i - 1) * 0.25
        ax.plot(
            [low, high], [y, y], lw=6, color=colours[i], label=f"{clo:.1f} clo" if k == 0 else None
        )
        ax.plot(neutral, y, "k|", ms=10)
ax.set_yticks(range(3), [f"activity {k}\n{m:.1f} met" for k, m in enumerate(occupant_a.met)])
ax.set(xlabel="air temperature T (°C)", xlim=(15, 29))
ax.set_title("Occupant a's comfortable temperatures at 50 %RH (tick: PMV = 0)")
ax.legend(title="outfit")
plt.show()

# %%
neutral = np.array([rows[:, 0] for rows in bands.values()])  # (outfit, activity)
assert np.all(np.diff(neutral, axis=1) < 0), "more activity -> a cooler neutral temperature"
assert np.all(np.diff(neutral, axis=0) < 0), "more clothing -> a cooler neutral temperature"

# %% [markdown]
# Two shifts, checked above: more metabolic heat (a later activity) and more clothing (a warmer
# outfit) both ask for cooler air. The outfit shift is of the same size as the gaps between
# people with similar metabolic rates, which is what makes telling occupants apart a question of
# probability rather than a lookup (exercise 1 measures it).

# %% [markdown]
# ## 3. The home
#
# `HomeConfig` holds everything about the home: its grid of reachable TH, where each day starts,
# the walls' temperature and the air speed used above, and the timer. The buttons change TH by
# one grid step (values are clamped at the ends of the grid). The occupant can press `incT`,
# `decT`, `incH`, `decH`; an SHS has the same four plus `none`. One simulation step is one action
# of the occupant; when there is an SHS, it acts first in every step.

# %%
from bayes_home.home import OCCUPANT_ACTIONS, SHS_ACTIONS

print("temperatures (°C):", grid.temperatures)
print("humidities (%RH): ", grid.humidities)
print(
    f"{grid.n_temperatures} × {grid.n_humidities} = "
    f"{grid.n_temperatures * grid.n_humidities} grid points"
)
print(f"each day starts at {grid.reset_temperature} °C, {grid.reset_humidity} %RH")
print(f"the timer ends a day after {home.max_steps} steps")
print("occupant actions:", OCCUPANT_ACTIONS)
print("SHS actions:     ", SHS_ACTIONS)

# %% [markdown]
# **Activities.** An occupant's day has three activities (0, 1, 2), each 40 steps of progress
# long. At every step inside an activity it chooses one of:
#
# - `continue`: one step of progress; it earns the activity's reward for that step of progress,
#   plus the comfort penalty at the current TH;
# - `leave`: also one step of progress, but it pays the activity's leaving cost and goes to
#   choose another activity (it can come back to this one later);
# - set TH: it presses one button, which costs 1 (its effort) and makes no progress.
#
# The day ends when all three activities are complete, or when the 140-step timer runs out. The
# rewards come from fixed schedules (`bayes_home.schedules`):

# %%
from bayes_home.schedules import MAX_EPISODE_REWARD, activity_rewards, leave_costs

rewards, costs = activity_rewards(), leave_costs()  # (activity, progress 0 … 39)
print("reward per activity if every continue is comfortable:", rewards.sum(axis=1))
print("maximum reward of a day:", MAX_EPISODE_REWARD)
np.testing.assert_array_equal(rewards.sum(axis=1), [80, 90, 124])
assert rewards.sum() == MAX_EPISODE_REWARD

fig, axes = plt.subplots(3, 1, figsize=(8, 5.5), sharex=True, layout="constrained")
progress = np.arange(rewards.shape[1])
for k, ax in enumerate(axes):
    ax.bar(progress, rewards[k], color="tab:green", label="reward of continue")
    ax.bar(progress, -costs[k], color="tab:red", label="cost of leave")
    ax.set(ylabel="reward", title=f"activity {k}")
axes[0].legend(loc="upper right", fontsize=8)
axes[-1].set_xlabel("progress t within the activity (steps)")
fig.suptitle("The activities' reward schedules")
plt.show()

# %% [markdown]
# The rewards come in bursts at fixed points of progress, and leaving costs something nearly
# everywhere. A full day of comfortable work earns 80 + 90 + 124 = 294; every button press
# (−1), every uncomfortable step (−1 … −3) and every leave costs something off that. Three
# activities of 40 steps make 120 steps of progress, so a day with p presses and no leaves lasts
# 120 + p steps, well inside the timer.

# %% [markdown]
# ## 4. A trained occupant lives a day
#
# The occupants are *hierarchical* reinforcement learners, built like a person organising a day: a
# top level picks the next unfinished activity; inside an activity, a middle level chooses
# `continue`, `leave` or "set TH"; and "set TH" hands over to a bottom level that picks which button
# to press. Each level is a Q-table, a table of how much future reward each choice is expected to
# bring in each situation, learnt by trial and error (Q-learning) over 350 simulated days alone in
# the home, with one policy per outfit (the occupant knows what it is wearing). Then the tables are
# frozen: a trained occupant always takes its table's best choice (ties broken at random).
#
# Training the pair a and b takes about half a minute, so the course trains them once and keeps
# them in a cache folder beside the notebooks: `cached_occupants` reads them from there, or
# trains and stores them the first time. `SimulationConfig()` is the default setting: occupants
# a and b, the default home and training.

# %%
from bayes_home.config import SimulationConfig
from bayes_home.occupants import cached_occupants

config = SimulationConfig()
trained = cached_occupants(OCCUPANT_SEED, config, OCCUPANT_CACHE)
for spec in config.occupants:
    print(
        f"occupant {spec.name}: met {spec.met}, outfits {spec.clothing_levels} clo, "
        f"band |PMV| ≤ {spec.band}"
    )

# %% [markdown]
# `simulate` runs each frozen occupant alone (no SHS) for `EPISODES` days, all at once. It
# returns a `StepRecord` of arrays shaped (occupant, episode, step): per step the TH at which the
# occupant acted, its activity, what it did (an index into `OCCUPANT_ACTIONS`), its reward,
# whether the step is real (`active`; steps after the day's end are padding), and the day's
# outfit (`clothing`, an index into the occupant's `clothing_levels`). The occupant's identity
# and outfit are there for us to score things; an SHS never sees them.

# %%
from bayes_home.simulation import simulate

records = simulate(trained, EPISODES, EPISODE_SEED)
records = type(records)(*(np.asarray(field) for field in records))  # NumPy arrays from here on
print("fields:", ", ".join(records._fields))
print("shape (occupant, episode, step):", records.temperature.shape)

# %% [markdown]
# **The trace of one day.** Below: occupant a on day `TRACE_EPISODE`. The top panel shows the
# temperature, with the shaded range where this activity is comfortable in today's outfit
# at the current humidity (read from the PMV table the home uses: `trained.params().pmv`, indexed by
# occupant, outfit, activity, T and H; the shading covers the comfortable grid temperatures, each
# drawn as its 1 °C cell, so its edges lie half a degree beyond them). The middle panel shows the
# humidity. The bottom panel shows the activity the occupant is in, with a marker at every button
# press.

# %%
params = trained.params()
pmv_lookup = np.asarray(params.pmv)  # (occupant, outfit, activity, T index, H index)
PRESS_STYLE = {  # occupant action -> (marker, colour)
    "incT": ("^", "tab:red"),
    "decT": ("v", "tab:blue"),
    "incH": ("^", "tab:orange"),
    "decH": ("v", "tab:cyan"),
}


def plot_trace(records, occupant, episode):
    """T, H, activity and presses of one episode of one occupant, on a shared step axis."""
    spec = config.occupants[occupant]
    day = type(records)(*(field[occupant, episode] for field in records))
    steps = np.flatnonzero(day.active)
    outfit = int(day.clothing[0])
    band_low, band_high = [], []
    for s in steps:  # the band's temperature range at this step's activity and humidity
        row = pmv_lookup[occupant, outfit, day.activity[s], :, day.humidity_index[s]]
        comfortable = grid.temperatures[np.abs(row) <= spec.band]
        band_low.append(comfortable.min() - 0.5)
        band_high.append(comfortable.max() + 0.5)
    fig, (ax_t, ax_h, ax_a) = plt.subplots(
        3, 1, figsize=(10, 6), sharex=True, height_ratios=[2, 1, 1.2], layout="constrained"
    )
    ax_t.fill_between(
        steps,
        band_low,
        band_high,
        step="mid",
        color="green",
        alpha=0.2,
        label="comfortable grid temperatures for the activity",
    )
    ax_t.step(steps, day.temperature[steps], where="mid", color="k", label="T")
    ax_t.set(ylabel="T (°C)", ylim=(grid.temperature_min - 0.5, grid.temperature_max + 0.5))
    ax_t.legend(loc="lower right", fontsize=8)
    ax_h.step(steps, day.humidity[steps], where="mid", color="tab:purple")
    ax_h.set(ylabel="H (%RH)", ylim=(grid.humidity_min - 2, grid.humidity_max + 2))
    ax_a.step(steps, day.activity[steps], where="mid", color="grey")
    for name, (marker, colour) in PRESS_STYLE.items():
        pressed = steps[day.occupant_action[steps] == OCCUPANT_ACTIONS.index(name)]
        if pressed.size:
            ax_a.scatter(
                pressed,
                day.activity[pressed],
                marker=marker,
                color=colour,
                s=45,
                zorder=3,
                label=name,
            )
    ax_a.set(ylabel="activity", yticks=[0, 1, 2], ylim=(-0.5, 2.5), xlabel="step of the day")
    ax_a.legend(loc="upper right", fontsize=8, ncol=4)
    clo = spec.clothing_levels[outfit]
    ax_t.set_title(
        f"Occupant {spec.name}, day {episode}: wearing {clo:.1f} clo, reward {day.reward.sum():.0f}"
    )
    plt.show()


plot_trace(records, occupant=0, episode=TRACE_EPISODE)

# %% [markdown]
# The pattern of every day: the occupant picks an activity, presses buttons until the
# temperature reaches that activity's comfortable range, works through the whole activity
# without leaving, and then moves on, pressing `incT` or `decT` again when the next activity
# wants another temperature. The day starts at 18 °C, too cold for every activity of a, so the
# first presses are `incT`. It stops pressing at the *first* comfortable grid point it reaches,
# at the edge of the range it came from, not in its middle: one press less is one point more.
# All presses come at the start of an activity, the humidity stays where the day began, and the
# day lasts 120 steps of progress plus the presses. (On day 0, drawn by default, occupant a
# wears 0.6 clo and takes activity 1 first, then 0, then 2.)
#
# **Reward and TH-setting steps.** `episode_metrics` sums each day: its reward, its number of
# TH-setting steps (button presses: the paper's "time-steps to set TH", which a good SHS should
# reduce), and its length in steps.

# %%
from bayes_home.occupants import episode_metrics

metrics = episode_metrics(records)
reward, th_steps, length = (np.asarray(m) for m in metrics)  # each (occupant, episode)
print("day | outfit a, reward, TH steps | outfit b, reward, TH steps")
for e in range(min(TABLE_ROWS, EPISODES)):
    cells = []
    for i, spec in enumerate(config.occupants):
        clo = spec.clothing_levels[records.clothing[i, e, 0]]
        cells.append(f"{clo:.1f} clo, {reward[i, e]:5.0f}, {th_steps[i, e]:3d}")
    print(f"{e:3d} |   {cells[0]}      |   {cells[1]}")
for i, spec in enumerate(config.occupants):
    print(
        f"occupant {spec.name} over {EPISODES} days: reward {reward[i].mean():.1f} "
        f"± {reward[i].std():.1f}, TH steps {th_steps[i].mean():.1f}, "
        f"length {length[i].mean():.1f} steps"
    )
assert np.all(length == 3 * 40 + th_steps), "a day: 120 steps of progress plus the presses"

# %% [markdown]
# Both occupants earn close to the 294 maximum, and what they lose is their presses (checked
# below). Occupant b, whose metabolic rates are higher (1.15, 1.25, 1.45 met), is comfortable
# closer to the cold start and presses fewer buttons than a (exercise 3 looks at why). Every
# day completes its three activities well before the timer: 120 steps of progress plus the
# presses.
#
# Where does a day's reward come from? The step log is enough to rebuild it: count each
# activity's progress, look up the schedule's reward of each `continue` and add the comfort
# penalty of the home's table (`params.penalty`, indexed like `params.pmv`), subtract the cost
# of each `leave`, and −1 per press. The check below does it for every step of every simulated
# day, then splits each occupant's mean reward into those parts.

# %%
action = records.occupant_action
is_continue = records.active & (action == OCCUPANT_ACTIONS.index("continue"))
is_leave = records.active & (action == OCCUPANT_ACTIONS.index("leave"))
is_press = records.active & ~records.valid
n_occ, n_days, _ = action.shape
occupant_index = np.arange(n_occ)[:, None, None]
progress_made = is_continue | is_leave
progress_at = np.zeros_like(action)  # progress of the current activity before each step
for k in range(3):
    in_k = progress_made & (records.activity == k)
    progress_at = np.where(records.activity == k, np.cumsum(in_k, axis=-1) - in_k, progress_at)
progress_at = np.minimum(progress_at, rewards.shape[1] - 1)  # padding steps: any valid index
schedule_reward = rewards[records.activity, progress_at]
leave_cost = costs[records.activity, progress_at]
comfort = np.asarray(params.penalty)[
    occupant_index,
    records.clothing,
    records.activity,
    records.temperature_index,
    records.humidity_index,
]
rebuilt = np.where(is_continue, schedule_reward + comfort, 0.0)
rebuilt += np.where(is_leave, -leave_cost, 0.0) + np.where(is_press, -1.0, 0.0)
np.testing.assert_allclose(rebuilt, np.where(records.active, records.reward, 0.0), atol=1e-6)

for i, spec in enumerate(config.occupants):
    parts = {
        "schedule": np.where(is_continue, schedule_reward, 0)[i].sum(-1).mean(),
        "discomfort": np.where(is_continue, comfort, 0)[i].sum(-1).mean(),
        "leaving": -np.where(is_leave, leave_cost, 0)[i].sum(-1).mean(),
        "presses": -is_press[i].sum(-1).mean(),
    }
    print(f"occupant {spec.name}: " + ", ".join(f"{n} {v:+.1f}" for n, v in parts.items()))
print("leaves in all simulated days:", is_leave.sum())
assert is_leave.sum() == 0, "every activity is done in one go"

# %% [markdown]
# The rebuilt reward matches the recorded one at every step. Split up, it says what the occupants
# learnt: they collect the whole schedule (294), pay nothing for discomfort and nothing for
# leaving (they finish each activity in one go); the only loss is the presses. An SHS can
# therefore help only by pressing for them, that is by knowing where each one wants TH.
#
# **Settled TH.** A step where the occupant `continue`s or `leave`s, not pressing, is a *valid*
# step (`records.valid`): the occupant accepts the TH it is in. Those readings, with the activity,
# are its **settled TH**, the data an SHS can learn a person's preferences from. They are
# everything the later notebooks use to tell a from b. Below, for each day, the settled temperature
# in each activity (the mean over the activity's valid steps), and a count of the activities in
# which the temperature changed after the occupant had settled (none, if it settles once and
# stays).

# %%
valid = records.valid & records.active
settled_t = np.full((n_occ, n_days, 3), np.nan)
settled_h = np.full((n_occ, n_days, 3), np.nan)
moved_after_settling = 0
for i in range(n_occ):
    for e in range(n_days):
        for k in range(3):
            here = valid[i, e] & (records.activity[i, e] == k)
            settled_t[i, e, k] = records.temperature[i, e][here].mean()
            settled_h[i, e, k] = records.humidity[i, e][here].mean()
            moved_after_settling += len(np.unique(records.temperature[i, e][here])) > 1

print("day | settled T of a per activity (°C) | settled T of b per activity (°C)")
for e in range(min(TABLE_ROWS, EPISODES)):
    row_a = " ".join(f"{t:5.1f}" for t in settled_t[0, e])
    row_b = " ".join(f"{t:5.1f}" for t in settled_t[1, e])
    print(f"{e:3d} | {row_a}                | {row_b}")
print("settled humidities seen (%RH):", np.unique(settled_h))
print("activities in which a day's settled T changed:", moved_after_settling)
assert moved_after_settling == 0, "one settled temperature per activity and day"


# %% [markdown]
# Three checks of what the table suggests, over all simulated days: every settled reading is
# inside the occupant's comfort band for that day's outfit and activity; the occupant settles
# on the comfortable grid temperature *nearest* to where the activity began (it stops at the
# first comfortable point on its way, not in the middle of the range); and the humidity buttons
# are left alone.

# %%
band = np.array([spec.band for spec in config.occupants])[occupant_index]  # (occupant, 1, 1)
felt = pmv_lookup[
    occupant_index,
    records.clothing,
    records.activity,
    records.temperature_index,
    records.humidity_index,
]  # PMV at every step, for that occupant, outfit and activity
print(f"largest |PMV| at a valid step: {np.abs(felt[valid]).max():.3f}")
assert np.all(np.abs(felt) <= band + 1e-6, where=valid), "settled inside the band"

nearest_count, activity_days = 0, 0
for i in range(n_occ):
    for e in range(n_days):
        for k in range(3):
            steps_k = np.flatnonzero(records.active[i, e] & (records.activity[i, e] == k))
            first = steps_k[0]  # the activity's first step: where the occupant found the room
            start_t = records.temperature_index[i, e, first]
            row = pmv_lookup[
                i, records.clothing[i, e, 0], k, :, records.humidity_index[i, e, first]
            ]
            comfortable = np.flatnonzero(np.abs(row) <= config.occupants[i].band)
            nearest = comfortable[np.argmin(np.abs(comfortable - start_t))]
            nearest_count += settled_t[i, e, k] == grid.temperatures[nearest]
            activity_days += 1
print(f"settled at the nearest comfortable temperature: {nearest_count} of {activity_days}")
assert nearest_count == activity_days

humidity_buttons = [OCCUPANT_ACTIONS.index(name) for name in ("incH", "decH")]
humidity_presses = (is_press & np.isin(action, humidity_buttons)).sum()
print(f"humidity presses: {humidity_presses} of {is_press.sum()} presses")
assert humidity_presses <= 0.05 * is_press.sum(), "humidity buttons are (nearly) never pressed"

# %% [markdown]
# Each day gives one settled temperature per activity, always inside the occupant's band, and
# the humidity stays at the 50 %RH of the morning: pressing a humidity button costs as much as a
# temperature button for a third of the effect or less. The settled temperature of an activity
# varies from day to day for two reasons: the outfit (about 1 °C per 0.1 clo), and the side
# from which the occupant entered the comfortable range (from below in its first activity, from
# wherever the previous activity left the room after that). So the settled temperature is not
# the occupant's ideal temperature: it is the comfortable grid point nearest to the room it
# found, which is the room itself when that is already comfortable and otherwise the edge of the
# comfortable range on the side it came from.
#
# A histogram of those settled temperatures over all simulated days shows the problem the rest
# of the course solves: each occupant has its own spread of settled temperatures per activity,
# and a's and b's overlap, so one reading rarely says who is home; the three activities of a day
# together say more.

# %%
from matplotlib.ticker import MaxNLocator

fig, axes = plt.subplots(1, 3, figsize=(12, 3.5), sharey=True, layout="constrained")
edges = np.arange(grid.temperature_min - 0.5, grid.temperature_max + 1.0)
for k, ax in enumerate(axes):
    names = [f"occupant {spec.name}" for spec in config.occupants]
    ax.hist(list(settled_t[:, :, k]), bins=edges, label=names, color=colours[:n_occ])
    ax.set(title=f"activity {k}", xlabel="settled temperature (°C)", xlim=(17.5, 29.5))
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
axes[0].set_ylabel("days")
axes[0].legend()
fig.suptitle(f"Settled temperature per activity over {EPISODES} days (no SHS)")
plt.show()

# %% [markdown]
# Occupant a, who rests at 1.0 met, keeps activity 0 warmer than b does; in activities 1 and 2
# their settled temperatures overlap much more. Notebook 02 writes these distributions down as a
# probabilistic model, and notebook 03 turns readings like these into a belief about who is
# home.

# %% [markdown]
# ## Exercises
#
# 1. How much does one light layer move the comfortable temperature at rest? For occupant a in
#    activity 0 (1.0 met) at 50 %RH, compute the neutral temperature (PMV = 0) in 0.4, 0.5 and
#    0.6 clo, and the shift per 0.1 clo. Compare it with the gap between a and b in activity 0
#    (b rests at 1.15 met).

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 1
occupant_b = OccupantSpec.paper("b")
levels = occupant_a.clothing_levels  # 0.4, 0.5, 0.6 clo
neutral_a = [band_at_50(occupant_a, clo)[0, 0] for clo in levels]  # activity 0 only
neutral_b = band_at_50(occupant_b, occupant_b.clothing)[0, 0]
for clo, t in zip(levels, neutral_a, strict=True):
    print(f"occupant a, activity 0, {clo:.1f} clo: neutral T = {t:.2f} °C")
shift = (neutral_a[0] - neutral_a[-1]) / (levels[-1] - levels[0]) * 0.1
print(f"shift per 0.1 clo: {shift:.2f} °C")
print(f"a minus b in activity 0, both in 0.5 clo: {neutral_a[1] - neutral_b:.2f} °C")
assert 0.8 < shift < 1.3
a_warm = band_at_50(occupant_a, levels[-1])[0]  # a in 0.6 clo, activity 0
b_light = band_at_50(occupant_b, occupant_b.clothing_levels[0])[0]  # b in 0.4 clo
print(
    f"a in {levels[-1]} clo is comfortable at {a_warm[1]:.1f}–{a_warm[2]:.1f} °C, "
    f"b in {occupant_b.clothing_levels[0]} clo at {b_light[1]:.1f}–{b_light[2]:.1f} °C"
)
assert a_warm[1] <= 25 <= a_warm[2] and b_light[1] <= 25 <= b_light[2]

# %% [markdown]
# About 1 °C per 0.1 clo. The gap between a and b at rest (about 1.8 °C) is less than two such
# layers, so a settled 25 °C in activity 0 fits a with one layer more as well as b with one
# layer less: the outfit they wear, which the home never sees, blurs who they are.
#
# 2. Which of occupant a's activities has the widest comfortable humidity range? At each
#    activity's neutral temperature (0.5 clo, found at 50 %RH), the band spans 2d / s %RH along
#    the humidity axis, where s is the PMV change per %RH. Compute it for the three activities.
#    Is any of them narrower than the home's 30–70 %RH?

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 2
# The heat maps' table fine_pmv (0.5 clo) has PMV at 30 and 70 %RH for every temperature of
# fine_t: take the row nearest each activity's neutral temperature.
widths = []
for k, met_k in enumerate(occupant_a.met):
    t0 = bands[occupant_a.clothing][k, 0]  # neutral temperature at 50 %RH, °C
    row = fine_pmv[k, np.argmin(np.abs(fine_t - t0))]  # PMV along fine_h
    slope = (row[-1] - row[0]) / (fine_h[-1] - fine_h[0])  # PMV per %RH
    widths.append(2 * occupant_a.band / slope)
    print(
        f"activity {k} ({met_k} met) at {t0:.1f} °C: {slope:.4f} PMV per %RH, "
        f"band {widths[-1]:.0f} %RH wide"
    )
home_range = grid.humidity_max - grid.humidity_min
assert int(np.argmax(widths)) == 2 and min(widths) > home_range

# %% [markdown]
# Activity 2, the most active one. PMV is a heat imbalance times a factor that shrinks as the
# metabolic rate grows (ISO 7730's 0.303·exp(−0.036 M) + 0.028, M in W/m²), so the same change
# of the air moves the vote less for a body that works harder: the band is wider along the
# humidity axis (and, as the first figure showed, along the temperature axis too). All three
# bands are wider than the home's whole humidity range: at the right temperature every humidity
# on the grid is comfortable, one more reason the occupants never touch the humidity buttons.
#
# 3. Trace occupant b instead of a (same day index). What differs, and why?

# %% tags=["solution"] jupyter={"source_hidden": true}
# Solution to exercise 3
plot_trace(records, occupant=1, episode=TRACE_EPISODE)
# no leaves (checked above): the day's first activity is the one it starts in, done in one go
in_first = records.activity == records.activity[:, :, :1]
first_presses = (is_press & in_first).sum(-1)  # (occupant, day): on the way up from 18 °C
later_presses = (is_press & ~in_first).sum(-1)  # (occupant, day): between activities
for i, spec in enumerate(config.occupants):
    print(
        f"occupant {spec.name}: mean settled T per activity "
        f"{np.round(np.nanmean(settled_t[i], axis=0), 1)} °C; presses a day: "
        f"{first_presses[i].mean():.1f} in the first activity, "
        f"{later_presses[i].mean():.1f} after it, {th_steps[i].mean():.1f} in all"
    )
assert th_steps[1].mean() < th_steps[0].mean()
assert first_presses[1].mean() < first_presses[0].mean()
saved_first = (first_presses[0] - first_presses[1]).mean()  # presses a day b saves over a
saved_later = (later_presses[0] - later_presses[1]).mean()
assert 0 < saved_first < saved_later, "b saves a little at first and most between activities"

# %% [markdown]
# Occupant b makes more heat in every activity, so its comfortable ranges lie lower: on the way
# up from 18 °C in its first activity it stops pressing `incT` earlier, on average. Its three
# metabolic rates are also closer together (1.15–1.45 met against a's 1.0–1.4), so its ranges
# overlap more and the temperature it settled on often suits the next activity as well: most of
# the difference is in the presses between activities. Fewer presses, more reward, and it is
# just as comfortable as a. (The two traces need not show this day by day: each occupant's days
# are drawn separately, so b's day may differ from a's in outfit and activity order, and a
# lighter outfit alone moves the comfortable range about 1 °C up, as exercise 1 found.)
