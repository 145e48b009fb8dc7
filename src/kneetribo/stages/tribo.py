"""Stage 3 — the tribo-contact stage: one compartment's transient mixed-EHL run.

:class:`TriboContactStage` holds the physical parameters (materials, radii, lubricant,
roughness, asperity set; defaults from :data:`kneetribo.parameters.MARIAN2023`) and the solver
settings (defaults from :data:`kneetribo.parameters.NUMERICS`), builds the
:class:`~kneetribo.solvers.ehl.contact.LineContact` and runs a
:class:`~kneetribo.cycles.CompartmentCycle` through
:func:`~kneetribo.solvers.ehl.transient.solve_transient`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar

from kneetribo.cycles import CompartmentCycle
from kneetribo.parameters import MARIAN2023, NUMERICS, ParameterSet, asperity_set
from kneetribo.physics import friction, hertz, materials
from kneetribo.physics.greenwood_tripp import AsperityParameters
from kneetribo.solvers.ehl.contact import LineContact, SolverSettings, TimeSettings
from kneetribo.solvers.ehl.results import TransientSolution
from kneetribo.solvers.ehl.transient import solve_transient


def _solver_settings() -> SolverSettings:
    return SolverSettings(nodes=NUMERICS["nodes"])


def _time_settings() -> TimeSettings:
    return TimeSettings(
        min_steps=NUMERICS["min_steps"],
        relative_tolerance=NUMERICS["relative_tolerance"],
        newton_tolerance=NUMERICS["newton_tolerance"],
    )


@dataclass(frozen=True)
class TriboContactStage:
    """Parameters and settings of the tribo-contact stage (SI units).

    Every default is the entry of the same key in :data:`kneetribo.parameters.MARIAN2023`
    (``asperity_set_name`` is its ``asperity_set``) and the solver settings those of
    :data:`kneetribo.parameters.NUMERICS`; :meth:`from_parameters` builds a stage from any
    :class:`~kneetribo.parameters.ParameterSet` with the same keys. ``radius_m`` and
    ``reduced_modulus_Pa``, when given, override the values derived from the radii and the
    materials. ``tibia_radius_m`` is signed: negative = concave (the tibial dish).
    ``roughness_rms_m = 0`` means smooth surfaces.
    """

    femur_radius_m: float = MARIAN2023["femur_radius_m"]
    tibia_radius_m: float = MARIAN2023["tibia_radius_m"]
    femur_youngs_modulus_Pa: float = MARIAN2023["femur_youngs_modulus_Pa"]
    femur_poisson_ratio: float = MARIAN2023["femur_poisson_ratio"]
    tibia_youngs_modulus_Pa: float = MARIAN2023["tibia_youngs_modulus_Pa"]
    tibia_poisson_ratio: float = MARIAN2023["tibia_poisson_ratio"]
    viscosity_Pa_s: float = MARIAN2023["viscosity_Pa_s"]
    density_kg_per_m3: float = MARIAN2023["density_kg_per_m3"]
    roughness_rms_m: float = MARIAN2023["roughness_rms_m"]
    asperity_set_name: str = MARIAN2023["asperity_set"]
    solid_friction_coefficient: float = MARIAN2023["solid_friction_coefficient"]
    radius_m: float | None = None
    reduced_modulus_Pa: float | None = None
    #: Explicit Greenwood–Tripp parameters (e.g. a calibrated set read from a file); when
    #: given they are used instead of the named built-in set ``asperity_set_name``.
    asperity_parameters: AsperityParameters | None = None
    solver: SolverSettings = field(default_factory=_solver_settings)
    time: TimeSettings = field(default_factory=_time_settings)
    #: Start every run from this rigid-body separation [m] at zero pressure (a squeeze film)
    #: instead of the steady state at the first time; None: the steady state, or the
    #: solver's automatic separation where none exists
    #: (:func:`kneetribo.solvers.ehl.start.automatic_initial_separation`).
    initial_separation_m: float | None = None
    #: ``"half-space"`` (default) or ``"layer"``: the tibial insert as an elastic layer of
    #: ``layer_thickness_m`` bonded to a rigid tray (Poisson's ratio the tibia's; the femur
    #: a half-space with its share of the compliance); see
    #: :class:`~kneetribo.solvers.ehl.contact.LineContact`.
    elasticity: str = "half-space"
    layer_thickness_m: float | None = None

    #: The stage fields that a parameter set provides (field name → parameter key).
    PARAMETER_KEYS: ClassVar[dict[str, str]] = {
        "femur_radius_m": "femur_radius_m",
        "tibia_radius_m": "tibia_radius_m",
        "femur_youngs_modulus_Pa": "femur_youngs_modulus_Pa",
        "femur_poisson_ratio": "femur_poisson_ratio",
        "tibia_youngs_modulus_Pa": "tibia_youngs_modulus_Pa",
        "tibia_poisson_ratio": "tibia_poisson_ratio",
        "viscosity_Pa_s": "viscosity_Pa_s",
        "density_kg_per_m3": "density_kg_per_m3",
        "roughness_rms_m": "roughness_rms_m",
        "asperity_set_name": "asperity_set",
        "solid_friction_coefficient": "solid_friction_coefficient",
    }

    @classmethod
    def from_parameters(
        cls,
        parameters: ParameterSet = MARIAN2023,
        numerics: ParameterSet = NUMERICS,
        **overrides,
    ) -> TriboContactStage:
        """A stage from a parameter set (keys of :data:`MARIAN2023`) and numerical settings."""
        values = {f: parameters[k] for f, k in cls.PARAMETER_KEYS.items()}
        values["solver"] = SolverSettings(nodes=numerics["nodes"])
        values["time"] = TimeSettings(
            min_steps=numerics["min_steps"],
            relative_tolerance=numerics["relative_tolerance"],
            newton_tolerance=numerics["newton_tolerance"],
        )
        values.update(overrides)
        return cls(**values)

    def equivalent_radius_m(self) -> float:
        """``R`` [m]: the override, or ``R_f R_t/(R_t + R_f)`` with the signed tibial radius."""
        if self.radius_m is not None:
            return self.radius_m
        return hertz.equivalent_radius(self.femur_radius_m, self.tibia_radius_m)

    def effective_reduced_modulus_Pa(self) -> float:
        """``E'`` [Pa]: the override, or the pair's reduced modulus."""
        if self.reduced_modulus_Pa is not None:
            return self.reduced_modulus_Pa
        return materials.reduced_modulus(
            self.femur_youngs_modulus_Pa,
            self.femur_poisson_ratio,
            self.tibia_youngs_modulus_Pa,
            self.tibia_poisson_ratio,
        )

    def contact(self) -> LineContact:
        """The line contact these parameters describe (``ValueError`` on bad values)."""
        rough = self.roughness_rms_m > 0
        return LineContact(
            radius_m=self.equivalent_radius_m(),
            reduced_modulus_Pa=self.effective_reduced_modulus_Pa(),
            viscosity_Pa_s=self.viscosity_Pa_s,
            roughness_rms_m=self.roughness_rms_m,
            asperity=(self.asperity_parameters or asperity_set(self.asperity_set_name))
            if rough
            else None,
            density_kg_per_m3=self.density_kg_per_m3,
            **self._layer_fields(),
        )

    def _layer_fields(self) -> dict:
        """The :class:`LineContact` fields of the elastic model."""
        if self.elasticity != "layer":
            return {"elasticity": self.elasticity}
        from kneetribo.physics.layer_elasticity import counterface_compliance_share

        return {
            "elasticity": "layer",
            "layer_thickness_m": self.layer_thickness_m,
            "layer_poisson_ratio": self.tibia_poisson_ratio,
            "counterface_compliance_share": counterface_compliance_share(
                self.femur_youngs_modulus_Pa,
                self.femur_poisson_ratio,
                self.tibia_youngs_modulus_Pa,
                self.tibia_poisson_ratio,
            ),
        }

    def run(
        self,
        cycle: CompartmentCycle,
        contact_length_m: float,
        progress: Callable[[float], None] | None = None,
    ) -> TriboContactResult:
        """Run one compartment's cycle (a run that stops early is returned with its status:
        ``solution.status``, ``solution.completed``, ``solution.message``)."""
        if not contact_length_m > 0:
            raise ValueError(f"contact length must be > 0, got {contact_length_m} m")
        if self.initial_separation_m is not None and not self.initial_separation_m > 0:
            raise ValueError(f"initial separation must be > 0, got {self.initial_separation_m} m")
        solution = solve_transient(
            self.contact(),
            cycle.time_s,
            cycle.load_N / contact_length_m,
            cycle.entrainment_velocity_m_per_s,
            cycle.sliding_velocity_m_per_s,
            settings=self.solver,
            time_settings=self.time,
            initial_separation_m=self.initial_separation_m,
            progress=progress,
        )
        return TriboContactResult.from_solution(self, solution, contact_length_m)


@dataclass(frozen=True)
class TriboContactResult:
    """A compartment's transient solution with its cycle-integrated friction metrics.

    Attributes
    ----------
    solid_friction_impulse_N_s : float
        The paper's eq. 10, ``integral mu p_a l dx dt`` [N s] (normalise within a study).
    solid_friction_energy_J : float
        ``integral mu p_a |du| l dx dt`` [J].
    """

    stage: TriboContactStage
    solution: TransientSolution
    contact_length_m: float
    solid_friction_impulse_N_s: float
    solid_friction_energy_J: float

    @classmethod
    def from_solution(
        cls, stage: TriboContactStage, solution: TransientSolution, contact_length_m: float
    ) -> TriboContactResult:
        load = solution.summary.asperity_load_per_length_N_per_m
        mu = stage.solid_friction_coefficient
        return cls(
            stage=stage,
            solution=solution,
            contact_length_m=contact_length_m,
            solid_friction_impulse_N_s=friction.solid_friction_impulse_N_s(
                solution.time_s, load, contact_length_m, mu
            ),
            solid_friction_energy_J=friction.solid_friction_energy_J(
                solution.time_s, load, solution.sliding_velocity_m_per_s, contact_length_m, mu
            ),
        )
