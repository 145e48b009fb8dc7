"""The contact, the solver and time settings, the Hertz scales and the Newton report.

:class:`LineContact` (geometry, materials, lubricant, roughness), :class:`SolverSettings`
(grid, cavitation model, kernels), :class:`TimeSettings` (BDF2 step control and stop limits),
:class:`Scales` (the Hertz values the solver's variables are made dimensionless with) and
:class:`NewtonReport`; the model choices as tuples (``CAVITATION_MODELS``, ``GRID_KINDS``, …).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from kneetribo.parameters import NUMERICS
from kneetribo.physics import film_thickness, hertz
from kneetribo.physics.greenwood_tripp import AsperityParameters

#: Elastic models of :class:`LineContact` (``elasticity``).
ELASTICITY_MODELS = ("half-space", "layer")


#: Cavitation models of :class:`SolverSettings` (``cavitation``).
CAVITATION_MODELS = ("penalty", "jfo")


#: Grids of :class:`SolverSettings` (``grid``).
GRID_KINDS = ("auto", "uniform", "graded", "core")


#: How the JFO chord iteration's per-iteration work runs (:attr:`SolverSettings.kernels`).
KERNEL_KINDS = ("auto", "numba", "numpy")


@dataclass(frozen=True)
class LineContact:
    """A lubricated line contact: geometry, elasticity, lubricant and roughness (SI units).

    Attributes
    ----------
    radius_m : float
        Equivalent radius ``R`` in the rolling plane [m] (:func:`hertz.equivalent_radius`).
    reduced_modulus_Pa : float
        ``E'`` [Pa] (:func:`kneetribo.physics.materials.reduced_modulus`).
    viscosity_Pa_s : float
        Dynamic viscosity ``eta`` [Pa s] (isoviscous).
    roughness_rms_m : float
        Combined RMS roughness ``sigma`` [m]; 0 means smooth surfaces (no asperity contact).
    asperity : AsperityParameters or None
        Greenwood–Tripp parameters; required when ``roughness_rms_m > 0``.
    density_kg_per_m3 : float
        Lubricant density [kg/m³]; it cancels from the incompressible Reynolds equation and
        only scales the reported mass flow.
    elastic : bool
        False makes the surfaces rigid (no deformation): a limit for verification.
    lubricated : bool
        False removes the fluid (dry contact carried by the asperities alone).
    elasticity : str
        ``"half-space"`` (default: both bodies elastic half-spaces, reduced modulus ``E'``)
        or ``"layer"``: the elastic body is a layer of ``layer_thickness_m`` bonded to a
        rigid base (the UHMWPE insert on its metal tray), with ``E'`` its plane-strain
        modulus (:mod:`kneetribo.physics.layer_elasticity`).
    layer_thickness_m : float or None
        Layer thickness ``t`` [m]; required with ``elasticity="layer"``.
    layer_poisson_ratio : float
        Poisson's ratio of the layer (default 0.46, UHMWPE).
    counterface_compliance_share : float
        Share of the compliance ``4/E'`` in a counterface treated as a half-space (the CoCr
        femur, ~0.003; :func:`kneetribo.physics.layer_elasticity.counterface_compliance_share`).
    """

    radius_m: float
    reduced_modulus_Pa: float
    viscosity_Pa_s: float
    roughness_rms_m: float = 0.0
    asperity: AsperityParameters | None = None
    density_kg_per_m3: float = 1000.0
    elastic: bool = True
    lubricated: bool = True
    elasticity: str = "half-space"
    layer_thickness_m: float | None = None
    layer_poisson_ratio: float = 0.46
    counterface_compliance_share: float = 0.0

    def __post_init__(self) -> None:
        if self.elasticity not in ELASTICITY_MODELS:
            raise ValueError(
                f"elasticity must be one of {ELASTICITY_MODELS}, got {self.elasticity!r}"
            )
        if self.elasticity == "layer":
            t = self.layer_thickness_m
            if t is None or not (math.isfinite(t) and t > 0):
                raise ValueError(f"a layer needs layer_thickness_m > 0, got {t}")
            if not -1.0 < self.layer_poisson_ratio <= 0.5:
                raise ValueError("layer_poisson_ratio must be in (-1, 0.5]")
            if not 0.0 <= self.counterface_compliance_share < 1.0:
                raise ValueError("counterface_compliance_share must be in [0, 1)")
        for name in ("radius_m", "reduced_modulus_Pa", "viscosity_Pa_s", "density_kg_per_m3"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive and finite, got {value}")
        if not (math.isfinite(self.roughness_rms_m) and self.roughness_rms_m >= 0):
            raise ValueError(f"roughness_rms_m must be >= 0, got {self.roughness_rms_m}")
        if self.roughness_rms_m > 0 and self.asperity is None:
            raise ValueError("a rough contact (roughness_rms_m > 0) needs asperity parameters")
        if not self.lubricated and not self.rough:
            raise ValueError("a dry contact (lubricated=False) needs roughness and asperities")

    @property
    def rough(self) -> bool:
        """Whether asperity contact is modelled."""
        return self.roughness_rms_m > 0 and self.asperity is not None

    @property
    def johnson_modulus_Pa(self) -> float:
        """``E* = E'/2`` [Pa], the modulus of the Greenwood–Tripp formula."""
        return 0.5 * self.reduced_modulus_Pa


