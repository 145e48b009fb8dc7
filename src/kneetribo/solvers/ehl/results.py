"""Result types of the solvers: the per-state profiles and summaries and the steady and
transient solutions, with the functions that make them from the unknowns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from kneetribo.solvers.ehl.contact import (
    LineContact,
    NewtonReport,
    Scales,
    SolverSettings,
    TimeSettings,
)
from kneetribo.solvers.ehl.discretisation import LineContactDiscretisation

#: Loaded zone: Q above this fraction of its peak (docs/solver.md, "Tuning constants").
LOADED_ZONE_FRACTION = 1e-3



@dataclass(frozen=True)
class ContactProfiles:
    """Dimensional fields of one or more solved states (SI).

    Profiles have shape ``(nodes,)`` for one state or ``(steps, nodes)`` for a run.

    Attributes
    ----------
    x_m : numpy.ndarray
        Node coordinates in the rolling direction [m]; ``x = 0`` under the undeformed
        point of closest approach.
    fluid_pressure_Pa, asperity_pressure_Pa, film_thickness_m, deformation_m : numpy.ndarray
        ``p``, ``p_a``, ``h`` and the elastic deformation ``delta`` (log-kernel datum, see
        :mod:`kneetribo.physics.elasticity`; only differences of ``delta`` are physical).
    separation_m : numpy.ndarray
        Rigid-body separation ``h0`` [m] (same datum as ``delta``).
    """

    x_m: np.ndarray
    fluid_pressure_Pa: np.ndarray
    asperity_pressure_Pa: np.ndarray
    film_thickness_m: np.ndarray
    deformation_m: np.ndarray
    separation_m: np.ndarray

    @property
    def total_pressure_Pa(self) -> np.ndarray:
        """``p + p_a`` [Pa]."""
        return self.fluid_pressure_Pa + self.asperity_pressure_Pa


def contact_profiles(disc: LineContactDiscretisation, states: np.ndarray) -> ContactProfiles:
    states = np.atleast_2d(states)
    q = states[:, : disc.n]
    h0 = states[:, -1]
    deformation = q @ disc.kernel.T
    film = h0[:, None] + disc.rigid_gap[None, :] + deformation
    pa, _ = disc.asperity(film)
    sc = disc.scales
    return ContactProfiles(
        x_m=disc.x * sc.half_width_m,
        fluid_pressure_Pa=(q - pa) * sc.pressure_Pa,
        asperity_pressure_Pa=pa * sc.pressure_Pa,
        film_thickness_m=film * sc.film_m,
        deformation_m=deformation * sc.film_m,
        separation_m=h0 * sc.film_m,
    )


@dataclass(frozen=True)
class ContactSummary:
    """Scalar results of one or more states (arrays over steps for a run; SI).

    Attributes
    ----------
    max_total_pressure_Pa, max_fluid_pressure_Pa : numpy.ndarray
        ``max(p + p_a)`` and ``max p`` [Pa].
    central_film_thickness_m, min_film_thickness_m : numpy.ndarray
        ``h`` at ``x = 0`` and the smallest ``h`` over the region carrying pressure [m]
        (the film outside the loaded zone grows without bound and is not "minimum film").
    film_parameter_central, film_parameter_min : numpy.ndarray
        ``h_c / sigma`` and ``h_min / sigma`` [-] (NaN for smooth surfaces).
    asperity_load_share : numpy.ndarray
        ``integral p_a dx / integral (p + p_a) dx`` [-].
    asperity_load_per_length_N_per_m : numpy.ndarray
        ``integral p_a dx`` [N/m].
    load_balance_residual : numpy.ndarray
        ``|integral (p + p_a) dx - w| / w`` [-] (trapezoid rule on the output profiles).
    inlet_mass_flow_kg_per_m_s, outlet_mass_flow_kg_per_m_s : numpy.ndarray
        Mass flow per unit contact length in +x through the first and last face [kg/(m s)].
    """

    max_total_pressure_Pa: np.ndarray
    max_fluid_pressure_Pa: np.ndarray
    central_film_thickness_m: np.ndarray
    min_film_thickness_m: np.ndarray
    film_parameter_central: np.ndarray
    film_parameter_min: np.ndarray
    asperity_load_share: np.ndarray
    asperity_load_per_length_N_per_m: np.ndarray
    load_balance_residual: np.ndarray
    inlet_mass_flow_kg_per_m_s: np.ndarray
    outlet_mass_flow_kg_per_m_s: np.ndarray

    def __getattr__(self, name: str):
        # Deprecated names from before the variable registry (kneetribo.variables), kept
        # read-only for callers not yet moved (study/sensitivity.py, benchmarks/speed/ehl.py).
        try:
            return getattr(self, _SUMMARY_RENAMED[name])
        except KeyError:
            raise AttributeError(name) from None


#: Old field names of :class:`ContactSummary` → the registry names (deprecated aliases).
_SUMMARY_RENAMED = {
    "central_film_m": "central_film_thickness_m",
    "min_film_m": "min_film_thickness_m",
    "lambda_central": "film_parameter_central",
    "lambda_min": "film_parameter_min",
    "asperity_load_fraction": "asperity_load_share",
}


def contact_summary(
    disc: LineContactDiscretisation,
    prof: ContactProfiles,
    load_per_length_N_per_m: np.ndarray,
    entrainment_m_per_s: np.ndarray,
    film_content: np.ndarray | None = None,
) -> ContactSummary:
    x = prof.x_m
    total = np.atleast_2d(prof.total_pressure_Pa)
    fluid = np.atleast_2d(prof.fluid_pressure_Pa)
    asp = np.atleast_2d(prof.asperity_pressure_Pa)
    film = np.atleast_2d(prof.film_thickness_m)
    w_total = np.trapezoid(total, x, axis=1)
    w_asp = np.trapezoid(asp, x, axis=1)
    centre = int(np.argmin(np.abs(x)))
    loaded = total > LOADED_ZONE_FRACTION * np.max(total, axis=1, keepdims=True)
    min_film = np.where(loaded, film, np.inf).min(axis=1)
    sigma = disc.contact.roughness_rms_m if disc.contact.rough else math.nan
    # mass flow in +x: rho (u_m h - h³/(12 eta) dp/dx), on the end faces
    eta, rho = disc.contact.viscosity_Pa_s, disc.contact.density_kg_per_m3
    forward = np.asarray(entrainment_m_per_s) >= 0
    # end-face upwind weights r/2 (0.5 on a uniform grid; reynolds.couette_face_film)
    s = np.diff(x)
    r_first, r_last = 0.5 * s[0] / s[1], 0.5 * s[-1] / s[-2]
    if not disc.nonuniform:
        r_first = r_last = 0.5

    def flow(i0: int, i1: int) -> np.ndarray:
        # the face film of the discrete Couette flux (second-order upwind, first-order on
        # the face next to the inflow boundary; kneetribo.physics.reynolds.couette_face_film)
        # so that these are the fluxes the scheme conserves
        if i0 == 0:
            h_face = np.where(
                forward, film[:, 0], (1 + r_first) * film[:, 1] - r_first * film[:, 2]
            )
        else:
            h_face = np.where(
                forward, (1 + r_last) * film[:, -2] - r_last * film[:, -3], film[:, -1]
            )
        dx = x[i1] - x[i0] if disc.nonuniform else x[1] - x[0]
        if film_content is not None:  # JFO: the content first-order upwind
            theta = np.atleast_2d(film_content)
            h_face = h_face * np.where(forward, theta[:, i0], theta[:, i1])
        h3_face = 0.5 * (film[:, i0] ** 3 + film[:, i1] ** 3)
        dpdx = (fluid[:, i1] - fluid[:, i0]) / dx
        return rho * (entrainment_m_per_s * h_face - h3_face / (12 * eta) * dpdx)

    w = np.asarray(load_per_length_N_per_m, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):  # an imposed unloaded initial state
        asperity_fraction = np.where(w_total > 0, w_asp / w_total, np.nan)
    return ContactSummary(
        max_total_pressure_Pa=total.max(axis=1),
        max_fluid_pressure_Pa=fluid.max(axis=1),
        central_film_thickness_m=film[:, centre],
        min_film_thickness_m=min_film,
        film_parameter_central=film[:, centre] / sigma,
        film_parameter_min=min_film / sigma,
        asperity_load_share=asperity_fraction,
        asperity_load_per_length_N_per_m=w_asp,
        load_balance_residual=np.abs(w_total - w) / w,
        inlet_mass_flow_kg_per_m_s=flow(0, 1),
        outlet_mass_flow_kg_per_m_s=flow(-2, -1),
    )


@dataclass(frozen=True)
class SteadySolution:
    """Result of :func:`solve_steady` (SI; scalars as 0-d values of ``summary``)."""

    contact: LineContact
    settings: SolverSettings
    scales: Scales
    load_per_length_N_per_m: float
    entrainment_velocity_m_per_s: float
    profiles: ContactProfiles
    summary: ContactSummary
    newton: NewtonReport
    unknowns: np.ndarray = field(repr=False)


@dataclass(frozen=True)
class TransientSolution:
    """Result of :func:`solve_transient`: every accepted time step (SI).

    Attributes
    ----------
    time_s : numpy.ndarray
        Times of the accepted steps, the initial state first [s].
    load_per_length_N_per_m, entrainment_velocity_m_per_s, sliding_velocity_m_per_s
        Inputs interpolated at ``time_s``.
    profiles : ContactProfiles
        Fields, shape ``(steps, nodes)``.
    summary : ContactSummary
        Per-step scalars, shape ``(steps,)``.
    newton_iterations, factorisations : numpy.ndarray
        Work per accepted step.
    rejected_steps : int
        Steps retried (failed Newton or too large an error estimate).
    completed : bool
        False when the run stopped early (see ``message``); all steps up to then are kept.
    status : str
        A :class:`kneetribo.solvers.ehl.transient.RunStatus` value: ``completed``,
        ``stopped_time``, ``stopped_wall_time``, ``stopped_steps``, ``stopped_max_attempts``
        or ``stalled`` (the reason in ``message``).
    start_note : str
        How the run started when that was not the requested start (e.g. the automatic
        separation where no initial steady state exists); empty otherwise.
    film_content : numpy.ndarray or None
        ``theta`` per step and node with ``settings.cavitation == "jfo"``, else None.
    """

    contact: LineContact
    settings: SolverSettings
    time_settings: TimeSettings
    scales: Scales
    time_s: np.ndarray
    load_per_length_N_per_m: np.ndarray
    entrainment_velocity_m_per_s: np.ndarray
    sliding_velocity_m_per_s: np.ndarray
    profiles: ContactProfiles
    summary: ContactSummary
    newton_iterations: np.ndarray
    factorisations: np.ndarray
    rejected_steps: int
    completed: bool
    message: str = ""
    status: str = "completed"
    start_note: str = ""
    film_content: np.ndarray | None = None
