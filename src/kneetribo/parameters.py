"""Named, cited parameter sets (SI units, the unit in every key), immutable.

A :class:`ParameterSet` (after PyBaMM's ``ParameterValues``) maps keys that carry their unit
(``viscosity_Pa_s``) to values, with a citation for the whole set and, per value, the
:class:`Parameter` entry: unit, description and the reference of that value where it differs.
It is read-only; :meth:`ParameterSet.updated` returns a changed copy.

``MARIAN2023`` holds the tribo-contact parameters of the reference paper (Rothammer, Wolf,
Winkler, Schulte-Hubbert, Bartz, Wartzack, Miehling, Marian 2023, *Biomech. Model.
Mechanobiol.*, "Tribological and musculoskeletal simulation of a total knee replacement"),
as corrected in docs/specification.md. ``NUMERICS`` holds kneetribo's numerical defaults (grid, time
steps, tolerances, load floor, filter). Every default of the stage dataclasses
(:class:`kneetribo.stages.tribo.TriboContactStage`), the study file
(:mod:`kneetribo.study.config`) and the command line (:mod:`kneetribo.cli.options`), and its
help text, is read from these two sets.

``ASPERITY_SETS`` are the Greenwood–Tripp surface parameters
(:class:`kneetribo.physics.greenwood_tripp.AsperityParameters`), which the paper does not give.

Sign convention: radii are signed, convex > 0 and **concave < 0** (the tibial dish), as
:func:`kneetribo.physics.hertz.equivalent_radius` takes them (docs/glossary.md).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from kneetribo.physics.contact_kinematics import DEFAULT_CUTOFF_HZ
from kneetribo.physics.greenwood_tripp import (
    AsperityParameters,
    calibrate_density_radius_roughness,
)
from kneetribo.physics.materials import johnson_contact_modulus, reduced_modulus


@dataclass(frozen=True)
class Parameter:
    """One entry of a parameter set.

    Attributes
    ----------
    key : str
        The name, with its unit (``femur_youngs_modulus_Pa``; none for dimensionless values).
    value : float, int or str
    units : str
        The unit in words (``"Pa"``, ``"m"``, ``"-"``).
    description : str
        What the value is (the help text of its command-line option).
    reference : str
        Where this value comes from, when known and different from the set's citation.
    """

    key: str
    value: float | int | str
    units: str
    description: str
    reference: str = ""


class ParameterSet(Mapping[str, Any]):
    """An immutable, cited mapping ``key → value`` with a :class:`Parameter` per key.

    ``parameters["viscosity_Pa_s"]`` is the value; :meth:`parameter` the whole entry;
    :meth:`reference` the citation of one value (its own, else the set's).
    """

    __slots__ = ("_entries", "citation", "name")

    def __init__(self, name: str, citation: str, parameters: Iterable[Parameter]):
        entries = {}
        for p in parameters:
            if p.key in entries:
                raise ValueError(f"parameter set {name!r}: {p.key!r} given twice")
            entries[p.key] = p
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "citation", citation)
        object.__setattr__(self, "_entries", MappingProxyType(entries))

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError(f"parameter set {self.name!r} is immutable; use .updated()")

    def __getitem__(self, key: str) -> Any:
        return self.parameter(key).value

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"ParameterSet({self.name!r}, {len(self)} values; {self.citation})"

    def parameter(self, key: str) -> Parameter:
        """The entry of ``key``; ``KeyError`` naming the set and the closest keys otherwise."""
        try:
            return self._entries[key]
        except KeyError:
            import difflib

            close = difflib.get_close_matches(key, list(self._entries), n=3)
            raise KeyError(
                f"parameter set {self.name!r} has no {key!r}"
                + (f" (did you mean {', '.join(close)}?)" if close else "")
            ) from None

    def reference(self, key: str) -> str:
        """The citation of one value: its own reference, else the set's citation."""
        return self.parameter(key).reference or self.citation

    def help(self, key: str) -> str:
        """One-line help text: description, unit, default and its source."""
        p = self.parameter(key)
        value = f"{p.value:g}" if isinstance(p.value, float) else str(p.value)
        unit = f" [{p.units}]" if p.units and p.units != "-" else " [-]"
        return f"{p.description}{unit} [default: {value}, {self.name}]"

    def updated(self, name: str | None = None, citation: str | None = None, **values: Any):
        """A copy with some values replaced (their reference becomes "changed")."""
        unknown = sorted(set(values) - set(self._entries))
        if unknown:
            self.parameter(unknown[0])  # raises with suggestions
        entries = []
        for key, p in self._entries.items():
            if key in values:
                p = Parameter(key, values[key], p.units, p.description, "changed by the user")
            entries.append(p)
        return ParameterSet(name or f"{self.name} (modified)", citation or self.citation, entries)


_PAPER = (
    "Rothammer B., Wolf A., Winkler A., Schulte-Hubbert F., Bartz M., Wartzack S., Miehling J., "
    "Marian M. (2023), Biomech. Model. Mechanobiol. (as corrected in docs/specification.md)"
)

MARIAN2023 = ParameterSet(
    "marian2023",
    _PAPER,
    [
        Parameter(
            "femur_youngs_modulus_Pa",
            240e9,
            "Pa",
            "femoral Young's modulus (CoCr)",
            "the paper, after Marian et al. (2021), Tribol. Int. 156, 106809",
        ),
        Parameter("femur_poisson_ratio", 0.29, "-", "femoral Poisson's ratio (CoCr)"),
        Parameter("tibia_youngs_modulus_Pa", 660e6, "Pa", "tibial Young's modulus (UHMWPE)"),
        Parameter("tibia_poisson_ratio", 0.46, "-", "tibial Poisson's ratio (UHMWPE)"),
        Parameter(
            "femur_radius_m",
            0.038,
            "m",
            "sagittal femoral radius R_f (convex > 0)",
            "the paper, measured from the DM implant STL",
        ),
        Parameter(
            "tibia_radius_m",
            -0.058,
            "m",
            "sagittal tibial radius R_t, negative = concave (conforming)",
            "the paper, measured from the DM implant STL",
        ),
        Parameter("contact_length_medial_m", 0.0283, "m", "medial contact length l"),
        Parameter("contact_length_lateral_m", 0.0273, "m", "lateral contact length l"),
        Parameter(
            "condyle_spacing_m",
            0.04,
            "m",
            "medial-lateral distance d between the compartments' contact centres",
            "not in the paper: OpenCap's value after Lerner et al. (2015)",
        ),
        Parameter(
            "viscosity_Pa_s",
            0.1,
            "Pa s",
            "dynamic viscosity eta of the lubricant",
            "the paper: synovial fluid of diseased joints at high shear rates",
        ),
        Parameter(
            "density_kg_per_m3",
            1000.0,
            "kg/m^3",
            "lubricant density (only scales the reported mass flow)",
            "assumed (water-like); it cancels from the incompressible Reynolds equation",
        ),
        Parameter(
            "roughness_rms_m",
            1.95e-6,
            "m",
            "combined RMS roughness sigma; 0 = smooth",
            "the paper: laser scanning microscopy",
        ),
        Parameter(
            "solid_friction_coefficient",
            0.1,
            "-",
            "solid (asperity) friction coefficient mu",
            "assumed; the paper normalises it away (its eq. 10)",
        ),
        Parameter(
            "asperity_set",
            "calibrated-marian2023",
            "-",
            "Greenwood-Tripp parameter set (engineering-typical, calibrated-marian2023)",
            "kneetribo's one-point calibration to the paper (kneetribo.parameters)",
        ),
    ],
)

NUMERICS = ParameterSet(
    "kneetribo-numerics",
    "kneetribo defaults; convergence in docs/validation.md",
    [
        Parameter("nodes", 201, "-", "grid nodes of a transient run"),
        Parameter(
            # the graded steady grid: central film within 0.4 % of the grid-converged value
            # for M = 10 ... 10000 at 201 nodes (docs/solver.md, "Accuracy per node")
            "steady_nodes",
            201,
            "-",
            "grid nodes of a steady solve (graded grid)",
        ),
        Parameter(
            # 250, not 500: on DM's treadmill cycles p_max and lambda change by <= 0.2 % and the
            # friction integrals by <= 1.2 % against 500 (penalty cavitation; docs/validation.md),
            # at 25-35 % less time per cycle; the adaptive error control refines where the
            # cycle needs it. With JFO (the default), on one cycle of each example subject and
            # both compartments: p_max <= 0.08 %, lambda <= 0.03 %, friction <= 0.62 %.
            "min_steps",
            250,
            "-",
            "the largest time step is the cycle duration / min_steps",
            "docs/validation.md: within 0.2 % of 500 on p_max and lambda",
        ),
        Parameter(
            "relative_tolerance",
            1e-2,
            "-",
            "relative local error tolerance of the adaptive time steps",
        ),
        Parameter(
            "newton_tolerance",
            1e-5,
            "-",
            "relative Newton error per time step",
            "tighter values change a cycle's results by < 0.2 % at twice the cost (JFO, 1e-6:"
            " <= 0.06 %, docs/validation.md)",
        ),
        Parameter(
            "minimum_load_N",
            20.0,
            "N",
            "floor of a compartment's force in stage 3 (a lifted-off compartment still "
            "touches under the ligaments' preload)",
        ),
        Parameter(
            "kinematics_cutoff_hz",
            DEFAULT_CUTOFF_HZ,
            "Hz",
            "zero-phase low-pass cut-off of the knee pose before differentiation",
        ),
    ],
)

#: sigma/beta used for the calibrated set: the middle of the range 1e-4 .. 1e-2 that
#: Greenwood & Williamson (1966) report for engineering surfaces; only the product
#: (n beta sigma)² sqrt(sigma/beta) enters the asperity pressure.
_CALIBRATION_SIGMA_OVER_BETA = 1e-3
#: One-point calibration target: the asperities carry the paper's largest maximum total
#: pressure (13.6 MPa, S3 medial) at lambda = 1, the lower end of its film parameter range.
_CALIBRATION_PRESSURE_Pa = 13.6e6
_CALIBRATION_LAMBDA = 1.0


def asperity_sets() -> dict[str, AsperityParameters]:
    """The named Greenwood–Tripp parameter sets, built on call (nothing at import time).

    ``engineering-typical``
        ``n beta sigma = 0.05``, ``sigma/beta = 1e-3``: typical values for machined
        engineering surfaces (Greenwood & Williamson 1966; Johnson 1985, sec. 13.2). For
        this contact they give asperity pressures of only tens of kPa at lambda = 1.
    ``calibrated-marian2023``
        ``sigma/beta = 1e-3`` and ``n beta sigma`` calibrated so that ``p_a(lambda = 1)``
        equals 13.6 MPa, the paper's largest maximum pressure: the paper's lambda ≈ 1–2 at
        2–14 MPa implies an asperity share of MPa level. A reproducible one-point
        calibration (:func:`calibrate_density_radius_roughness`); not a measured surface.
    """
    johnson_modulus = johnson_contact_modulus(
        reduced_modulus(
            MARIAN2023["femur_youngs_modulus_Pa"],
            MARIAN2023["femur_poisson_ratio"],
            MARIAN2023["tibia_youngs_modulus_Pa"],
            MARIAN2023["tibia_poisson_ratio"],
        )
    )
    calibrated = calibrate_density_radius_roughness(
        _CALIBRATION_PRESSURE_Pa,
        _CALIBRATION_LAMBDA,
        johnson_modulus,
        _CALIBRATION_SIGMA_OVER_BETA,
    )
    return {
        "engineering-typical": AsperityParameters(
            name="engineering-typical",
            density_radius_roughness=0.05,
            roughness_over_radius=1e-3,
            source="typical engineering surfaces: Greenwood & Williamson 1966; Johnson 1985",
        ),
        "calibrated-marian2023": AsperityParameters(
            name="calibrated-marian2023",
            density_radius_roughness=calibrated,
            roughness_over_radius=_CALIBRATION_SIGMA_OVER_BETA,
            source=(
                "calibrated to p_a(lambda=1) = 13.6 MPa (the paper's largest max pressure) "
                "with sigma/beta = 1e-3; see kneetribo.parameters"
            ),
        ),
    }


DEFAULT_ASPERITY_SET = MARIAN2023["asperity_set"]


def asperity_set(name: str) -> AsperityParameters:
    """Look up a named asperity set; ``ValueError`` naming the known sets otherwise."""
    sets = asperity_sets()
    try:
        return sets[name]
    except KeyError:
        raise ValueError(
            f"unknown asperity set {name!r}; known sets: {', '.join(sorted(sets))}"
        ) from None
