"""Daily aims: readings of one episode and activity are one choice, not independent draws.

An occupant does not draw each reading afresh. In each activity of each episode it settles on a
TH and stays there (in the simulated home: about 40 readings at one grid point, moved from day to
day by the outfit it wears). The independent-readings model (``models.preferences``) cannot
reproduce those blocks. The daily-aims model adds the day:

- per episode ``e`` and activity ``k`` an aim ``m[e, k, v] ~ Normal(mu[z, k, v], sigma[z, k, v])``:
  ``mu`` and ``sigma`` are the occupant's preference, ``sigma`` now its spread between days;
- each valid reading ``x[t, v] ~ DiscretisedNormal(m[e, k_t, v], within_std[v])`` on the grid:
  the spread within a day, shared by every occupant.

The aims are integrated out on a fine grid of nodes: each grid cell split into
``AIM_NODES_PER_STEP`` equal node cells, from ``AIM_MARGIN_STEPS`` cells below the grid's lowest
cell to as many above its highest. The aim's Gaussian is discretised on the node cells (each node
the probability of its cell, the outermost censored, so it stays proper as ``sigma -> 0``), and the
readings of an (episode, activity) enter as counts per grid point,

    log p(readings of e, k | z)
        = sum_v logsumexp_j [ log w_j(mu, sigma) + sum_g n[e, k, v, g] log P(g | node_j, within) ].

Node cells tile the grid cells, so with the within-day spread at 0 this is exactly the probability
that the aim falls in the readings' cell: a block of 40 equal readings is one piece of evidence,
not 40. A spread within a day of a node or more is integrated to a few 1e-3 nats (tests).
"""

import jax.numpy as jnp
from jax import Array
from jax.scipy.special import logsumexp

from models.grid import ReadingGrid, discretised_normal_log_prob, grid_index

__all__ = [
    "AIM_MARGIN_STEPS",
    "AIM_NODES_PER_STEP",
    "aim_log_likelihood",
    "aim_nodes",
    "check_aims_grid",
    "reading_counts",
]

# [choice] node cells per grid cell. Node cells tile the grid cells, so a spread within a day of 0
# is exact for any count; 20 keeps a spread of a node (a 20th of a step) within 2e-3 nats of
# adaptive quadrature and the models.grid floor of a 50th of a step within 0.05 nats (tests), where
# 10 nodes are 5e-3 and 0.08 nats off (measured) for a third less time per NUTS gradient.
AIM_NODES_PER_STEP = 20
AIM_MARGIN_STEPS = 2  # [choice] grid cells of nodes beyond each end; further aims read as the end


def aim_nodes(grid: ReadingGrid, variable: int) -> ReadingGrid:
    """The quadrature nodes of ``variable``'s aims, as a one-variable grid (both pairs equal): the
    centres of ``AIM_NODES_PER_STEP`` equal cells per grid cell, from ``AIM_MARGIN_STEPS`` cells
    below the lowest grid cell to as many above the highest."""
    step = grid.step[variable] / AIM_NODES_PER_STEP
    first_edge = grid.low[variable] - (AIM_MARGIN_STEPS + 0.5) * grid.step[variable]
    low = first_edge + 0.5 * step
    high = low + step * (AIM_NODES_PER_STEP * (grid.n_points(variable) + 2 * AIM_MARGIN_STEPS) - 1)
    return ReadingGrid(low=(low, low), high=(high, high), step=(step, step))


def reading_counts(
    activity: Array, readings: Array, mask: Array, grid: ReadingGrid, n_activities: int
) -> tuple[Array, Array]:
    """Valid readings per (episode, activity, grid point): (temperature counts
    (n_episodes, n_activities, n_points(0)), humidity counts (..., n_points(1))), float.

    ``activity`` and ``mask`` (n_episodes, n_steps); ``readings`` (n_episodes, n_steps, 2)."""
    activity_one_hot = (activity[..., None] == jnp.arange(n_activities)) & mask[..., None]
    counts = []
    for v in range(2):
        index = grid_index(readings[..., v], grid, v)
        point_one_hot = index[..., None] == jnp.arange(grid.n_points(v))
        counts.append(
            jnp.einsum("esk,esg->ekg", activity_one_hot.astype(float), point_one_hot.astype(float))
        )
    return counts[0], counts[1]


def _node_log_weights(mean: Array, std: Array, nodes: ReadingGrid) -> Array:
    """log P(aim in each node's cell) under Normal(mean, std) (...,) -> (..., n_nodes)."""
    points = jnp.asarray(nodes.points(0), jnp.result_type(float))
    return discretised_normal_log_prob(
        points, mean[..., None], std[..., None], nodes.low[0], nodes.high[0], nodes.step[0]
    )


def aim_log_likelihood(
    mean: Array,
    std: Array,
    within_std: Array,
    counts: tuple[Array, Array],
    grid: ReadingGrid,
    rows: Array,
) -> Array:
    """Log-likelihood of each episode under each occupant with the aims integrated out,
    (n_episodes, n_occupants).

    ``mean``, ``std``: preferences (n_occupants, n_rows, 2) (°C, %RH; ``std`` between days);
    ``within_std`` (2,) the spread within a day; ``counts`` from ``reading_counts``; ``rows``
    (n_activities,) int: the preference row of each activity (``models.activity_index``).
    """
    total = 0.0
    for v in range(2):
        nodes = aim_nodes(grid, v)
        node_points = jnp.asarray(nodes.points(0), jnp.result_type(float))
        grid_points = jnp.asarray(grid.points(v), jnp.result_type(float))
        within = discretised_normal_log_prob(
            grid_points[None, :],
            node_points[:, None],
            within_std[v],
            grid.low[v],
            grid.high[v],
            grid.step[v],
        )  # fmt: skip  (n_nodes, n_points): log P(reading g | aim at node j)
        readings_given_node = jnp.einsum("ekg,jg->ekj", counts[v], within)
        weights = _node_log_weights(mean[:, rows, v], std[:, rows, v], nodes)  # (N, K, n_nodes)
        per_activity = logsumexp(readings_given_node[:, None] + weights[None], axis=-1)
        total = total + per_activity.sum(-1)  # (n_episodes, n_occupants)
    return total


def check_aims_grid(grid: ReadingGrid | None) -> None:
    """ValueError unless there is a grid: the aims' quadrature needs the readings' cells."""
    if grid is None:
        raise ValueError(
            "daily_aims=True needs readings on a grid (grid=ReadingGrid(...)); continuous "
            "readings keep the independent-readings model"
        )
