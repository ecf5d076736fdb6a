"""Online belief over the known occupants: the exact posterior of the episode's identity ``z``.

Pure JAX, log space, one unbatched step at a time (``update_belief``); ``jax.vmap`` it over homes.
Two likelihoods, chosen by the static ``FilterConfig.likelihood``:

- ``"plugin"`` (the paper's): each occupant's pool entry is taken as its true Gaussian
  preference; a valid observation multiplies the belief by its Gaussian density (the likelihood
  of ``models.preferences``, shared with the numpyro model).
- ``"conjugate"``: each occupant's preferences are unknown with a Normal-Inverse-Gamma
  posterior: the prior of ``FilterConfig.prior`` updated with its pool entry read as
  ``pseudo_count`` observations of that mean and sd (``nig_from_preferences``). Within the
  episode the occupant's NIG is updated with the episode's own observations so far, so a new
  observation is weighted by the Student-t posterior predictive; the product of predictives is
  the occupant's marginal likelihood of the episode, so the belief is the exact posterior of ``z``
  given the episode so far, with the preferences integrated out.

Readings on a grid (``FilterConfig.grid``, the home's 1 °C and 5 %RH steps) are scored by the
probability of their grid cell (``models.grid``) instead of a density: the plug-in's Gaussian and
the conjugate's Student-t predictive integrated over the cell. The conjugate variant then updates
each NIG with the grid readings as if they were exact values (a grid reading is not conjugate to
the NIG); its evidence is the product of the discretised predictives, with no closed form.

The episode's running moments (the paper's mu_e, sigma_e) travel in the state; the conjugate
likelihood needs them and end-of-episode rules read them.
"""

from dataclasses import dataclass, field
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.scipy.special import logsumexp

from inference.estimators import (
    MomentState,
    init_moments,
    moments_from_observations,
    nig_from_preferences,
    nig_log_marginal_likelihood,
    nig_update,
    update_moments,
)
from models import (
    N_ACTIVITIES,
    STD_FLOOR,
    NormalInverseGamma,
    PreferencePrior,
    Preferences,
    ReadingGrid,
    activity_index,
    floor_std,
    grid_index,
    grid_point_log_probabilities,
    nig_log_predictive,
    observation_log_likelihood,
)

__all__ = [
    "LIKELIHOODS",
    "PSEUDO_COUNT",
    "BeliefState",
    "FilterConfig",
    "FilterParams",
    "belief_probabilities",
    "episode_log_evidence",
    "filter_episode",
    "filter_params",
    "init_belief",
    "update_belief",
]

LIKELIHOODS = ("plugin", "conjugate")
PSEUDO_COUNT = 40.0  # [choice] observations a pool entry is worth: about one activity's 40 steps


@dataclass(frozen=True)
class FilterConfig:
    """Static filter settings.

    - ``likelihood``: ``"plugin"`` (paper, default) or ``"conjugate"``.
    - ``grid``: the grid the readings lie on (their cells' probabilities are the likelihood), or
      None for continuous readings (densities, the paper).
    - ``std_floor``: (degC, %RH) floor enforced on every pool std before use; None = the
      likelihood's own (``floor``): ``STD_FLOOR`` for continuous readings, none (0) on a grid,
      where a std of 0 is a proper point mass on one cell.
    - ``pseudo_count``: conjugate only, how many observations a pool entry is worth.
    - ``prior``: conjugate only, the NIG prior is ``prior.nig()``; also the fresh-occupant prior of
      the Bayesian new-occupant rule.
    """

    likelihood: str = "plugin"
    grid: ReadingGrid | None = None
    std_floor: tuple[float, float] | None = None
    pseudo_count: float = PSEUDO_COUNT
    prior: PreferencePrior = field(default_factory=PreferencePrior)

    def __post_init__(self) -> None:
        if self.likelihood not in LIKELIHOODS:
            raise ValueError(f"likelihood={self.likelihood!r}: allowed {LIKELIHOODS}")
        if self.grid is not None and not isinstance(self.grid, ReadingGrid):
            raise ValueError(f"grid={self.grid!r}: expected a ReadingGrid or None (continuous)")
        if self.std_floor is not None:
            floor = tuple(float(f) for f in self.std_floor)
            object.__setattr__(self, "std_floor", floor)  # hashable: configs are static jit args
            lowest = "≥ 0" if self.grid is not None else "> 0 (continuous readings)"
            if len(floor) != 2 or not all(
                np.isfinite(f) and (f >= 0 if self.grid is not None else f > 0) for f in floor
            ):
                raise ValueError(
                    f"std_floor={self.std_floor!r}: expected two finite floats {lowest}"
                )
        if not (np.isfinite(self.pseudo_count) and self.pseudo_count > 0):
            raise ValueError(f"pseudo_count={self.pseudo_count!r}: must be a finite float > 0")

    @property
    def floor(self) -> tuple[float, float]:
        """The std floor in use (degC, %RH): ``std_floor``, or the likelihood's own if None."""
        if self.std_floor is not None:
            return self.std_floor
        return STD_FLOOR if self.grid is None else (0.0, 0.0)


