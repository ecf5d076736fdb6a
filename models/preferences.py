"""Thermal-preference model of occupants: the single statement of the probabilistic assumptions.

Generative story (SPEC section 6). Per occupant ``i`` and activity ``k`` there is a preference
mean ``mu[i, k, v]`` and standard deviation ``sigma[i, k, v]`` for each variable ``v``
(0 = temperature in degC, 1 = relative humidity in %RH). Every episode has one occupant
``z ~ Categorical(pi)``; each valid observation of that episode is
``x[t, v] ~ Normal(mu[z, k_t, v], sigma[z, k_t, v])``, temperature and humidity independent.
Readings on a grid (``models.grid.ReadingGrid``, e.g. the home's 1 °C and 5 %RH steps) are the
Gaussian draw rounded to the grid: each has the probability of its grid cell
(``DiscretisedNormal``), which stays proper as ``sigma -> 0``; without a grid the readings are
continuous and the density is Gaussian.
"12d" preferences have 3 activities, "4d" preferences have 1 (every activity maps to 0).

Everything else in the project (the online belief filter, the new-occupant rules, MCMC) uses the
likelihood defined here, so the model and the filter cannot drift apart.

Conjugate variant. Integrating ``mu`` and ``sigma`` out needs a conjugate prior: the
Normal-Inverse-Gamma ``NIG(loc, kappa, alpha, beta)``, ``sigma^2 ~ InverseGamma(alpha, beta)``
and ``mu | sigma^2 ~ Normal(loc, sigma^2 / kappa)``. Its posterior predictive for one more
observation is a Student-t (``nig_log_predictive``).
"""

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
from jax import Array
from jax.scipy.special import gammaln, logsumexp
from numpyro.distributions import constraints

from models.aims import aim_log_likelihood, check_aims_grid, reading_counts
from models.grid import (
    DiscretisedNormal,
    ReadingGrid,
    check_pair,
    discretised_normal_log_prob,
    discretised_student_t_log_prob,
)

__all__ = [
    "HUMIDITY",
    "N_ACTIVITIES",
    "N_VARIABLES",
    "REPRESENTATIONS",
    "STD_FLOOR",
    "TEMPERATURE",
    "EpisodeBatch",
    "NormalInverseGamma",
    "OrderedNormal",
    "PreferencePrior",
    "Preferences",
    "activity_index",
    "episode_aim_log_likelihood",
    "episode_batch",
    "episode_log_likelihood",
    "floor_std",
    "nig_log_predictive",
    "observation_log_likelihood",
    "occupant_model",
    "pointwise_log_likelihood",
    "reading_log_prob",
    "validated_preferences",
]

TEMPERATURE = 0  # index of temperature (degC) on the last axis of preference arrays
HUMIDITY = 1  # index of relative humidity (%RH) on the last axis
N_VARIABLES = 2  # temperature and humidity
N_ACTIVITIES = 3  # activities per episode (SPEC section 3); "12d" = 2 params x 2 vars x 3
# Preference rows per representation: one per activity ("12d") or one for the episode ("4d").
REPRESENTATIONS = {"12d": N_ACTIVITIES, "4d": 1}
STD_FLOOR = (0.5, 1.0)  # degC, %RH: humidity preferences are very narrow (SPEC section 3)


class EpisodeBatch(NamedTuple):
    """Episodes padded to a common length.

    ``activity`` int32 (n_episodes, n_steps) in 0..n_activities-1; ``temperature`` degC and
    ``humidity`` %RH, float (n_episodes, n_steps); ``mask`` bool (n_episodes, n_steps), True for a
    valid (``continue``/``leave``), present observation.
    """

    activity: Array
    temperature: Array
    humidity: Array
    mask: Array


class Preferences(NamedTuple):
    """Gaussian TH preferences: ``mean`` and ``std`` of shape (n_occupants, n_activities, 2).

    The last axis is (temperature degC, humidity %RH); ``std`` > 0. Single-occupant preferences
    (an episode's estimate) drop the leading axis: shape (n_activities, 2).
    """

    mean: Array
    std: Array


