"""Figures of the experiments from plain arrays: training accuracy (Fig. 2), belief (Fig. 3),
the new-occupant ROC, TH-setting steps per SHS (Fig. 4) and training loss (Fig. 5).

Every function takes NumPy arrays (no experiment objects), builds a ``matplotlib.figure.Figure``
without pyplot's global state, and ``save_figure`` writes it atomically as PNG. Bands are the
95% Student-t intervals over seeds of ``experiments.metrics.interval_over_seeds``.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from experiments.intervals import interval_row
from experiments.metrics import RocCurve, interval_over_seeds
from inference.files import atomic_write

__all__ = [
    "SHS_LABELS",
    "SMOOTHING_EPISODES",
    "belief_figure",
    "grouped_bars_figure",
    "loss_figure",
    "roc_figure",
    "save_figure",
    "smooth",
    "th_steps_figure",
    "training_accuracy_figure",
]

SMOOTHING_EPISODES = 10  # [choice] window of the running mean of per-episode 0/1 accuracy
_DPI = 120
# How each SHS (a summary key) is named in legends and tables, in the order they are drawn.
SHS_LABELS = {
    "without_shs": "without SHS",
    "poshs": "POSHS",
    "lstm": "LSTM",
    "transformer": "Transformer",
    "oracle_shs": "oracle SHS",  # presses what the occupant would (bayes_home.oracle_shs)
}


def smooth(values: np.ndarray, window: int = SMOOTHING_EPISODES) -> np.ndarray:
    """Trailing running mean over the last axis (the first points average what exists)."""
    values = np.asarray(values, dtype=float)
    if window < 1:
        raise ValueError(f"window={window!r}: allowed a whole number of episodes ≥ 1")
    total = np.cumsum(values, axis=-1)
    shifted = np.zeros_like(total)
    shifted[..., window:] = total[..., :-window]
    count = np.minimum(np.arange(1, values.shape[-1] + 1), window)
    return (total - shifted) / count


def _band(axes, x, values: np.ndarray, label: str, **style) -> None:
    """Mean over seeds (leading axis) as a line, its 95% interval as a shaded band."""
    interval = interval_over_seeds(values)
    (line,) = axes.plot(x, interval.mean, label=label, **style)
    if interval.seeds > 1:
        axes.fill_between(x, interval.low, interval.high, color=line.get_color(), alpha=0.15)


def training_accuracy_figure(
    correct: Mapping[str, np.ndarray], window: int = SMOOTHING_EPISODES
) -> Figure:
    """Fig. 2: identification accuracy per training episode, one curve per label.

    ``correct[label]`` (n_seeds, n_episodes) is 1 where the episode was identified correctly; each
    seed's curve is a running mean over ``window`` episodes, then averaged over seeds.
    """
    figure = Figure(figsize=(6.4, 4.0))
    axes = figure.add_subplot()
    for label, values in correct.items():
        values = np.asarray(values, dtype=float)
        _band(axes, np.arange(1, values.shape[1] + 1), smooth(values, window), label)
    axes.set_xlabel("POSHS training episode")
    axes.set_ylabel("identification accuracy")
    axes.set_title(f"running mean over {window} episodes; band: 95% interval over seeds")
    axes.set_ylim(0.0, 1.02)
    axes.grid(alpha=0.3)
    axes.legend(loc="lower right")
    figure.tight_layout()
    return figure


def belief_figure(panels: Mapping[str, Mapping[str, np.ndarray]]) -> Figure:
    """Fig. 3: mean belief in the true occupant over the steps of test episodes.

    ``panels[title][label]`` (n_seeds, n_steps) is each seed's mean belief after each step; one
    panel per title (e.g. "12d", "4d"), one curve per label (e.g. "d_0.25"). An empty panel says
    that nothing was run for it.
    """
    figure = Figure(figsize=(4.2 * max(len(panels), 1), 3.8))
    axes_list = figure.subplots(1, max(len(panels), 1), sharey=True, squeeze=False)[0]
    for axes, (title, curves) in zip(axes_list, panels.items(), strict=False):
        for label, values in curves.items():
            values = np.asarray(values, dtype=float)
            style = {"linestyle": "--"} if label.startswith("oracle") else {}
            _band(axes, np.arange(1, values.shape[1] + 1), values, label, **style)
        if not curves:
            axes.text(0.5, 0.5, "not run", ha="center", transform=axes.transAxes)
        else:
            axes.legend(loc="lower right")
        axes.set_title(title)
        axes.set_xlabel("step of the test episode")
        axes.set_ylim(0.0, 1.02)
        axes.grid(alpha=0.3)
    axes_list[0].set_ylabel("belief in the true occupant")
    figure.tight_layout()
    return figure


def roc_figure(curves: Mapping[str, RocCurve], title: str = "") -> Figure:
    """ROC curves of new-occupant scores, one per label, with their AUC in the legend."""
    figure = Figure(figsize=(4.6, 4.4))
    axes = figure.add_subplot()
    for label, curve in curves.items():
        axes.plot(
            curve.false_positive_rate,
            curve.true_positive_rate,
            label=f"{label} (AUC {curve.auc:.3f})",
        )
    axes.plot([0, 1], [0, 1], color="grey", linewidth=0.8, linestyle=":", label="chance")
    axes.set_xlabel("false positive rate (known occupant called new)")
    axes.set_ylabel("true positive rate (new occupant detected)")
    axes.set_xlim(0.0, 1.0)
    axes.set_ylim(0.0, 1.02)
    axes.set_title(title)
    axes.grid(alpha=0.3)
    axes.legend(loc="lower right")
    figure.tight_layout()
    return figure


def grouped_bars_figure(
    groups: Sequence[str],
    bars: Mapping[str, np.ndarray],
    *,
    xlabel: str,
    ylabel: str,
    title: str = "",
) -> Figure:
    """Grouped bars with error bars: one group per entry of ``groups``, one bar per label.

    ``bars[label]`` (len(groups), 3) holds each group's mean, low and high bound; NaN means
    leaves the bar out, NaN bounds its error bar (one seed).
    """
    figure = Figure(figsize=(6.4, 4.4), layout="constrained")
    axes = figure.add_subplot()
    positions = np.arange(len(groups), dtype=float)
    width = 0.8 / max(len(bars), 1)
    for index, (label, values) in enumerate(bars.items()):
        values = np.asarray(values, dtype=float)
        if values.shape != (len(groups), 3):
            raise ValueError(
                f"bars[{label!r}] of shape {values.shape}: expected ({len(groups)}, 3)"
            )
        mean, low, high = values.T
        errors = np.stack([mean - low, high - mean])
        offset = (index - (len(bars) - 1) / 2) * width
        axes.bar(positions + offset, mean, width, yerr=errors, capsize=3, label=label)
    axes.set_xticks(positions, list(groups))
    axes.set_xlabel(xlabel)
    axes.set_ylabel(ylabel)
    axes.set_title(title)
    axes.grid(alpha=0.3, axis="y")
    figure.legend(loc="outside lower center", ncols=max(len(bars), 1))
    return figure


def th_steps_figure(steps: Mapping[str, Mapping[str, Mapping | None]]) -> Figure | None:
    """Fig. 4: TH-setting steps per test episode, one group per N, one bar per SHS.

    ``steps[N][shs]`` is a summary interval (``{"mean", "ci95"}``) or None; an N without any
    value and an SHS without any value are left out; None when nothing is left.
    """
    groups = [n for n in steps if any(value is not None for value in steps[n].values())]
    present = [s for s in SHS_LABELS if any(steps[n].get(s) is not None for n in groups)]
    if not present:
        return None
    bars = {
        SHS_LABELS[shs]: np.array([interval_row(steps[n].get(shs)) for n in groups])
        for shs in present
    }
    return grouped_bars_figure(
        [f"N = {n}" for n in groups],
        bars,
        xlabel="occupants in the home",
        ylabel="TH-setting steps per test episode",
        title="Fig. 4: mean over seeds, error bars: 95% interval",
    )


def loss_figure(curves: Mapping[str, np.ndarray], title: str = "", window: int = 5) -> Figure:
    """Fig. 5: training loss per episode, one curve per label (e.g. "N = 2"); ``curves[label]``
    (n_seeds, n_episodes), each seed smoothed over ``window`` episodes, band = 95% over seeds."""
    figure = Figure(figsize=(6.4, 4.0))
    axes = figure.add_subplot()
    for label, values in curves.items():
        values = np.asarray(values, dtype=float)
        _band(axes, np.arange(1, values.shape[1] + 1), smooth(values, window), label)
    axes.set_xlabel("training episode")
    axes.set_ylabel("mean TD loss (MSE) of the episode's updates")
    axes.set_yscale("log")
    axes.set_title(title)
    axes.grid(alpha=0.3)
    axes.legend(loc="upper right")
    figure.tight_layout()
    return figure


def save_figure(figure: Figure, path: str | Path) -> None:
    """Write ``figure`` as PNG atomically."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=_DPI)
    atomic_write(path, buffer.getvalue())