@dataclass(frozen=True)
class SolverSettings:
    """Spatial discretisation and Newton settings.

    Attributes
    ----------
    nodes : int
        Grid nodes ``N`` (both ends included).
    domain_start, domain_end : float
        Domain in units of the reference Hertz half-width ``a_H(t_ref)``. It must hold the
        inlet for either direction of entrainment, which reverses during gait.
    newton_tolerance : float
        Relative size of the last Newton correction at convergence.
    max_newton_iterations : int
        Iterations of a steady solve (damped Newton).
    cavitation_penalty : float
        Penalty ``xi dX`` on negative pressure (Wu 1986), dimensionless. The negative
        pressure left in the cavitated zone is ~ (Couette flux change per cell)/penalty,
        about 1e-5 p_H for the default; much larger values only make Newton switch the
        cavitated set less smoothly.
    adaptive_domain : bool
        :func:`solve_steady` only: replace ``domain_start``/``domain_end`` by
        :func:`steady_domain` of the solve's Moes load parameter ``M`` (a long inlet where
        the film is thick, a tight domain, hence a finer grid, where it is thin). The
        transient solver ignores it (its domain must hold either inlet over a cycle).
    cavitation : str
        ``"jfo"`` (default): the mass-conserving Jakobsson–Floberg–Olsson condition in the
        Elrod–Adams form, with a film content ``theta`` per node as a second unknown
        (``P (1 - theta) = 0``, ``P >= 0``, ``theta <= 1`` by a smoothed
        Fischer–Burmeister function; docs/solver.md); the state vector is then
        ``(Q, theta, H0)`` (``2N + 1``). Or ``"penalty"`` (Wu 1986: ``P >= 0``
        approximately, Reynolds/Swift–Stieber outlet, not mass conserving: it removes
        fluid where the film ruptures and cannot reform a film with the right content).
        Ignored for a dry contact.
    grid : str
        ``"auto"`` (default): ``"graded"`` for a steady solve and for a transient run whose
        smallest load's Hertz half-width is at least
        :data:`kneetribo.solvers.ehl.grid.AUTO_GRID_MIN_EDGE_RATIO` (0.75) of its
        largest's, else ``"core"`` (a run reports the kind it used). ``"core"``: equal
        spacing over the contact core ``|X| <= 1.2`` (the
        largest load's Hertz zone and its inlet and outlet) with 70 % of the cells, the
        spacing growing geometrically outside (:func:`core_grid`): where a transient
        cycle's contact edges move, at 2.3 times the resolution of the uniform grid of
        the same nodes (docs/solver.md, "Transient grid"); ``"uniform"`` (equal spacing);
        or ``"graded"``: nodes clustered at the Hertz edges
        ``X = ±1`` (in a transient run: at the band of its Hertz edges, from the smallest
        load's half-width to the largest's) on the scale of the inlet and outlet features,
        ``H_c^(2/3)`` with Moes' central film ``H_c`` at the reference load and speed (or
        the initial separation if thicker), the spacing growing away
        from them (:func:`graded_grid`; docs/solver.md). The non-uniform grids (core,
        graded) use the piecewise-linear-pressure influence matrix
        (:func:`kneetribo.physics.elasticity.nonuniform_influence_matrix`, or
        :func:`kneetribo.physics.layer_elasticity.bonded_layer_nonuniform_influence_matrix`
        for the layer) and finite volumes on the non-uniform cells.
    kernels : str
        How the work of the JFO Newton and chord iterations runs: ``"numba"``, the
        compiled loops of :mod:`kneetribo.solvers.ehl.kernels` (residual, Jacobian parts,
        Schur elimination and solves around LAPACK's getrf/getrs, Woodbury row update,
        damped update; needs numba, ``pip install "kneetribo[fast]"``);
        ``"numpy"``, the array code of this module (the reference the kernels are tested
        against: the same results to rounding); ``"auto"`` (default): ``"numba"`` where
        numba is installed. Runs resolve it (:func:`resolve_kernels`) and report the kind
        they used. The penalty model always runs on NumPy.
    """

    nodes: int = NUMERICS["nodes"]
    domain_start: float = -4.0
    domain_end: float = 4.0
    newton_tolerance: float = 1e-9
    max_newton_iterations: int = 80
    cavitation_penalty: float = 1e2
    adaptive_domain: bool = False
    cavitation: str = "jfo"
    grid: str = "auto"
    kernels: str = "auto"

    def __post_init__(self) -> None:
        if self.kernels not in KERNEL_KINDS:
            raise ValueError(f"kernels must be one of {KERNEL_KINDS}, got {self.kernels!r}")
        if self.grid not in GRID_KINDS:
            raise ValueError(f"grid must be one of {GRID_KINDS}, got {self.grid!r}")
        if self.cavitation not in CAVITATION_MODELS:
            raise ValueError(
                f"cavitation must be one of {CAVITATION_MODELS}, got {self.cavitation!r}"
            )
        if self.nodes < 11:
            raise ValueError(f"nodes must be >= 11, got {self.nodes}")
        if not self.domain_start < 0.0 < self.domain_end:
            raise ValueError("the domain must contain x = 0 (domain_start < 0 < domain_end)")


