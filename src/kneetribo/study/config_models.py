"""The pydantic models of the study file (:mod:`kneetribo.study.config`) and its validation.

Each section of the TOML file is a strict, frozen model: an unknown key, a missing one, a
value of the wrong type (no ``true`` for a number) or outside its physical range fails, and
:func:`parse_study` turns pydantic's errors into one :class:`~kneetribo.errors.InputError`
line per key (with the closest known key for a typo).
"""

from __future__ import annotations

import difflib
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from kneetribo.cycles import COMPARTMENTS
from kneetribo.errors import InputError
from kneetribo.parameters import MARIAN2023, NUMERICS, ParameterSet


class _Strict(BaseModel):
    # strict: a TOML boolean or string is never taken for a number (``viscosity_Pa_s = true``)
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class TrialConfig(_Strict):
    """One trial: markers (+ plates) for stage 1, or stage-1/-2 results from elsewhere.

    Exactly one of ``markers`` (a ``.trc`` walking trial), ``compartment_loads`` (a
    bring-your-own-loads CSV, one gait cycle, columns
    :data:`kneetribo.cycles.LOADS_CSV_COLUMNS`) or ``knee_reaction`` (per-cycle files of
    ``kneetribo msk``) is given.
    """

    name: str | None = None
    markers: str | None = None
    grf: str | None = None
    external_loads: str | None = None
    static: str | None = None
    subject_model: str | None = None
    #: run stage 1 on this subject model itself (DM.osim: IK, ID and the knee-and-muscle
    #: solve with its implant knee; ``kneetribo msk --model``), needs grf and external_loads
    model: str | None = None
    predict_grf: bool = False
    compartment_loads: list[str] | None = None
    knee_reaction: list[str] | None = None

    @model_validator(mode="after")
    def _one_source(self) -> TrialConfig:
        given = [k for k in ("markers", "compartment_loads", "knee_reaction") if getattr(self, k)]
        if len(given) != 1:
            raise ValueError(
                "give exactly one of 'markers', 'compartment_loads' or 'knee_reaction' "
                f"(got {given or 'none'})"
            )
        if self.markers is None and (self.grf or self.external_loads or self.static
                                     or self.model):
            raise ValueError("'grf', 'external_loads', 'static' and 'model' go with 'markers'")
        if self.model and not (self.grf and self.external_loads):
            raise ValueError("'model' (stage 1 on the subject's own model) needs measured "
                             "plates: 'grf' and 'external_loads'")
        return self

    @property
    def kind(self) -> str:
        """``"markers"``, ``"compartment_loads"`` or ``"knee_reaction"``."""
        for k in ("markers", "compartment_loads", "knee_reaction"):
            if getattr(self, k):
                return k
        raise AssertionError("validated")


class SubjectConfig(_Strict):
    """A subject: body mass, knee side and trials."""

    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")
    mass_kg: float = Field(gt=10.0, lt=400.0)
    height_m: float | None = Field(default=None, gt=0.5, lt=2.6)
    side: Literal["right", "left"] = "right"
    max_cycles: int | None = Field(default=None, ge=1)
    trials: list[TrialConfig] = Field(min_length=1)


def _from_set(parameters: ParameterSet, key: str, **bounds: Any):
    """A pydantic field whose default and description are the parameter set's entry."""
    return Field(default=parameters[key], description=parameters.help(key), **bounds)


class CompartmentConfig(_Strict):
    """One compartment's geometry (SI); the tibial radius is signed, negative = concave."""

    femur_radius_m: float = Field(gt=0.005, lt=0.5, description="femoral radius R_f > 0 [m]")
    tibia_radius_m: float = Field(
        gt=-5.0, lt=-0.005, description="tibial dish radius R_t < 0 (concave) [m]"
    )
    contact_length_m: float = Field(gt=0.001, lt=0.1, description="contact length l [m]")

    @model_validator(mode="after")
    def _conforming(self) -> CompartmentConfig:
        if not -self.tibia_radius_m > self.femur_radius_m:
            raise ValueError(
                f"tibia_radius_m = {self.tibia_radius_m}: |R_t| must exceed femur_radius_m = "
                f"{self.femur_radius_m} (a conforming concave dish)"
            )
        return self


