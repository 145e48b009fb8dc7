"""The variable registry: one name, unit, long name and description per result quantity.

Every result that leaves kneetribo goes by the name it has here, from the solver's
:class:`~kneetribo.solvers.ehl.results.ContactSummary` and
:class:`~kneetribo.solvers.ehl.results.ContactProfiles` through the ``kneetribo ehl`` JSON and
NetCDF output (:mod:`kneetribo.io.results`), the per-cycle task files and the study dataset
(:mod:`kneetribo.study.results`) to the figures' axis labels (:mod:`kneetribo.plotting`).
Names carry their SI unit (``_m``, ``_Pa``, ``_N_s``); dimensionless ones have none.
``units`` are UDUNITS/CF strings (what NetCDF readers expect); ``label`` and
``display_units`` (with ``display_scale``, the factor from SI) make the axis labels.

>>> from kneetribo.variables import VARIABLES, axis_label
>>> VARIABLES["min_film_thickness_m"].units
'm'
>>> axis_label("max_total_pressure_Pa")
'max total pressure [MPa]'

The table is documented in ``docs/results.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType


@dataclass(frozen=True)
class Variable:
    """One result quantity.

    Attributes
    ----------
    name : str
        The one name of the quantity everywhere (unit in the name where it has one).
    units : str
        SI unit as a UDUNITS/CF string (``"m s-1"``, ``"1"`` for dimensionless).
    long_name : str
        Short human-readable name (the NetCDF ``long_name`` attribute).
    description : str
        Definition, with the symbol and formula where they help.
    label : str
        Axis label without the unit (default: ``long_name``).
    display_units : str
        Unit of the axis label (default: ``units``; ``"-"`` for dimensionless).
    display_scale : float
        Factor from the SI value to ``display_units``.
    """

    name: str
    units: str
    long_name: str
    description: str = ""
    label: str = ""
    display_units: str = ""
    display_scale: float = 1.0

    def attrs(self) -> dict[str, str]:
        """NetCDF attributes: ``units``, ``long_name`` and ``description``."""
        return {"units": self.units, "long_name": self.long_name, "description": self.description}

    def axis_label(self) -> str:
        """``"<label> [<display unit>]"``."""
        unit = self.display_units or ("-" if self.units == "1" else self.units)
        return f"{self.label or self.long_name} [{unit}]"


def _table(*variables: Variable) -> Mapping[str, Variable]:
    table = {v.name: v for v in variables}
    assert len(table) == len(variables), "a variable is registered twice"
    return MappingProxyType(table)


#: DM's secondary knee coordinates as written by the contact split (name, unit, meaning).
CONTACT_SECONDARY = (
    ("knee_add_r", "rad", "adduction (varus +) of DM's knee"),
    ("knee_rot_r", "rad", "internal rotation of DM's knee"),
    ("knee_tx_r", "m", "anterior translation of DM's knee"),
    ("knee_ty_r", "m", "superior translation of DM's knee"),
    ("knee_tz_r", "m", "lateral translation of DM's knee"),
)


def _contact_split_variables() -> tuple[Variable, ...]:
    """Stage-1 cycle variables of the contact split (kneetribo.msk.knee.contact_step)."""
    out = []
    for c in ("medial", "lateral", "total"):
        out.append(Variable(
            f"contact_force_normal_{c}_N", "N", f"{c} contact force normal to the insert",
            f"{c} contact force of DM's implant knee along the insert's normal (-y of the "
            "insert frame; compressive positive)"))
        out += [Variable(
            f"contact_force_{c}_{a}_N", "N", f"{c} contact force on the insert, {a}",
            f"{c} contact force on the insert, {a} of DM's insert frame (x posterior, y "
            "superior, z medial)") for a in "xyz"]
    for c in ("medial", "lateral"):
        out += [
            Variable(f"contact_cop_ap_{c}_m", "m", f"{c} centre of pressure, anterior",
                     f"{c} centre of pressure along the tibia's anterior axis, from the "
                     "insert origin (anterior +)"),
            Variable(f"contact_cop_ml_{c}_m", "m", f"{c} centre of pressure, medial",
                     f"{c} centre of pressure along the insert's z, from its origin "
                     "(medial +)"),
            Variable(f"contact_area_{c}_m2", "m2", f"{c} contact area",
                     f"{c} contact area of the elastic-foundation contact"),
            Variable(f"contact_peak_pressure_{c}_Pa", "Pa", f"{c} peak contact pressure",
                     f"{c} peak elastic-foundation contact pressure", display_units="MPa",
                     display_scale=1e-6),
        ]
    out += [Variable(f"contact_{n}_{u}", u, f"{m} (solved)",
                     f"secondary coordinate {n} of DM.osim solved for equilibrium")
            for n, u, m in CONTACT_SECONDARY]
    out += [
        Variable("contact_medial_share", "1", "medial share of the contact force",
                 "|F_medial| / (|F_medial| + |F_lateral|) of the contact forces"),
        Variable("contact_ligament_force_total_N", "N", "total ligament force",
                 "sum of the tensions of DM's ligament bundles"),
        Variable("contact_force_residual_N", "N", "equilibrium force residual",
                 "norm of the force residual of the secondary equilibrium"),
        Variable("contact_moment_residual_Nm", "N m", "equilibrium moment residual",
                 "norm of the moment residual of the secondary equilibrium"),
        Variable("contact_converged", "1", "contact equilibrium converged",
                 "1 where the frame's secondary equilibrium converged, 0 where it did not "
                 "(listed with its reason in the summary)"),
        Variable("contact_passive_flexion_moment_Nm", "N m",
                 "unbalanced knee-flexion moment of the implant knee",
                 "generalized force on DM's knee flexion of ligaments, contact and the 1-DOF "
                 "reaction at the solved pose (positive flexing); the re-recruited muscles "
                 "balance it (force-dependent knee)"),
        Variable("contact_flexion_residual_Nm", "N m", "knee-flexion equation residual",
                 "muscle change times knee moment arm plus the unbalanced flexion moment at "
                 "the solution (force-dependent knee)"),
        Variable("contact_muscle_force_change_N", "N", "change of the summed muscle forces",
                 "sum over the leg's muscles of the re-recruited minus the static-optimisation "
                 "force (force-dependent knee)"),
        *(Variable(f"contact_{w}_{c}_m_per_s", "m s-1", f"{c} {what} surface velocity "
                   "from the contact path",
                   f"{what} surface velocity of the {c} compartment from the centre-of-"
                   "pressure paths, positive anterior (kneetribo.msk.knee.contact_paths)")
          for c in ("medial", "lateral")
          for w, what in (("u_fem", "femoral"), ("u_tib", "tibial"))),
        Variable("contact_cop_ap_m", "m", "centre of pressure, anterior",
                 "centre of pressure of the compartment along the tibia's anterior axis from "
                 "the insert origin (study dataset, per compartment)", display_units="mm",
                 display_scale=1e3),
        Variable("contact_cop_ml_m", "m", "centre of pressure, medial",
                 "centre of pressure of the compartment along the insert's medial axis "
                 "(study dataset, per compartment)", display_units="mm", display_scale=1e3),
        Variable("contact_outer_iterations", "1", "muscle/equilibrium outer iterations",
                 "outer iterations of the force-dependent knee in the frame"),
    ]
    return tuple(out)


#: Every registered variable by name.
VARIABLES: Mapping[str, Variable] = _table(
    # ------------------------------------------------------------ contact profiles (time, x)
    Variable("x_m", "m", "rolling direction", "coordinate x; 0 under the closest approach"),
    Variable("fluid_pressure_Pa", "Pa", "fluid pressure", "hydrodynamic (fluid) pressure p"),
    Variable(
        "asperity_pressure_Pa", "Pa", "asperity pressure", "Greenwood-Tripp asperity pressure p_a"
    ),
    Variable("film_thickness_m", "m", "film thickness", "film thickness h"),
    Variable(
        "deformation_m",
        "m",
        "elastic deformation",
        "elastic deformation delta (log-kernel datum: only differences are physical)",
    ),
    Variable(
        "separation_m", "m", "rigid-body separation", "rigid-body separation h0 (datum of delta)"
    ),
    Variable("film_content", "1", "film content",
             "JFO film content theta: share of the gap filled with lubricant (1 in the full "
             "film, < 1 where cavitated; only with cavitation = jfo)"),
    # ------------------------------------------------------------ per step (solver summary)
    Variable(
        "max_total_pressure_Pa",
        "Pa",
        "maximum total pressure",
        "maximum over x of the total (fluid + asperity) pressure p + p_a",
        label="max total pressure",
        display_units="MPa",
        display_scale=1e-6,
    ),
    Variable(
        "max_fluid_pressure_Pa",
        "Pa",
        "maximum fluid pressure",
        "maximum over x of the fluid pressure p",
        label="max fluid pressure",
        display_units="MPa",
        display_scale=1e-6,
    ),
    Variable(
        "central_film_thickness_m",
        "m",
        "central film thickness",
        "film thickness h_c at x = 0",
        label="central film thickness h_c",
        display_units="µm",
        display_scale=1e6,
    ),
    Variable(
        "min_film_thickness_m",
        "m",
        "minimum film thickness",
        "smallest film thickness h_min in the loaded zone (where p + p_a > 1e-3 of its max)",
        label="minimum film thickness h_min",
        display_units="µm",
        display_scale=1e6,
    ),
    Variable(
        "film_parameter_central",
        "1",
        "central film parameter",
        "film parameter lambda = h_c / sigma (NaN for smooth surfaces)",
        label="film parameter λ = h_c/σ",
    ),
    Variable(
        "film_parameter_min",
        "1",
        "minimum film parameter",
        "film parameter lambda = h_min / sigma (NaN for smooth surfaces)",
        label="film parameter λ = h_min/σ",
    ),
    Variable(
        "asperity_load_share",
        "1",
        "asperity load share",
        "asperity part of the load, integral p_a dx / integral (p + p_a) dx",
    ),
    Variable(
        "asperity_load_per_length_N_per_m",
        "N m-1",
        "asperity load per length",
        "integral of p_a over x",
    ),
    Variable(
        "load_balance_residual",
        "1",
        "load balance residual",
        "|integral (p + p_a) dx - w| / w (trapezoid rule on the output profiles)",
    ),
    Variable(
        "inlet_mass_flow_kg_per_m_s",
        "kg m-1 s-1",
        "inlet mass flow",
        "mass flow per contact length in +x through the first face",
    ),
    Variable(
        "outlet_mass_flow_kg_per_m_s",
        "kg m-1 s-1",
        "outlet mass flow",
        "mass flow per contact length in +x through the last face",
    ),
    Variable("newton_iterations", "1", "Newton iterations", "Newton iterations of the step"),
    Variable("hertz_pressure_Pa", "Pa", "Hertz peak pressure", "Hertz peak pressure p_H at t_ref"),
    Variable("hertz_half_width_m", "m", "Hertz half-width", "Hertz half-width a_H at t_ref"),
    # ------------------------------------------------------------ inputs of stage 3
    Variable(
        "contact_load_N",
        "N",
        "compartment contact force",
        "compartment contact force F",
        label="contact load",
    ),
    Variable(
        "load_per_length_N_per_m", "N m-1", "load per length", "load per contact length w = F/l"
    ),
    Variable(
        "femur_velocity_m_per_s",
        "m s-1",
        "femoral surface velocity",
        "femoral surface velocity u_fem relative to the contact point (positive anterior)",
        label="femoral u_fem",
        display_units="mm/s",
        display_scale=1e3,
    ),
    Variable(
        "tibia_velocity_m_per_s",
        "m s-1",
        "tibial surface velocity",
        "tibial surface velocity u_tib relative to the contact point (positive anterior)",
        label="tibial u_tib",
        display_units="mm/s",
        display_scale=1e3,
    ),
    Variable(
        "entrainment_velocity_m_per_s",
        "m s-1",
        "entrainment velocity",
        "entrainment velocity u_m = (u_fem + u_tib)/2",
        label="entrainment u_m",
        display_units="mm/s",
        display_scale=1e3,
    ),
    Variable(
        "sliding_velocity_m_per_s",
        "m s-1",
        "sliding velocity",
        "sliding velocity du = u_fem - u_tib",
        label="sliding Δu",
        display_units="mm/s",
        display_scale=1e3,
    ),
    # ------------------------------------------------------------ per run / per cycle
    Variable(
        "solid_friction_impulse_N_s",
        "N s",
        "solid friction impulse",
        "solid friction impulse, integral mu p_a l dx dt (the paper's eq. 10)",
    ),
    Variable(
        "solid_friction_energy_J",
        "J",
        "solid friction energy",
        "solid friction energy, integral mu p_a |du| l dx dt",
    ),
    Variable(
        "solid_friction_normalised",
        "1",
        "normalised solid friction impulse",
        "solid friction impulse / largest in the study (completed cycles only)",
    ),
    Variable(
        "lift_off_fraction",
        "1",
        "lift-off fraction",
        "fraction of the cycle's samples where the compartment force was below the minimum "
        "load (a tensile split or a force under the floor); those samples ran at the floor",
    ),
    Variable(
        "tribo_completed",
        "1",
        "tribo run completed",
        "1 finished, 0 stopped early (steps kept), -1 task failed, -2 no such cycle",
    ),
    # ------------------------------------------------------------ stage 4, wear
    Variable(
        "insert_ap_m",
        "m",
        "insert AP position",
        "AP coordinate on the insert's contact line (tibia frame, anterior +) of the "
        "line-contact wear map",
        label="insert AP position",
        display_units="mm",
        display_scale=1e3,
    ),
    Variable(
        "wear_depth_per_cycle_m",
        "m",
        "wear depth per cycle",
        "linear wear depth of the insert per cycle along its AP contact line, h(X) = "
        "integral k p_a(X - s(t), t) |du| dt (line-contact map: uniform over the contact "
        "length in ML)",
    ),
    Variable(
        "wear_depth_rate_m_per_Mc",
        "m",
        "wear depth per million cycles",
        "linear wear depth of the insert per million cycles along its AP contact line "
        "(line-contact map); units: m per 1e6 cycles",
        label="wear depth per Mc",
        display_units="µm/Mc",
        display_scale=1e6,
    ),
    Variable(
        "wear_volume_per_cycle_m3",
        "m3",
        "wear volume per cycle",
        "Archard wear volume of the insert per cycle on the asperity pressure, "
        "V = k l integral p_a |du| dx dt = (k / mu) x solid friction energy",
    ),
    Variable(
        "wear_volume_rate_mm3_per_Mc",
        "mm3",
        "wear volume per million cycles",
        "Archard wear volume of the insert per million cycles (completed cycles only); "
        "units: mm3 per 1e6 cycles; proportional to the study's wear factor",
        label="wear rate",
        display_units="mm³/Mc",
    ),
    Variable(
        "cross_shear_ratio",
        "1",
        "cross-shear ratio",
        "wear-weighted mean cross-shear ratio W_perp / (W_par + W_perp) of the insert's "
        "contact line; NaN where the cycle has no IE rotation (free-body knee), the reason "
        "in the attribute cross_shear_note_json",
    ),
    # ------------------------------------------------------------ study (subject, cycle)
    Variable("body_mass_kg", "kg", "body mass", "subject body mass"),
    Variable("cycle_valid", "1", "cycle exists", "1 where the cycle exists"),
    Variable("cycle_duration_s", "s", "gait cycle duration", "gait cycle duration"),
    Variable(
        "knee_force_total_N",
        "N",
        "tibiofemoral contact force",
        "tibiofemoral contact force (sum of the compartments, before any floor)",
        label="total knee contact force",
    ),
    Variable(
        "knee_force_total_bw",
        "1",
        "tibiofemoral contact force in body weights",
        "tibiofemoral contact force / (body mass x standard gravity)",
        label="total knee contact force",
        display_units="BW",
    ),
    # ------------------------------------------------------------ stage 1, contact split
    *_contact_split_variables(),
)


def variable(name: str) -> Variable:
    """The registered variable ``name``; ``KeyError`` naming the close ones otherwise."""
    try:
        return VARIABLES[name]
    except KeyError:
        import difflib

        close = difflib.get_close_matches(name, list(VARIABLES), n=3)
        raise KeyError(f"no variable {name!r} in the registry (close: {close})") from None


def attrs(name: str) -> dict[str, str]:
    """NetCDF attributes of variable ``name`` (``units``, ``long_name``, ``description``)."""
    return variable(name).attrs()


def axis_label(name: str) -> str:
    """Axis label of variable ``name``, e.g. ``"max total pressure [MPa]"``."""
    return variable(name).axis_label()
