"""The chain's cycle files: stage 1's per-cycle NetCDF and the bring-your-own-loads CSV.

- :func:`read_stage1_cycle` reads a per-cycle file of ``kneetribo msk`` (either route) into a
  :class:`~kneetribo.cycles.KneeReactionCycle`;
- :func:`read_loads_csv` / :func:`write_loads_csv` read and write both compartments' loads
  and surface velocities (columns :data:`~kneetribo.cycles.LOADS_CSV_COLUMNS`) as a
  :class:`~kneetribo.cycles.CompartmentInputs` (e.g. exported from AnyBody).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from kneetribo.cycles import (
    COMPARTMENTS,
    LOADS_CSV_COLUMNS,
    POSE_KEYS,
    CompartmentCycle,
    CompartmentInputs,
    KneeReactionCycle,
)
from kneetribo.errors import InputError
from kneetribo.parameters import NUMERICS


def read_stage1_cycle(path: str | os.PathLike) -> KneeReactionCycle:
    """Read a per-cycle file of ``kneetribo msk`` (:func:`kneetribo.msk.pipeline.run_msk` or
    :func:`kneetribo.msk.subject_pipeline.run_subject_model_msk`).

    Raises
    ------
    InputError
        An unreadable file, or one lacking the knee force and pose variables.
    """
    import xarray as xr

    path = Path(path)
    try:
        with xr.open_dataset(path) as ds:
            ds = ds.load()
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: cannot read the stage-1 cycle file ({exc})") from None
    needed = [f"knee_force_{a}" for a in "xyz"] + [f"knee_pose_{k}" for k in POSE_KEYS]
    missing = [v for v in needed + ["time_s"] if v not in ds]
    if missing:
        raise InputError(
            f"{path}: not a stage-1 cycle file of this kneetribo version: lacks "
            f"{', '.join(missing)} (rerun `kneetribo msk`)"
        )
    return KneeReactionCycle(
        time_s=ds["time_s"].values,
        force_N=np.column_stack([ds[f"knee_force_{a}"].values for a in "xyz"]),
        moment_Nm=np.column_stack([ds[f"knee_moment_{a}"].values for a in "xyz"]),
        side=str(ds.attrs["side"]),
        body_mass_kg=float(ds.attrs["mass_kg"]),
        pose={k: ds[f"knee_pose_{k}"].values for k in POSE_KEYS},
        source=f"{path} (cycle {ds.attrs.get('cycle', '?')})",
        **_contact_loads(ds),
    )


def _contact_loads(ds) -> dict:
    """The contact split of a stage-1 cycle file, when it has one (keyword arguments)."""
    names = [f"contact_force_{c}_{a}_N" for c in COMPARTMENTS for a in "xyz"]
    if not all(n in ds for n in names):
        return {}
    force = {
        c: np.column_stack([ds[f"contact_force_{c}_{a}_N"].values for a in "xyz"])
        for c in COMPARTMENTS
    }
    converged = ds["contact_converged"].values > 0.5 if "contact_converged" in ds else None
    rotation = ds["contact_knee_rot_r_rad"].values if "contact_knee_rot_r_rad" in ds else None
    out = {"contact_force_N": force, "contact_converged": converged,
           "contact_ie_rotation_rad": rotation}
    speeds = [f"contact_{w}_{c}_m_per_s" for c in COMPARTMENTS for w in ("u_fem", "u_tib")]
    if all(n in ds for n in speeds):
        out["contact_velocity_m_per_s"] = {
            c: np.column_stack([ds[f"contact_{w}_{c}_m_per_s"].values
                                for w in ("u_fem", "u_tib")])
            for c in COMPARTMENTS
        }
    if all(f"contact_cop_ap_{c}_m" in ds for c in COMPARTMENTS):
        out["contact_cop_ap_m"] = {c: ds[f"contact_cop_ap_{c}_m"].values for c in COMPARTMENTS}
    return out


def read_loads_csv(
    path: str | os.PathLike,
    body_mass_kg: float | None = None,
    minimum_load_N: float = NUMERICS["minimum_load_N"],
) -> CompartmentInputs:
    """Read a bring-your-own-loads CSV (columns :data:`~kneetribo.cycles.LOADS_CSV_COLUMNS`,
    any order).

    Loads below ``minimum_load_N`` (the chain's floor; give the chain's own value when it
    is not the default) are raised to it, as stage 3 runs them, and counted per
    compartment in ``lift_off_fraction``; ``knee_force_total_N`` is the sum of the
    loads as read.

    Raises
    ------
    InputError
        Naming the file, row (header = row 1) and column for a missing column, a
        non-number, a non-increasing time or a negative load.
    """
    from kneetribo.io.contact_inputs import read_numeric_columns

    path = Path(path)
    data = read_numeric_columns(path, LOADS_CSV_COLUMNS, min_rows=3)
    t = data["time_s"]
    cycles, lifted = {}, {}
    for c in COMPARTMENTS:
        load = data[f"{c}_load_N"]
        neg = np.flatnonzero(load < 0)
        if neg.size:
            raise InputError(
                f"{path}, row {neg[0] + 2}, column {c}_load_N: a contact force cannot be "
                f"negative ({load[neg[0]]:g} N)"
            )
        cycles[c], lifted[c] = CompartmentCycle(
            t, load, data[f"{c}_u_fem_m_per_s"], data[f"{c}_u_tib_m_per_s"]
        ).with_load_floor(minimum_load_N)
    return CompartmentInputs(
        medial=cycles["medial"],
        lateral=cycles["lateral"],
        knee_force_total_N=data["medial_load_N"] + data["lateral_load_N"],
        body_mass_kg=body_mass_kg,
        lift_off_fraction=lifted,
        source=str(path),
    )


def write_loads_csv(inputs: CompartmentInputs, path: str | os.PathLike) -> Path:
    """Write the bring-your-own-loads CSV that :func:`read_loads_csv` reads."""
    from kneetribo.io.atomic import atomic_write_text

    cols = [inputs.time_s]
    for c in COMPARTMENTS:
        cyc = inputs.compartment(c)
        cols += [cyc.load_N, cyc.u_fem_m_per_s, cyc.u_tib_m_per_s]
    lines = [",".join(LOADS_CSV_COLUMNS)]
    lines += [",".join(f"{v:.10g}" for v in row) for row in np.column_stack(cols)]
    return atomic_write_text(Path(path), "\n".join(lines) + "\n")