class NormalInverseGamma(NamedTuple):
    """Normal-Inverse-Gamma parameters, broadcastable arrays (usually (..., n_activities, 2)).

    ``sigma^2 ~ InverseGamma(alpha, beta)``, ``mu | sigma^2 ~ Normal(loc, sigma^2 / kappa)``.
    ``kappa`` and ``2 alpha`` act as pseudo-counts of observations behind ``loc`` and the scale.
    """

    loc: Array
    kappa: Array
    alpha: Array
    beta: Array


@dataclass(frozen=True)
class PreferencePrior:
    """Priors on the preference parameters; every pair is (temperature degC, humidity %RH).

    - ``mean_loc``, ``mean_scale``: ``mu ~ Normal(mean_loc, mean_scale)``; the defaults cover the
      15-29 degC and 30-70 %RH grid of the home (SPEC section 1) within about two scales.
    - ``std_scale``, ``std_floor``: ``sigma = std_floor + HalfNormal(std_scale)``, so every std is
      at least the floor (a TruncatedNormal at the floor, smooth for NUTS). A floor of 0 suits grid
      readings only: continuous readings of one value would send a Gaussian density to infinity.
    - ``nig_alpha``: shape of the conjugate NIG prior. Its other parameters are moment-matched to
      the priors above (``nig()``): ``beta = (alpha - 1) v`` so that ``E[sigma^2] = v``, the prior
      mean of ``sigma^2`` above, and ``kappa = v / mean_scale^2`` so that ``mu`` has prior std
      ``mean_scale`` at ``sigma^2 = v``; ``loc = mean_loc``.
    """

    mean_loc: tuple[float, float] = (22.0, 50.0)
    mean_scale: tuple[float, float] = (5.0, 15.0)
    std_scale: tuple[float, float] = (2.0, 5.0)
    std_floor: tuple[float, float] = STD_FLOOR
    nig_alpha: float = 2.0  # > 1 so that E[sigma^2] is finite

    def __post_init__(self) -> None:
        check_pair("mean_loc", self.mean_loc)
        for name in ("mean_scale", "std_scale"):
            check_pair(name, getattr(self, name), lowest="positive")
        check_pair("std_floor", self.std_floor, lowest="non-negative")
        for name in ("mean_loc", "mean_scale", "std_scale", "std_floor"):
            # Tuples, not lists from TOML: configs are hashed as static jit arguments.
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        if not (np.isfinite(self.nig_alpha) and self.nig_alpha > 1.0):
            raise ValueError(f"nig_alpha={self.nig_alpha!r}: must be a finite float > 1")

    def nig(self) -> NormalInverseGamma:
        """The moment-matched conjugate prior, arrays of shape (2,) (temperature, humidity)."""
        floor = np.asarray(self.std_floor)
        scale = np.asarray(self.std_scale)
        # E[(floor + |N(0, scale^2)|)^2] = floor^2 + 2 floor scale sqrt(2/pi) + scale^2
        variance = floor**2 + 2.0 * floor * scale * np.sqrt(2.0 / np.pi) + scale**2
        return NormalInverseGamma(
            loc=jnp.asarray(self.mean_loc, dtype=float),
            kappa=jnp.asarray(variance / np.asarray(self.mean_scale) ** 2, dtype=float),
            alpha=jnp.full((N_VARIABLES,), self.nig_alpha, dtype=float),
            beta=jnp.asarray((self.nig_alpha - 1.0) * variance, dtype=float),
        )


def floor_std(std: Array, std_floor: tuple[float, float]) -> Array:
    """Enforce the per-variable floor (degC, %RH) on a std array of shape (..., 2)."""
    return jnp.maximum(std, jnp.asarray(std_floor, dtype=jnp.result_type(std, float)))