class ImplantConfig(_Strict):
    """Implant geometry: both articulating-surface STLs, or every value given (SI).

    Given values go per compartment, ``[implant.medial]`` and ``[implant.lateral]``
    (``femur_radius_m``, ``tibia_radius_m`` negative = concave, ``contact_length_m``), with
    ``condyle_spacing_m`` in ``[implant]``.
    """

    femoral_stl: str | None = None
    tibial_stl: str | None = None
    condyle_spacing_m: float | None = Field(default=None, gt=0.01, lt=0.15)
    medial: CompartmentConfig | None = None
    lateral: CompartmentConfig | None = None

    @model_validator(mode="after")
    def _stl_or_values(self) -> ImplantConfig:
        stl = self.femoral_stl is not None, self.tibial_stl is not None
        compartments = [c for c in COMPARTMENTS if getattr(self, c) is not None]
        if any(stl):
            if not all(stl):
                raise ValueError("give both 'femoral_stl' and 'tibial_stl'")
            if compartments:
                raise ValueError(
                    f"with STLs, only 'condyle_spacing_m' may be given too (got "
                    f"{', '.join(compartments)})"
                )
        else:
            missing = [c for c in COMPARTMENTS if c not in compartments]
            if self.condyle_spacing_m is None:
                missing.append("condyle_spacing_m")
            if missing:
                raise ValueError(f"no STLs: give every value; missing {', '.join(missing)}")
        return self

    @classmethod
    def paper(cls) -> ImplantConfig:
        """The reference paper's DM implant (:data:`kneetribo.parameters.MARIAN2023`)."""
        p = MARIAN2023
        return cls(
            condyle_spacing_m=p["condyle_spacing_m"],
            **{
                c: CompartmentConfig(
                    femur_radius_m=p["femur_radius_m"],
                    tibia_radius_m=p["tibia_radius_m"],
                    contact_length_m=p[f"contact_length_{c}_m"],
                )
                for c in COMPARTMENTS
            },
        )


class LubricantConfig(_Strict):
    viscosity_Pa_s: float = _from_set(MARIAN2023, "viscosity_Pa_s", gt=1e-4, lt=10.0)
    density_kg_per_m3: float = _from_set(MARIAN2023, "density_kg_per_m3", gt=500, lt=2000)


class MaterialsConfig(_Strict):
    femur_youngs_modulus_Pa: float = _from_set(
        MARIAN2023, "femur_youngs_modulus_Pa", gt=1e7, lt=2e12
    )
    femur_poisson_ratio: float = _from_set(MARIAN2023, "femur_poisson_ratio", ge=0, lt=0.5)
    tibia_youngs_modulus_Pa: float = _from_set(
        MARIAN2023, "tibia_youngs_modulus_Pa", gt=1e7, lt=2e12
    )
    tibia_poisson_ratio: float = _from_set(MARIAN2023, "tibia_poisson_ratio", ge=0, lt=0.5)


class RoughnessConfig(_Strict):
    """Combined RMS roughness and the Greenwood–Tripp set (a built-in name or a file)."""

    rms_m: float = _from_set(MARIAN2023, "roughness_rms_m", ge=0.0, lt=1e-4)
    asperity_set: str = _from_set(MARIAN2023, "asperity_set")
    asperity_set_file: str | None = None
    solid_friction_coefficient: float = _from_set(
        MARIAN2023, "solid_friction_coefficient", gt=0.0, le=2.0
    )


def _dataclass_default(module: str, cls: str, name: str):
    """The default of a dataclass field (one place for each default)."""
    import importlib

    return getattr(importlib.import_module(module), cls).__dataclass_fields__[name].default


