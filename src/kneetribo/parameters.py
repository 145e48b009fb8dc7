"""Named, cited parameter sets (SI units, the unit in every key).

``MARIAN2023`` holds the tribo-contact parameters of the reference paper (Rothammer, Wolf,
Winkler, Schulte-Hubbert, Bartz, Wartzack, Miehling, Marian 2023, *Biomech. Model.
Mechanobiol.*, "Tribological and musculoskeletal simulation of a total knee replacement"),
as corrected in SPEC.md. ``ASPERITY_SETS`` are the Greenwood–Tripp surface parameters
(:class:`kneetribo.physics.greenwood_tripp.AsperityParameters`), which the paper does not give.
"""

from __future__ import annotations

from types import MappingProxyType

from kneetribo.physics.greenwood_tripp import (
    AsperityParameters,
    calibrate_density_radius_roughness,
)
from kneetribo.physics.materials import johnson_contact_modulus, reduced_modulus

MARIAN2023 = MappingProxyType(
    {
        "femur_youngs_modulus_Pa": 240e9,  # CoCr (paper, after Marian et al. 2021)
        "femur_poisson_ratio": 0.29,
        "tibia_youngs_modulus_Pa": 660e6,  # UHMWPE
        "tibia_poisson_ratio": 0.46,
        "femur_radius_m": 0.038,  # sagittal radius of the femoral condyle (paper, from STL)
        "tibia_radius_m": -0.058,  # tibial dish, concave (negative): conforming contact
        "contact_length_medial_m": 0.0283,
        "contact_length_lateral_m": 0.0273,
        "viscosity_Pa_s": 0.1,  # synovial fluid of diseased joints at high shear rates
        "density_kg_per_m3": 1000.0,
        "roughness_rms_m": 1.95e-6,  # combined RMS roughness, laser scanning microscopy
        "solid_friction_coefficient": 0.1,  # assumed; the paper normalises it away (eq. 10)
    }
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


DEFAULT_ASPERITY_SET = "calibrated-marian2023"


def asperity_set(name: str) -> AsperityParameters:
    """Look up a named asperity set; ``ValueError`` naming the known sets otherwise."""
    sets = asperity_sets()
    try:
        return sets[name]
    except KeyError:
        raise ValueError(
            f"unknown asperity set {name!r}; known sets: {', '.join(sorted(sets))}"
        ) from None