def validated_preferences(mean, std) -> Preferences:
    """Preferences from concrete arrays of shape (n_occupants, n_activities, 2), checked.

    Raises ValueError on mismatched or wrong shapes, non-finite values or ``std <= 0``.
    """
    mean = np.asarray(mean, dtype=float)
    std = np.asarray(std, dtype=float)
    if mean.ndim != 3 or mean.shape[-1] != N_VARIABLES:
        raise ValueError(
            f"mean shape {mean.shape}: expected (n_occupants, n_activities, {N_VARIABLES})"
        )
    if std.shape != mean.shape:
        raise ValueError(f"std shape {std.shape}: must equal mean shape {mean.shape}")
    if not np.all(np.isfinite(mean)):
        raise ValueError(f"mean={mean.tolist()}: all entries must be finite")
    if not (np.all(np.isfinite(std)) and np.all(std > 0)):
        raise ValueError(f"std={std.tolist()}: all entries must be finite and > 0")
    return Preferences(mean=jnp.asarray(mean), std=jnp.asarray(std))


def episode_batch(activity, temperature, humidity, mask=None, n_activities: int = N_ACTIVITIES):
    """An EpisodeBatch from concrete arrays of shape (n_episodes, n_steps), checked.

    ``mask`` defaults to all valid; it is set False wherever a reading is NaN. Raises ValueError on
    mismatched shapes or an activity index outside 0..n_activities-1 at a valid step.
    """
    activity = np.asarray(activity)
    temperature = np.asarray(temperature, dtype=float)
    humidity = np.asarray(humidity, dtype=float)
    mask = np.ones(activity.shape, bool) if mask is None else np.asarray(mask, dtype=bool)
    if activity.ndim != 2:
        raise ValueError(f"activity shape {activity.shape}: expected (n_episodes, n_steps)")
    for name, array in (("temperature", temperature), ("humidity", humidity), ("mask", mask)):
        if array.shape != activity.shape:
            raise ValueError(f"{name} shape {array.shape}: must equal activity {activity.shape}")
    if not np.issubdtype(activity.dtype, np.integer):
        raise ValueError(f"activity dtype {activity.dtype}: expected integers")
    mask = mask & np.isfinite(temperature) & np.isfinite(humidity)
    bad = mask & ((activity < 0) | (activity >= n_activities))
    if bad.any():
        raise ValueError(
            f"activity={int(activity[bad][0])} at a valid step: allowed 0..{n_activities - 1}"
        )
    return EpisodeBatch(
        activity=jnp.asarray(activity, dtype=jnp.int32),
        temperature=jnp.asarray(temperature),
        humidity=jnp.asarray(humidity),
        mask=jnp.asarray(mask),
    )


def activity_index(activity: Array, n_activities: int) -> Array:
    """The preference row of each activity: itself for 12d, 0 for 4d (``n_activities == 1``)."""
    activity = jnp.asarray(activity, dtype=jnp.int32)
    return jnp.zeros_like(activity) if n_activities == 1 else activity


def _observations(temperature: Array, humidity: Array, mask: Array) -> Array:
    """Stacked (..., 2) readings with masked entries replaced by 0 (keeps NaN out of gradients)."""
    readings = jnp.stack([jnp.asarray(temperature), jnp.asarray(humidity)], axis=-1)
    return jnp.where(jnp.asarray(mask)[..., None], readings, 0.0)


def reading_log_prob(readings: Array, mean: Array, std: Array, grid: ReadingGrid | None) -> Array:
    """Log-likelihood of readings (..., 2) under Gaussian preferences (..., 2), summed over the
    two variables: the log probability of each grid cell (``grid``) or the log density (None)."""
    if grid is None:
        return dist.Normal(mean, std).log_prob(readings).sum(-1)
    return sum(
        discretised_normal_log_prob(
            readings[..., v], mean[..., v], std[..., v], grid.low[v], grid.high[v], grid.step[v]
        )
        for v in range(N_VARIABLES)
    )