class SolverConfig(_Strict):
    """Stage-3 numerics (see :class:`kneetribo.solvers.ehl.contact.SolverSettings`).

    Defaults: :data:`kneetribo.parameters.NUMERICS` (``min_steps = 250``: within 0.2 % of
    500 on p_max and λ, docs/validation.md).
    """

    nodes: int = _from_set(NUMERICS, "nodes", ge=51, le=4001)
    min_steps: int = _from_set(NUMERICS, "min_steps", ge=20)
    # bounded below: a tolerance under ~1e-10 cannot be met in double precision (the local
    # error estimate underflows) and only stalls the run
    relative_tolerance: float = _from_set(NUMERICS, "relative_tolerance", ge=1e-10, lt=1)
    newton_tolerance: float = _from_set(NUMERICS, "newton_tolerance", ge=1e-14, lt=1e-2)
    minimum_load_N: float = _from_set(NUMERICS, "minimum_load_N", gt=0, lt=1e4)
    kinematics_cutoff_hz: float = _from_set(NUMERICS, "kinematics_cutoff_hz", gt=0.5, lt=100)
    #: "jfo" (default: mass-conserving Elrod-Adams cavitation) or "penalty" (Reynolds
    #: outlet, not mass conserving; kneetribo.solvers.ehl.contact.SolverSettings.cavitation).
    #: "auto" (default: "graded" when a run's load varies by less than a factor 0.5625, else
    #: "core"), "core" (uniform over the contact zone, stretched outside), "uniform" or
    #: "graded" (kneetribo.solvers.ehl.contact.SolverSettings.grid; docs/solver.md).
    grid: Literal["auto", "core", "uniform", "graded"] = Field(
        default=_dataclass_default("kneetribo.solvers.ehl.contact", "SolverSettings", "grid"))
    cavitation: Literal["penalty", "jfo"] = Field(
        default=_dataclass_default("kneetribo.solvers.ehl.contact", "SolverSettings",
                                   "cavitation"))
    #: "auto" (default: "numba" where numba is installed), "numba" (the chord iteration's
    #: compiled kernels) or "numpy" (the array code they are tested against: the same
    #: results to rounding; kneetribo.solvers.ehl.contact.SolverSettings.kernels).
    kernels: Literal["auto", "numba", "numpy"] = Field(
        default=_dataclass_default("kneetribo.solvers.ehl.contact", "SolverSettings", "kernels"))
    #: Start every run from this rigid-body separation at zero pressure [m] (a squeeze film)
    #: instead of the steady state at the first time; unset: the steady state, or the
    #: solver's automatic separation where none exists.
    initial_separation_m: float | None = Field(default=None, gt=0, lt=1e-3)
    #: "half-space" (default) or "layer": the insert as an elastic layer of
    #: layer_thickness_m bonded to a rigid tray (docs/layer_elasticity.md).
    elasticity: Literal["half-space", "layer"] = Field(
        default=_dataclass_default("kneetribo.stages.tribo", "TriboContactStage", "elasticity"))
    layer_thickness_m: float | None = Field(default=None, gt=1e-4, lt=0.05)

    @model_validator(mode="after")
    def _layer(self) -> SolverConfig:
        if self.elasticity == "layer" and self.layer_thickness_m is None:
            raise ValueError("elasticity = \"layer\" needs layer_thickness_m [m]")
        if self.elasticity != "layer" and self.layer_thickness_m is not None:
            raise ValueError("layer_thickness_m needs elasticity = \"layer\"")
        return self


class WearConfig(_Strict):
    """Stage 4 (wear, :class:`kneetribo.stages.wear.WearStage`); without the section no wear.

    ``wear_factor_mm3_per_N_m`` has no default: no published constant Archard factor of
    UHMWPE on CoCr could be read in an available source (``kneetribo.wear_parameters``,
    docs/wear.md), so a study states its own, with its source.
    """

    wear_factor_mm3_per_N_m: float = Field(gt=0.0, lt=1.0)
    #: a law of kneetribo.wear_parameters.CROSS_SHEAR_LAWS giving k(CS); None: constant k
    cross_shear_law: str | None = None


def _msk_default(name: str, **bounds: Any):
    """A field whose default is the stage-1 settings' own (one place for each default)."""
    from kneetribo.msk.settings import MskSettings  # a plain dataclass: no OpenSim import

    return Field(default=MskSettings.__dataclass_fields__[name].default, **bounds)


class MskConfig(_Strict):
    """Stage-1 settings (defaults: :class:`kneetribo.msk.settings.MskSettings`)."""

    activation_exponent: float = _msk_default("activation_exponent", ge=1, le=10)
    lowpass_hz: float = _msk_default("lowpass_hz", gt=0.5, lt=100)
    grf_lowpass_hz: float | None = _msk_default("grf_lowpass_hz", gt=0.5, lt=100)
    reserve_optimal_force_nm: float = _msk_default("reserve_optimal_force_nm", gt=0)
    residual_optimal_force_n: float = _msk_default("residual_optimal_force_n", gt=0)
    #: "force-dependent" (muscles and DM's implant knee solved together per frame,
    #: kneetribo.msk.knee.force_dependent_knee) or "free-body" (stage 2 splits the 1-DOF reaction
    #: over the condyle spacing).
    knee_model: Literal["force-dependent", "free-body"] = _msk_default("knee_model")
    #: false: the force-dependent knee keeps the static-optimisation muscle forces.
    knee_muscle_coupling: bool = _msk_default("knee_muscle_coupling")
    #: recruitment of the knee-and-muscle solve on a trial's own ``model``:
    #: "volume-weighted-2" (validated on DM) or "paper" (exponent 5).
    recruitment: Literal["volume-weighted-2", "paper"] = _msk_default("recruitment")


