"""Divergences between preferences: the paper's discretised Jensen-Shannon (Algorithm 1), the
exact Gaussian JS divergence by quadrature, and the two-sample Kolmogorov-Smirnov test.

Algorithm 1 discretises both densities on a fine grid of its own. When the readings themselves
lie on a grid (the home's), ``jsd_on_grid`` uses that grid instead: the two distributions of a
reading (each grid point's cell probability) are compared, so two preferences are as different
as the readings they produce. A std of 0 is then a point mass on one cell, not a degenerate grid.

All functions are elementwise over broadcastable parameter arrays, pure JAX, natural log.
"""

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.scipy.special import logsumexp
from jax.scipy.stats import norm

from models import Preferences, ReadingGrid, discretised_normal_log_prob

__all__ = [
    "COMBINE_METHODS",
    "DIVERGENCE_METHODS",
    "jsd_algorithm1",
    "jsd_gaussian",
    "jsd_on_grid",
    "ks_two_sample",
    "preference_divergence",
]

ALGORITHM1_GRID_SIZE = 512  # [choice] points of the discretisation grid
ALGORITHM1_GRID_WIDTH = 6.0  # [choice] half-width in stds; mass outside is below 2e-9
QUADRATURE_SIZE = 4096  # uniform quadrature nodes of the exact JS divergence
QUADRATURE_WIDTH = 10.0  # half-width in stds; tails beyond are below 1e-22
DIVERGENCE_METHODS = ("algorithm1", "gaussian")
COMBINE_METHODS = ("mean", "max")  # [choice] SPEC section 5; mean is the default


def _log_densities(mean_a, std_a, mean_b, std_b, size: int, width: float):
    """Log densities of both Gaussians on a uniform grid of ``size`` points spanning
    ``mean -/+ width std`` of both, and the grid step; shapes (..., size), (...).

    The grid is built as offsets from ``mean_a`` so float32 keeps its resolution at 20-70.
    """
    shift = mean_b - mean_a
    low = jnp.minimum(-width * std_a, shift - width * std_b)
    high = jnp.maximum(width * std_a, shift + width * std_b)
    offset = low[..., None] + (high - low)[..., None] * jnp.linspace(0.0, 1.0, size)
    log_a = norm.logpdf(offset / std_a[..., None]) - jnp.log(std_a)[..., None]
    log_b = norm.logpdf((offset - shift[..., None]) / std_b[..., None]) - jnp.log(std_b)[..., None]
    return log_a, log_b, (high - low) / (size - 1)


def _mixture_divergence(log_a: Array, log_b: Array) -> Array:
    """Pointwise ``(a log(a / m) + b log(b / m)) / 2`` with ``m = (a + b) / 2``, ``0 log 0 = 0``.

    Evaluated from log densities so that underflow gives 0, never ``0 * inf``.
    """
    log_middle = jnp.logaddexp(log_a, log_b) - jnp.log(2.0)

    def term(log_p: Array) -> Array:
        p = jnp.exp(log_p)
        return jnp.where(p > 0, p * (log_p - log_middle), 0.0)

    return 0.5 * (term(log_a) + term(log_b))


def _broadcast(*arrays) -> list[Array]:
    """Float arrays broadcast to a common shape."""
    return jnp.broadcast_arrays(*(jnp.asarray(x, dtype=jnp.result_type(float)) for x in arrays))