def pointwise_log_likelihood(
    preferences: Preferences,
    activity: Array,
    temperature: Array,
    humidity: Array,
    mask: Array,
    grid: ReadingGrid | None = None,
) -> Array:
    """Log-likelihood of each observation under each occupant, shape (*obs_shape, n_occupants).

    Plug-in Gaussian, temperature and humidity independent: the probability of the reading's
    cell when the readings lie on ``grid``, the density when ``grid`` is None; 0 where ``mask`` is
    False or a reading is NaN. ``preferences`` has shape (n_occupants, n_activities, 2).
    """
    mask = jnp.asarray(mask) & jnp.isfinite(temperature) & jnp.isfinite(humidity)
    readings = _observations(temperature, humidity, mask)
    rows = activity_index(activity, preferences.mean.shape[-2])
    mean = jnp.moveaxis(preferences.mean[:, rows], 0, -2)  # (*obs_shape, n_occupants, 2)
    std = jnp.moveaxis(preferences.std[:, rows], 0, -2)
    log_likelihood = reading_log_prob(readings[..., None, :], mean, std, grid)
    return jnp.where(mask[..., None], log_likelihood, 0.0)


def observation_log_likelihood(
    preferences: Preferences,
    activity: Array,
    temperature: Array,
    humidity: Array,
    mask: Array,
    grid: ReadingGrid | None = None,
) -> Array:
    """Joint log-likelihood of all the given observations under each occupant, (n_occupants,)."""
    pointwise = pointwise_log_likelihood(preferences, activity, temperature, humidity, mask, grid)
    return pointwise.reshape(-1, pointwise.shape[-1]).sum(0)


def episode_log_likelihood(
    preferences: Preferences, episodes: EpisodeBatch, grid: ReadingGrid | None = None
) -> Array:
    """Log-likelihood of each episode under each occupant, shape (n_episodes, n_occupants)."""
    pointwise = pointwise_log_likelihood(preferences, *episodes, grid)
    return pointwise.sum(-2)


def nig_log_predictive(nig: NormalInverseGamma, value: Array, grid: ReadingGrid | None = None):
    """Log density of ``value`` (..., 2) under the NIG posterior predictive Student-t, per
    variable: ``t(df=2 alpha, loc, scale=sqrt(beta (kappa + 1) / (alpha kappa)))``; with ``grid``
    the log probability of the reading's grid cell under that Student-t.
    """
    df = 2.0 * nig.alpha
    scale = jnp.sqrt(nig.beta * (nig.kappa + 1.0) / (nig.alpha * nig.kappa))
    if grid is not None:
        return jnp.stack(
            [
                discretised_student_t_log_prob(
                    value[..., v],
                    df[..., v],
                    nig.loc[..., v],
                    scale[..., v],
                    grid.low[v],
                    grid.high[v],
                    grid.step[v],
                )  # fmt: skip
                for v in range(N_VARIABLES)
            ],
            axis=-1,
        )
    z = (value - nig.loc) / scale
    return (
        gammaln(0.5 * (df + 1.0))
        - gammaln(0.5 * df)
        - 0.5 * jnp.log(df * jnp.pi)
        - jnp.log(scale)
        - 0.5 * (df + 1.0) * jnp.log1p(z**2 / df)
    )


class OrderedNormal(dist.Distribution):
    """Order statistics of ``size`` iid ``Normal(loc, scale)``: a sorted vector, event (size,).

    Density ``size! * prod_j Normal(x_j | loc, scale)`` on increasing vectors; numpyro maps it to
    unconstrained space with the ordered transform.
    """

    arg_constraints = {"loc": constraints.real, "scale": constraints.positive}
    support = constraints.ordered_vector
    reparametrized_params = ["loc", "scale"]

    def __init__(self, loc: float, scale: float, size: int, *, validate_args=None):
        self.loc, self.scale, self.size = loc, scale, size
        super().__init__(batch_shape=(), event_shape=(size,), validate_args=validate_args)

    def sample(self, key, sample_shape=()):
        draws = self.loc + self.scale * jax.random.normal(key, sample_shape + (self.size,))
        return jnp.sort(draws, axis=-1)

    def log_prob(self, value):
        log_density = dist.Normal(self.loc, self.scale).log_prob(value).sum(-1)
        return log_density + gammaln(self.size + 1.0)