@dataclass(frozen=True)
class TimeSettings:
    """Time-integration settings of :func:`solve_transient`.

    Attributes
    ----------
    min_steps : int
        The largest step is ``duration / min_steps``. The defaults of ``min_steps``,
        ``relative_tolerance`` and ``newton_tolerance`` are
        :data:`kneetribo.parameters.NUMERICS` (250: within 0.2 % of 500 on p_max and λ).
    relative_tolerance : float
        Local error tolerance of the step-size control (relative to the film and pressure).
    adaptive : bool
        False uses constant steps of ``duration / min_steps`` with no error control (for
        time-step convergence studies).
    max_chord_iterations : int
        Simplified-Newton iterations per attempt before the step is retried smaller.
    newton_tolerance : float
        Relative Newton error per step; 1e-5 is three orders below the default local time
        error, and tighter values change the cycle's results by < 0.2 % at twice the cost.
    min_step_fraction : float
        Smallest step as a fraction of the largest; below it the run stops.
    max_attempts : int
        Stop limit on step attempts (accepted + retried): a run that creeps on with tiny
        steps stops here, with every accepted step kept, instead of running for hours
        (a gait cycle takes ~500–600 attempts).
    reference_time_s : float or None
        ``t_ref`` of the Hertz normalisation; default: the time of the largest load.
    minimum_initial_entrainment_fraction : float
        The initial state is the steady solution at the first time. A steady film needs
        entrainment; when ``|u_m(t0)|`` is below this fraction of ``max |u_m|``, the initial
        steady solve uses that fraction (same sign) and the squeeze term takes over at once.
    """

    min_steps: int = NUMERICS["min_steps"]
    relative_tolerance: float = NUMERICS["relative_tolerance"]
    adaptive: bool = True
    max_chord_iterations: int = 12
    newton_tolerance: float = NUMERICS["newton_tolerance"]
    min_step_fraction: float = 1e-6
    max_attempts: int = 20_000
    reference_time_s: float | None = None
    minimum_initial_entrainment_fraction: float = 0.05

    def __post_init__(self) -> None:
        if self.min_steps < 2:
            raise ValueError("min_steps must be >= 2")
        if not self.relative_tolerance > 0:
            raise ValueError("relative_tolerance must be > 0")
        if self.max_attempts < self.min_steps:
            raise ValueError("max_attempts must be >= min_steps")