class ChainConfig(_Strict):
    """The chain's sections of a study (implant, lubricant, materials, roughness, solver,
    msk) — what the commands that run the chain read with ``--study`` and override with
    their flags. Without a study file: the paper's implant and the parameter sets' values.
    """

    implant: ImplantConfig = Field(default_factory=ImplantConfig.paper)
    lubricant: LubricantConfig = LubricantConfig()
    materials: MaterialsConfig = MaterialsConfig()
    roughness: RoughnessConfig = RoughnessConfig()
    solver: SolverConfig = SolverConfig()
    msk: MskConfig = MskConfig()
    wear: WearConfig | None = None


class StudyConfig(ChainConfig):
    """A whole study (the TOML file's top level): the chain's sections and the subjects."""

    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = ""
    implant: ImplantConfig
    subjects: list[SubjectConfig] = Field(min_length=1)

    @model_validator(mode="after")
    def _unique_subjects(self) -> StudyConfig:
        names = [s.name for s in self.subjects]
        doubles = sorted({n for n in names if names.count(n) > 1})
        if doubles:
            raise ValueError(f"subject names must be unique; repeated: {', '.join(doubles)}")
        return self


#: Keys of format 1 of the study file's ``[implant]`` (before per-compartment tables).
_RENAMED_IMPLANT_KEYS = {
    f"{q}_{c}_m": f"implant.{c}.{q}_m"
    for c in COMPARTMENTS
    for q in ("femur_radius", "tibia_radius", "contact_length")
}


#: Unit suffixes of the study file's keys and how an error message names them, longest
#: first (a key without one, e.g. ``newton_tolerance`` or ``min_steps``, has no unit).
_KEY_UNITS = (
    ("_mm3_per_N_m", "mm³/(N m)"),
    ("_kg_per_m3", "kg/m³"),
    ("_Pa_s", "Pa s"),
    ("_Pa", "Pa"),
    ("_kg", "kg"),
    ("_hz", "Hz"),
    ("_nm", "N m"),
    ("_m", "m"),
    ("_N", "N"),
    ("_n", "N"),
)


def _unit_of_key(key: str) -> str:
    """The unit a key's suffix names (``viscosity_Pa_s`` → ``Pa s``), or ``""``."""
    return next((unit for suffix, unit in _KEY_UNITS if key.endswith(suffix)), "")


def _format_errors(exc: ValidationError, where: str) -> str:
    lines = []
    for err in exc.errors():
        loc = err["loc"]
        key = ".".join(str(p) for p in loc) or "(top level)"
        if err["type"] == "extra_forbidden" and str(loc[-1]) in _RENAMED_IMPLANT_KEYS:
            new_key = _RENAMED_IMPLANT_KEYS[str(loc[-1])]
            sign = " (negative = concave)" if "tibia" in new_key else ""
            lines.append(f"{where}: {key}: this key is now {new_key}{sign}")
        elif err["type"] == "extra_forbidden":
            model = _model_at(loc[:-1])
            close = difflib.get_close_matches(str(loc[-1]), list(model.model_fields), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            known = ", ".join(model.model_fields)
            lines.append(f"{where}: {key}: unknown key{hint} (known here: {known})")
        else:
            unit = _unit_of_key(str(loc[-1])) if loc else ""
            got = f" (got {err.get('input')!r}{', unit ' + unit if unit else ''})"
            lines.append(f"{where}: {key}: {err['msg']}{got if 'input' in err else ''}")
    return "\n".join(lines)


def _model_at(loc: tuple) -> type[BaseModel]:
    """The pydantic model that a location in the study file points into."""
    model: type[BaseModel] = StudyConfig
    for part in loc:
        if isinstance(part, int):
            continue
        annotation = model.model_fields[part].annotation
        for candidate in (
            SubjectConfig,
            TrialConfig,
            ImplantConfig,
            CompartmentConfig,
            LubricantConfig,
            MaterialsConfig,
            RoughnessConfig,
            SolverConfig,
            MskConfig,
            WearConfig,
        ):
            if candidate is annotation or candidate in getattr(annotation, "__args__", ()):
                model = candidate
                break
    return model


def parse_study(data: dict[str, Any], where: str = "study") -> StudyConfig:
    """Validate a study given as a dictionary (the parsed TOML)."""
    try:
        return StudyConfig.model_validate(data)
    except ValidationError as exc:
        raise InputError(_format_errors(exc, where)) from None