class FilterParams(NamedTuple):
    """Pool as the filter sees it; arrays of shape (n_occupants, n_activities, 2).

    ``preferences`` with std floored; ``nig`` the conjugate NIG of each pool entry;
    ``point_log_probabilities``, for the plug-in filter on a grid, each entry's log probability of
    every grid point: (n_occupants, n_activities, n_points) for temperature, then humidity. A step
    then looks its reading's point up (the nearest one) instead of computing its cell.
    """

    preferences: Preferences
    nig: NormalInverseGamma
    point_log_probabilities: tuple[Array, Array] | None = None


class BeliefState(NamedTuple):
    """``log_belief`` (n_occupants,) normalised; ``moments`` of the episode's valid readings."""

    log_belief: Array
    moments: MomentState


def filter_params(preferences: Preferences, config: FilterConfig = FilterConfig()) -> FilterParams:
    """Filter parameters from pool preferences of shape (n_occupants, n_activities, 2)."""
    floored = Preferences(
        mean=jnp.asarray(preferences.mean), std=floor_std(preferences.std, config.floor)
    )
    nig = nig_from_preferences(floored, config.prior.nig(), config.pseudo_count)
    tables = None
    if config.grid is not None and config.likelihood == "plugin":
        tables = grid_point_log_probabilities(floored.mean, floored.std, config.grid)
    return FilterParams(preferences=floored, nig=nig, point_log_probabilities=tables)


def init_belief(occupants: int | Array, n_activities: int = N_ACTIVITIES) -> BeliefState:
    """Belief at the start of an episode.

    ``occupants`` is the number of occupants (uniform belief) or a log prior of shape
    (n_occupants,) (normalised here; ``-inf`` excludes an occupant, e.g. an unused pool slot).
    """
    if isinstance(occupants, int):
        log_prior = jnp.full((occupants,), -jnp.log(occupants))
    else:
        log_prior = jnp.asarray(occupants, dtype=jnp.result_type(float))
        log_prior = log_prior - logsumexp(log_prior)
    return BeliefState(log_belief=log_prior, moments=init_moments(n_activities))


def _step_log_likelihood(
    moments: MomentState,
    params: FilterParams,
    activity: Array,
    temperature: Array,
    humidity: Array,
    valid: Array,
    config: FilterConfig,
) -> Array:
    """Log-likelihood (n_occupants,) of one observation given the episode so far."""
    if params.point_log_probabilities is not None:
        row = activity_index(activity, params.preferences.mean.shape[1])
        log_likelihood = sum(
            table[:, row, grid_index(reading, config.grid, v)]
            for v, (table, reading) in enumerate(
                zip(params.point_log_probabilities, (temperature, humidity), strict=True)
            )
        )
        return jnp.where(valid, log_likelihood, 0.0)
    if config.likelihood == "plugin":
        return observation_log_likelihood(
            params.preferences, activity, temperature, humidity, valid, config.grid
        )
    row = activity_index(activity, moments.count.shape[0])
    occupant_nig = NormalInverseGamma(*(part[:, row] for part in params.nig))
    posterior = nig_update(
        occupant_nig, moments.count[row], moments.mean[row], moments.sum_squares[row]
    )
    reading = jnp.stack([temperature, humidity])
    return nig_log_predictive(posterior, jnp.where(valid, reading, 0.0), config.grid).sum(-1)