@dataclass(frozen=True)
class Scales:
    """Hertz reference values of the dimensionless variables (all SI)."""

    load_per_length_N_per_m: float
    half_width_m: float
    pressure_Pa: float
    film_m: float
    velocity_m_per_s: float

    @property
    def time_s(self) -> float:
        """``a / u_ref`` [s]."""
        return self.half_width_m / self.velocity_m_per_s

    @classmethod
    def from_hertz(
        cls, contact: LineContact, load_per_length_N_per_m: float, velocity_m_per_s: float
    ) -> Scales:
        """Scales of the Hertz contact under ``w`` with reference speed ``u_ref > 0``."""
        h = hertz.hertz_line_contact(
            load_per_length_N_per_m, contact.radius_m, contact.reduced_modulus_Pa
        )
        if not velocity_m_per_s > 0:
            raise ValueError("the reference velocity must be > 0")
        return cls(
            load_per_length_N_per_m=h.load_per_length_N_per_m,
            half_width_m=h.half_width_m,
            pressure_Pa=h.max_pressure_Pa,
            film_m=h.film_scale_m,
            velocity_m_per_s=float(velocity_m_per_s),
        )


@dataclass
class NewtonReport:
    """What a Newton solve did (for diagnostics and the benchmark).

    ``iterations`` and ``factorisations`` count the work on the solve's own grid;
    ``coarse_iterations`` the damped Newton iterations on the coarser grids of the grid
    sequencing of a cold steady solve (:func:`sequenced_start`; 0 without it), each far
    cheaper (a quarter of the nodes is ~1/64 of the LU).
    """

    iterations: int = 0
    factorisations: int = 0
    converged: bool = False
    last_correction: float = math.inf
    message: str = ""
    coarse_iterations: int = 0
    #: the residual's fields (:meth:`LineContactDiscretisation.residual`) at the returned
    #: state when the solve evaluated them there (the JFO chord stop does), else None: the
    #: caller's film, asperity pressure and film content of that state without recomputing
    state_fields: dict | None = field(default=None, repr=False, compare=False)


@dataclass(frozen=True)
class Conditions:
    """Operating conditions of one nonlinear solve (dimensionless)."""

    entrainment: float  # U = u_m / u_ref
    load: float  # W = w / (p_H a)
    rate_coefficient: float = 0.0  # a0 of BDF: dH/dT = a0 H + history
    rate_history: np.ndarray | float = 0.0


#: Settings of :func:`solve_steady` when none are given: the graded grid on the adaptive
#: domain (docs/solver.md, "Accuracy per node").
STEADY_DEFAULT_SETTINGS = SolverSettings(
    nodes=NUMERICS["steady_nodes"], grid="graded", adaptive_domain=True
)


def moes_central_film_dimensionless(load: float, entrainment: float, eps: float) -> float:
    """Moes' isoviscous central film ``H_c`` in the solver's units (``h R / a_ref²``).

    With ``a = a_ref``, ``p_H = E' a/(4R)`` and ``s = a/R``: Moes' ``W = load s²/4`` and
    ``2U = entrainment s⁴ / (24 eps)``, so ``M = (load/4) sqrt(24 eps / entrainment)`` and
    ``H = H_Moes sqrt(entrainment / (24 eps))``; ``s`` cancels.
    """
    if entrainment <= 0:
        return 0.0
    m = 0.25 * load * math.sqrt(24.0 * eps / entrainment)
    return film_thickness.moes_central_film_dimensionless(m) * math.sqrt(entrainment / (24.0 * eps))
