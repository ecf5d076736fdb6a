"""Readings on a grid: the probability of a grid reading under a Gaussian or Student-t preference.

The home sets temperature and humidity on a grid (1 °C and 5 %RH steps, SPEC §1), so a reading is
a grid point, not a draw from a density. A preference ``Normal(mu, sigma)`` gives the reading ``g``
the probability of its cell,

    P(reading = g) = Phi((g + step/2 - mu) / sigma) - Phi((g - step/2 - mu) / sigma),

with the ends censored (the lowest point takes all the mass below it, the highest all above: the
home cannot go beyond them). This stays a proper probability as ``sigma -> 0`` (the cell holding
``mu`` gets 1), so no floor on ``sigma`` is needed to keep it finite. The same construction with the
Student-t CDF gives the conjugate filter's discretised predictive.
"""

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
import numpyro.distributions as dist
from jax import Array
from jax.scipy.special import betainc, log_ndtr
from numpyro.distributions import constraints

__all__ = [
    "DiscretisedNormal",
    "ReadingGrid",
    "discretised_normal_log_prob",
    "discretised_student_t_log_prob",
    "grid_index",
    "grid_point_log_probabilities",
]

# A scale below this share of the step is raised to it before dividing: the cell holding the
# mean then keeps probability 1 - 1e-130 and the next cell exp(-316), as good as a point mass, and
# the log-likelihoods stay small enough for float32 beliefs to normalise (no 0 / 0, no -inf).
_MIN_SCALE_PER_STEP = 0.02
_FAR = 40.0  # standard scores beyond a cell taken as infinitely far (normal mass beyond: 1e-350)


def check_pair(name: str, value, *, lowest: str | None = None) -> tuple[float, float]:
    """``value`` as a (temperature, humidity) pair of floats, or ValueError naming ``name``:
    both finite, and > 0 (``lowest="positive"``) or ≥ 0 (``lowest="non-negative"``) when asked.
    The one check of every pair of the models package."""
    if len(value) != 2 or not all(np.isfinite(float(v)) for v in value):
        raise ValueError(f"{name}={value!r}: expected (temperature, humidity), two finite floats")
    if lowest == "positive" and min(value) <= 0:
        raise ValueError(f"{name}={value!r}: both entries must be > 0")
    if lowest == "non-negative" and min(value) < 0:
        raise ValueError(f"{name}={value!r}: both entries must be ≥ 0")
    return tuple(float(v) for v in value)


@dataclass(frozen=True)
class ReadingGrid:
    """The grid the readings lie on; every pair is (temperature °C, humidity %RH).

    ``low`` and ``high`` are the end points, ``step`` the spacing; readings are
    ``low + k * step`` for k = 0 … ``n_points - 1``, and the ends are censored (see module doc).
    """

    low: tuple[float, float]
    high: tuple[float, float]
    step: tuple[float, float]

    def __post_init__(self) -> None:
        for name in ("low", "high", "step"):
            # Tuples of floats: configs are hashed as static jit arguments.
            object.__setattr__(self, name, check_pair(name, getattr(self, name)))
        for v, variable in enumerate(("temperature", "humidity")):
            low, high, step = self.low[v], self.high[v], self.step[v]
            if not step > 0:
                raise ValueError(f"step={self.step!r}: the {variable} step must be > 0")
            points = (high - low) / step
            if not (high > low and abs(points - round(points)) < 1e-6):
                raise ValueError(
                    f"high={self.high!r}: the {variable} end must lie a whole number (≥ 1) of "
                    f"steps {step:g} above low = {low:g}"
                )

    def n_points(self, variable: int) -> int:
        """Number of grid points of ``variable`` (0 temperature, 1 humidity)."""
        return int(round((self.high[variable] - self.low[variable]) / self.step[variable])) + 1

    def points(self, variable: int) -> np.ndarray:
        """The grid points of ``variable``, shape (n_points,)."""
        return self.low[variable] + self.step[variable] * np.arange(self.n_points(variable))


def _cell_bounds(value, low: float, high: float, step: float) -> tuple[Array, Array]:
    """Lower and upper end of the cell of grid reading ``value``; ±inf at the censored ends."""
    half = 0.5 * step
    value = jnp.asarray(value, dtype=jnp.result_type(value, float))
    lower = jnp.where(value - half <= low, -jnp.inf, value - half)
    upper = jnp.where(value + half >= high, jnp.inf, value + half)
    return lower, upper


