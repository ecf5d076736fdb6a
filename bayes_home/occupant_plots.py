"""The policy map of trained occupants as a heat-map: what each presses on entering an activity.

``policy_figure`` takes plain arrays (``occupant_check.policy_map`` and ``comfort_targets``) and
builds a ``matplotlib.figure.Figure`` on the Agg canvas, without pyplot's global state;
``save_figure`` writes it atomically as PNG.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle

from bayes_home.home import OCCUPANT_ACTIONS
from inference.files import atomic_write

__all__ = ["ACTION_COLOURS", "policy_figure", "save_figure"]

# One colour per occupant primitive (OCCUPANT_ACTIONS order) from the Okabe–Ito palette, which
# stays distinct under common colour-vision deficiencies: continue green, leave grey, incT
# vermilion, decT blue, incH orange, decH sky blue (warming reddish, cooling bluish).
ACTION_COLOURS = ("#009E73", "#999999", "#D55E00", "#0072B2", "#E69F00", "#56B4E9")
_DPI = 120
_TARGET_HATCH = "////"


def policy_figure(
    actions: np.ndarray,
    targets: np.ndarray,
    temperatures: np.ndarray,
    humidities: np.ndarray,
    names: Sequence[str],
    met: Sequence[Sequence[float]],
    clothing: Sequence[float],
) -> Figure:
    """One panel per occupant (row) and activity (column): the primitive pressed at each grid
    point (T on x, H on y), the comfort target cells hatched.

    ``actions`` (n, 3, nT, nH) int indices into ``OCCUPANT_ACTIONS``; ``targets`` (n, 3, nT, nH)
    bool at the same clothing level; ``met`` (n, 3); ``clothing`` (n,) the clo shown.
    """
    actions, targets = np.asarray(actions), np.asarray(targets)
    n, n_activities, n_t, n_h = actions.shape
    assert targets.shape == actions.shape, (targets.shape, actions.shape)
    assert (len(temperatures), len(humidities)) == (n_t, n_h)
    colours = ListedColormap(ACTION_COLOURS)
    norm = BoundaryNorm(np.arange(len(ACTION_COLOURS) + 1) - 0.5, len(ACTION_COLOURS))
    t_step = temperatures[1] - temperatures[0] if n_t > 1 else 1.0
    h_step = humidities[1] - humidities[0] if n_h > 1 else 1.0
    extent = (
        temperatures[0] - t_step / 2,
        temperatures[-1] + t_step / 2,
        humidities[0] - h_step / 2,
        humidities[-1] + h_step / 2,
    )
    figure = Figure(figsize=(3.6 * n_activities, 2.7 * n + 0.9), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(n, n_activities, squeeze=False, sharex=True, sharey=True)
    for i in range(n):
        for k in range(n_activities):
            panel = axes[i, k]
            panel.imshow(
                actions[i, k].T, origin="lower", extent=extent, aspect="auto", cmap=colours,
                norm=norm, interpolation="nearest",
            )  # fmt: skip
            for t_index, h_index in zip(*np.nonzero(targets[i, k]), strict=True):
                panel.add_patch(
                    Rectangle(
                        (temperatures[t_index] - t_step / 2, humidities[h_index] - h_step / 2),
                        t_step, h_step, fill=False, hatch=_TARGET_HATCH, edgecolor="black",
                        linewidth=0.0,
                    )
                )  # fmt: skip
            panel.set_title(
                f"{names[i]} ({clothing[i]:.2f} clo) · activity {k} · {met[i][k]:.2f} met",
                fontsize=9,
            )
            if i == n - 1:
                panel.set_xlabel("temperature (°C)")
            if k == 0:
                panel.set_ylabel("humidity (%RH)")
    legend = [
        Patch(facecolor=c, label=a) for c, a in zip(ACTION_COLOURS, OCCUPANT_ACTIONS, strict=True)
    ]
    legend.append(
        Patch(facecolor="white", edgecolor="black", hatch=_TARGET_HATCH, label="comfort target")
    )
    figure.legend(handles=legend, loc="outside lower center", ncol=len(legend), fontsize=8)
    figure.suptitle("What the frozen occupant does on entering each activity (progress 0)")
    return figure


def save_figure(figure: Figure, path: str | Path) -> None:
    """Write ``figure`` as PNG atomically (readers see the old file or the whole new one)."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=_DPI)
    atomic_write(path, buffer.getvalue())
