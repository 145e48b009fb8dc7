"""Figures of stage 1 (:mod:`kneetribo.msk`): the total knee force over the gait cycle.

The figures are built with :class:`matplotlib.figure.Figure` directly, not
:mod:`matplotlib.pyplot` (no global state, nothing to close; the Agg canvas renders them
whatever backend is configured); matplotlib is imported only when a figure is drawn.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kneetribo.cycles import mean_sd
from kneetribo.io.atomic import atomic_write

_DPI = 120


def knee_force_figure(percent: np.ndarray, cycles_bw: np.ndarray, title: str):
    """Total knee force [BW] over the cycle: every cycle in grey, the mean ± SD over them.

    Parameters
    ----------
    percent : ndarray, shape (n,)
        Percent of the gait cycle.
    cycles_bw : ndarray, shape (n_cycles, n)
        Total knee force of each cycle [BW].
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    cycles_bw = np.asarray(cycles_bw, dtype=float)
    mean, sd = mean_sd(cycles_bw)
    fig = Figure(figsize=(6, 3.5), dpi=_DPI, layout="tight")
    ax = fig.subplots()
    for curve in cycles_bw:
        ax.plot(percent, curve, color="0.75", lw=0.8)
    if cycles_bw.shape[0] > 1:
        ax.fill_between(percent, mean - sd, mean + sd, color="C0", alpha=0.3, label="± SD")
    ax.plot(percent, mean, color="C0", lw=2, label=f"mean of {cycles_bw.shape[0]} cycle(s)")
    ax.set_xlabel("gait cycle [%]")
    ax.set_ylabel("total knee force [BW]")
    ax.set_title(title)
    ax.set_xlim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return fig


def plot_knee_force_cycles(
    path: str | Path, percent: np.ndarray, cycles_bw: np.ndarray, title: str
) -> Path:
    """Write :func:`knee_force_figure` as PNG to ``path`` atomically; returns the path."""
    fig = knee_force_figure(percent, cycles_bw, title)
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=_DPI))


def knee_contact_force_figure(percent, total_bw, medial_bw, lateral_bw, reaction_bw, title: str):
    """The force-dependent knee's contact forces [BW] over the cycle (mean over cycles):
    total, medial and lateral, with the 1-DOF knee's joint reaction dashed for comparison.

    Parameters
    ----------
    percent : ndarray, shape (n,)
    total_bw, medial_bw, lateral_bw, reaction_bw : ndarray, shape (n_cycles, n)
        Per cycle [BW]: |F_med| + |F_lat|, |F_med|, |F_lat| and |JR| of the 1-DOF knee.
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 3.5), dpi=_DPI, layout="tight")
    ax = fig.subplots()
    n = np.asarray(total_bw).shape[0]
    for values, label, style in (
        (total_bw, "total (force-dependent knee)", dict(color="C0", lw=2)),
        (medial_bw, "medial", dict(color="C3", lw=1.2)),
        (lateral_bw, "lateral", dict(color="C2", lw=1.2)),
        (reaction_bw, "1-DOF joint reaction", dict(color="0.4", lw=1.2, ls="--")),
    ):
        mean, _ = mean_sd(np.asarray(values, dtype=float))
        ax.plot(percent, mean, label=label, **style)
    ax.set_xlabel("gait cycle [%]")
    ax.set_ylabel(f"knee force [BW], mean of {n} cycle(s)")
    ax.set_title(title)
    ax.set_xlim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return fig


def plot_knee_contact_forces(path: str | Path, percent, total_bw, medial_bw, lateral_bw,
                             reaction_bw, title: str) -> Path:
    """Write :func:`knee_contact_force_figure` as PNG to ``path`` atomically."""
    fig = knee_contact_force_figure(percent, total_bw, medial_bw, lateral_bw, reaction_bw,
                                    title)
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=_DPI))


__all__ = ["knee_contact_force_figure", "knee_force_figure", "plot_knee_contact_forces",
           "plot_knee_force_cycles"]
