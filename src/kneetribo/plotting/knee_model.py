"""Figures of the knee model's ligaments (matplotlib, imported only when a figure is drawn)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kneetribo.io.atomic import atomic_write


def plot_ligament_strain_sweep(sweep, path: str | Path, title: str | None = None) -> Path:
    """Bundle strain against knee flexion, one panel per ligament; written atomically as PNG.

    Parameters
    ----------
    sweep : kneetribo.msk.knee.model.FlexionSweep
        Result of :meth:`LigamentPathEvaluator.flexion_sweep`.
    path : str or pathlib.Path
        Output PNG.
    title : str, optional
        Figure title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = list(dict.fromkeys(sweep.groups))
    ncol = 4
    nrow = int(np.ceil(len(groups) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.2 * ncol, 2.6 * nrow), sharex=True,
                             constrained_layout=True, squeeze=False)
    flex_deg = np.degrees(sweep.flexion_rad)
    for ax, group in zip(axes.flat, groups, strict=False):
        cols = [i for i, g in enumerate(sweep.groups) if g == group]
        for i in cols:
            ax.plot(flex_deg, sweep.strain[:, i], linewidth=0.9)
        ax.axhline(0.0, color="k", linewidth=0.5)
        ax.axhline(0.06, color="0.5", linewidth=0.5, linestyle=":")
        ax.set_title(f"{group} ({len(cols)})", fontsize=9)
        ax.grid(True, alpha=0.3)
    for ax in axes.flat[len(groups):]:
        ax.set_visible(False)
    for ax in axes[:, 0]:
        ax.set_ylabel("strain [-]")
    for ax in axes[-1, :]:
        ax.set_xlabel("knee flexion [°]")
    fig.suptitle(title or "ligament bundle strain, passive flexion (other coordinates at default)")
    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    finally:
        plt.close(fig)