def _sample_preferences(
    n_occupants: int, n_activities: int, prior: PreferencePrior, order_occupants: bool
) -> Preferences:
    """Sample sites ``temperature_mean``, ``temperature_std``, ``humidity_mean``,
    ``humidity_std``, each of shape (n_occupants, n_activities).

    With ``order_occupants`` the activity-0 temperature means are an ordered vector across
    occupants (site ``temperature_mean_ordered``, the order statistics of the Normal prior; the
    remaining activities are site ``temperature_mean_rest``) and ``temperature_mean`` is a
    deterministic site.
    """
    means, stds = [], []
    with (
        numpyro.plate("occupants", n_occupants, dim=-2),
        numpyro.plate("activities", n_activities, dim=-1),
    ):
        for v, name in enumerate(("temperature", "humidity")):
            mean_prior = dist.Normal(prior.mean_loc[v], prior.mean_scale[v])
            if order_occupants and v == TEMPERATURE:
                means.append(None)  # filled below, outside the plates
            else:
                means.append(numpyro.sample(f"{name}_mean", mean_prior))
            floor = prior.std_floor[v]
            std_prior = dist.TruncatedNormal(floor, prior.std_scale[v], low=floor)
            stds.append(numpyro.sample(f"{name}_std", std_prior))
    if order_occupants:
        loc, scale = prior.mean_loc[TEMPERATURE], prior.mean_scale[TEMPERATURE]
        first = numpyro.sample("temperature_mean_ordered", OrderedNormal(loc, scale, n_occupants))
        columns = [first[:, None]]
        if n_activities > 1:
            with (
                numpyro.plate("occupants_rest", n_occupants, dim=-2),
                numpyro.plate("activities_rest", n_activities - 1, dim=-1),
            ):
                columns.append(numpyro.sample("temperature_mean_rest", dist.Normal(loc, scale)))
        means[TEMPERATURE] = numpyro.deterministic(
            "temperature_mean", jnp.concatenate(columns, axis=1)
        )
    return Preferences(mean=jnp.stack(means, axis=-1), std=jnp.stack(stds, axis=-1))


def episode_aim_log_likelihood(
    preferences: Preferences, within_std: Array, episodes: EpisodeBatch, grid: ReadingGrid
) -> Array:
    """Log-likelihood of each episode under each occupant in the daily-aims model (aims
    integrated out, ``models.aims``), shape (n_episodes, n_occupants); ``within_std`` (2,)."""
    mask = episodes.mask & jnp.isfinite(episodes.temperature) & jnp.isfinite(episodes.humidity)
    readings = _observations(episodes.temperature, episodes.humidity, mask)
    counts = reading_counts(episodes.activity, readings, mask, grid, N_ACTIVITIES)
    rows = activity_index(jnp.arange(N_ACTIVITIES), preferences.mean.shape[-2])
    within_std = jnp.asarray(within_std, jnp.result_type(float))
    return aim_log_likelihood(preferences.mean, preferences.std, within_std, counts, grid, rows)


def _sampled_aims(preferences: Preferences, z: Array, activity: Array) -> Array:
    """Sites ``temperature_aim``, ``humidity_aim``: each episode's aim per activity, drawn from
    its occupant's preference; returns each step's aim (n_episodes, n_steps, 2)."""
    rows = activity_index(jnp.arange(N_ACTIVITIES), preferences.mean.shape[-2])
    mean = preferences.mean[z[:, None], rows]  # (n_episodes, N_ACTIVITIES, 2)
    std = preferences.std[z[:, None], rows]
    aims = jnp.stack(
        [
            numpyro.sample(f"{name}_aim", dist.Normal(mean[..., v], std[..., v]).to_event(1))
            for v, name in enumerate(("temperature", "humidity"))
        ],
        axis=-1,
    )
    step_activity = jnp.clip(jnp.asarray(activity, jnp.int32), 0, N_ACTIVITIES - 1)
    return aims[jnp.arange(aims.shape[0])[:, None], step_activity]


