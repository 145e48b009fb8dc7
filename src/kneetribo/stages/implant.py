"""Stage 2 — implant contact: the geometry of the TKR.

:class:`ImplantGeometry` carries the measured (:func:`measure_stl`) or hand-entered implant
geometry into stage 3, and reads and writes it as JSON; the per-compartment velocities from a
knee kinematics table are :mod:`kneetribo.stages.implant_velocities`.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from kneetribo import __version__
from kneetribo.cycles import COMPARTMENTS
from kneetribo.errors import InputError
from kneetribo.io.atomic import atomic_write
from kneetribo.io.stl import read_stl
from kneetribo.parameters import MARIAN2023
from kneetribo.physics import hertz
from kneetribo.physics.implant_frames import SIDES
from kneetribo.physics.implant_surfaces import ImplantMeasurement, measure_implant

_FORMAT = "kneetribo.ImplantGeometry"
#: 2: per-compartment objects, signed tibial radius (negative = concave). 1 (still read):
#: flat ``<quantity>_<compartment>_m`` keys with a positive tibial radius.
_FORMAT_VERSION = 2

#: Largest length accepted in a geometry [m]; larger values are almost surely millimetres.
_MAX_LENGTH_M = 0.5


@dataclass(frozen=True)
class CompartmentGeometry:
    """Geometry of one compartment's line contact, in SI units.

    Radii are **signed** (docs/glossary.md): convex > 0, concave < 0. The femoral condyle is
    convex (``femur_radius_m > 0``); the tibial dish is concave and conforming
    (``tibia_radius_m < 0`` with ``|tibia_radius_m| > femur_radius_m``), so the equivalent
    radius ``1/R = 1/R_f + 1/R_t`` is positive and larger than ``R_f``.

    Attributes
    ----------
    femur_radius_m : float
        Sagittal radius of the femoral condyle [m] (> 0).
    tibia_radius_m : float
        Sagittal radius of the tibial dish [m] (< 0: concave).
    contact_length_m : float
        Medial–lateral length of the line contact [m].
    femur_fit_rms_m, tibia_fit_rms_m : float or None
        RMS residuals of the circle fits [m] (None when not measured).
    femur_centre_m : tuple of 3 float or None
        Condyle circle centre in the femoral component's frame, knee axes (x anterior,
        y superior, z lateral) [m]; used with kinematics given in the implant frames.
    tibia_centre_m : tuple of 3 float or None
        Dish circle centre in the insert's frame, knee axes [m].
    """

    femur_radius_m: float
    tibia_radius_m: float
    contact_length_m: float
    femur_fit_rms_m: float | None = None
    tibia_fit_rms_m: float | None = None
    femur_centre_m: tuple[float, float, float] | None = None
    tibia_centre_m: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("femur_radius_m", "tibia_radius_m", "contact_length_m"):
            value = _as_float(getattr(self, name), name)
            if not math.isfinite(value):
                raise InputError(f"{name} must be a finite length in metres, not {value}")
            if abs(value) > _MAX_LENGTH_M:
                raise InputError(
                    f"{name} = {value} m is implausibly large for a knee implant "
                    "(millimetres given as metres?)"
                )
            object.__setattr__(self, name, value)
        for name in ("femur_radius_m", "contact_length_m"):
            if not getattr(self, name) > 0:
                raise InputError(
                    f"{name} must be a positive length in metres, not {getattr(self, name)}"
                )
        rf, rt = self.femur_radius_m, self.tibia_radius_m
        if not rt < 0:
            raise InputError(
                f"tibia_radius_m = {rt} m must be negative: the tibial dish is concave "
                "(sign convention negative = concave, docs/glossary.md)"
            )
        if not -rt > rf:
            raise InputError(
                f"tibia_radius_m = {rt} m: the dish must conform, |R_t| greater than the femoral "
                f"radius femur_radius_m = {rf} m"
            )
        for name in ("femur_fit_rms_m", "tibia_fit_rms_m"):
            value = getattr(self, name)
            if value is not None:
                value = _as_float(value, name)
                if not (math.isfinite(value) and value >= 0):
                    raise InputError(f"{name} must be a non-negative length, not {value}")
                object.__setattr__(self, name, value)
        for name in ("femur_centre_m", "tibia_centre_m"):
            value = getattr(self, name)
            if value is not None:
                try:
                    centre = tuple(float(v) for v in value)
                except (TypeError, ValueError):
                    raise InputError(f"{name} must be three numbers (x, y, z) in metres") from None
                if len(centre) != 3 or not all(math.isfinite(v) for v in centre):
                    raise InputError(f"{name} must be three finite numbers (x, y, z) in metres")
                object.__setattr__(self, name, centre)

    def equivalent_radius_m(self) -> float:
        """``R`` with ``1/R = 1/R_f + 1/R_t`` (signed radii; conforming: ``R > R_f``) [m]."""
        return hertz.equivalent_radius(self.femur_radius_m, self.tibia_radius_m)

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


@dataclass(frozen=True)
class ImplantGeometry:
    """Geometry of a TKR's two compartments, in SI units.

    Attributes
    ----------
    medial, lateral : CompartmentGeometry
        Radii (signed: the tibial dish negative, concave), contact length, fit residuals and
        circle centres of each compartment.
    condyle_spacing_m : float
        ML distance between the compartments' contact centres [m].
    side : {"right", "left"}
    provenance : str
        Where the values come from.
    source_files : tuple of str
        Files measured.
    """

    medial: CompartmentGeometry
    lateral: CompartmentGeometry
    condyle_spacing_m: float
    side: str = "right"
    provenance: str = ""
    source_files: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in COMPARTMENTS:
            if not isinstance(getattr(self, name), CompartmentGeometry):
                raise InputError(f"{name} must be a CompartmentGeometry")
        value = _as_float(self.condyle_spacing_m, "condyle_spacing_m")
        if not (math.isfinite(value) and 0 < value <= _MAX_LENGTH_M):
            raise InputError(f"condyle_spacing_m must be a positive length in metres, not {value}")
        object.__setattr__(self, "condyle_spacing_m", value)
        if self.side not in SIDES:
            raise InputError(f"side must be 'right' or 'left', not {self.side!r}")
        if not isinstance(self.provenance, str):
            raise InputError("provenance must be a string")
        if isinstance(self.source_files, str) or not all(
            isinstance(s, str) for s in self.source_files
        ):
            raise InputError("source_files must be a list of file names")
        object.__setattr__(self, "source_files", tuple(self.source_files))

    # ---------------------------------------------------------------- per compartment

    def compartment(self, name: str) -> CompartmentGeometry:
        """The geometry of ``"medial"`` or ``"lateral"``."""
        if name not in COMPARTMENTS:
            raise InputError(f"compartment must be 'medial' or 'lateral', not {name!r}")
        return getattr(self, name)

    def femur_radius_m(self, compartment: str) -> float:
        """Femoral sagittal radius [m] (> 0)."""
        return self.compartment(compartment).femur_radius_m

    def tibia_radius_m(self, compartment: str) -> float:
        """Tibial dish radius [m], signed: negative = concave."""
        return self.compartment(compartment).tibia_radius_m

    def contact_length_m(self, compartment: str) -> float:
        """ML contact length [m]."""
        return self.compartment(compartment).contact_length_m

    def equivalent_radius_m(self, compartment: str) -> float:
        """Equivalent radius of the conforming line contact [m]."""
        return self.compartment(compartment).equivalent_radius_m()

    def map_compartments(self, change) -> ImplantGeometry:
        """A copy with ``change(CompartmentGeometry) -> CompartmentGeometry`` applied to both.

        E.g. ``g.map_compartments(lambda c: replace(c, tibia_radius_m=1.1 * c.tibia_radius_m))``.
        """
        return replace(self, medial=change(self.medial), lateral=change(self.lateral))

    # ---------------------------------------------------------------- constructors

    @classmethod
    def paper_marian2023(
        cls, condyle_spacing_m: float = MARIAN2023["condyle_spacing_m"]
    ) -> ImplantGeometry:
        """The values the reference paper gives for the DM implant (:data:`MARIAN2023`).

        Rothammer, Wolf, Winkler, Schulte-Hubbert, Bartz, Wartzack, Miehling, Marian (2023),
        *Biomech. Model. Mechanobiol.*: ``R_f = 38 mm``, ``R_t = −58 mm`` (concave; both
        compartments), ``l = 28.3 mm`` medial and ``27.3 mm`` lateral. The paper gives no
        compartment spacing; the default 40 mm is the one OpenCap uses after Lerner et al.
        (2015) (the DM STLs measure ≈ 44 mm, see :func:`kneetribo.physics.implant_surfaces`).
        """
        return cls(
            medial=CompartmentGeometry(
                MARIAN2023["femur_radius_m"],
                MARIAN2023["tibia_radius_m"],
                MARIAN2023["contact_length_medial_m"],
            ),
            lateral=CompartmentGeometry(
                MARIAN2023["femur_radius_m"],
                MARIAN2023["tibia_radius_m"],
                MARIAN2023["contact_length_lateral_m"],
            ),
            condyle_spacing_m=condyle_spacing_m,
            side="right",
            provenance=(
                "Rothammer et al. 2023 (Biomech Model Mechanobiol), DM implant; condyle "
                "spacing not in the paper"
            ),
        )

    @classmethod
    def from_measurement(
        cls, measurement: ImplantMeasurement, source_files: tuple[str, ...] = ()
    ) -> ImplantGeometry:
        """Geometry from :func:`kneetribo.physics.implant_surfaces.measure_implant`.

        The measured dish radius (a circle radius, unsigned) becomes negative (concave).
        """
        unit = measurement.length_unit + (" inferred" if measurement.length_unit_inferred else "")

        def compartment(c) -> CompartmentGeometry:
            return CompartmentGeometry(
                femur_radius_m=c.femur.radius_m,
                tibia_radius_m=-c.tibia.radius_m,
                contact_length_m=c.contact_length_m,
                femur_fit_rms_m=c.femur.rms_residual_m,
                tibia_fit_rms_m=c.tibia.rms_residual_m,
                femur_centre_m=c.femur.centre_m,
                tibia_centre_m=c.tibia.centre_m,
            )

        return cls(
            medial=compartment(measurement.medial),
            lateral=compartment(measurement.lateral),
            condyle_spacing_m=measurement.condyle_spacing_m,
            side=measurement.side,
            provenance=(
                f"measured from STL by kneetribo {__version__} (implant_surfaces.measure_implant,"
                f" gap tolerance {measurement.gap_tolerance_m * 1e3:g} mm, input unit {unit})"
            ),
            source_files=tuple(source_files),
        )

    @classmethod
    def from_stl(
        cls, femoral: str | Path, tibial: str | Path, *, side: str = "right", **options: Any
    ) -> ImplantGeometry:
        """Measure the geometry from the articulating-surface STLs.

        ``options`` go to :func:`kneetribo.physics.implant_surfaces.measure_implant`.
        """
        measurement = measure_stl(femoral, tibial, side=side, **options)
        return cls.from_measurement(measurement, (Path(femoral).name, Path(tibial).name))

    # ---------------------------------------------------------------- JSON

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary (JSON-ready), with a format tag (format_version 2)."""
        return {
            "format": _FORMAT,
            "format_version": _FORMAT_VERSION,
            "medial": self.medial.to_dict(),
            "lateral": self.lateral.to_dict(),
            "condyle_spacing_m": self.condyle_spacing_m,
            "side": self.side,
            "provenance": self.provenance,
            "source_files": list(self.source_files),
        }

    def to_json(self, path: str | Path) -> Path:
        """Write the geometry as JSON (atomically)."""
        text = json.dumps(self.to_dict(), indent=2) + "\n"
        return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))

    @classmethod
    def from_dict(cls, data: Any, where: str = "geometry") -> ImplantGeometry:
        """Geometry from a dictionary as written by :meth:`to_dict`.

        Format version 1 (flat keys such as ``tibia_radius_medial_m``, tibial radius
        positive) is still read and converted.

        Raises
        ------
        InputError
            Naming ``where`` and the key (``medial.tibia_radius_m``): not an object, wrong
            format tag, missing or unknown key, or an invalid value.
        """
        if not isinstance(data, dict):
            raise InputError(f"{where}: expected a JSON object")
        data = dict(data)
        tag = data.pop("format", _FORMAT)
        version = data.pop("format_version", _FORMAT_VERSION)
        # informational: the measurement report that `implant measure --json` adds
        data.pop("measurement_report", None)
        if tag != _FORMAT:
            raise InputError(f"{where}: key 'format' is {tag!r}, expected {_FORMAT!r}")
        if version == 1:
            data = _from_version_1(data, where)
        elif version != _FORMAT_VERSION:
            raise InputError(f"{where}: unsupported format_version {version!r} (1 or 2)")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InputError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(known)})")
        for name in (*COMPARTMENTS, "condyle_spacing_m"):
            if name not in data:
                raise InputError(f"{where}: missing key {name!r}")
        compartment_keys = {f.name for f in fields(CompartmentGeometry)}
        for name in COMPARTMENTS:
            values = data[name]
            if not isinstance(values, dict):
                raise InputError(f"{where}: key {name!r} must be an object")
            unknown = sorted(set(values) - compartment_keys)
            if unknown:
                raise InputError(f"{where}: unknown key '{name}.{unknown[0]}'")
            for key in ("femur_radius_m", "tibia_radius_m", "contact_length_m"):
                if key not in values:
                    raise InputError(f"{where}: missing key '{name}.{key}'")
            try:
                data[name] = CompartmentGeometry(**values)
            except InputError as exc:
                raise InputError(f"{where}: {name}.{exc}") from None
        if "source_files" in data and isinstance(data["source_files"], list):
            data["source_files"] = tuple(data["source_files"])
        try:
            return cls(**data)
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None

    @classmethod
    def from_json(cls, path: str | Path) -> ImplantGeometry:
        """Read a geometry written by :meth:`to_json` (format version 1 or 2).

        Raises
        ------
        InputError
            Naming the file: unreadable, not JSON, or an invalid/missing/unknown key.
        """
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise InputError(f"{path}: cannot be read ({exc.strerror or exc})") from exc
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(
                f"{path}: not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})"
            ) from None
        return cls.from_dict(data, where=str(path))


