"""Stage 2 — per-compartment surface velocities from a knee kinematics table.

:func:`compute_contact_velocities` turns the table into the velocities stage 3 needs on
:class:`~kneetribo.stages.implant.ImplantGeometry`, :func:`write_velocities_csv` writes them
atomically (the figure is :func:`kneetribo.plotting.implant.plot_velocities`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from kneetribo.errors import InputError
from kneetribo.io.atomic import atomic_write
from kneetribo.io.kinematics import KneeKinematics
from kneetribo.physics.contact_kinematics import (
    DEFAULT_CUTOFF_HZ,
    KneeContactKinematics,
    contact_kinematics,
    knee_pose,
)
from kneetribo.stages.implant import ImplantGeometry


def compute_contact_velocities(
    kinematics: KneeKinematics,
    geometry: ImplantGeometry,
    *,
    cutoff_hz: float | None = DEFAULT_CUTOFF_HZ,
) -> KneeContactKinematics:
    """Per-compartment contact points and surface velocities from a kinematics table.

    When the kinematics are given in the implant STL frames (the DM fluoroscopy) and the
    geometry carries the STL-measured condyle and dish centres, those centres are used (and
    the condyle-to-dish gap is computed as a check); otherwise the condyle centres lie on
    the femoral frame's ML axis at ``∓d/2``.
    """
    if kinematics.side != geometry.side:
        raise InputError(
            f"{kinematics.source}: {kinematics.side} knee kinematics with a {geometry.side} "
            "knee implant geometry"
        )
    pose = knee_pose(
        kinematics.time_s,
        kinematics.rotation_axes,
        kinematics.angles_rad,
        kinematics.translation_m,
        femur_in_tibia=kinematics.femur_in_tibia,
        to_knee_frame=kinematics.to_knee_frame,
        cutoff_hz=cutoff_hz,
        periodic=kinematics.periodic,
    )
    med, lat = geometry.medial, geometry.lateral
    radii = (med.femur_radius_m, lat.femur_radius_m)
    femur_centres = tibia_centres = tibia_radii = None
    if kinematics.implant_frames and med.femur_centre_m is not None:
        femur_centres = (med.femur_centre_m, lat.femur_centre_m)
        if med.tibia_centre_m is not None:
            tibia_centres = (med.tibia_centre_m, lat.tibia_centre_m)
            # the dish circles' radii (unsigned) for the condyle-to-dish gap
            tibia_radii = (-med.tibia_radius_m, -lat.tibia_radius_m)
    return contact_kinematics(
        pose,
        femur_radius_m=radii,
        condyle_spacing_m=geometry.condyle_spacing_m,
        femur_centres_m=femur_centres,
        tibia_radius_m=tibia_radii,
        tibia_centres_m=tibia_centres,
    )


def velocity_columns(result: KneeContactKinematics) -> dict[str, np.ndarray]:
    """Columns of the velocities CSV, in order (stage-3 inputs first)."""
    cols: dict[str, np.ndarray] = {"time_s": result.time_s}
    for c in (result.medial, result.lateral):
        cols[f"u_fem_{c.compartment}_m_per_s"] = c.u_fem_m_per_s
        cols[f"u_tib_{c.compartment}_m_per_s"] = c.u_tib_m_per_s
    for c in (result.medial, result.lateral):
        n = c.compartment
        cols[f"entrainment_{n}_m_per_s"] = c.entrainment_m_per_s
        cols[f"sliding_{n}_m_per_s"] = c.sliding_m_per_s
        cols[f"slide_roll_ratio_{n}"] = c.slide_roll_ratio
        cols[f"contact_ap_{n}_m"] = c.contact_ap_m
        cols[f"contact_si_{n}_m"] = c.contact_si_m
        cols[f"contact_ml_{n}_m"] = c.contact_ml_m
        if c.gap_m is not None:
            cols[f"gap_{n}_m"] = c.gap_m
    return cols


def write_velocities_csv(result: KneeContactKinematics, path: str | Path) -> Path:
    """Write the per-compartment velocities as CSV (atomically).

    Columns: ``time_s``, ``u_fem_medial_m_per_s``, ``u_tib_medial_m_per_s``,
    ``u_fem_lateral_m_per_s``, ``u_tib_lateral_m_per_s``, then entrainment, sliding,
    slide/roll ratio, contact-point coordinates (tibia knee frame: x anterior, y superior,
    z lateral) and, when known, the condyle-to-dish gap of each compartment. Velocities are
    positive anterior, relative to the moving contact point.
    """
    cols = velocity_columns(result)
    data = np.column_stack(list(cols.values()))

    def write(tmp: Path) -> None:
        np.savetxt(tmp, data, delimiter=",", header=",".join(cols), comments="", fmt="%.9g")

    return atomic_write(path, write)


def velocity_summary(result: KneeContactKinematics) -> dict[str, Any]:
    """Peak values per compartment (largest magnitude, signed, and when)."""
    out: dict[str, Any] = {}
    t = result.time_s
    for c in (result.medial, result.lateral):
        for key, values in (
            ("u_fem_m_per_s", c.u_fem_m_per_s),
            ("u_tib_m_per_s", c.u_tib_m_per_s),
            ("entrainment_m_per_s", c.entrainment_m_per_s),
            ("sliding_m_per_s", c.sliding_m_per_s),
        ):
            i = int(np.argmax(np.abs(values)))
            out[f"peak_{key.replace('_m_per_s', '')}_{c.compartment}_m_per_s"] = float(values[i])
            out[f"peak_{key.replace('_m_per_s', '')}_{c.compartment}_time_s"] = float(t[i])
        out[f"contact_ap_range_{c.compartment}_m"] = [
            float(c.contact_ap_m.min()),
            float(c.contact_ap_m.max()),
        ]
    return out