def occupant_model(
    episodes: EpisodeBatch,
    n_occupants: int,
    n_activities: int = N_ACTIVITIES,
    prior: PreferencePrior = PreferencePrior(),
    identity_probs: Array | None = None,
    preferences: Preferences | None = None,
    marginalize_identity: bool = False,
    order_occupants: bool = False,
    observed: bool = True,
    grid: ReadingGrid | None = None,
    daily_aims: bool = False,
    within_std: Array | None = None,
) -> None:
    """numpyro model of preferences, episode identities and TH observations.

    - Preferences: sampled (``_sample_preferences`` sites) unless ``preferences`` is given, then
      fixed (plug-in; their shape then sets the number of activities).
    - Identity: plate ``episodes``; ``z ~ Categorical(identity_probs)`` (uniform by default),
      site ``z`` of shape (n_episodes,). With ``marginalize_identity`` the site ``z`` is replaced by
      the factor ``episode_log_likelihood`` = ``logsumexp_i(log pi_i + log p(episode | i))``, shape
      (n_episodes,): what NUTS uses, and the pointwise unit for LOO over episodes.
    - Observations: sites ``temperature`` and ``humidity`` of shape (n_episodes,) with event shape
      (n_steps,), ``Normal(mu[z, k], sigma[z, k])`` masked by ``episodes.mask``.
    - ``order_occupants``: breaks label switching when identities are unknown, by ordering the
      activity-0 temperature means across occupants (see ``_sample_preferences``).
    - ``observed=False`` samples the observation sites instead of conditioning on the episode's
      readings (prior/posterior predictive checks; masked steps are sampled too).
    - ``n_activities = 1`` is the 4d model: every activity maps to row 0.
    - ``grid``: the readings lie on this grid, each a ``DiscretisedNormal``; None = continuous.
    - ``daily_aims`` (needs ``grid``; ``models.aims``): each episode and activity has an aim, sites
      ``temperature_aim`` and ``humidity_aim`` (n_episodes,) with event (N_ACTIVITIES,),
      ``Normal(mu[z, k], sigma[z, k])``, and the readings scatter around it with the spread within
      a day, sites ``temperature_within_std`` and ``humidity_within_std`` (HalfNormal of the
      prior's ``std_scale``), or ``within_std`` (2,) fixed. Marginalised, the aims are integrated
      out (``aim_log_likelihood``).
    """
    if preferences is None:
        preferences = _sample_preferences(n_occupants, n_activities, prior, order_occupants)
    if daily_aims:
        check_aims_grid(grid)
        if within_std is None:
            within_std = jnp.stack(
                [
                    numpyro.sample(f"{name}_within_std", dist.HalfNormal(prior.std_scale[v]))
                    for v, name in enumerate(("temperature", "humidity"))
                ]
            )
    if identity_probs is None:
        identity_probs = jnp.full((n_occupants,), 1.0 / n_occupants)
    log_identity = jnp.log(identity_probs)
    n_episodes = episodes.activity.shape[0]
    with numpyro.plate("episodes", n_episodes, dim=-1):
        if marginalize_identity:
            if daily_aims:
                per_occupant = episode_aim_log_likelihood(preferences, within_std, episodes, grid)
            else:
                per_occupant = episode_log_likelihood(preferences, episodes, grid)
            numpyro.factor(
                "episode_log_likelihood",
                logsumexp(log_identity + per_occupant, axis=-1),
            )
            return
        z = numpyro.sample("z", dist.Categorical(probs=identity_probs))
        mask = episodes.mask & jnp.isfinite(episodes.temperature) & jnp.isfinite(episodes.humidity)
        readings = _observations(episodes.temperature, episodes.humidity, mask)
        rows = activity_index(episodes.activity, preferences.mean.shape[-2])
        mean = preferences.mean[z[:, None], rows]  # (n_episodes, n_steps, 2)
        std = preferences.std[z[:, None], rows]
        if daily_aims:
            mean, std = _sampled_aims(preferences, z, episodes.activity), within_std
            std = jnp.broadcast_to(std, mean.shape)
        for v, name in enumerate(("temperature", "humidity")):
            if grid is None:
                reading = dist.Normal(mean[..., v], std[..., v])
            else:
                reading = DiscretisedNormal(
                    mean[..., v], std[..., v], grid.low[v], grid.high[v], grid.step[v]
                )
            numpyro.sample(
                name,
                reading.mask(mask).to_event(1),
                obs=readings[..., v] if observed else None,
            )
