"""Figure of a knee equilibrium sweep (matplotlib, imported only when a figure is drawn)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kneetribo.io.atomic import atomic_write


def plot_knee_equilibrium_sweep(sweep, path: str | Path, title: str | None = None) -> Path:
    """Secondary kinematics, centres of pressure and contact forces against flexion (PNG).

    Panels: tibial translations (``knee_tx_r`` anterior, ``knee_ty_r``, ``knee_tz_r``) [mm];
    internal-external rotation (``knee_rot_r``) and varus-valgus (``knee_add_r``) [deg];
    medial and lateral centre of pressure along the tibia's anterior axis [mm] (femoral
    rollback: decreasing); medial and lateral contact force [N] and the passive flexion
    moment [N m]. Frames that did not converge are marked with a cross.

    Parameters
    ----------
    sweep : kneetribo.msk.knee.sweep.EquilibriumSweep
    path : str or pathlib.Path
        Output PNG (written atomically).
    title : str, optional
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.degrees(sweep.values)
    bad = ~sweep.converged
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.6), constrained_layout=True)

    ax = axes[0]
    for name, label in (("knee_tx_r", "AP (tx, anterior +)"), ("knee_ty_r", "ty"),
                        ("knee_tz_r", "tz")):
        if name in sweep.secondary_names:
            ax.plot(x, 1e3 * sweep.column(name), marker=".", label=label)
    ax.set_ylabel("tibial translation [mm]")
    ax.legend(fontsize=8)

    ax = axes[1]
    for name, label in (("knee_rot_r", "IE (internal +)"), ("knee_add_r", "VV (varus +)")):
        if name in sweep.secondary_names:
            ax.plot(x, np.degrees(sweep.column(name)), marker=".", label=label)
    ax.set_ylabel("rotation [deg]")
    ax.legend(fontsize=8)

    ax = axes[2]
    for comp in ("medial", "lateral"):
        ax.plot(x, 1e3 * sweep.cop_ap_m(comp), marker=".", label=comp)
    ax.set_ylabel("centre of pressure AP [mm] (anterior +)")
    ax.legend(fontsize=8)

    ax = axes[3]
    for comp in ("medial", "lateral"):
        ax.plot(x, [r.contact_force_N[comp] for r in sweep.results], marker=".", label=comp)
    ax.set_ylabel("contact force [N]")
    flex = [r.primary_gf.get("knee_flex_r", np.nan) for r in sweep.results]
    twin = ax.twinx()
    twin.plot(x, flex, color="k", linestyle="--", linewidth=0.9, label="flexion moment")
    twin.set_ylabel("passive flexion moment [N m]")
    ax.legend(fontsize=8, loc="center right")
    twin.legend(fontsize=8, loc="upper right")

    for ax in axes:
        ax.set_xlabel("knee flexion [deg]")
        ax.grid(alpha=0.3)
        if bad.any():
            for xb in x[bad]:
                ax.axvline(xb, color="r", linewidth=0.6, linestyle=":")
    fig.suptitle(title or f"Passive flexion, {sweep.compressive_load_N:.0f} N compressive load")

    def write(tmp: Path) -> None:
        fig.savefig(tmp, dpi=130, format="png")

    try:
        return atomic_write(path, write)
    finally:
        plt.close(fig)