@partial(jax.jit, static_argnames=("grid_size",))
def jsd_algorithm1(
    mean_a,
    std_a,
    mean_b,
    std_b,
    *,
    amplification: float = 1.0,
    grid_size: int = ALGORITHM1_GRID_SIZE,
    grid_width: float = ALGORITHM1_GRID_WIDTH,
) -> Array:
    """The paper's Algorithm 1: ``amplification * sqrt(JS(d_a, d_b))``.

    ``d_a`` and ``d_b`` are the two Gaussian densities evaluated on one uniform grid of
    ``grid_size`` points spanning ``mean -/+ grid_width std`` of both, each normalised to sum to 1;
    their discrete JS divergence (natural log, ``0 log 0 = 0``) approximates the continuous one.
    Broadcasts over its parameter arrays.
    """
    arguments = _broadcast(mean_a, std_a, mean_b, std_b)
    log_a, log_b, _ = _log_densities(*arguments, grid_size, grid_width)
    log_a = log_a - logsumexp(log_a, axis=-1, keepdims=True)  # normalised: sum to 1
    log_b = log_b - logsumexp(log_b, axis=-1, keepdims=True)
    divergence = jnp.clip(_mixture_divergence(log_a, log_b).sum(-1), 0.0, jnp.log(2.0))
    return amplification * jnp.sqrt(divergence)


def jsd_on_grid(
    mean_a, std_a, mean_b, std_b, *, low: float, high: float, step: float,
    amplification: float = 1.0,
) -> Array:  # fmt: skip
    """Algorithm 1 on the readings' grid ``low, low + step, …, high``: ``amplification *
    sqrt(JS(p_a, p_b))`` with ``p`` the probability of each grid point's cell under each Gaussian
    (ends censored, ``models.grid``; each sums to 1). Broadcasts over its parameter arrays."""
    arguments = [x[..., None] for x in _broadcast(mean_a, std_a, mean_b, std_b)]
    points = jnp.asarray(low + step * np.arange(round((high - low) / step) + 1), float)
    log_a = discretised_normal_log_prob(points, *arguments[:2], low, high, step)
    log_b = discretised_normal_log_prob(points, *arguments[2:], low, high, step)
    divergence = jnp.clip(_mixture_divergence(log_a, log_b).sum(-1), 0.0, jnp.log(2.0))
    return amplification * jnp.sqrt(divergence)


@partial(jax.jit, static_argnames=("n_points",))
def jsd_gaussian(mean_a, std_a, mean_b, std_b, *, n_points: int = QUADRATURE_SIZE) -> Array:
    """Jensen-Shannon divergence (natural log, in [0, ln 2]) of two Gaussians, by quadrature.

    Rectangle rule on ``n_points`` uniform nodes over ``mean -/+ 10 std`` of both. The integrand is
    smooth and negligible at the ends, so the rule is spectrally accurate while the step stays
    below about a third of the smaller std (span / n_points < std_min / 3); float32 rounding then
    limits it to about 1e-7 (measured against scipy's adaptive quadrature).
    """
    arguments = _broadcast(mean_a, std_a, mean_b, std_b)
    log_a, log_b, step = _log_densities(*arguments, n_points, QUADRATURE_WIDTH)
    return jnp.clip(_mixture_divergence(log_a, log_b).sum(-1) * step, 0.0, jnp.log(2.0))


def _kolmogorov_survival(x: Array, n_terms: int = 100) -> Array:
    """P(K > x) of the Kolmogorov distribution, ``2 sum_k (-1)^(k-1) exp(-2 k^2 x^2)``."""
    k = jnp.arange(1, n_terms + 1, dtype=jnp.result_type(float))
    terms = (-1.0) ** (k - 1) * jnp.exp(-2.0 * k**2 * jnp.asarray(x)[..., None] ** 2)
    # The series converges slowly near 0, where the survival is 1.
    return jnp.where(x < 0.2, 1.0, jnp.clip(2.0 * terms.sum(-1), 0.0, 1.0))