def discretised_normal_log_prob(value, loc, scale, low: float, high: float, step: float) -> Array:
    """Log probability of grid reading ``value`` under ``Normal(loc, scale)`` (elementwise).

    The mass of ``value``'s cell (module doc), computed in the tail where it is small:
    ``log Phi(b) + log(1 - Phi(a) / Phi(b))`` with the cell mirrored to the left of ``loc``.
    A censored end is placed 40 scales beyond the cell's other end (the mass beyond is below
    1e-300), so no infinity enters the arithmetic and gradients stay finite for NUTS.
    """
    value = jnp.asarray(value, dtype=jnp.result_type(value, float))
    half = 0.5 * step
    scale = jnp.maximum(scale, _MIN_SCALE_PER_STEP * step)
    a = (value - half - loc) / scale
    b = (value + half - loc) / scale
    a = jnp.where(value - half <= low, jnp.minimum(b, 0.0) - _FAR, a)
    b = jnp.where(value + half >= high, jnp.maximum(a, 0.0) + _FAR, b)
    mirrored = a + b > 0  # more of the cell right of loc: use Phi(-a) - Phi(-b) instead
    a, b = jnp.where(mirrored, -b, a), jnp.where(mirrored, -a, b)
    log_b = log_ndtr(b)
    return log_b + jnp.log(-jnp.expm1(log_ndtr(a) - log_b))


def _student_t_cdf(x: Array, df: Array) -> Array:
    """CDF of the standard Student-t with ``df`` degrees of freedom (±inf allowed)."""
    tail = 0.5 * betainc(0.5 * df, 0.5, df / (df + jnp.where(jnp.isfinite(x), x**2, jnp.inf)))
    return jnp.where(x < 0, tail, 1.0 - tail)


def discretised_student_t_log_prob(
    value, df, loc, scale, low: float, high: float, step: float
) -> Array:
    """Log probability of grid reading ``value`` under ``loc + scale * StudentT(df)``.

    The cell's mass ``F(b) - F(a)``, mirrored left of ``loc`` like the normal's; floored at the
    smallest positive float so that a cell the predictive cannot reach stays finite.
    """
    lower, upper = _cell_bounds(value, low, high, step)
    a, b = (lower - loc) / scale, (upper - loc) / scale
    mirrored = a + b > 0
    a, b = jnp.where(mirrored, -b, a), jnp.where(mirrored, -a, b)
    mass = _student_t_cdf(b, df) - _student_t_cdf(a, df)
    return jnp.log(jnp.maximum(mass, jnp.finfo(mass.dtype).tiny))


def grid_point_log_probabilities(mean, std, grid: ReadingGrid) -> tuple[Array, Array]:
    """Log probability of every grid point under Gaussians ``mean``, ``std`` of shape (..., 2):
    (temperature table (..., n_points(0)), humidity table (..., n_points(1))). A lookup in these
    tables is ``discretised_normal_log_prob`` of a grid reading, without its arithmetic."""
    return tuple(
        discretised_normal_log_prob(
            jnp.asarray(grid.points(v), jnp.result_type(float)),
            jnp.asarray(mean)[..., v, None],
            jnp.asarray(std)[..., v, None],
            grid.low[v],
            grid.high[v],
            grid.step[v],
        )  # fmt: skip
        for v in range(2)
    )


def grid_index(value, grid: ReadingGrid, variable: int) -> Array:
    """Index of the grid point nearest to ``value`` (clipped to the ends; int32)."""
    position = (value - grid.low[variable]) / grid.step[variable]
    index = jnp.round(jnp.where(jnp.isfinite(position), position, 0.0))
    return jnp.clip(index, 0, grid.n_points(variable) - 1).astype(jnp.int32)


class DiscretisedNormal(dist.Distribution):
    """A grid reading of ``Normal(loc, scale)``: the draw rounded to the nearest grid point and
    clipped to ``[low, high]``; ``log_prob`` is ``discretised_normal_log_prob``."""

    arg_constraints = {"loc": constraints.real, "scale": constraints.positive}
    support = constraints.real

    def __init__(self, loc, scale, low: float, high: float, step: float, *, validate_args=None):
        self.loc, self.scale = jnp.broadcast_arrays(jnp.asarray(loc), jnp.asarray(scale))
        self.low, self.high, self.step = low, high, step
        super().__init__(batch_shape=self.loc.shape, validate_args=validate_args)

    def sample(self, key, sample_shape=()):
        draws = dist.Normal(self.loc, self.scale).sample(key, sample_shape)
        nearest = self.low + self.step * jnp.round((draws - self.low) / self.step)
        return jnp.clip(nearest, self.low, self.high)

    def log_prob(self, value):
        return discretised_normal_log_prob(
            value, self.loc, self.scale, self.low, self.high, self.step
        )