#: Format-1 key → (compartment, format-2 key).
_VERSION_1_KEYS = {
    f"{quantity}_{c}_m": (c, new)
    for c in COMPARTMENTS
    for quantity, new in (
        ("femur_radius", "femur_radius_m"),
        ("tibia_radius", "tibia_radius_m"),
        ("contact_length", "contact_length_m"),
        ("femur_fit_rms", "femur_fit_rms_m"),
        ("tibia_fit_rms", "tibia_fit_rms_m"),
        ("femur_centre", "femur_centre_m"),
        ("tibia_centre", "tibia_centre_m"),
    )
}


def _from_version_1(data: dict, where: str) -> dict:
    """Format 1 (flat keys, tibial radius positive) → the format-2 layout."""
    out: dict[str, Any] = {c: {} for c in COMPARTMENTS}
    for key, value in data.items():
        if key in _VERSION_1_KEYS:
            compartment, new = _VERSION_1_KEYS[key]
            if new == "tibia_radius_m":
                value = _as_float(value, key)
                if value < 0:
                    raise InputError(
                        f"{where}: {key} = {value}: format_version 1 stores the concave "
                        "tibial radius as a positive number"
                    )
                value = -value
            out[compartment][new] = value
        else:
            out[key] = value
    return out


def _as_float(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise InputError(f"{name} must be a number, not {value!r}")
    return float(value)


def measure_stl(
    femoral: str | Path, tibial: str | Path, *, side: str = "right", **options: Any
) -> ImplantMeasurement:
    """Read the two articulating-surface STLs and measure them.

    The ``*_contact.stl`` surfaces are open by nature, so no closure is required.
    ``options`` go to :func:`kneetribo.physics.implant_surfaces.measure_implant`.
    """
    femur = read_stl(femoral)
    tibia = read_stl(tibial)
    if femur.vertices.shape == tibia.vertices.shape and np.array_equal(
        femur.vertices, tibia.vertices
    ):
        raise InputError(
            f"{femoral} and {tibial} hold the same surface; give the femoral component's and "
            "the tibial insert's articulating surfaces"
        )
    try:
        return measure_implant(
            femur.vertices, femur.faces, tibia.vertices, tibia.faces, side=side, **options
        )
    except InputError as exc:
        raise InputError(f"{Path(femoral).name} on {Path(tibial).name}: {exc}") from None


def measurement_summary(measurement: ImplantMeasurement) -> dict[str, Any]:
    """JSON-ready summary of a measurement (the keys of ``kneetribo implant measure``)."""
    out: dict[str, Any] = {}
    for c in (measurement.medial, measurement.lateral):
        n = c.compartment
        out[f"R_femur_{n}_m"] = c.femur.radius_m
        out[f"R_tibia_{n}_m"] = -c.tibia.radius_m  # signed: negative = concave
        out[f"contact_length_{n}_m"] = c.contact_length_m
    out["condyle_spacing_m"] = measurement.condyle_spacing_m
    for c in (measurement.medial, measurement.lateral):
        n = c.compartment
        out[f"R_femur_{n}_rms_residual_m"] = c.femur.rms_residual_m
        out[f"R_tibia_{n}_rms_residual_m"] = c.tibia.rms_residual_m
        out[f"R_femur_{n}_slice_spread_m"] = c.femur.spread_m
        out[f"R_tibia_{n}_slice_spread_m"] = c.tibia.spread_m
    details: dict[str, Any] = {
        "side": measurement.side,
        "input_length_unit": measurement.length_unit,
        "input_length_unit_inferred": measurement.length_unit_inferred,
        "file_axes_to_knee_frame": [list(r) for r in measurement.to_knee_frame],
        "knee_frame": "x anterior, y superior, z lateral",
        "gap_tolerance_m": measurement.gap_tolerance_m,
    }
    for c in (measurement.medial, measurement.lateral):
        details[c.compartment] = {
            "femur_arc_deg": list(c.femur.arc_deg),
            "tibia_arc_deg": list(c.tibia.arc_deg),
            "femur_slice_radii_m": list(c.femur.slice_radii_m),
            "tibia_slice_radii_m": list(c.tibia.slice_radii_m),
            "femur_centre_m": list(c.femur.centre_m),
            "tibia_centre_m": list(c.tibia.centre_m),
            "contact_interval_ml_m": list(c.contact_interval_m),
            "contact_length_by_gap_m": [list(p) for p in c.contact_length_by_gap_m],
            "femur_condyle_width_at_contact_m": c.femur_condyle_width_m,
            "femur_condyle_max_width_m": c.femur_condyle_max_width_m,
            "femur_condyle_max_width_ap_m": c.femur_condyle_max_width_ap_m,
            "femur_lowest_point_m": list(c.femur_lowest_point_m),
            "tibia_lowest_point_m": list(c.tibia_lowest_point_m),
            "femur_radius_by_flexion": [
                {"flexion_deg": a, "radius_m": r, "rms_residual_m": e}
                for a, r, e in c.femur_radius_profile
            ],
        }
    out["details"] = details
    return out


# -------------------------------------------------------------------------------------------
# velocities