@jax.jit
def ks_two_sample(
    x: Array, y: Array, x_mask: Array | None = None, y_mask: Array | None = None
) -> tuple[Array, Array]:
    """Two-sample Kolmogorov-Smirnov test of 1-D samples ``x`` (n,) and ``y`` (m,), two-sided.

    Optional boolean masks keep only some values of each sample (fixed shapes under jit; a sample
    needs at least one kept value). Returns (statistic D, p-value). D is exact (ties included), as
    scipy's ``ks_2samp``. The p-value is asymptotic: the Kolmogorov distribution at
    ``sqrt(n m / (n + m)) D`` with n, m the kept counts (scipy's ``kstwobign``); ``ks_2samp``'s
    default exact p-value differs from it for small samples.
    """
    dtype = jnp.result_type(float)
    x_mask = jnp.ones(x.shape, bool) if x_mask is None else jnp.asarray(x_mask, bool)
    y_mask = jnp.ones(y.shape, bool) if y_mask is None else jnp.asarray(y_mask, bool)
    n_x, n_y = x_mask.sum(), y_mask.sum()
    # One sort of the pooled values; each value steps its own sample's empirical CDF. The CDFs
    # are compared after the last of each run of tied values (where both have counted it).
    values = jnp.concatenate([jnp.asarray(x, dtype), jnp.asarray(y, dtype)])
    kept = jnp.concatenate([x_mask, y_mask])
    from_x = jnp.arange(values.shape[0]) < x.shape[0]
    values = jnp.where(kept, values, jnp.inf)  # dropped values sort last and weigh nothing
    order = jnp.argsort(values)
    values, kept, from_x = values[order], kept[order], from_x[order]
    cdf_x = jnp.cumsum(kept & from_x) / n_x
    cdf_y = jnp.cumsum(kept & ~from_x) / n_y
    run_ends = jnp.append(values[1:] != values[:-1], True)
    statistic = jnp.max(jnp.where(run_ends, jnp.abs(cdf_x - cdf_y), 0.0))
    effective = n_x * n_y / (n_x + n_y)
    return statistic, _kolmogorov_survival(jnp.sqrt(effective) * statistic)


@partial(jax.jit, static_argnames=("method", "combine", "grid"))
def preference_divergence(
    episode_preferences: Preferences,
    stored_preferences: Preferences,
    counts: Array,
    *,
    method: str = "algorithm1",
    combine: str = "mean",
    amplification: float = 1.0,
    grid: ReadingGrid | None = None,
) -> Array:
    """One divergence between an episode's preferences and stored ones.

    Shapes: episode (n_activities, 2), stored (..., n_activities, 2) (e.g. a whole pool),
    ``counts`` (n_activities,) valid observations of the episode. Each (activity, variable) pair is
    compared by ``method``: ``"algorithm1"`` (paper) or ``"gaussian"`` (the exact JS, square root,
    times ``amplification``, i.e. Algorithm 1 without discretisation); with ``grid`` (readings on
    a grid) ``"algorithm1"`` is ``jsd_on_grid`` on it. The values are combined by
    ``combine`` (``"mean"`` or ``"max"``) over the activities with at least one valid observation;
    activities without any are excluded, and with none at all the result is ``inf``.
    Returns shape (...,).
    """
    if method not in DIVERGENCE_METHODS:
        raise ValueError(f"method={method!r}: allowed {DIVERGENCE_METHODS}")
    if combine not in COMBINE_METHODS:
        raise ValueError(f"combine={combine!r}: allowed {COMBINE_METHODS}")
    arguments = (
        episode_preferences.mean,
        episode_preferences.std,
        stored_preferences.mean,
        stored_preferences.std,
    )
    if method == "algorithm1" and grid is not None:
        cells = jnp.stack(
            [
                jsd_on_grid(
                    *(x[..., v] for x in arguments),
                    low=grid.low[v],
                    high=grid.high[v],
                    step=grid.step[v],
                    amplification=amplification,
                )  # fmt: skip
                for v in range(2)
            ],
            axis=-1,
        )
    elif method == "algorithm1":
        cells = jsd_algorithm1(*arguments, amplification=amplification)
    else:
        cells = amplification * jnp.sqrt(jsd_gaussian(*arguments))
    observed = jnp.broadcast_to((jnp.asarray(counts) > 0)[:, None], cells.shape)
    if combine == "mean":
        total = jnp.where(observed, cells, 0.0).sum((-2, -1))
        combined = total / observed.sum((-2, -1))
    else:
        combined = jnp.where(observed, cells, -jnp.inf).max((-2, -1))
    return jnp.where(observed.any((-2, -1)), combined, jnp.inf)