def _observe(moments: MomentState, params, activity, temperature, humidity, valid, config):
    """One step's (log-likelihood given the episode so far (n_occupants,), 0 where the step is
    not valid or reads NaN; whether it counted; the episode's moments after it)."""
    valid = jnp.asarray(valid) & jnp.isfinite(temperature) & jnp.isfinite(humidity)
    log_likelihood = _step_log_likelihood(
        moments, params, activity, temperature, humidity, valid, config
    )
    moments = update_moments(moments, activity, temperature, humidity, valid)
    return jnp.where(valid, log_likelihood, 0.0), valid, moments


def update_belief(
    state: BeliefState,
    params: FilterParams,
    activity: Array,
    temperature: Array,
    humidity: Array,
    valid: Array,
    config: FilterConfig = FilterConfig(),
) -> BeliefState:
    """Bayes' rule for one step (scalars ``activity``, ``temperature`` degC, ``humidity`` %RH).

    A step that is not ``valid`` or has a NaN reading leaves the state unchanged.
    """
    log_likelihood, counted, moments = _observe(
        state.moments, params, activity, temperature, humidity, valid, config
    )
    joint = state.log_belief + log_likelihood
    log_belief = jnp.where(counted, joint - logsumexp(joint), state.log_belief)
    return BeliefState(log_belief=log_belief, moments=moments)


def belief_probabilities(state: BeliefState) -> Array:
    """The belief as probabilities, shape (n_occupants,)."""
    return jnp.exp(state.log_belief)


def filter_episode(
    params: FilterParams,
    activity: Array,
    temperature: Array,
    humidity: Array,
    valid: Array,
    config: FilterConfig = FilterConfig(),
    state: BeliefState | None = None,
) -> tuple[BeliefState, Array]:
    """Run ``update_belief`` over an episode of shape (n_steps,) with ``lax.scan``.

    Starts from ``state`` (uniform belief and empty moments by default). Returns the final state
    and the belief probabilities after every step, shape (n_steps, n_occupants).
    """
    if state is None:
        n_occupants, n_activities = params.preferences.mean.shape[:2]
        state = init_belief(n_occupants, n_activities)

    def step(carry: BeliefState, observation) -> tuple[BeliefState, Array]:
        carry = update_belief(carry, params, *observation, config)
        return carry, belief_probabilities(carry)

    return jax.lax.scan(step, state, (activity, temperature, humidity, valid))


def _sequential_log_evidence(
    params: FilterParams,
    activity: Array,
    temperature: Array,
    humidity: Array,
    valid: Array,
    config: FilterConfig,
    n_activities: int,
) -> Array:
    """Sum over the episode of each step's log-likelihood given the steps before it, (n_occ,)."""

    def step(carry, observation):
        moments, total = carry
        log_likelihood, _, moments = _observe(moments, params, *observation, config)
        return (moments, total + log_likelihood), None

    n_occupants = params.nig.loc.shape[0]
    start = (init_moments(n_activities), jnp.zeros((n_occupants,), params.nig.loc.dtype))
    (_, total), _ = jax.lax.scan(step, start, (activity, temperature, humidity, valid))
    return total


@partial(jax.jit, static_argnames=("config",))
def episode_log_evidence(
    params: FilterParams,
    activity: Array,
    temperature: Array,
    humidity: Array,
    valid: Array,
    config: FilterConfig = FilterConfig(),
) -> Array:
    """Log marginal likelihood of a whole episode under each occupant, shape (n_occupants,).

    Plug-in: the sum of Gaussian log densities (or cell log probabilities on a grid).
    Conjugate: the closed-form NIG marginal likelihood of the episode's statistics, equal to the
    sum of the filter's sequential Student-t predictives; on a grid, that sum of discretised
    predictives itself (no closed form). ``log_prior + evidence``, normalised, is the filter's
    final belief.
    """
    if config.likelihood == "plugin":
        return observation_log_likelihood(
            params.preferences, activity, temperature, humidity, valid, config.grid
        )
    n_activities = params.preferences.mean.shape[1]
    if config.grid is not None:
        return _sequential_log_evidence(
            params, activity, temperature, humidity, valid, config, n_activities
        )
    moments = moments_from_observations(activity, temperature, humidity, valid, n_activities)
    per_cell = nig_log_marginal_likelihood(
        params.nig, moments.count[:, None], moments.mean, moments.sum_squares
    )
    return per_cell.sum((-2, -1))
