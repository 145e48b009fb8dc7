"""Steady and transient mixed-EHL line-contact solver (full-system Newton, BDF2 in time).

The unknowns on a grid of ``N`` nodes (uniform, or the non-uniform ``core`` and ``graded``
grids) are the total pressure ``Q = P + P_a`` at every node, with the default mass-conserving
(JFO) cavitation the film content ``theta`` at every node, and the rigid-body separation
``H0``; everything else follows from them:

    H   = H0 + X²/2 + K Q                       (film: rigid gap + elastic deformation)
    P_a = A F_{5/2}(H / Sigma)                  (Greenwood–Tripp asperity pressure)
    P   = Q - P_a                               (fluid pressure)

and the equations are the finite-volume Reynolds balance of each interior node
(:mod:`kneetribo.physics.reynolds`; the Couette and squeeze terms of ``theta H``), the
complementarity ``P (1 - theta) = 0``, ``P >= 0``, ``theta <= 1`` per node (a smoothed
Fischer–Burmeister function), ``P = 0`` and ``theta = 1`` at the two ends, and the load
balance ``integral Q dX = W`` (``2N + 1``); with ``SolverSettings(cavitation="penalty")`` the
Reynolds balances carry a penalty on negative pressure instead (Wu 1986; ``N + 1``
unknowns, not mass conserving). They are solved together by Newton's method (the
"full-system" approach of Habchi 2018) with the exact Jacobian

    dR/dQ = J_P + (J_H - J_P diag(P_a')) K,     dR/dH0 = (J_H - J_P diag(P_a')) 1,

where ``J_P`` and ``J_H`` are the tridiagonal Reynolds partials: the Jacobian is a tridiagonal
matrix times the dense influence matrix plus a tridiagonal one, assembled in O(N²) without
re-assembling ``K``. In time the solver uses a simplified (chord) Newton iteration that keeps
the LU factorisation of the Jacobian across iterations and time steps while the iteration
contracts fast, and refactors only when it does not — the "reused factorisations" that make a
gait cycle of 500+ steps cost about as much as a few dozen steady solves.

Variables are dimensionless on the Hertz values at a reference time ``t_ref``
(docs/specification.md):
``X = x/a``, ``P = p/p_H``, ``H = h R/a²``, ``T = t u_ref/a``. The time integrator is the
variable-step, second-order backward differentiation formula (BDF2), started with one backward
Euler step from the converged initial state, with a local error estimate from the difference of
the corrector and a quadratic predictor and step-size control; a step whose Newton iteration
fails is retried with a quarter of the step.

References
----------
Habchi, W. (2018). *Finite Element Modeling of Elastohydrodynamic Lubrication Problems*.
Wiley. Hairer, E., Wanner, G. (1996). *Solving Ordinary Differential Equations II*, Springer,
sec. IV.8 (simplified Newton iterations and their stopping criterion) and III.5 (variable-step
BDF). Marian, M. et al. (2021). Towards the understanding of lubrication mechanisms in total
knee replacements. *Tribol. Int.* 156, 106809.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.util
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import sparse
from scipy.linalg import LinAlgWarning
from scipy.linalg.lapack import dgesv as _gesv
from scipy.linalg.lapack import dgetrf as _getrf
from scipy.linalg.lapack import dgetrs as _getrs

from kneetribo.errors import ConvergenceError
from kneetribo.parameters import NUMERICS
from kneetribo.physics import film_thickness, greenwood_tripp, hertz, reynolds
from kneetribo.physics.elasticity import (
    line_contact_influence_matrix,
    nonuniform_influence_matrix,
)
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
        :data:`kneetribo.solvers.ehl_stepper.AUTO_GRID_MIN_EDGE_RATIO` (0.75) of its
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
        compiled loops of :mod:`kneetribo.solvers.ehl_kernels` (residual, Jacobian parts,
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
    sequencing of a cold steady solve (:func:`_sequenced_start`; 0 without it), each far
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


# -- numerical constants (dimensionless; values unchanged from the tuned literals) -----------
#: Relative Newton correction below which a stalled full-step iteration counts as converged.
ROUNDING_FLOOR = 1e-6
#: Newton damping: no iteration may thin the film anywhere by more than this fraction.
FILM_THINNING_LIMIT = 0.75
#: Floors of the pressure and film scales of the Newton correction norm.
CORRECTION_NORM_FLOOR = 1e-12
#: Chord (simplified Newton) iteration: refactor when the contraction rate exceeds this ...
CHORD_REFACTOR_CONTRACTION = 0.5
#: ... after this many iterations on one factorisation.
CHORD_REFACTOR_AGE = 2
#: A first iteration on a fresh factorisation is converged below this fraction of the tolerance.
CHORD_FIRST_ITERATION_FRACTION = 0.1
#: JFO cavitation: the chord iteration stops only when the summed cell imbalances are below
#: this fraction of the step's largest flow as well (the correction test alone left per-step
#: mass errors up to 2e-3 at the default Newton tolerance; docs/solver.md).
JFO_MASS_TOLERANCE = 1e-7
#: JFO chord iteration: after a failed mass check (the correction converged, the cell
#: balances not yet below :data:`JFO_MASS_TOLERANCE`) the factors are kept, instead of
#: refactoring, when the last contraction rate times the imbalance's ratio to its tolerance
#: is at most 1 (a linear iteration is predicted to meet the balances in one more
#: iteration); False: always refactor (a factorisation older than one iteration). On the
#: rough gait example (with :data:`JFO_ROW_UPDATE_MAX` = 8) 411 -> 380 factorisations,
#: p_max/min film/solid friction impulse within 4e-10; on the smooth one 393 -> 351,
#: rejected 18 -> 19, min film -2.8 %: a tolerance-level difference, the smooth minimum
#: film being +3.1 % (always refactor) and +0.2 % (kept) from a run at 10x tighter Newton
#: and mass tolerances.
JFO_MASS_KEEP_FACTORS = True
#: JFO: weight of the film content's RMS change in the local error norm of the step-size
#: control (0: not controlled). BDF2 is not monotone: without it, steps across a reformation
#: front undershot theta to -1.1 (docs/solver.md).
JFO_CONTENT_ERROR_WEIGHT = 1.0
#: JFO: the chord iteration solves through the N+1 Schur complement of the film content
#: (:meth:`_Factorisation.factorise_jfo`) instead of the full 2N+1 LU: the same corrections
#: to round-off, the dense LU ~8x smaller (docs/solver.md). False: the full LU.
JFO_SCHUR = True
#: ... a node's ``Q_i`` is eliminated (cavitated pivot) only where the complementarity row's
#: ``|d phi/d theta_i|`` is below this fraction of its ``|d phi/d Q_i|`` (threshold pivoting,
#: element growth at most 1/threshold): in the far field, where ``P ~ 0`` and ``theta = 1``,
#: both are ~1 and eliminating ``theta`` there keeps the dense cavitated block (the
#: complementarity rows are dense in ``Q`` through ``P_a' K`` for a rough contact) to the
#: cavitated zone (181 of 201 nodes pivoted on ``Q`` with 1, ~what with 0.1).
JFO_SCHUR_PIVOT_THRESHOLD = 0.1
#: ... the diagonals of the Reynolds rows' theta block (the upwind content of the two faces
#: and the squeeze term: -1..1; +-2 kept for safety, they are zero)
JFO_SCHUR_THETA_OFFSETS = (-2, -1, 0, 1, 2)
#: JFO chord iteration: a node's complementarity row is taken at the current iterate
#: (Woodbury update of the factors) where its pivot entries ``d phi/d Q_i``,
#: ``d phi/d theta_i`` moved by more than this since the factorisation (they are in [0, 2];
#: crossing the Fischer–Burmeister corner moves one from ~0 to ~1) ...
JFO_ROW_UPDATE_CHANGE = 0.1
#: ... for at most this many nodes (each one more solve per factorisation, the solves kept
#: with the factors, and a ``k × k`` system per iteration); 0: never. More rows updated
#: keep the chord iteration contracting through cavitation and reformation: on the rough
#: gait example 8 -> 64 took 282 -> 267 steps, 15 -> 4 rejected, 1797 -> 1462 iterations,
#: 380 -> 257 factorisations (128: 1447 and 246, but ``k² (2N+1)`` per iteration for the
#: ``k × k`` system approaches a factorisation's cost).
JFO_ROW_UPDATE_MAX = 64
#: JFO chord factorisation (:meth:`_Factorisation.factorise_jfo`): a complementarity row's
#: asperity coupling ``g_i = phi_P P_a'_i`` (dense in ``Q`` through ``-g_i K_i``, and ``-g_i``
#: on ``H0``) is dropped from the *factored* matrix where ``|g_i| max_j |K_ij|`` is below
#: this fraction of the row's pivot (``|d phi/d Q_i|`` cavitated, ``|d phi/d theta_i|`` full
#: film): the neglected term then moves the row's correction by less than that fraction of
#: the pivot's (``P_a'`` times the film change, Greenwood–Tripp's ``F_{5/2}`` tail far from
#: contact), so the chord iteration's contraction is unchanged to that order while the row
#: leaves the dense cavitated block ``c1`` (the ``c1`` LU, its ``N+1`` right-hand sides and the
#: ``top[:, c1] Y_c1`` product are most of a rough factorisation). The residual and the stop
#: are exact, so the converged state is set by the tolerances, not by this; ``jacobian``
#: stays exact. 0: every ``g_i != 0`` kept (the exact Jacobian factored). On the rough gait
#: example ``c1`` (median over the factorisations) 74 -> 51 (1e-1: 48, but 3 more rejected
#: steps), ``factorise_jfo`` ~15 % cheaper, iterations 1795 -> 1787, results within 3e-9.
#: Not in the damped full Newton of the steady solves (``factorise_jfo(exact=True)``): there
#: the dropped terms made the last iterations linear (rate ~0.05); exact, the rough cold
#: map (``benchmarks/ehl_steady_map.py --rough --cavitation jfo``) took 218 -> 208
#: iterations, the same central films (session 9; the smooth map has no couplings).
JFO_COUPLING_DROP_FRACTION = 1e-2
#: JFO damped (full) Newton of the steady solves: each iterate's film content is projected
#: onto this range. Every solution lies in it (``1 - theta >= 0`` is a complementarity
#: condition, ``theta >= 0`` the film's), so the projection keeps the solutions and only
#: stops an iterate from starting the next Fischer–Burmeister rows on the wrong side of
#: their corner while the cavitation zone forms (content corrections of 1-2 from a
#: full-film start). Cold steady map (``benchmarks/ehl_steady_map.py --cavitation jfo``,
#: 25 points each): rough 9-11 -> 8-11 iterations (points at 11: 6 -> 1), smooth 8-10 ->
#: 7-10, the same central films. Not used by the transient chord iteration: on the
#: example study's six cycles it cut factorisations by 5 % but added 3 % steps and 10 %
#: residuals (more rejected steps).
JFO_NEWTON_CONTENT_RANGE = (0.0, 1.0)
#: The loaded zone (minimum film, error norm) is where ``Q`` exceeds this fraction of its peak.
LOADED_ZONE_FRACTION = 1e-3
#: Initial guess: film at least this many roughness RMS, and at least this (in ``a²/R``).
GUESS_FILM_SIGMA_MULTIPLE = 2.0
GUESS_FILM_FLOOR = 1e-6
#: Initial guess: the thinnest gap is lifted to at least this fraction of the guessed film.
GUESS_THINNEST_FRACTION = 0.5
#: Cold start (:meth:`LineContactDiscretisation.contact_guess`): fewer nodes in the Hertz zone
#: than this and the sampled Hertz ellipse is used instead.
GUESS_MIN_CONTACT_NODES = 5
#: ... the active-set iterations of the discrete dry contact, and the relative undershoot of
#: the gap below the film that adds a node to the active set.
GUESS_ACTIVE_SET_ITERATIONS = 30
GUESS_GAP_TOLERANCE = 1e-9
#: ... and the film of the guess is this multiple of Moes' central film: Newton thinning a
#: film (pressure flow dominant, well conditioned) converges in 8-10 iterations for M = 1 to
#: 1000, from Moes' film itself it can collapse the film to contact (docs/solver.md).
GUESS_FILM_FACTOR = 2.0
#: Cold start of :func:`solve_steady` (:meth:`LineContactDiscretisation.cold_start`): passes
#: of the nodal balance of the cavitated (``P <= 0``) nodes of the dry-contact guess.
GUESS_BALANCE_PASSES = 1
#: ... and :meth:`LineContactDiscretisation.balance_cavitated` leaves a node alone where the
#: Poiseuille conductance of its two faces exceeds this multiple of the penalty: there the
#: node's own pressure moves its flows more than the penalty does, the nodal root with the
#: flows frozen is no correction, and simultaneous nodal roots with Newton cycled (thick
#: film near the outlet end at M = 10000, 801 nodes: residual stuck at 0.5 for 25
#: iterations). Nowhere in the cavitated zones of the 201-node map is it that large.
BALANCE_CONDUCTANCE_LIMIT = 1.0
#: Cold start of a rough JFO solve (:meth:`LineContactDiscretisation.mixed_guess`): the
#: asperities carry the pressure where the gap exceeds the fluid film; nodes whose gap
#: exceeds this many roughness RMS carry nothing (``F_{5/2}(6) ~ 1e-10``) ...
MIXED_GUESS_FREE_GAP_SIGMAS = 6.0
#: ... the Newton iterations of the mixed contact (each one dense solve on the loaded nodes,
#: like a pass of the dry-contact active set; 3, 5 and 30 gave the same map within one
#: iteration) and their film tolerance (relative) ...
MIXED_GUESS_ITERATIONS = 5
MIXED_GUESS_TOLERANCE = 1e-3
#: ... and the largest factor by which one iteration changes an asperity node's pressure
#: (the update is multiplicative there: ``Q`` stays positive).
MIXED_GUESS_PRESSURE_FACTOR = math.exp(5.0)
#: Moes' load parameter range over which the cold steady solve is verified (smooth and
#: rough, u = 0.5 mm/s … 1 m/s: ``benchmarks/ehl_steady_map.py``); a failed solve outside it
#: says so. Beyond it the rough knee contact still converged at M = 5.8e4 (35 kN/m,
#: u = 1e-8 m/s: 91 iterations) and failed at M = 1.8e5 (u = 1e-9 m/s), where the asperities
#: carry the load (lambda_c 1.17 from 1e-7 to 5e-4 m/s); a transient run from a separation
#: reaches the same film at 1e-9 m/s (lambda_c 1.17).
STEADY_VERIFIED_MOES_RANGE = (1.0, 1.0e4)
#: Steady solve: damped Newton iterations from the start before continuation takes over.
STEADY_DIRECT_ITERATIONS = 25
#: Continuation in entrainment speed (:func:`_continue_in_speed`): the first solve is at this
#: multiple of the target speed (Moes' M smaller by its square root: a thicker, easier film),
#: tried up to this many times, each time this factor faster, ...
SPEED_CONTINUATION_START = 4.0
SPEED_CONTINUATION_TRIES = 4
#: ... then the speed steps down by this ratio per solve; a failed step is retried with the
#: square root of the ratio, down to the smallest ratio (then the continuation fails).
SPEED_CONTINUATION_RATIO = 4.0
SPEED_CONTINUATION_MIN_RATIO = 1.05
#: Damped Newton iterations of each continuation solve.
CONTINUATION_NEWTON_ITERATIONS = 20
#: Pseudo-transient continuation (in units of ``a/u_ref``): first pseudo-time step, its growth
#: after a converged step and its cut after a failed one, the smallest step (below it the
#: continuation has stalled), the step beyond which the steady equations are solved, the
#: budget of pseudo-steps and the damped Newton iterations per pseudo-step.
PSEUDO_STEP_INITIAL = 1e-2
PSEUDO_STEP_GROWTH = 4.0
PSEUDO_STEP_CUT = 16.0
PSEUDO_STEP_MIN = 1e-8
PSEUDO_STEP_STEADY = 1e8
PSEUDO_STEPS_MAX = 200
PSEUDO_STEP_NEWTON_ITERATIONS = 12
#: Grid sequencing (nested iteration) of a cold steady solve on the graded grid
#: (:func:`_sequenced_start`): a grid is started from the solution on the graded grid of
#: the same domain with ``(N - 1)/2 + 1`` nodes when that has at least this many nodes,
#: recursively. The cold start's damped Newton needs more iterations on finer grids (smooth,
#: M = 26: 7 at 201 nodes, 12 at 801, 25 at 3201); from the interpolated coarse solution
#: it needs 4-6 (docs/solver.md, "Large N"). The coarsest level is the default grid.
GRID_SEQUENCE_MIN_NODES = 201
#: ... the interpolated total pressure is corrected so that the fine film equals the
#: interpolated coarse film on the loaded nodes (one dense solve there, as in
#: :meth:`LineContactDiscretisation.contact_guess`) when the interpolated film is thinner
#: somewhere in the loaded zone than this fraction of the coarse minimum film: at large M a
#: nodal pressure difference of 1e-2 p_H between the grids is a film error of 50 films
#: (M = 10000: negative films, Newton diverged); at small M the correction only adds
#: noise (it made M = 1 slower), so it is used only where the plain transfer fails.
GRID_SEQUENCE_FILM_FRACTION = 0.5


@dataclass(frozen=True)
class _JfoJacobian:
    """The JFO Jacobian (2N+1, unknowns ``(Q, theta, H0)``) as the parts of its structure.

    What :meth:`_Factorisation.factorise_jfo` uses, without the dense (2N+1)² matrix
    (:meth:`full` assembles it, :meth:`from_full` takes it apart again, to the bit).

    Attributes
    ----------
    top : numpy.ndarray
        (N+1)×(N+1): the N Reynolds rows and the load row on ``(Q, H0)`` (laid out as the
        penalty's Jacobian).
    theta : dict[int, numpy.ndarray]
        The Reynolds rows' banded theta block ``T[i, i + o] = theta[o][i]`` (the nonzero
        bands of :data:`JFO_SCHUR_THETA_OFFSETS`; entries pointing outside the grid 0).
    pivot_q, pivot_theta : numpy.ndarray
        The complementarity rows' diagonals on ``Q`` (``a``) and on ``theta`` (``d``).
    asperity_slope : numpy.ndarray
        ``g = phi_P P_a'``: row ``N + i`` is ``-g_i K_ij`` off the diagonal on ``Q`` and
        ``-g_i`` on ``H0``.
    kernel : numpy.ndarray
        ``K`` (the discretisation's, not a copy).
    """

    top: np.ndarray
    theta: dict[int, np.ndarray]
    pivot_q: np.ndarray
    pivot_theta: np.ndarray
    asperity_slope: np.ndarray
    kernel: np.ndarray

    def full(self) -> np.ndarray:
        """The dense (2N+1)×(2N+1) Jacobian."""
        top, n = self.top, self.top.shape[0] - 1
        size = 2 * n + 1
        jac = np.zeros((size, size))
        jac[:n, :n] = top[:n, :n]
        jac[:n, -1] = top[:n, -1]
        jac[-1, :n] = top[-1, :n]
        jac[-1, -1] = top[-1, -1]
        flat = jac.reshape(-1)
        for o, band in self.theta.items():  # the block's entries (i, n + i + o)
            lo, hi = max(0, -o), n - max(0, o)
            flat[lo * (size + 1) + n + o :: size + 1][: hi - lo] += band[lo:hi]
        idx = np.arange(n)
        np.multiply(-self.asperity_slope[:, None], self.kernel, out=jac[n : 2 * n, :n])
        jac[n + idx, idx] = self.pivot_q
        jac[n + idx, n + idx] = self.pivot_theta
        jac[n : 2 * n, -1] = -self.asperity_slope
        return jac

    @classmethod
    def from_full(cls, jac: np.ndarray, kernel: np.ndarray) -> _JfoJacobian:
        """The parts of a dense JFO Jacobian (:meth:`full`'s inverse)."""
        n = (jac.shape[0] - 1) // 2
        top = np.empty((n + 1, n + 1))
        top[:n, :n] = jac[:n, :n]
        top[:n, n] = jac[:n, -1]
        top[n, :n] = jac[-1, :n]
        top[n, n] = jac[-1, -1]
        theta = {}
        for o in JFO_SCHUR_THETA_OFFSETS:
            band = np.zeros(n)
            lo, hi = max(0, -o), n - max(0, o)
            band[lo:hi] = np.diagonal(jac[:n, n : 2 * n], o)
            if np.any(band):
                theta[o] = band
        idx = np.arange(n)
        return cls(
            top=top,
            theta=theta,
            pivot_q=jac[n + idx, idx],
            pivot_theta=jac[n + idx, n + idx],
            asperity_slope=-jac[n : 2 * n, -1],
            kernel=kernel,
        )


def resolve_kernels(kind: str) -> str:
    """:attr:`SolverSettings.kernels` resolved: ``"auto"`` is ``"numba"`` where numba is
    installed, else ``"numpy"``."""
    if kind != "auto":
        return kind
    return "numba" if importlib.util.find_spec("numba") is not None else "numpy"


def kernel_module(kind: str):
    """The compiled kernels (:mod:`kneetribo.solvers.ehl_kernels`) for ``kind``, or None
    (``"numpy"``). Imported here, on the first run that uses them: numba stays out of the
    import of the package."""
    if resolve_kernels(kind) == "numpy":
        return None
    try:
        from kneetribo.solvers import ehl_kernels
    except ImportError as exc:
        raise ImportError(
            "SolverSettings(kernels='numba') needs numba: pip install 'kneetribo[fast]' "
            "(or kernels='numpy')"
        ) from exc
    return ehl_kernels


@dataclass(frozen=True)
class _KernelConstants:
    """What the residual and Jacobian kernels (:mod:`ehl_kernels`) take from a
    discretisation besides its state: the grid as arrays (the uniform grid's scalar spacing
    too) and the asperity table."""

    spacing: np.ndarray  # N-1 node spacings
    volumes: np.ndarray  # N-2 interior cell widths
    weight_pos: np.ndarray  # upwind weights r/2 of faces 1..N-2 (U >= 0) ...
    weight_neg: np.ndarray  # ... and 0..N-3 (U < 0)
    table: np.ndarray  # (5, cells): c0, c1, c2, c3, 2 c2 of the F_{5/2} Hermite table
    lam0: float
    step: float
    log_f0: float
    dlog_f0: float

    @classmethod
    def of(cls, spacing, n: int) -> _KernelConstants:
        s = np.ascontiguousarray(np.broadcast_to(np.asarray(spacing, dtype=float), (n - 1,)))
        if np.ndim(spacing) == 1:
            weight_pos = reynolds._upwind_weight(s, 1.0)
            weight_neg = reynolds._upwind_weight(s, -1.0)
        else:  # the uniform scheme's 1.5 H_up - 0.5 H_upup
            weight_pos = weight_neg = np.full(n - 2, 0.5)
        table = greenwood_tripp._f52_table()
        return cls(
            spacing=s,
            volumes=np.ascontiguousarray(
                np.broadcast_to(reynolds.cell_volumes(spacing), (n - 2,)), dtype=float
            ),
            weight_pos=weight_pos,
            weight_neg=weight_neg,
            table=np.vstack([table.c0, table.c1, table.c2, table.c3, table.c2_twice]),
            lam0=table.lam0,
            step=table.step,
            log_f0=float(table.log_f[0]),
            dlog_f0=float(table.dlog_f[0]),
        )


@functools.lru_cache(maxsize=1)
def _log_f52_grid() -> tuple[np.ndarray, np.ndarray]:
    """``(lambda, log F_{5/2}(lambda))`` on the table's range, ``log F`` ascending."""
    lam = np.linspace(greenwood_tripp.TABLE_LAMBDA_MIN, greenwood_tripp.TABLE_LAMBDA_MAX, 1101)
    return lam[::-1].copy(), np.log(greenwood_tripp.f52(lam))[::-1].copy()


def _schur_state(
    parts: _JfoJacobian,
    cav: np.ndarray,
    g: np.ndarray,
    pivot: np.ndarray,
    y_diag: np.ndarray,
    c1: np.ndarray,
    fg: np.ndarray,
    k_c1,
    k_fg,
    c1_lu,
    y_c1,
    y_fg,
) -> dict:
    """:meth:`_Factorisation.factorise_jfo`'s elimination as its solve uses it (the
    ``schur`` dict): ``g`` the factored asperity slopes, ``pivot`` D's diagonal."""
    n = cav.size
    d = parts.pivot_theta
    dense = g != 0.0
    idx = np.arange(n)
    kept_of = np.where(cav, n + idx, idx)  # the kept unknown of node i ...
    elim_of = np.where(cav, idx, n + idx)  # ... and the eliminated one
    # the solve stacks (kept (N+1) | eliminated (N)) and permutes it into the unknowns'
    # order with one take: order[j] is the stacked row of unknown j
    order = np.empty(2 * n + 1, dtype=np.intp)
    order[kept_of] = idx
    order[elim_of] = n + 1 + idx
    order[-1] = n
    # everything the solve uses that depends on the factors only, made here once (the
    # chord iteration solves several times per factorisation): the column vectors
    # ([:, None]) and the theta bands' slices
    return {
        "parts": parts,
        "cav": cav,
        "c1": c1,
        "fg": fg,
        "pivot_col": pivot[:, None],
        "c0_mask_col": (cav & ~dense).astype(float)[:, None],
        "full_mask_col": (~cav).astype(float)[:, None],
        "y_diag_col": y_diag[:, None],
        "g_c1_col": g[c1, None],
        "g_over_d_fg_col": (g[fg] / d[fg])[:, None],
        "k_c1": k_c1,
        "k_fg": k_fg,
        "c1_lu": c1_lu,
        "y_c1": y_c1,
        "y_fg": y_fg,
        # the Reynolds rows and the load row of the right-hand side
        "top_rows": np.append(idx, 2 * n),
        # the reduced right-hand side's theta bands: rows lo:hi, t's rows lo+o:hi+o
        "bands": [
            (max(0, -o), n - max(0, o), band[max(0, -o) : n - max(0, o), None], o)
            for o, band in parts.theta.items()
        ],
        "order": order,
    }


class _Factorisation:
    """Row-equilibrated LU factors of a Jacobian, reused while the chord iteration contracts.

    The rows of the EHL Jacobian differ by many orders of magnitude (penalised cavitated
    nodes, thick-film far field, the load row); scaling each row by its largest entry before
    the partial-pivoting LU keeps the pivots meaningful.
    """

    def __init__(self, kernels=None) -> None:
        #: :mod:`ehl_kernels` (the JFO solve of one right-hand side compiled) or None
        self.kernels = kernels
        self.lu: tuple[np.ndarray, np.ndarray] | None = None
        self.row_scale: np.ndarray | None = None
        #: JFO Schur complement (:meth:`factorise_jfo`): the arrays of the elimination, or None
        self.schur: dict[str, np.ndarray] | None = None
        self._row_max: tuple[np.ndarray, np.ndarray] | None = None  # _kernel_row_max's

    def factorise(self, jac: np.ndarray) -> None:
        self.schur = None
        self._factorise(jac)

    def _factorise(self, jac: np.ndarray) -> None:
        self.row_scale = 1.0 / np.max(np.abs(jac), axis=1)
        # LAPACK getrf directly, as scipy.linalg.lu_factor calls it but without its argument
        # handling (~30 us a call here), on the scaled matrix made in Fortran order so that
        # getrf factors it in place instead of copying it: the same factors to the bit
        scaled = np.multiply(jac, self.row_scale[:, None], order="F")
        self._getrf_scaled(scaled)

    def _getrf_scaled(self, scaled: np.ndarray) -> None:
        """The LU of the row-scaled matrix (Fortran order, factored in place)."""
        lu, piv, info = _getrf(scaled, overwrite_a=True)
        if info < 0:
            raise ValueError(f"illegal value in {-info}th argument of internal getrf")
        if info > 0:  # as lu_factor: a warning (the solve then gives a non-finite correction)
            warnings.warn(
                f"Diagonal number {info} is exactly zero. Singular matrix.",
                LinAlgWarning,
                stacklevel=2,
            )
        self.lu = (lu, piv)

    def _solve(self, rhs: np.ndarray) -> np.ndarray:
        lu, piv = self.lu
        scale = self.row_scale if rhs.ndim == 1 else self.row_scale[:, None]
        x, info = _getrs(lu, piv, rhs * scale, overwrite_b=True)  # as lu_solve
        if info != 0:
            raise ValueError(f"illegal value in {-info}th argument of internal getrs")
        return x

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        if self.schur is None:
            return self._solve(rhs)
        return self._solve_jfo(rhs)

    def clear(self) -> None:
        self.lu = None
        self.schur = None

    def _kernel_row_max(self, kernel: np.ndarray) -> np.ndarray:
        """``max_j |K_ij|``, kept for the last kernel (the discretisation's: fixed, and the
        same array at every factorisation of a solve)."""
        if self._row_max is None or self._row_max[0] is not kernel:
            self._row_max = (kernel, np.max(np.abs(kernel), axis=1))
        return self._row_max[1]

    # -- JFO: the film content eliminated per node (a pivoted Schur complement) -----------
    def factorise_jfo(self, parts: _JfoJacobian, exact: bool = False) -> None:
        """Factors of the JFO Jacobian (2N+1) through an N+1 Schur complement.

        ``exact``: factor ``parts`` as they are, without dropping the negligible asperity
        couplings (:data:`JFO_COUPLING_DROP_FRACTION`): the damped full Newton of the steady
        solves, whose quadratic convergence needs the exact Jacobian.

        Unknowns ``(Q, theta, H0)``; rows: N Reynolds rows, N complementarity rows
        ``phi_i(P_i, 1 - theta_i)``, the load row (``parts``: :class:`_JfoJacobian`). Row
        ``N + i`` has ``theta`` only on its diagonal ``d_i``; on ``Q`` it has ``a_i`` on the
        diagonal and ``-g_i K_ij`` elsewhere, on ``H0`` ``-g_i`` (``g = phi_P P_a'``; the
        row is diagonal where ``g_i = 0``). Per node one of ``theta_i`` (full-film side) and
        ``Q_i`` (cavitated side: ``|d_i|`` below :data:`JFO_SCHUR_PIVOT_THRESHOLD`
        ``|a_i|``) is eliminated with that row. The eliminated block D (complementarity rows
        × eliminated columns) is block triangular: diagonal ``a`` for the cavitated nodes
        without asperity slope (``c0``), dense for those with (``c1``, LU-factored),
        diagonal ``d`` for the full-film nodes, whose rows with ``g != 0`` (``fg``) couple
        to the cavitated ``Q``. With ``x_elim = y - Y x_kept`` (``y = D^-1 r``,
        ``Y = D^-1`` (rows on the kept columns)) the Schur complement on the kept
        unknowns (``Q_F``, ``theta_c``, ``H0``: N + 1, the kept unknown of node ``i`` at
        position ``i``) is ``S = A_kept - A_elim Y``; ``Y`` is diagonal but for its
        ``c1`` and ``fg`` rows, so ``S`` is the Reynolds/load block ``top`` with its columns
        scaled, the banded theta block ``T`` with its columns scaled, and two products:
        ``top[:, c1] Y_c1`` and ``T[:, fg] Y_fg`` (banded). Only those dense rows of ``Y``
        are kept for the solve (:meth:`_solve_jfo`). ``S`` is factored as :meth:`factorise`
        does. This is Gaussian elimination in another pivot order: the full solve's
        corrections to round-off (``test_ehl_jfo.py``) of the factored matrix, which is
        ``parts`` with the negligible asperity couplings dropped
        (:data:`JFO_COUPLING_DROP_FRACTION`; 0: ``parts`` exactly). The factored parts are
        ``self.schur["parts"]`` (the chord row updates replace rows of that matrix).
        """
        if self.kernels is not None:
            self._factorise_jfo_compiled(parts, exact)
            return
        top, kernel = parts.top, parts.kernel
        n = top.shape[0] - 1
        a, d, g = parts.pivot_q, parts.pivot_theta, parts.asperity_slope
        cav = np.abs(d) < JFO_SCHUR_PIVOT_THRESHOLD * np.abs(a)
        pivot = np.where(cav, a, d)  # D's diagonal
        if JFO_COUPLING_DROP_FRACTION > 0.0 and not exact:  # negligible couplings dropped
            weak = np.abs(g) * self._kernel_row_max(kernel) < JFO_COUPLING_DROP_FRACTION * np.abs(
                pivot
            )
            if weak.any():
                g = np.where(weak, 0.0, g)
                parts = dataclasses.replace(parts, asperity_slope=g)  # what is factored
        dense = g != 0.0  # the row is dense in Q (and has H0)
        # c0 (cavitated, no asperity slope): diagonal, handled through y_diag below
        c1 = np.flatnonzero(cav & dense)
        fg = np.flatnonzero(~cav & dense)
        with np.errstate(divide="ignore", invalid="ignore"):  # the other side's pivot: unused
            # each quotient once (-d/a is -(d/a) to the bit: division rounds sign-symmetrically)
            d_over_a, a_over_d = d / a, a / d
            y_diag = np.where(cav, d_over_a, a_over_d)  # Y's diagonal (c0, full); 0 on c1
            # S's columns: top's scaled by 1 (Q kept: full, H0), -d/a (c0), 0 (c1) ...
            w_q = np.where(cav, -d_over_a, 1.0)
            # ... T's by 1 (theta kept: cavitated), -a/d (full)
            w_theta = np.where(cav, 1.0, -a_over_d)
        y_diag[c1] = 0.0
        w_q[c1] = 0.0
        schur = top * np.append(w_q, 1.0)
        flat = schur.reshape(-1)
        for o, band in parts.theta.items():  # S[i, i + o] += T[i, i + o] w_theta[i + o]
            lo, hi = max(0, -o), n - max(0, o)
            flat[lo * (n + 2) + o :: n + 2][: hi - lo] += band[lo:hi] * w_theta[lo + o : hi + o]
        y_c1 = y_fg = k_c1 = k_fg = c1_lu = None
        if c1.size:
            # Y_c1 = C1^-1 B1: C1 the c1 rows on Q_c1; B1 their kept columns less the c0
            # columns' elimination: -g (K w_q | 1), d on theta_c1
            k_c1 = kernel[c1]
            block = -g[c1, None] * k_c1.take(c1, axis=1)
            block.flat[:: c1.size + 1] = a[c1]
            c1_lu = _getrf(block, overwrite_a=True)[:2]
            if np.any(np.diag(c1_lu[0]) == 0.0):
                raise np.linalg.LinAlgError("singular cavitated block of the JFO Jacobian")
            rows = np.empty((c1.size, n + 1), order="F")  # getrs works in place
            np.multiply(k_c1, w_q, out=rows[:, :n])
            rows[:, n] = 1.0
            rows *= -g[c1, None]
            rows[np.arange(c1.size), c1] = d[c1]
            y_c1 = _getrs(*c1_lu, rows, overwrite_b=True)[0]
            schur -= top.take(c1, axis=1) @ y_c1
        if fg.size:
            # Y_fg = (a e_i - g ((K w_q | 1) without K_ii - K[:, c1] Y_c1)) / d, less its
            # diagonal a/d (in y_diag)
            k_fg = kernel[fg]
            rows = np.empty((fg.size, n + 1))
            np.multiply(k_fg, w_q, out=rows[:, :n])
            rows[np.arange(fg.size), fg] = 0.0
            rows[:, n] = 1.0
            if c1.size:
                rows -= k_fg.take(c1, axis=1) @ y_c1
            rows *= -(g[fg] / d[fg])[:, None]
            y_fg = rows
            for o, band in parts.theta.items():  # T[:, f] is band[f - o] at row f - o
                inside = (fg - o >= 0) & (fg - o < n)
                r = fg[inside] - o
                schur[r] -= band[r, None] * y_fg[inside]
        self.schur = _schur_state(
            parts, cav, g, pivot, y_diag, c1, fg, k_c1, k_fg, c1_lu, y_c1, y_fg
        )
        self._factorise(schur)

    def _factorise_jfo_compiled(self, parts: _JfoJacobian, exact: bool) -> None:
        """:meth:`factorise_jfo` by :func:`ehl_kernels.schur_prepare` and
        :func:`ehl_kernels.schur_finish` around LAPACK's getrf and getrs: the same
        elimination, the same ``schur`` state."""
        top, kernel = parts.top, parts.kernel
        n = top.shape[0] - 1
        bands = np.zeros((len(JFO_SCHUR_THETA_OFFSETS), n))
        for k, o in enumerate(JFO_SCHUR_THETA_OFFSETS):
            if o in parts.theta:
                bands[k] = parts.theta[o]
        cav, g, c1, fg, y_diag, w_q, schur, block, rows = self.kernels.schur_prepare(
            top,
            bands,
            parts.pivot_q,
            parts.pivot_theta,
            parts.asperity_slope,
            kernel,
            self._kernel_row_max(kernel),
            JFO_SCHUR_PIVOT_THRESHOLD,
            0.0 if exact else JFO_COUPLING_DROP_FRACTION,
        )
        if not np.array_equal(g, parts.asperity_slope):  # what is factored
            parts = dataclasses.replace(parts, asperity_slope=g)
        c1_lu = None
        y_c1 = np.empty((0, n + 1), order="F")
        if c1.size:
            c1_lu = _getrf(block, overwrite_a=True)[:2]
            if np.any(np.diag(c1_lu[0]) == 0.0):
                raise np.linalg.LinAlgError("singular cavitated block of the JFO Jacobian")
            y_c1 = _getrs(*c1_lu, rows, overwrite_b=True)[0]
        scaled, row_scale, y_fg, k_c1, k_fg = self.kernels.schur_finish(
            schur, top, bands, kernel, c1, y_c1, fg, w_q, g, parts.pivot_theta
        )
        pivot = np.where(cav, parts.pivot_q, parts.pivot_theta)
        self.schur = _schur_state(
            parts,
            cav,
            g,
            pivot,
            y_diag,
            c1,
            fg,
            k_c1 if c1.size else None,
            k_fg if fg.size else None,
            c1_lu,
            y_c1 if c1.size else None,
            y_fg if fg.size else None,
        )
        self.row_scale = row_scale
        self._getrf_scaled(scaled)

    def _solve_jfo(self, rhs: np.ndarray) -> np.ndarray:
        """The solve with :meth:`factorise_jfo`'s factors: ``y = D^-1 r_c``, the Schur
        system for the kept unknowns, ``x_elim = y - Y x_kept``.

        The operations (and the shapes of the products: the same BLAS calls) are those of
        the plain form, so the result is the same to the bit; what depends on the factors
        only is precomputed by :meth:`factorise_jfo`.
        """
        s = self.schur
        if self.kernels is not None:
            compiled = s.get("compiled")
            if compiled is None:
                compiled = s["compiled"] = self.kernels.schur_arrays(s, self.row_scale)
            if rhs.ndim == 1:
                reduced, y = self.kernels.schur_reduce(rhs, *compiled[0])
            else:
                reduced, y = self.kernels.schur_reduce_columns(
                    np.ascontiguousarray(rhs, dtype=float), *compiled[0]
                )
            kept, info = _getrs(*self.lu, reduced, overwrite_b=True)
            if info != 0:
                raise ValueError(f"illegal value in {-info}th argument of internal getrs")
            if rhs.ndim == 1:
                return self.kernels.schur_complete(kept, y, *compiled[1])
            return self.kernels.schur_complete_columns(kept, y, *compiled[1])
        top = s["parts"].top
        n = top.shape[0] - 1
        vector = rhs.ndim == 1
        rhs = rhs.reshape(rhs.shape[0], -1)
        m = rhs.shape[1]
        # the stacked solution (kept unknowns, N + 1 | eliminated, N): y is its lower part
        stacked = np.empty((2 * n + 1, m))
        y = stacked[n + 1 :]
        r_c = rhs[n : 2 * n]
        np.divide(r_c, s["pivot_col"], out=y)
        q = np.zeros((n + 1, m))  # y on the cavitated nodes (eliminated Q), H0: 0
        np.multiply(y, s["c0_mask_col"], out=q[:n])
        c1, fg = s["c1"], s["fg"]
        if c1.size:
            rhs_c1 = s["g_c1_col"] * (s["k_c1"] @ q[:n])
            rhs_c1 += r_c[c1]  # r_c[c1] + that (addition commutes, to the bit)
            y[c1] = q[c1] = _getrs(*s["c1_lu"], rhs_c1, overwrite_b=True)[0]
        if fg.size:
            y[fg] += s["g_over_d_fg_col"] * (s["k_fg"] @ q[:n])
        t = y * s["full_mask_col"]  # the eliminated theta (full-film nodes)
        reduced = rhs.take(s["top_rows"], axis=0)
        reduced -= top @ q
        for lo, hi, band, o in s["bands"]:
            reduced[lo:hi] -= band * t[lo + o : hi + o]
        kept = self._solve(reduced)
        y -= s["y_diag_col"] * kept[:n]
        if c1.size:
            y[c1] -= s["y_c1"] @ kept
        if fg.size:
            y[fg] -= s["y_fg"] @ kept
        stacked[: n + 1] = kept
        x = stacked.take(s["order"], axis=0)
        return x[:, 0] if vector else x


@dataclass(frozen=True)
class _Conditions:
    """Operating conditions of one nonlinear solve (dimensionless)."""

    entrainment: float  # U = u_m / u_ref
    load: float  # W = w / (p_H a)
    rate_coefficient: float = 0.0  # a0 of BDF: dH/dT = a0 H + history
    rate_history: np.ndarray | float = 0.0


class LineContactDiscretisation:
    """The discrete full-system EHL equations of one contact on one grid.

    Built once per (contact, grid, scales); holds the influence matrix and evaluates residuals
    and Jacobians. Not for direct use; see :func:`solve_steady` and :func:`solve_transient`.
    """

    def __init__(
        self,
        contact: LineContact,
        settings: SolverSettings,
        scales: Scales,
        film_hint_m: float | None = None,
        edges: tuple[float, float] = (1.0, 1.0),
    ):
        self.contact = contact
        self.settings = settings
        self.scales = scales
        r = contact.radius_m
        self.eps = (
            scales.half_width_m**3
            * scales.pressure_Pa
            / (12.0 * contact.viscosity_Pa_s * r**2 * scales.velocity_m_per_s)
        )
        if settings.grid == "auto":
            raise ValueError(
                "grid 'auto' is resolved by solve_steady or the transient stepper, which know "
                "the loads; a discretisation needs 'core', 'graded' or 'uniform'"
            )
        #: a non-uniform grid (graded or core): per-cell spacings, the general matrix
        self.nonuniform = settings.grid != "uniform"
        if self.nonuniform:
            film = moes_central_film_dimensionless(math.pi / 2, 1.0, self.eps)
            if contact.rough:  # a rough film is set by the roughness too
                film = max(film, contact.roughness_rms_m / scales.film_m)
            # a run from a given (thick) separation: its pressure zone first
            film = max(film, (film_hint_m or 0.0) / scales.film_m)
            if settings.grid == "core":
                core = max(CORE_GRID_HALF_WIDTH, CORE_GRID_FILM_ZONES * math.sqrt(2.0 * film))
                self.x = core_grid(
                    settings.nodes, settings.domain_start, settings.domain_end, core
                )
            else:
                self.x = graded_grid(
                    settings.nodes, settings.domain_start, settings.domain_end, film, edges
                )
            #: node spacings (N-1) on a non-uniform grid; the scalar dX on a uniform one
            self.spacing = np.diff(self.x)
            self.dx = float(np.min(self.spacing))
        else:
            self.x = np.linspace(settings.domain_start, settings.domain_end, settings.nodes)
            self.dx = float(self.x[1] - self.x[0])
            self.spacing = self.dx
        self.n = settings.nodes
        #: mass-conserving cavitation: the state is (Q, theta, H0), else (Q, H0)
        self.jfo = settings.cavitation == "jfo" and contact.lubricated
        self.size = 2 * self.n + 1 if self.jfo else self.n + 1
        self.rigid_gap = 0.5 * self.x**2
        self.kernel = self._influence_matrix()
        self._band_offsets = (-2, -1, 0, 1, 2)
        index = np.arange(self.n)
        self._band_rows = {o: index[max(0, -o) : self.n - max(0, o)] for o in self._band_offsets}
        self._band_cols = {o: r + o for o, r in self._band_rows.items()}
        #: the banded M of :meth:`jacobian` as a CSR matrix of fixed sparsity (row i: columns
        #: i-2..i+2 inside the grid, ascending — the canonical order scipy gives the matrix
        #: built from the bands, so ``M K`` sums in the same order); :meth:`jacobian` refills
        #: its data from the (5, N) stacked bands through ``_band_take`` instead of building
        #: a CSR matrix per call (0.12 -> 0.06 ms at N = 201, 1.2 -> 1.1 ms at N = 801)
        rows = np.concatenate([self._band_rows[o] for o in self._band_offsets])
        cols = np.concatenate([self._band_cols[o] for o in self._band_offsets])
        stacked = np.concatenate(
            [k * self.n + self._band_rows[o] for k, o in enumerate(self._band_offsets)]
        )
        self._band_matrix = sparse.csr_matrix(
            (stacked.astype(float), (rows, cols)), shape=(self.n, self.n)
        )
        self._band_take = self._band_matrix.data.astype(np.intp)
        #: ... and each band's entries (rows ``lo:hi``) as flat strided views of the rows of
        #: the (N+1)-wide Reynolds/load block (the penalty's Jacobian, the JFO's
        #: :attr:`_JfoJacobian.top`): ``(lo, hi, start)``, ``jac.ravel()[start::N+2][:hi-lo]``
        #: being the entries (i, i+o) of its top-left N×N block
        self._band_diagonals = {
            o: (max(0, -o), self.n - max(0, o), max(0, -o) * (self.n + 2) + o)
            for o in self._band_offsets
        }
        if self.nonuniform:  # trapezoid rule (the integral of the hat-function pressure)
            self.load_weights = np.zeros(self.n)
            self.load_weights[:-1] += 0.5 * self.spacing
            self.load_weights[1:] += 0.5 * self.spacing
        else:
            self.load_weights = np.full(self.n, self.dx)
            self.load_weights[[0, -1]] *= 0.5
        if contact.rough:
            self.sigma = contact.roughness_rms_m / scales.film_m
            self.asperity_scale = (
                contact.asperity.coefficient * contact.johnson_modulus_Pa / scales.pressure_Pa
            )
        else:
            self.sigma = 0.0
            self.asperity_scale = 0.0
        #: the compiled kernels of the JFO chord iteration (:attr:`SolverSettings.kernels`),
        #: or None: the NumPy code
        self.kernels = kernel_module(settings.kernels) if self.jfo else None
        if self.kernels is not None:
            self._kernel_constants = _KernelConstants.of(self.spacing, self.n)
            self.kernel_diagonal = np.diagonal(self.kernel).copy()

    def _influence_matrix(self) -> np.ndarray:
        """``K`` of the contact's elastic model on this grid (zero for a rigid contact)."""
        contact = self.contact
        if not contact.elastic:
            return np.zeros((self.n, self.n))
        if contact.elasticity == "layer":
            from kneetribo.physics import layer_elasticity

            thickness = contact.layer_thickness_m / self.scales.half_width_m
            if self.nonuniform:  # hat-function pressure, as the half-space's below
                return layer_elasticity.bonded_layer_nonuniform_influence_matrix(
                    self.x,
                    thickness,
                    contact.layer_poisson_ratio,
                    contact.counterface_compliance_share,
                )
            return layer_elasticity.bonded_layer_influence_matrix(
                self.n,
                self.dx,
                thickness,
                contact.layer_poisson_ratio,
                contact.counterface_compliance_share,
            )
        if self.nonuniform:
            return nonuniform_influence_matrix(self.x)
        return line_contact_influence_matrix(self.n, self.dx)

    # -- pieces of the state -------------------------------------------------------------
    def film(self, unknowns: np.ndarray) -> np.ndarray:
        """``H = H0 + X²/2 + K Q``."""
        return unknowns[-1] + self.rigid_gap + self.kernel @ unknowns[: self.n]

    def content(self, unknowns: np.ndarray) -> np.ndarray:
        """Film content ``theta`` (JFO; 1 everywhere with the penalty)."""
        if self.jfo:
            return unknowns[self.n : 2 * self.n]
        return np.ones(self.n)

    def mass_film(self, unknowns: np.ndarray, fields: dict | None = None) -> np.ndarray:
        """The film whose rate is the squeeze term: ``H`` (penalty) or ``theta H`` (JFO).

        ``fields``: :meth:`residual`'s at ``unknowns`` if at hand (its ``h`` is
        :meth:`film`'s, its ``theta`` :meth:`content`'s: the same numbers).
        """
        film = self.film(unknowns) if fields is None else fields["h"]
        if self.jfo:
            content = self.content(unknowns) if fields is None else fields["theta"]
            return content * film
        return film

    def state(
        self, pressure: np.ndarray, separation: float, content: np.ndarray | None = None
    ) -> np.ndarray:
        """Unknowns from ``Q`` and ``H0`` (with JFO and ``content`` None a full film,
        ``theta = 1``)."""
        if self.jfo:
            theta = np.ones(self.n) if content is None else content
            return np.concatenate([pressure, theta, [separation]])
        return np.append(pressure, separation)

    def asperity(self, film: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``P_a(H)`` and ``dP_a/dH``."""
        if self.asperity_scale == 0.0:
            zero = np.zeros_like(film)
            return zero, zero
        f, df = greenwood_tripp.f52_with_derivative(film / self.sigma)
        return self.asperity_scale * f, self.asperity_scale * df / self.sigma

    # -- equations -----------------------------------------------------------------------
    def residual(self, unknowns: np.ndarray, cond: _Conditions) -> tuple[np.ndarray, dict]:
        """Residual vector (N+1) and the intermediate fields used by the Jacobian."""
        if self.kernels is not None:
            return self._compiled_residual(unknowns, cond)
        q = unknowns[: self.n]
        h = self.film(unknowns)
        pa, dpa = self.asperity(h)
        p = q - pa
        r = np.empty(self.size)
        if self.jfo:
            n = self.n
            theta = unknowns[n : 2 * n]
            rate = cond.rate_coefficient * theta * h + cond.rate_history
            # reynolds.jfo_cell_residual in its two parts, the fluxes kept for the mass stop
            # (mass_residual_ratio)
            flux = reynolds.jfo_face_flux(p, h, theta, self.spacing, self.eps, cond.entrainment)
            r[1 : n - 1] = reynolds.jfo_cell_balance(flux, rate, self.spacing)  # rate: (N,)
            r[0], r[n - 1] = p[0], p[-1]
            fb, fb_p, fb_b = reynolds.fischer_burmeister(p, 1.0 - theta)
            r[n : 2 * n] = fb
            r[n], r[2 * n - 1] = theta[0] - 1.0, theta[-1] - 1.0  # flooded ends
            r[-1] = self.load_weights @ q - cond.load
            return r, {
                "h": h,
                "p": p,
                "pa": pa,
                "dpa": dpa,
                "theta": theta,
                "fb_p": fb_p,
                "fb_b": fb_b,
                "flux": flux,
                "rate": rate,
            }
        if self.contact.lubricated:
            rate = cond.rate_coefficient * h + cond.rate_history
            r[1:-2] = reynolds.cell_residual(
                p,
                h,
                rate,  # an (N,) array: h is
                self.spacing,
                self.eps,
                cond.entrainment,
                self.settings.cavitation_penalty,
            )
            r[0], r[-2] = p[0], p[-1]
        else:
            r[:-1] = p
        r[-1] = self.load_weights @ q - cond.load
        return r, {"h": h, "p": p, "pa": pa, "dpa": dpa}

    def _compiled_residual(
        self, unknowns: np.ndarray, cond: _Conditions
    ) -> tuple[np.ndarray, dict]:
        """:meth:`residual` (JFO) by :func:`ehl_kernels.jfo_residual`: the same fields."""
        n, c = self.n, self._kernel_constants
        history = cond.rate_history
        history = (
            np.full(n, float(history))
            if np.ndim(history) == 0
            else np.ascontiguousarray(history, dtype=float)
        )
        r, h, p, pa, dpa, fb_p, fb_b, flux, rate = self.kernels.jfo_residual(
            np.ascontiguousarray(unknowns, dtype=float),
            self.kernel,
            self.rigid_gap,
            *self._kernel_flow_arguments(cond),
            history,
            self.load_weights,
            float(cond.load),
            self.asperity_scale,
            self.sigma,
            c.table,
            c.lam0,
            c.step,
            c.log_f0,
            c.dlog_f0,
            reynolds.JFO_SMOOTHING,
        )
        fields = {
            "h": h,
            "p": p,
            "pa": pa,
            "dpa": dpa,
            "theta": unknowns[n : 2 * n],
            "fb_p": fb_p,
            "fb_b": fb_b,
            "flux": flux,
            "rate": rate,
        }
        return r, fields

    def jacobian(self, fields: dict, cond: _Conditions) -> np.ndarray:
        """Exact dense Jacobian (N+1)×(N+1) at the state whose ``fields`` are given
        ((2N+1)×(2N+1) with JFO: :meth:`jfo_jacobian` assembled)."""
        if self.jfo:
            return self.jfo_jacobian(fields, cond).full()
        n = self.n
        jac = np.zeros((self.size, self.size))
        if self.contact.lubricated:
            b = reynolds.cell_residual_bands(
                fields["p"],
                fields["h"],
                self.spacing,
                self.eps,
                cond.entrainment,
                self.settings.cavitation_penalty,
                cond.rate_coefficient,
            )
        else:
            zeros = np.zeros(n)
            b = reynolds.ReynoldsBands(
                p={-1: zeros, 0: np.ones(n), 1: zeros}, h={o: zeros for o in (-2, -1, 0, 1, 2)}
            )
        self._reynolds_rows(b, fields["dpa"], jac)
        return jac

    def jfo_jacobian(self, fields: dict, cond: _Conditions) -> _JfoJacobian:
        """The exact JFO Jacobian at the state whose ``fields`` are given, in its parts.

        The Reynolds rows on theta are banded; the complementarity rows
        ``phi(P_i, 1 - theta_i)`` have ``dP_i/dQ = e_i - P_a'_i K_i``,
        ``dP_i/dH0 = -P_a'_i``.
        """
        n = self.n
        dpa = fields["dpa"]
        if self.kernels is not None:
            return self._compiled_jfo_jacobian(fields, cond)
        b, theta_bands = reynolds.jfo_cell_residual_bands(
            fields["p"],
            fields["h"],
            fields["theta"],
            self.spacing,
            self.eps,
            cond.entrainment,
            cond.rate_coefficient,
        )
        top = np.zeros((n + 1, n + 1))
        self._reynolds_rows(b, dpa, top)
        theta = {}
        for o, band in theta_bands.items():
            lo, hi = max(0, -o), n - max(0, o)
            if np.any(band[lo:hi]):
                theta[o] = np.zeros(n)
                theta[o][lo:hi] = band[lo:hi]
        fb_p, fb_b = self._complementarity_slopes(fields)
        slope = fb_p * dpa
        return _JfoJacobian(
            top=top,
            theta=theta,
            pivot_q=fb_p - slope * np.diagonal(self.kernel),
            pivot_theta=-fb_b,
            asperity_slope=slope,
            kernel=self.kernel,
        )

    def _kernel_flow_arguments(self, cond: _Conditions) -> tuple:
        """The grid and flow arguments the residual and Jacobian kernels share: spacings,
        cell widths, upwind weights, ``eps``, ``U`` and the rate coefficient ``a0``."""
        c = self._kernel_constants
        return (
            c.spacing,
            c.volumes,
            c.weight_pos,
            c.weight_neg,
            self.eps,
            float(cond.entrainment),
            float(cond.rate_coefficient),
        )

    def _compiled_jfo_jacobian(self, fields: dict, cond: _Conditions) -> _JfoJacobian:
        """:meth:`jfo_jacobian` by :func:`ehl_kernels.jfo_jacobian_parts`."""
        fb_p, fb_b = self._complementarity_slopes(fields)
        top, bands, pivot_q, pivot_theta, slope = self.kernels.jfo_jacobian_parts(
            fields["p"],
            fields["h"],
            np.ascontiguousarray(fields["theta"]),
            fields["dpa"],
            fb_p,
            fb_b,
            self.kernel,
            self.kernel_diagonal,
            self.load_weights,
            *self._kernel_flow_arguments(cond),
        )
        theta = {o: bands[k] for k, o in enumerate(JFO_SCHUR_THETA_OFFSETS) if bands[k].any()}
        return _JfoJacobian(
            top=top,
            theta=theta,
            pivot_q=pivot_q,
            pivot_theta=pivot_theta,
            asperity_slope=slope,
            kernel=self.kernel,
        )

    def _reynolds_rows(self, b: reynolds.ReynoldsBands, dpa: np.ndarray, jac: np.ndarray):
        """Fill the Reynolds rows on ``(Q, H0)`` and the load row of the (N+1)-wide ``jac``
        (zeros) from the bands ``b`` of ``d/dP``, ``d/dH``."""
        n = self.n
        # M = J_H - J_P diag(P_a'): banded (column j of J_P scaled by P_a'_j), stacked (5, N)
        offsets = self._band_offsets
        stacked = np.empty((len(offsets), n))
        m = {o: stacked[k] for k, o in enumerate(offsets)}
        for o, band in b.h.items():
            if o in b.p:
                shifted = np.zeros(n)
                if o >= 0:
                    shifted[: n - o] = dpa[o:]
                else:
                    shifted[-o:] = dpa[: n + o]
                np.subtract(band, b.p[o] * shifted, out=m[o])
            else:
                m[o][:] = band
        # M K as a sparse-times-dense product (one C loop instead of five N² passes), the
        # fixed-pattern CSR matrix refilled
        banded = self._band_matrix
        np.take(stacked.reshape(-1), self._band_take, out=banded.data)
        jac[:n, :n] = banded @ self.kernel
        flat = jac.reshape(-1)
        stride = n + 2
        for o, band in b.p.items():
            lo, hi, start = self._band_diagonals[o]
            flat[start::stride][: hi - lo] += band[lo:hi]
        jac[:n, -1] = sum(m.values())  # row sums of M: dH/dH0 = 1
        jac[-1, :n] = self.load_weights

    def mass_residual_converged(self, residual: np.ndarray, fields: dict) -> bool:
        """JFO stop: the summed cell imbalances are below :data:`JFO_MASS_TOLERANCE` of the
        flows."""
        return self.mass_residual_ratio(residual, fields) <= 1.0

    def mass_residual_ratio(self, residual: np.ndarray, fields: dict) -> float:
        """The summed cell imbalances over :data:`JFO_MASS_TOLERANCE` of the flows (the
        stop of :meth:`mass_residual_converged` is ``<= 1``); ``residual`` and ``fields``
        are :meth:`residual`'s of one state (its face fluxes and content rate are used).

        The interior balances telescope: their sum is the step's mass-balance error
        (in - out - storage), so bounding ``sum |R_i|`` by the largest face flux or storage
        term bounds what :func:`kneetribo.solvers.ehl_balance.mass_balance` reports.
        """
        n = self.n
        h = fields["h"]
        flux, rate = fields["flux"], fields["rate"]  # the residual's face fluxes and d(theta H)/dT
        storage = np.sum(
            reynolds.cell_volumes(self.spacing) * np.broadcast_to(rate, h.shape)[1:-1]
        )
        scale = max(float(np.max(np.abs(flux))), abs(storage), CORRECTION_NORM_FLOOR)
        return float(np.sum(np.abs(residual[1 : n - 1]))) / (JFO_MASS_TOLERANCE * scale)

    def _complementarity_slopes(self, fields: dict) -> tuple[np.ndarray, np.ndarray]:
        """``d phi/d P`` and ``d phi/d b`` of the complementarity rows, the end rows theta = 1."""
        fb_p, fb_b = fields["fb_p"].copy(), fields["fb_b"].copy()
        fb_p[0] = fb_p[-1] = 0.0  # the end rows are theta = 1
        fb_b[0] = fb_b[-1] = -1.0
        return fb_p, fb_b

    def complementarity_pivots(
        self, fields: dict, slopes: tuple[np.ndarray, np.ndarray] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Diagonals of the JFO complementarity rows on ``Q`` and on ``theta`` (N each);
        ``slopes``: :meth:`_complementarity_slopes` of ``fields`` if at hand."""
        fb_p, fb_b = self._complementarity_slopes(fields) if slopes is None else slopes
        return fb_p * (1.0 - fields["dpa"] * np.diagonal(self.kernel)), -fb_b

    # -- helpers -------------------------------------------------------------------------
    def correction_norm(
        self, correction: np.ndarray, unknowns: np.ndarray, thinnest_film: float | None = None
    ) -> float:
        """Size of a Newton correction relative to the pressure level and the thinnest film."""
        n = self.n
        q_scale = max(float(np.abs(unknowns[:n]).max()), CORRECTION_NORM_FLOOR)
        if thinnest_film is None:
            thinnest_film = float(self.film(unknowns).min())
        h_scale = max(thinnest_film, CORRECTION_NORM_FLOOR)
        size = max(float(np.abs(correction[:n]).max()) / q_scale, abs(correction[-1]) / h_scale)
        if self.jfo:  # the film content is O(1)
            size = max(size, float(np.abs(correction[n : 2 * n]).max()))
        return size

    def hertz_guess(self, load: float, entrainment: float) -> np.ndarray:
        """Initial state: Hertz pressure for load ``W`` and Moes' central film (or ~2 sigma)."""
        half_width = math.sqrt(2.0 * load / math.pi)  # W = (pi/2) (a/a_ref)²
        q = half_width * np.sqrt(np.clip(1.0 - (self.x / half_width) ** 2, 0.0, None))
        q[[0, -1]] = 0.0
        film = moes_central_film_dimensionless(load, abs(entrainment), self.eps)
        if not self.contact.lubricated:
            film = 0.0
        film = max(film, GUESS_FILM_SIGMA_MULTIPLE * self.sigma, GUESS_FILM_FLOOR)
        deformation = self.kernel @ q
        h0 = film - deformation[self.n // 2]
        # the discrete Hertz deformation is not exactly flat at the contact edges; with a
        # thin film that alone can make the guessed gap negative there
        thinnest = float(np.min(h0 + self.rigid_gap + deformation))
        h0 += max(0.0, GUESS_THINNEST_FRACTION * film - thinnest)
        return self.state(q, h0)

    def contact_guess(self, load: float, entrainment: float) -> np.ndarray:
        """Cold start of a steady solve: the discrete dry contact, lifted by a film.

        The total pressure solves the discrete contact problem with the gap offset by
        ``H_c`` = :data:`GUESS_FILM_FACTOR` times Moes' central film (at least
        :data:`GUESS_FILM_SIGMA_MULTIPLE` roughness RMS): ``Q >= 0``,
        ``H = H0 + X²/2 + K Q >= H_c``, ``Q (H - H_c) = 0`` and ``integral Q dX = W``,
        by an active-set iteration started on the Hertz zone (each pass one small dense
        solve). Unlike the sampled Hertz ellipse, whose discrete gap is flat only to
        O(dX) — far more than a thin film at large M — its gap is flat to round-off where
        it carries load. Falls back to :meth:`hertz_guess` for a rigid contact, an
        unresolved Hertz zone or no convergence of the active set.
        """
        film = GUESS_FILM_FACTOR * moes_central_film_dimensionless(load, abs(entrainment), self.eps)
        if not self.contact.lubricated:
            film = 0.0
        film = max(film, GUESS_FILM_SIGMA_MULTIPLE * self.sigma, GUESS_FILM_FLOOR)
        half_width = math.sqrt(2.0 * load / math.pi)
        active = np.zeros(self.n, dtype=bool)
        active[1:-1] = np.abs(self.x[1:-1]) < half_width
        if not self.contact.elastic or active.sum() < GUESS_MIN_CONTACT_NODES:
            return self.hertz_guess(load, entrainment)
        for _ in range(GUESS_ACTIVE_SET_ITERATIONS):
            idx = np.flatnonzero(active)
            m = idx.size
            system = self.loaded_nodes_system(idx)
            solution = np.linalg.solve(system, np.append(film - self.rigid_gap[idx], load))
            q = np.zeros(self.n)
            q[idx] = solution[:m]
            h0 = float(solution[m])
            gap = h0 + self.rigid_gap + self.kernel @ q
            new = (q > 0) | (gap < film * (1.0 - GUESS_GAP_TOLERANCE))
            new[[0, -1]] = False
            if np.array_equal(new, active) and np.all(q >= 0):
                return self.state(q, h0)
            active = new & ~(q < 0) if np.any(q < 0) else new
            if active.sum() < GUESS_MIN_CONTACT_NODES:
                break
        return self.hertz_guess(load, entrainment)

    def asperity_film(self, pressure: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The film ``H`` with ``P_a(H) = pressure`` (> 0) and ``dP_a/dH`` there (rough only).

        ``log F_{5/2}`` (monotone) interpolated inversely on the table's range, then two
        Newton steps.
        """
        target = np.log(pressure / self.asperity_scale)
        lam_grid, log_f = _log_f52_grid()
        lam = np.interp(target, log_f, lam_grid)  # log_f ascending (lambda descending)
        for _ in range(2):
            f, df = greenwood_tripp.f52_with_derivative(lam)
            lam = lam - (np.log(f) - target) * f / df
        _, df = greenwood_tripp.f52_with_derivative(lam)
        return lam * self.sigma, self.asperity_scale * df / self.sigma

    def mixed_guess(self, load: float, entrainment: float) -> np.ndarray:
        """Cold start of a rough solve: the dry contact with the asperity pressure included.

        :meth:`contact_guess` lifts the dry contact by a film of at least
        :data:`GUESS_FILM_SIGMA_MULTIPLE` roughness RMS, flat where it carries load, and
        leaves ``Q = 0`` (so ``P = -P_a``) where the asperities touch outside it. Here the
        total pressure carries the load with the film ``H_i = max(H_f, H_a(Q_i))`` on the
        loaded nodes, ``H_f`` = :data:`GUESS_FILM_FACTOR` times Moes' central film (the
        fluid's) and ``H_a(Q)`` the film at which the asperities alone carry ``Q``
        (:meth:`asperity_film`): the fluid pressure ``P = Q - P_a(H)`` is ``>= 0`` where the
        film is ``H_f`` and 0 elsewhere. Where the asperities carry most of the load (small
        lambda) the film is theirs, within a few per cent of the converged one, instead of
        the 2 sigma that Newton had to thin in 4-6 iterations (M = 10000 at 0.5 mm/s:
        lambda 0.33). Nodes whose gap exceeds :data:`MIXED_GUESS_FREE_GAP_SIGMAS` RMS carry
        nothing. Semismooth Newton from the dry contact's pressure,
        :data:`MIXED_GUESS_ITERATIONS` dense solves on the loaded nodes at most; a smooth
        contact gets :meth:`contact_guess`.
        """
        z = self.contact_guess(load, entrainment)
        if self.asperity_scale == 0.0 or not self.contact.lubricated:
            return z
        n = self.n
        film = max(
            GUESS_FILM_FACTOR * moes_central_film_dimensionless(load, abs(entrainment), self.eps),
            GUESS_FILM_FLOOR,
        )
        fluid_pressure = float(self.asperity(np.array([film]))[0][0])  # P_a at the fluid film
        free_gap = MIXED_GUESS_FREE_GAP_SIGMAS * self.sigma
        least = float(self.asperity(np.array([free_gap]))[0][0])
        q = z[:n].copy()
        h0 = float(z[-1])
        for _ in range(MIXED_GUESS_ITERATIONS + 1):
            gap = h0 + self.rigid_gap + self.kernel @ q
            loaded = (q > least) | (gap < free_gap)
            loaded[[0, -1]] = False
            idx = np.flatnonzero(loaded)
            q_a = np.maximum(q[idx], least)
            film_a, slope = self.asperity_film(q_a)
            fluid = q_a >= fluid_pressure
            target = np.where(fluid, film, film_a)
            residual = np.append(gap[idx] - target, self.load_weights @ q - load)
            if (
                np.max(np.abs(residual[:-1]) / target) < MIXED_GUESS_TOLERANCE
                and abs(residual[-1]) < MIXED_GUESS_TOLERANCE * load
            ):
                break
            if _ == MIXED_GUESS_ITERATIONS:
                break
            system = self.loaded_nodes_system(idx)
            # d target/dQ = 1/P_a'(H_a) on the asperity nodes, 0 on the fluid ones
            system[np.arange(idx.size), np.arange(idx.size)] -= np.where(fluid, 0.0, 1.0 / slope)
            try:
                step = np.linalg.solve(system, -residual)
            except np.linalg.LinAlgError:
                return z
            factor = MIXED_GUESS_PRESSURE_FACTOR
            change = np.clip(step[:-1] / q_a, -math.log(factor), math.log(factor))
            new = np.where(fluid, q_a + step[:-1], q_a * np.exp(change))
            # a fluid node whose pressure falls below P_a(H_f) becomes an asperity node
            new = np.where(fluid & (new < fluid_pressure), 0.999 * fluid_pressure, new)
            q = np.zeros(n)
            q[idx] = np.maximum(new, 0.0)
            h0 += float(step[-1])
        if not (np.all(np.isfinite(q)) and math.isfinite(h0)):
            return z
        return self.state(q, h0)

    def loaded_nodes_system(self, idx: np.ndarray) -> np.ndarray:
        """``[[K_aa, 1], [w_a, 0]]``: the film on the nodes ``idx`` and the load they carry.

        The ``(m + 1)²`` matrix of the unknowns ``(Q_a, H0)`` of a contact whose pressure is
        non-zero on ``idx`` only: rows ``K_aa Q_a + H0`` (the elastic film less the rigid
        gap) and the load ``w_a Q_a`` (trapezoid weights).
        """
        m = idx.size
        system = np.zeros((m + 1, m + 1))
        system[:m, :m] = self.kernel[np.ix_(idx, idx)]
        system[:m, m] = 1.0
        system[m, :m] = self.load_weights[idx]
        return system

    def balance_cavitated(
        self, z: np.ndarray, cond: _Conditions, guess: bool = False
    ) -> np.ndarray:
        """Nodal balance of the penalised (``P < 0``) nodes: a cheap correction of Newton's.

        In the cavitated zone the penalty ``-xi min(P, 0)`` balances the cell's Couette flux
        imbalance at ``P ~ -1e-6``, inside the C¹ rounding (width ``w`` =
        :data:`kneetribo.physics.reynolds.PENALTY_ROUNDING`) where ``min(P, 0) = -P²/(2w)``:
        Newton approaches that root of a quadratic from below by halving ``P`` per
        iteration (from ``P = -w`` about six iterations). Here each interior node with
        ``-w < P < 0`` gets the ``P`` that zeroes its own cell residual with every other
        unknown frozen (the rounding inverted), and ``Q = P + P_a``, where that makes ``P``
        larger (towards 0). With ``guess`` (a start), every interior node with ``P <= 0``
        gets it, ``P = 0`` where the cell would need ``P > 0``. The solution is a fixed
        point: it changes the path, not the converged state. Penalty cavitation of a
        lubricated contact with entrainment only (else ``z`` is returned unchanged).
        """
        if self.jfo or not self.contact.lubricated or cond.entrainment == 0:
            return z
        penalty = self.settings.cavitation_penalty
        width = reynolds.PENALTY_ROUNDING
        r, fields = self.residual(z, cond)
        interior = np.arange(1, self.n - 1)
        p = fields["p"][interior]
        # R = flux part - penalty * negpart(P): the negpart that zeroes the cell residual
        value = np.minimum(
            (r[interior] + penalty * reynolds.negative_part(p, width)[0]) / penalty, 0.0
        )
        balanced = np.where(
            value < -0.5 * width, value - 0.5 * width, -np.sqrt(-2.0 * width * value)
        )
        if guess:
            nodes = p <= 0.0
        else:
            nodes = (p < 0.0) & (balanced > p) & (p > -width)
            # the nodal root assumes the cell's flows frozen: not where the Poiseuille
            # conductance of the node's faces is comparable with the penalty
            h = fields["h"]
            conductance = self.eps * 0.5 * (h[:-1] ** 3 + h[1:] ** 3) / self.spacing
            nodes &= conductance[:-1] + conductance[1:] < BALANCE_CONDUCTANCE_LIMIT * penalty
        if not np.any(nodes):
            return z
        q = z[: self.n].copy()
        q[interior[nodes]] = balanced[nodes] + fields["pa"][interior[nodes]]
        out = z.copy()
        out[: self.n] = q
        return out

    def cold_start(self, cond: _Conditions) -> np.ndarray:
        """Cold start of :func:`solve_steady`: :meth:`contact_guess` with a balanced outlet.

        The dry-contact guess leaves the fluid pressure at ``P = 0`` where the gap opens;
        the converged cavitated zone has ``P ~ -1e-6``, which Newton reaches by halving
        steps (:meth:`balance_cavitated`). Here :data:`GUESS_BALANCE_PASSES` passes of
        :meth:`balance_cavitated` (``guess=True``) set those nodes to their own cell
        balance first. On a rough contact (``P = -P_a`` wherever the asperities touch
        outside the Hertz zone) on the non-uniform grids too (measured on the graded one,
        the steady default): there it takes the direct Newton
        iteration from 8-83 to 8-15 over the convergence map (without it the cavitation
        boundary crept one node per iteration and the direct iteration failed at
        u = 0.5-1 m/s, M >= 10, so the speed continuation ran). Not on a rough contact
        on the uniform grid, where it was no better (docs/solver.md): the guess is
        returned as it is there. A rough contact with JFO cavitation on the non-uniform
        grids starts from :meth:`mixed_guess` instead (the asperity pressure in the film
        condition: 8-15 -> 9-11 iterations over the convergence map; with the penalty it
        was 6-20 against 8-15 and is not used there, docs/solver.md). A JFO start has its
        outlet cavitated (:meth:`outlet_content_guess`).
        """
        if self.jfo and self.contact.rough and self.nonuniform:
            return self.outlet_content_guess(
                self.mixed_guess(cond.load, abs(cond.entrainment)), cond.entrainment
            )
        z = self.contact_guess(cond.load, abs(cond.entrainment))
        if self.contact.rough and not self.nonuniform:  # docs/solver.md: no gain on uniform
            return z
        for _ in range(GUESS_BALANCE_PASSES):
            z = self.balance_cavitated(z, cond, guess=True)
        return self.outlet_content_guess(z, cond.entrainment) if self.jfo else z

    def outlet_content_guess(self, z: np.ndarray, entrainment: float) -> np.ndarray:
        """A JFO start with the outlet cavitated: ``theta = min(1, H_e / H)`` downstream of
        the pressurised zone.

        Past the last node ``e`` (in the entrainment direction) with fluid pressure
        ``P > 0`` the gap diverges; in a cavitated zone the film is at ``P = 0`` and carries
        the Couette flux alone, which is constant, so ``theta H = H_e`` there (the
        Swift–Stieber outlet of the JFO theory; Elrod 1981, *J. Lubr. Technol.* 103,
        350–354). The full-film start ``theta = 1`` (:meth:`state`) left Newton to form
        that zone, in corrections of ``theta`` of 0.5–2 over 3–5 iterations. ``Q`` and
        ``H0`` are kept. Smooth convergence map 7–10 → 7–8 iterations, rough 8–11 → 7–11
        (docs/solver.md, "Convergence map"), the same solutions.
        """
        n = self.n
        film = self.film(z)
        fluid = z[:n] - self.asperity(film)[0]
        pressurised = np.flatnonzero(fluid[1:-1] > 0.0) + 1
        if pressurised.size == 0:
            return z
        if entrainment >= 0.0:
            outlet, downstream = pressurised[-1], slice(pressurised[-1] + 1, n - 1)
        else:
            outlet, downstream = pressurised[0], slice(1, pressurised[0])
        out = z.copy()
        content = out[n : 2 * n]
        content[downstream] = np.minimum(1.0, film[outlet] / film[downstream])
        return out


#: Adaptive steady domain (:func:`steady_domain`, Hertz half-widths): the inlet is this many
#: rigid pressure-zone widths ``sqrt(2 H_c)`` before the Hertz zone (inlet truncation then
#: thins the film by < ~0.5 %, cf. the Martin test), the outlet this many after it, ...
DOMAIN_INLET_ZONES = 20.0
DOMAIN_OUTLET_ZONES = 4.0
#: ... and never shorter than these (at large M the gap at X = -1.5 is > 100 films: flooded).
DOMAIN_MIN_INLET = 1.5
DOMAIN_MIN_OUTLET = 1.25


def steady_domain(moes_load: float, film_floor: float = 0.0) -> tuple[float, float]:
    """Domain ``(X_start, X_end)`` in Hertz half-widths for a steady solve at Moes' ``M``.

    With Moes' central film ``H_c = pi H_Moes(M) / (8 M)`` in Hertz units (``h R / a²``),
    or ``film_floor`` (Hertz units) if larger — a rough contact's film is set by the
    roughness — the rigid pressure-zone width is ``z = sqrt(2 H_c)``; the domain is
    ``[-max(DOMAIN_MIN_INLET, 1 + DOMAIN_INLET_ZONES z), max(DOMAIN_MIN_OUTLET,
    1 + DOMAIN_OUTLET_ZONES z)]`` for entrainment in +x: [-35.5, 7.9] at M = 1,
    [-8.2, 2.5] at M = 10, [-2.8, 1.4] at M = 100, [-1.6, 1.25] at M = 590 and
    [-1.5, 1.25] from M ≈ 700 up (smooth).
    """
    if not moes_load > 0:
        raise ValueError(f"Moes' load parameter must be > 0, got {moes_load}")
    h_c = math.pi * film_thickness.moes_central_film_dimensionless(moes_load) / (8.0 * moes_load)
    zone = math.sqrt(2.0 * max(h_c, film_floor))
    return (
        -max(DOMAIN_MIN_INLET, 1.0 + DOMAIN_INLET_ZONES * zone),
        max(DOMAIN_MIN_OUTLET, 1.0 + DOMAIN_OUTLET_ZONES * zone),
    )


#: Graded grid (:func:`graded_grid`, Hertz half-widths): the node density is
#: ``(l + d)^(-GRID_EXPONENT)`` with ``d`` the distance to a Hertz edge ``X = ±1`` and
#: ``l = GRID_EDGE_SCALE H_c^(2/3)``: ``H_c^(2/3)`` is the width of the inlet and outlet
#: regions (where the Hertz gap outside the contact, ~ (|X| - 1)^(3/2), is comparable with
#: the film). Tuned on the smooth knee case at 201 nodes, M = 26 ... 10000 (docs/solver.md,
#: "Accuracy per node"): with exponent 1 (a geometric grading) the central film stayed
#: ~1 % low at M = 10000 whatever the edge scale; 1.25 puts more nodes into the inlet.
GRID_EDGE_SCALE = 0.5
GRID_EXPONENT = 1.25
#: ... on a domain whose outlet side is the shorter one (the steady adaptive domain), the
#: outlet edge scale is this multiple of the inlet's: the central film is set by the inlet
#: flow, and nodes moved from the outlet to the inlet improved it while the minimum film
#: at the outlet stayed within 0.3 % (the pressure spike is then the least resolved).
GRID_OUTLET_FACTOR = 4.0
#: Samples per node (uniform, and geometric towards each edge) of the numerical
#: equidistribution of the grid density.
GRID_SAMPLES_PER_NODE = 20


def graded_grid(
    nodes: int, start: float, end: float, film: float, edges: tuple[float, float] = (1.0, 1.0)
) -> np.ndarray:
    """Nodes on ``[start, end]`` (Hertz half-widths) clustered at the Hertz edges ``X = ±1``.

    The node density is ``max((l_in + |X + 1|)^-a, (l_out + |X - 1|)^-a)``, ``a =``
    :data:`GRID_EXPONENT`, with ``l_in = GRID_EDGE_SCALE film^(2/3)`` (``film``: the central
    film in Hertz units, ``h R/a²``) and ``l_out = GRID_OUTLET_FACTOR l_in`` when the domain
    is longer on the -x side (the inlet side of a steady solve with ``u > 0``), ``l_in``
    on a domain symmetric about 0; equidistributed over ``nodes`` nodes, both ends and
    ``X = 0`` (where the central film is reported) included. A thick film (low M, ``l`` ≳ 1)
    gives a mildly graded grid, a thin one a grid with spacing ~``0.05 l`` at the inlet
    edge at 201 nodes. The grid of the mirrored domain is the mirror image, to the bit (the
    construction runs on the orientation with the longer side first).

    ``edges = (inner, outer)`` other than ``(1, 1)``: the Hertz edges of a transient run
    range over ``inner <= |X| <= outer`` (its smallest and largest load's half-widths);
    the density is then ``(l + d)^-a`` with ``d`` the distance to that band on the same
    side of ``X = 0`` (``l_in`` for ``X < 0``, ``l_out`` else): flat over the band,
    falling away from it.
    """
    if end > -start:  # build on the mirrored domain and mirror back
        return -graded_grid(nodes, -end, -start, film, edges)[::-1]
    scale = max(GRID_EDGE_SCALE * max(film, 0.0) ** (2.0 / 3.0), 1e-12)
    outlet_scale = scale * (GRID_OUTLET_FACTOR if end < -start else 1.0)
    # samples for the equidistribution: uniform, plus geometric towards each edge (they
    # must resolve the density peak of width ~scale)
    samples = GRID_SAMPLES_PER_NODE * nodes
    offsets = np.geomspace(1e-3 * scale, end - start, samples)
    inner, outer = edges
    band = (inner, outer) != (1.0, 1.0)
    samples_at = [
        np.linspace(start, 0.0, samples + 1),
        np.linspace(0.0, end, samples + 1),
        -1.0 - offsets,
        -1.0 + offsets,
        1.0 - offsets,
        1.0 + offsets,
        [-1.0, 1.0],
    ]
    if band:  # ... and towards each end of the band of edges
        for edge in (-outer, -inner, inner, outer):
            samples_at += [edge - offsets, edge + offsets, [edge]]
    sample = np.concatenate(samples_at)
    sample = np.unique(sample[(sample >= start) & (sample <= end)])
    if band:
        # the distance to the band inner <= |X| <= outer on the same side of X = 0
        distance = np.maximum(np.abs(sample) - outer, 0.0) + np.maximum(inner - np.abs(sample), 0.0)
        density = np.where(
            sample < 0.0,
            (scale + distance) ** -GRID_EXPONENT,
            (outlet_scale + distance) ** -GRID_EXPONENT,
        )
    else:
        density = np.maximum(
            (scale + np.abs(sample + 1.0)) ** -GRID_EXPONENT,
            (outlet_scale + np.abs(sample - 1.0)) ** -GRID_EXPONENT,
        )
    cumulative = np.concatenate(
        [[0.0], np.cumsum(0.5 * (density[1:] + density[:-1]) * np.diff(sample))]
    )
    at_zero = cumulative[int(np.searchsorted(sample, 0.0))]
    left = min(max(int(round((nodes - 1) * at_zero / cumulative[-1])), 1), nodes - 2)
    x = np.concatenate(
        [
            np.interp(np.linspace(0.0, at_zero, left + 1), cumulative, sample),
            np.interp(np.linspace(at_zero, cumulative[-1], nodes - left), cumulative, sample)[1:],
        ]
    )
    x[0], x[left], x[-1] = start, 0.0, end
    return x


#: Core grid of a transient run (:func:`core_grid`, Hertz half-widths of the run's largest
#: load): the contact zone moves and changes size over a cycle (its edges from ~0.3 to 1 at
#: gait loads), so the nodes are spread evenly over ``|X| <= CORE_GRID_HALF_WIDTH``, which
#: holds the largest contact and its inlet and outlet features, ...
CORE_GRID_HALF_WIDTH = 1.2
#: ... or this many rigid pressure-zone widths ``sqrt(2 H)`` of the run's thickest film
#: ``H`` (Moes' at the reference load and speed, 1 sigma, or a given initial separation)
#: if wider: a thick film's pressure ``~ (H + X²/2)^-2`` is then below ~1/300 of its peak
#: outside the core (a squeeze from a given separation, a light load).
CORE_GRID_FILM_ZONES = 4.0
#: ... with this share of the grid's cells; outside, the spacing grows geometrically to the
#: domain ends, where the gap is wide and the pressure smooth or zero.
CORE_GRID_CELL_FRACTION = 0.7


def core_grid(
    nodes: int,
    start: float,
    end: float,
    core_half_width: float = CORE_GRID_HALF_WIDTH,
    core_fraction: float = CORE_GRID_CELL_FRACTION,
) -> np.ndarray:
    """Nodes on ``[start, end]`` (Hertz half-widths): uniform over the core, stretched outside.

    ``round(core_fraction (nodes - 1))`` cells (made even, so that ``X = 0`` is a node) of
    equal width ``d`` cover ``[-c, c]``, ``c = core_half_width`` (clipped to the domain);
    the remaining cells are shared between the two outer parts in proportion to their
    lengths, each a geometric progression starting from ``d`` at the core edge and ending
    exactly at the domain end (the growth ratio solved for; uniform ``d`` if the outer part
    is no longer than its cells at ``d``: then the core absorbs the rest). The spacing is
    continuous at the core edges, and the grid of a symmetric domain is symmetric.
    """
    from scipy.optimize import brentq

    lo, hi = max(start, -core_half_width), min(end, core_half_width)
    cells = nodes - 1
    left_len, right_len = lo - start, end - hi
    core_cells = int(round(core_fraction * cells))
    core_cells = min(max(2, core_cells - core_cells % 2), cells)
    outer = cells - core_cells
    if left_len + right_len <= 0.0 or outer == 0:
        return np.linspace(start, end, nodes)
    n_left = int(round(outer * left_len / (left_len + right_len)))
    n_right = outer - n_left
    spacing = (hi - lo) / core_cells

    def progression(length: float, count: int) -> np.ndarray:
        # spacings spacing*r, spacing*r², ... summing to length (r >= 1)
        if count == 0:
            return np.zeros(0)
        if length <= count * spacing:
            return np.full(count, length / count)
        k = np.arange(1, count + 1)
        ratio = brentq(lambda r: spacing * np.sum(r**k) - length, 1.0, 10.0**(6.0 / count) + 1.0)
        steps = spacing * ratio**k
        return steps * (length / steps.sum())

    core = lo + spacing * np.arange(core_cells + 1)
    core[-1] = hi
    left = lo - np.cumsum(progression(left_len, n_left))[::-1]
    right = hi + np.cumsum(progression(right_len, n_right))
    x = np.concatenate([left, core, right])
    x[0], x[-1] = start, end
    if -lo == hi:  # symmetric core: X = 0 exactly
        x[n_left + core_cells // 2] = 0.0
    return x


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


# =========================================================================================
# Results
# =========================================================================================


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


def _profiles(disc: LineContactDiscretisation, states: np.ndarray) -> ContactProfiles:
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
        # read-only for callers not yet moved (study/sensitivity.py, benchmarks/ehl.py).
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


def _summary(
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
        A :class:`kneetribo.solvers.ehl_stepper.RunStatus` value: ``completed``,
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


# =========================================================================================
# Newton iterations
# =========================================================================================


def _newton_damped(
    disc: LineContactDiscretisation,
    z0: np.ndarray,
    cond: _Conditions,
    max_iterations: int | None = None,
    balance: bool = False,
    confirm_stall: bool = False,
) -> tuple[np.ndarray, NewtonReport]:
    """Full Newton, damped so that no step thins the film anywhere by more than 75 %.

    A merit-function line search stalls on the kinks of the cavitation penalty; limiting the
    film change is what keeps the iterates physical (``H > 0``) from a Hertzian start, and
    full steps are taken as soon as they are safe, which restores quadratic convergence.

    A full step whose correction is below :data:`ROUNDING_FLOOR` and less than halved counts
    as converged (stalled at the rounding floor). With ``confirm_stall`` (the steady solves
    of :func:`solve_steady`) the previous correction must have been below the floor too:
    the single test also stopped iterations that were still converging (correction 1e-6,
    the next two 6e-9 and 8e-12; the state then differs from the converged one by ~1e-6,
    and depends on the start).
    """
    report = NewtonReport()
    tol = disc.settings.newton_tolerance
    max_iterations = max_iterations or disc.settings.max_newton_iterations
    z = z0.copy()
    for it in range(1, max_iterations + 1):
        r, fields = disc.residual(z, cond)
        if not np.all(np.isfinite(r)):
            report.message = "non-finite residual"
            break
        factors = _Factorisation(disc.kernels)
        try:
            if disc.jfo and JFO_SCHUR:  # the N+1 Schur complement, not the 2N+1 LU
                factors.factorise_jfo(disc.jfo_jacobian(fields, cond), exact=True)
            else:
                factors.factorise(disc.jacobian(fields, cond))
        except (ValueError, np.linalg.LinAlgError) as exc:
            report.message = f"singular Jacobian: {exc}"
            break
        report.factorisations += 1
        dz = factors.solve(r)
        film = fields["h"]
        film_change = -(disc.kernel @ dz[: disc.n]) - dz[-1]
        with np.errstate(divide="ignore"):
            limit = np.where(film_change < 0, -FILM_THINNING_LIMIT * film / film_change, np.inf)
        step = min(1.0, float(np.min(limit)))
        z = z - step * dz
        if disc.jfo:  # projected onto the content's range (JFO_NEWTON_CONTENT_RANGE)
            content = z[disc.n : 2 * disc.n]
            np.clip(content, *JFO_NEWTON_CONTENT_RANGE, out=content)
        report.iterations = it
        previous, report.last_correction = report.last_correction, disc.correction_norm(dz, z)
        # Thin films make the Jacobian ill-conditioned (condition ~1e10): full steps then
        # stall at a rounding floor above a tight tolerance; a full step that is small and no
        # longer contracting is converged as far as floating point allows.
        stalled = (
            report.last_correction < ROUNDING_FLOOR
            and report.last_correction > 0.5 * previous
            and (not confirm_stall or previous < ROUNDING_FLOOR)
        )
        if step == 1.0 and (report.last_correction < tol or stalled):
            report.converged = True
            break
        if balance:
            z = disc.balance_cavitated(z, cond)
    else:
        report.message = f"no convergence in {max_iterations} iterations"
    return z, report


def _solve_steady_state(
    disc: LineContactDiscretisation, z0: np.ndarray, cond: _Conditions
) -> tuple[np.ndarray, NewtonReport]:
    """Steady state: damped Newton, and pseudo-transient continuation where that fails.

    From a Hertzian start Newton converges in ~10–30 iterations for most loads, but not
    always (light loads on fine grids, where the pressure must leave the Hertz shape far
    behind). The fallback marches the real transient equations with backward Euler at fixed
    operating conditions and pseudo-time steps growing fourfold from ``1e-2`` (in units of
    ``a/u_ref``) — the squeeze term regularises each step — until the steady equations
    (infinite step) converge from the marched state (pseudo-transient continuation, Kelley &
    Keyes 1998, *SIAM J. Numer. Anal.* 35, 508–523).
    """
    direct_iterations = min(STEADY_DIRECT_ITERATIONS, disc.settings.max_newton_iterations)
    z, report = _newton_damped(disc, z0, cond, direct_iterations)
    if report.converged:
        return z, report
    total = NewtonReport(iterations=report.iterations, factorisations=report.factorisations)
    z = z0.copy()
    dtau = PSEUDO_STEP_INITIAL
    for _ in range(PSEUDO_STEPS_MAX):
        steady = dtau > PSEUDO_STEP_STEADY
        if steady:
            step_cond = cond
        else:
            h_old = disc.mass_film(z)
            step_cond = replace(cond, rate_coefficient=1.0 / dtau, rate_history=-h_old / dtau)
        z_new, rep = _newton_damped(disc, z, step_cond, PSEUDO_STEP_NEWTON_ITERATIONS)
        total.iterations += rep.iterations
        total.factorisations += rep.factorisations
        if not rep.converged:
            dtau /= PSEUDO_STEP_CUT
            if dtau < PSEUDO_STEP_MIN:
                total.message = f"pseudo-transient continuation stalled: {rep.message}"
                return z, total
            continue
        if steady:
            total.converged = True
            total.last_correction = rep.last_correction
            return z_new, total
        z = z_new
        dtau *= PSEUDO_STEP_GROWTH
    total.message = "pseudo-transient continuation did not reach a steady state"
    return z, total


def _continue_in_speed(
    disc: LineContactDiscretisation, cond: _Conditions
) -> tuple[np.ndarray, NewtonReport]:
    """Steady state by continuation in the entrainment speed from a faster, easier one.

    Faster entrainment is a smaller Moes load parameter ``M ∝ U^(-1/2)``: a thicker film,
    smoother pressure and a wider basin of attraction of Newton. The first solve is at
    :data:`SPEED_CONTINUATION_START` times the target speed (cold start); the speed then
    steps down geometrically, each solve started from the previous solution, the step ratio
    shrinking on failure. Everything is on the target's grid and scales.
    """
    total = NewtonReport()
    speed = cond.entrainment * SPEED_CONTINUATION_START
    z = None
    for _ in range(SPEED_CONTINUATION_TRIES):
        start_cond = replace(cond, entrainment=speed)
        z, rep = _newton_damped(
            disc,
            disc.contact_guess(cond.load, abs(speed)),
            start_cond,
            STEADY_DIRECT_ITERATIONS,
            confirm_stall=True,
        )
        total.iterations += rep.iterations
        total.factorisations += rep.factorisations
        if rep.converged:
            break
        speed *= SPEED_CONTINUATION_START
    else:
        total.message = "speed continuation found no converging start"
        return z, total
    ratio = SPEED_CONTINUATION_RATIO
    while True:
        target = max(abs(speed) / ratio, abs(cond.entrainment))
        step_cond = replace(cond, entrainment=math.copysign(target, cond.entrainment))
        z_new, rep = _newton_damped(
            disc, z, step_cond, CONTINUATION_NEWTON_ITERATIONS, confirm_stall=True
        )
        total.iterations += rep.iterations
        total.factorisations += rep.factorisations
        if not rep.converged:
            ratio = math.sqrt(ratio)
            if ratio < SPEED_CONTINUATION_MIN_RATIO:
                total.message = f"speed continuation stalled at U = {speed:.4g}: {rep.message}"
                return z, total
            continue
        z, speed = z_new, step_cond.entrainment
        if target == abs(cond.entrainment):
            total.converged = True
            total.last_correction = rep.last_correction
            return z, total


def _sequenced(disc: LineContactDiscretisation) -> bool:
    """Whether a cold steady solve on ``disc`` starts from a coarser grid (grid sequencing).

    The graded grid with half-space (or rigid) elasticity and a lubricated contact, either
    cavitation model, when the coarser grid has at least :data:`GRID_SEQUENCE_MIN_NODES`
    nodes. The uniform grid is not sequenced (its coarse grids cannot resolve the thin films
    that its fine grids do, and its results stay as they were), nor the transient's core
    grid (not checked).
    """
    contact = disc.contact
    return (
        disc.settings.grid == "graded"
        and contact.lubricated
        and contact.elasticity == "half-space"
        and (disc.n - 1) // 2 + 1 >= GRID_SEQUENCE_MIN_NODES
    )


def _transfer_from_coarse(
    disc: LineContactDiscretisation,
    coarse: LineContactDiscretisation,
    z_coarse: np.ndarray,
    cond: _Conditions,
) -> np.ndarray:
    """Start on ``disc`` from a solution on the ``coarse`` grid of the same domain and scales.

    The total pressure ``Q`` (and with JFO the film content ``theta``) is interpolated
    linearly and ``H0`` kept (the kernel datum does not depend on the grid). Where that
    leaves the fine film thinner than
    :data:`GRID_SEQUENCE_FILM_FRACTION` of the coarse minimum film somewhere in the loaded
    zone (thin films: the film is far more sensitive to ``Q`` than ``Q``'s grid error), ``Q``
    on the loaded nodes and ``H0`` are corrected so that the fine film equals the linearly
    interpolated coarse film there and the load is carried: one dense solve.
    """
    q = np.interp(disc.x, coarse.x, z_coarse[: coarse.n])
    theta = np.interp(disc.x, coarse.x, coarse.content(z_coarse))
    z = disc.state(q, float(z_coarse[-1]), theta)
    film_coarse = coarse.film(z_coarse)
    loaded = q > LOADED_ZONE_FRACTION * float(np.max(q))
    loaded[[0, -1]] = False
    q_coarse = z_coarse[: coarse.n]
    thinnest = float(np.min(film_coarse[q_coarse > LOADED_ZONE_FRACTION * np.max(q_coarse)]))
    film = disc.film(z)
    if float(np.min(film[loaded])) >= GRID_SEQUENCE_FILM_FRACTION * thinnest:
        return z
    idx = np.flatnonzero(loaded)
    m = idx.size
    system = disc.loaded_nodes_system(idx)
    target = np.interp(disc.x[idx], coarse.x, film_coarse)
    rhs = np.append(target - film[idx], cond.load - disc.load_weights @ q)
    correction = np.linalg.solve(system, rhs)
    q = q.copy()
    q[idx] += correction[:m]
    return disc.state(q, float(z_coarse[-1]) + float(correction[m]), theta)


def _sequenced_start(
    disc: LineContactDiscretisation, cond: _Conditions
) -> tuple[np.ndarray | None, NewtonReport]:
    """Grid sequencing: the steady state on the graded grid of ``(N - 1)/2 + 1`` nodes.

    Solved by :func:`_solve_steady_robust` (itself sequenced while :func:`_sequenced`),
    transferred by :func:`_transfer_from_coarse`. Returns ``(None, report)`` when the
    coarse solve does not converge (the report counts its iterations).
    """
    settings = replace(disc.settings, nodes=(disc.n - 1) // 2 + 1)
    coarse = LineContactDiscretisation(disc.contact, settings, disc.scales)
    z_coarse, report = _solve_steady_robust(coarse, None, cond)
    if not report.converged:
        return None, report
    return _transfer_from_coarse(disc, coarse, z_coarse, cond), report


def _solve_steady_robust(
    disc: LineContactDiscretisation, z0: np.ndarray | None, cond: _Conditions
) -> tuple[np.ndarray, NewtonReport]:
    """Steady state of :func:`solve_steady`: direct, then speed continuation, then pseudo-time.

    Damped Newton from ``z0`` (default: the interpolated solution on a coarser grid,
    :func:`_sequenced_start`, where :func:`_sequenced`, else
    :meth:`LineContactDiscretisation.cold_start`); where that fails and the contact is
    lubricated, :func:`_continue_in_speed`; where that fails too, the pseudo-transient
    continuation of :func:`_solve_steady_state`. A sequenced start that does not converge
    in :data:`STEADY_DIRECT_ITERATIONS` falls back to the cold start first.
    """
    if z0 is not None or not _sequenced(disc):
        return _solve_steady_robust_cold(disc, cond, z0)
    start, coarse = _sequenced_start(disc, cond)
    spent = NewtonReport(coarse_iterations=coarse.iterations + coarse.coarse_iterations)
    if start is not None:
        direct_iterations = min(STEADY_DIRECT_ITERATIONS, disc.settings.max_newton_iterations)
        # the balance of the cavitated nodes as in the smooth cold solve (not rough: it cycles)
        z, report = _newton_damped(
            disc,
            start,
            cond,
            direct_iterations,
            balance=not disc.contact.rough,
            confirm_stall=True,
        )
        report.coarse_iterations = spent.coarse_iterations
        if report.converged:
            return z, report
        spent.iterations, spent.factorisations = report.iterations, report.factorisations
    z, report = _solve_steady_robust_cold(disc, cond)
    report.iterations += spent.iterations
    report.factorisations += spent.factorisations
    report.coarse_iterations = spent.coarse_iterations
    return z, report


def _solve_steady_robust_cold(
    disc: LineContactDiscretisation, cond: _Conditions, z0: np.ndarray | None = None
) -> tuple[np.ndarray, NewtonReport]:
    """:func:`_solve_steady_robust` without grid sequencing (from ``z0`` or the cold start)."""
    start = z0 if z0 is not None else disc.cold_start(cond)
    direct_iterations = min(STEADY_DIRECT_ITERATIONS, disc.settings.max_newton_iterations)
    # the nodal balance of the cavitated nodes after each step helps a smooth cold solve
    # (M = 1 ... 10000: 7-9 iterations); on a rough contact it cycles (docs/solver.md)
    balance = z0 is None and not disc.contact.rough
    z, report = _newton_damped(
        disc, start, cond, direct_iterations, balance=balance, confirm_stall=True
    )
    if report.converged:
        return z, report
    total = NewtonReport(iterations=report.iterations, factorisations=report.factorisations)
    messages = [f"direct Newton: {report.message}"]
    if disc.contact.lubricated and cond.entrainment != 0:
        z, rep = _continue_in_speed(disc, cond)
        total.iterations += rep.iterations
        total.factorisations += rep.factorisations
        if rep.converged:
            total.converged, total.last_correction = True, rep.last_correction
            return z, total
        messages.append(rep.message)
    z, rep = _solve_steady_state(disc, start, cond)
    total.iterations += rep.iterations
    total.factorisations += rep.factorisations
    total.converged, total.last_correction = rep.converged, rep.last_correction
    if not rep.converged:
        messages.append(rep.message)
        total.message = "; ".join(messages)
    return z, total


def _solve_with_fresh_complementarity(
    disc: LineContactDiscretisation, factors: _Factorisation, r: np.ndarray, fields: dict
) -> np.ndarray:
    """JFO chord correction with the complementarity rows of the nodes that changed updated.

    Where the pivot entries of a node's row ``phi_i(P_i, 1 - theta_i)`` moved by more than
    :data:`JFO_ROW_UPDATE_CHANGE` since the factorisation (a node crossing the corner of
    the Fischer–Burmeister function: cavitation or reformation), the stale row is replaced
    by the current one through the Woodbury formula on the factors: ``k`` more solves and a
    ``k × k`` system (the solves ``J^-1 e_{N+i}`` are kept with the factors: a node's
    column is solved once per factorisation). With more than :data:`JFO_ROW_UPDATE_MAX`
    such nodes the plain chord correction is returned. Only the iteration matrix changes,
    not the residual or the stop.
    """
    n = disc.n
    schur = factors.schur
    parts = schur["parts"]
    a_ref, d_ref = parts.pivot_q, parts.pivot_theta
    # the slopes once, for the pivots and the rows
    fb_p, fb_b = disc._complementarity_slopes(fields)
    dpa = fields["dpa"]
    if disc.kernels is not None:  # the same, compiled
        changed = disc.kernels.changed_complementarity_rows(
            fb_p, fb_b, dpa, disc.kernel_diagonal, a_ref, d_ref, JFO_ROW_UPDATE_CHANGE
        )
        x0 = factors.solve(r)
        if changed.size == 0 or changed.size > JFO_ROW_UPDATE_MAX:
            return x0
        columns = _update_columns(disc, factors, changed)
        return disc.kernels.woodbury_correction(
            x0, changed, columns, fb_p, fb_b, dpa, disc.kernel, a_ref, d_ref, parts.asperity_slope
        )
    a_new, d_new = disc.complementarity_pivots(fields, (fb_p, fb_b))
    changed = np.flatnonzero(np.abs(a_new - a_ref) + np.abs(d_new - d_ref) > JFO_ROW_UPDATE_CHANGE)
    x0 = factors.solve(r)
    if changed.size == 0 or changed.size > JFO_ROW_UPDATE_MAX:
        return x0
    # J_new = J + E v: v = the current complementarity rows of the changed nodes less the
    # stale ones of the factored parts, made directly as their difference entry by entry
    # (off the rows' nonzeros both are 0, and 0 - 0 is the 0 of the difference)
    fb_p, dpa = fb_p[changed], dpa[changed]
    slope, slope_ref = fb_p * dpa, parts.asperity_slope[changed]
    kernel_rows = disc.kernel[changed]
    k = np.arange(changed.size)
    v = np.zeros((changed.size, disc.size))
    np.subtract(-slope[:, None] * kernel_rows, -slope_ref[:, None] * kernel_rows, out=v[:, :n])
    v[k, changed] = (fb_p - slope * kernel_rows[k, changed]) - a_ref[changed]
    v[k, n + changed] = -fb_b[changed] - d_ref[changed]
    v[:, -1] = -slope - -slope_ref
    w = _update_columns(disc, factors, changed).take(changed, axis=1)
    m = np.eye(changed.size) + v @ w
    # the k x k system by LAPACK gesv directly (what np.linalg.solve calls, the same
    # solution to the bit, without its argument handling: ~5 us of a ~10 us call)
    solution, info = _gesv(m, v @ x0)[2:]
    if info > 0:
        raise np.linalg.LinAlgError("Singular matrix")
    return x0 - w @ solution


def _chord_update(
    disc: LineContactDiscretisation, z: np.ndarray, dz: np.ndarray, film: np.ndarray
) -> tuple[np.ndarray, float, float]:
    """The chord iteration's update ``z - damping dz``, its correction norm and damping."""
    film_change = -(disc.kernel @ dz[: disc.n]) - dz[-1]
    # the step limit -FILM_THINNING_LIMIT H / dH of the thinning nodes (inf elsewhere)
    thinning = film_change < 0
    damping = 1.0
    if thinning.any():
        limit = -FILM_THINNING_LIMIT * film[thinning] / film_change[thinning]
        damping = min(1.0, float(limit.min()))
    if damping == 1.0:  # the undamped step (most): 1.0 * x is x, to the bit
        z_new = z - dz
        thinnest = float((film + film_change).min())
    else:
        z_new = z - damping * dz
        thinnest = float((film + damping * film_change).min())
    return z_new, disc.correction_norm(dz, z_new, thinnest), damping


def _update_columns(
    disc: LineContactDiscretisation, factors: _Factorisation, changed: np.ndarray
) -> np.ndarray:
    """The solves ``J^-1 e_{N+i}`` of the Woodbury row update, column ``i`` node ``i``'s,
    those of the ``changed`` nodes made where missing.

    ``w = J^-1 E``: a node's column depends on the factors only, so it is kept with them
    (the changed nodes of one factorisation's iterations are mostly the same ones) in a
    (2N+1) × N array; the missing ones are solved together (one LAPACK getrs for all).
    """
    n, schur = disc.n, factors.schur
    if "update_columns" not in schur:
        schur["update_columns"] = np.empty((disc.size, n))
        schur["update_known"] = np.zeros(n, dtype=bool)
    columns, known = schur["update_columns"], schur["update_known"]
    missing = changed[~known[changed]]
    if missing.size:
        unit = np.zeros((disc.size, missing.size))
        unit[n + missing, np.arange(missing.size)] = 1.0
        columns[:, missing] = factors.solve(unit)
        known[missing] = True
    return columns


def _newton_chord(
    disc: LineContactDiscretisation,
    z0: np.ndarray,
    cond: _Conditions,
    factors: _Factorisation,
    max_iterations: int,
    tol: float,
) -> tuple[np.ndarray, NewtonReport]:
    """Simplified Newton reusing ``factors``; refactors when contraction is slow.

    Stopping test of Hairer & Wanner (1996, eq. IV.8.10): with the contraction rate
    ``theta_k = |dz_k| / |dz_{k-1}|`` the remaining error is about
    ``theta/(1-theta) |dz_k|``. A correction from a stale Jacobian that grows
    (``theta >= 1``) is discarded and the Jacobian refactored at the last good iterate; the
    iteration budget bounds the rest, after which the caller shortens the step. JFO: the
    stop needs the cell balances as well (:meth:`LineContactDiscretisation.mass_residual_ratio`);
    after a failed check the factors are refactored unless the last contraction rate
    predicts one more iteration meets them (:data:`JFO_MASS_KEEP_FACTORS`), and the
    factored matrix may lack negligible asperity couplings
    (:data:`JFO_COUPLING_DROP_FRACTION`): only the iteration matrix is approximate.
    """
    report = NewtonReport()
    z = z0.copy()
    previous = math.inf
    age = 1_000  # iterations since the factorisation in `factors` was made
    pending = False  # JFO: converged by the correction, the mass residual still to check
    pending_rate = math.inf  # ... and the contraction rate of the iteration that got there
    evaluated = False  # r and fields are those of the current z (kept over a refactoring)
    for it in range(1, max_iterations + 1):
        if not evaluated:
            r, fields = disc.residual(z, cond)
        evaluated = False
        if not np.isfinite(r).all():
            report.message = "non-finite residual"
            return z, report
        if pending:
            ratio = disc.mass_residual_ratio(r, fields)
            if ratio <= 1.0:
                report.converged = True
                report.state_fields = fields  # those of z
                return z, report
            pending = False
            # a fresh Jacobian meets the balances in one or two iterations; the old one is
            # kept when its contraction rate predicts that one more iteration meets them
            keep = JFO_MASS_KEEP_FACTORS and pending_rate * ratio <= 1.0
            if age > 1 and not keep:
                factors.clear()
                previous = math.inf
        if factors.lu is None:
            try:
                if disc.jfo and JFO_SCHUR:
                    factors.factorise_jfo(disc.jfo_jacobian(fields, cond))
                else:
                    factors.factorise(disc.jacobian(fields, cond))
            except (ValueError, np.linalg.LinAlgError) as exc:
                report.message = f"singular Jacobian: {exc}"
                return z, report
            report.factorisations += 1
            age = 0
        age += 1
        if disc.jfo and age > 1 and factors.schur is not None and JFO_ROW_UPDATE_MAX > 0:
            dz = _solve_with_fresh_complementarity(disc, factors, r, fields)
        else:
            dz = factors.solve(r)
        if disc.kernels is not None:  # the same update, compiled
            z_new, size, damping = disc.kernels.chord_update(
                z, dz, fields["h"], disc.kernel, FILM_THINNING_LIMIT, CORRECTION_NORM_FLOOR
            )
        else:
            z_new, size, damping = _chord_update(disc, z, dz, fields["h"])
        report.iterations = it
        report.last_correction = size
        theta = size / previous if math.isfinite(previous) else math.nan
        if math.isfinite(theta) and theta >= 1.0 and age > 1:
            factors.clear()  # stale Jacobian: refactor at the last good iterate
            evaluated = True  # z is unchanged: its residual is still r (16 % of them)
            continue
        z = z_new
        if damping < 1.0:  # a damped step says nothing about the contraction rate
            previous = math.inf
            continue
        contracting = math.isfinite(theta) and theta < 1.0
        if (contracting and theta / (1.0 - theta) * size < tol) or (
            age == 1 and size < CHORD_FIRST_ITERATION_FRACTION * tol
        ):
            if disc.jfo:  # the stop also needs the cell balances (mass) to be met
                pending = True
                pending_rate = theta if contracting else math.inf
                previous = size
                continue
            report.converged = True
            return z, report
        if math.isfinite(theta) and theta > CHORD_REFACTOR_CONTRACTION and age > CHORD_REFACTOR_AGE:
            factors.clear()
        previous = size
    if pending:
        r, fields = disc.residual(z, cond)
        if np.all(np.isfinite(r)) and disc.mass_residual_converged(r, fields):
            report.converged = True
            report.state_fields = fields  # those of z
            return z, report
    report.message = f"no convergence in {max_iterations} simplified-Newton iterations"
    return z, report


# =========================================================================================
# Public solvers
# =========================================================================================


def _discretise(
    contact: LineContact,
    settings: SolverSettings,
    reference_load_N_per_m: float,
    reference_velocity_m_per_s: float,
    film_hint_m: float | None = None,
    edges: tuple[float, float] = (1.0, 1.0),
) -> LineContactDiscretisation:
    scales = Scales.from_hertz(contact, reference_load_N_per_m, reference_velocity_m_per_s)
    return LineContactDiscretisation(contact, settings, scales, film_hint_m, edges)


def _outside_verified_range(contact: LineContact, load_per_length_N_per_m: float, u: float) -> str:
    """A hint for a failed steady solve whose Moes load parameter lies outside
    :data:`STEADY_VERIFIED_MOES_RANGE` ("" inside it, or for a dry contact)."""
    if not contact.lubricated:
        return ""
    moes_load, _ = film_thickness.moes_parameters(
        load_per_length_N_per_m,
        u,
        contact.viscosity_Pa_s,
        contact.radius_m,
        contact.reduced_modulus_Pa,
    )
    low, high = STEADY_VERIFIED_MOES_RANGE
    if low <= moes_load <= high:
        return ""
    return (
        f" (Moes' load parameter M = {moes_load:.3g} is outside the range the steady solver is "
        f"verified for, M = {low:g} … {high:g}; a transient run from a given separation "
        "(initial_separation_m, CLI --initial-separation) needs no steady start)"
    )


def solve_steady(
    contact: LineContact,
    load_per_length_N_per_m: float,
    entrainment_velocity_m_per_s: float,
    settings: SolverSettings | None = None,
    initial_unknowns: np.ndarray | None = None,
) -> SteadySolution:
    """Steady mixed-EHL line contact under load ``w`` and entrainment ``u_m``.

    Parameters
    ----------
    contact : LineContact
    load_per_length_N_per_m : float
        ``w = F/l`` [N/m] > 0.
    entrainment_velocity_m_per_s : float
        ``u_m = (u_1 + u_2)/2`` [m/s]; its sign sets the inlet side. Must be non-zero for a
        lubricated contact (a steady film needs entrainment).
    settings : SolverSettings, optional
        Default :data:`STEADY_DEFAULT_SETTINGS`: 201 nodes (``NUMERICS["steady_nodes"]``) on
        the graded grid of the adaptive domain (central film within 0.4 % of the
        grid-converged value for M = 10 ... 10000; docs/solver.md). ``SolverSettings()``
        itself is the transient solver's core grid on [-4, 4].
    initial_unknowns : numpy.ndarray, optional
        Start from a previous solution's ``unknowns`` (same grid and scales); with
        ``cavitation="jfo"`` a penalty solution's ``(Q, H0)`` is taken with ``theta = 1``.

    Notes
    -----
    Cold start: :meth:`LineContactDiscretisation.contact_guess` (the discrete dry contact
    with twice Moes' central film); where damped Newton fails from it, continuation in
    entrainment speed from a faster (smaller-M) state (:func:`_continue_in_speed`), and
    pseudo-transient continuation last. ``settings.adaptive_domain`` fits the domain to
    Moes' M (:func:`steady_domain`). Convergence map and accuracy vs Moes: docs/solver.md.

    Raises
    ------
    ConvergenceError
        When Newton does not converge (the message names the residual).
    """
    settings = settings or STEADY_DEFAULT_SETTINGS
    if settings.grid == "auto":  # one load: its Hertz edges are the graded grid's
        settings = replace(settings, grid="graded")
    if settings.kernels == "auto":  # the solution says which ran
        settings = replace(settings, kernels=resolve_kernels(settings.kernels))
    if not (math.isfinite(load_per_length_N_per_m) and load_per_length_N_per_m > 0):
        raise ValueError(f"load per length must be > 0, got {load_per_length_N_per_m} N/m")
    u = float(entrainment_velocity_m_per_s)
    if contact.lubricated and not (math.isfinite(u) and u != 0):
        raise ValueError("a steady lubricated contact needs a non-zero entrainment velocity")
    if settings.adaptive_domain and contact.lubricated:
        moes_load, _ = film_thickness.moes_parameters(
            load_per_length_N_per_m,
            u,
            contact.viscosity_Pa_s,
            contact.radius_m,
            contact.reduced_modulus_Pa,
        )
        hertz_film = hertz.hertz_line_contact(
            load_per_length_N_per_m, contact.radius_m, contact.reduced_modulus_Pa
        ).film_scale_m
        start, end = steady_domain(moes_load, contact.roughness_rms_m / hertz_film)
        if u < 0:  # the inlet is on the +x side
            start, end = -end, -start
        settings = replace(settings, domain_start=start, domain_end=end)
    disc = _discretise(contact, settings, load_per_length_N_per_m, abs(u) or 1.0)
    cond = _Conditions(entrainment=math.copysign(1.0, u) if u else 0.0, load=math.pi / 2)
    if initial_unknowns is not None and disc.jfo and initial_unknowns.size == disc.n + 1:
        # a penalty solution's (Q, H0): start from it with a full film
        initial_unknowns = disc.state(initial_unknowns[:-1], float(initial_unknowns[-1]))
    z, report = _solve_steady_robust(disc, initial_unknowns, cond)
    if not report.converged:
        r, _ = disc.residual(z, cond)
        raise ConvergenceError(
            f"steady EHL solve did not converge: {report.message}; "
            f"last correction {report.last_correction:.3g}, "
            f"max residual {np.max(np.abs(r)):.3g}"
            + _outside_verified_range(contact, load_per_length_N_per_m, u)
        )
    prof = _profiles(disc, z)
    summ = _summary(
        disc,
        prof,
        np.array([load_per_length_N_per_m]),
        np.array([u]),
        disc.content(z) if disc.jfo else None,
    )
    # one state: drop the step axis of every per-state field, by name (the grid has none)
    prof = dataclasses.replace(
        prof,
        **{
            f.name: np.asarray(getattr(prof, f.name))[0]
            for f in dataclasses.fields(ContactProfiles)
            if f.name != "x_m"
        },
    )
    summ = ContactSummary(
        **{f.name: np.asarray(getattr(summ, f.name))[0] for f in dataclasses.fields(ContactSummary)}
    )
    return SteadySolution(
        contact, settings, disc.scales, float(load_per_length_N_per_m), u, prof, summ, report, z
    )


def _bdf_coefficients(dt: float, dt_previous: float | None) -> tuple[float, float, float]:
    """``dH/dT ≈ a0 H_{n+1} + a1 H_n + a2 H_{n-1}`` (variable-step BDF2; BDF1 without history)."""
    if dt_previous is None:
        return 1.0 / dt, -1.0 / dt, 0.0
    w = dt / dt_previous
    return (1 + 2 * w) / ((1 + w) * dt), -(1 + w) / dt, w * w / ((1 + w) * dt)


def _local_error_norm(
    disc: LineContactDiscretisation,
    corrected: np.ndarray,
    predicted: np.ndarray,
    corrected_fields: dict | None = None,
) -> float:
    """Relative RMS difference of pressure and film (loaded zone) between two states.

    RMS rather than maximum norms: the cavitation boundary moves node by node, so the
    pressure at single nodes next to it is not smooth in time, and a max-norm error estimate
    there would force needlessly small steps without making the fields more accurate.
    ``corrected_fields``: the residual's fields at ``corrected`` if at hand (their film and
    asperity pressure are the ones computed here otherwise, to the bit).
    """
    q = corrected[: disc.n]
    loaded = q > LOADED_ZONE_FRACTION * np.max(q)
    if corrected_fields is None:
        film_c = disc.film(corrected)
        asperity_c = disc.asperity(film_c)[0]
    else:
        film_c, asperity_c = corrected_fields["h"], corrected_fields["pa"]
    film_p = disc.film(predicted)
    h_c, h_p = film_c[loaded], film_p[loaded]
    q_norm = np.linalg.norm(q)
    q_err = np.linalg.norm(q - predicted[: disc.n]) / q_norm
    h_err = np.linalg.norm(h_c - h_p) / np.linalg.norm(h_c)
    # the fluid/asperity split of a smooth total pressure can oscillate on its own where the
    # asperities carry most of the load, so the fluid pressure is checked separately
    p_c = q - asperity_c
    p_p = predicted[: disc.n] - disc.asperity(film_p)[0]
    p_err = np.linalg.norm(p_c - p_p) / q_norm
    if disc.jfo and JFO_CONTENT_ERROR_WEIGHT > 0:  # theta (O(1)), RMS: the fronts move in it
        n = disc.n
        theta_err = (
            JFO_CONTENT_ERROR_WEIGHT
            * np.linalg.norm(corrected[n : 2 * n] - predicted[n : 2 * n])
            / math.sqrt(n)
        )
        return float(max(q_err, h_err, p_err, theta_err))
    return float(max(q_err, h_err, p_err))


def _extrapolate(times: list[float], states: list[np.ndarray], t: float) -> np.ndarray:
    """Lagrange extrapolation of the last (up to three) states to time ``t``."""
    ts, zs = times[-3:], states[-3:]
    out = np.zeros_like(zs[-1])
    for i, (ti, zi) in enumerate(zip(ts, zs, strict=True)):
        weight = 1.0
        for j, tj in enumerate(ts):
            if j != i:
                weight *= (t - tj) / (ti - tj)
        out += weight * zi
    return out


#: A transient run that stalls (Newton fails at the smallest time step) is run again from its
#: start on 2N - 1 nodes, up to this many (``solve_transient(refine_on_stall=True)``, the
#: default). Measured (benchmarks/ehl_transient_map.py): the smooth, thin films of a large
#: Moes M collapse at one node on the 201-node grid (a grid artefact) and complete on 401 or
#: 801 nodes; rough contacts in the knee's range did not stall.
STALL_REFINEMENT_MAX_NODES = 801


def solve_transient(
    contact: LineContact,
    time_s,
    load_per_length_N_per_m,
    entrainment_velocity_m_per_s,
    sliding_velocity_m_per_s=None,
    settings: SolverSettings | None = None,
    time_settings: TimeSettings | None = None,
    initial_separation_m: float | None = None,
    progress: Callable[[float], None] | None = None,
    refine_on_stall: bool = True,
) -> TransientSolution:
    """Transient mixed-EHL line contact under time-varying load and entrainment.

    A thin wrapper over :class:`kneetribo.solvers.ehl_stepper.TransientStepper` (run to the
    end; stop statuses, wall-time limits and checkpoint/restart are there).

    The inputs are sampled at ``time_s`` and interpolated linearly between samples. The
    entrainment may change sign and pass through zero (pure squeeze); the load must stay
    positive.

    Parameters
    ----------
    contact : LineContact
    time_s : array_like
        Strictly increasing sample times [s].
    load_per_length_N_per_m : array_like
        ``w(t) = F(t)/l`` [N/m], > 0.
    entrainment_velocity_m_per_s : array_like
        ``u_m(t)`` [m/s].
    sliding_velocity_m_per_s : array_like, optional
        ``du(t) = u_fem - u_tib`` [m/s], only carried to the results (friction energy).
    settings, time_settings : optional
    initial_separation_m : float, optional
        Start from the rigid-body separation ``h0`` with zero pressure history instead of the
        steady solution at the first time (used for squeeze-film problems). Without it, where
        no initial steady state exists (no entrainment at all, or the steady solve fails),
        the run starts from :func:`kneetribo.solvers.ehl_stepper.automatic_initial_separation`
        (said in the result's ``start_note``).
    progress : callable, optional
        Called with the fraction of the time span done after each accepted step (from 0
        again when a stalled run is repeated on a finer grid).
    refine_on_stall : bool
        Where the run stalls (Newton fails at the smallest step), run it again from the start
        on ``2N - 1`` nodes, up to :data:`STALL_REFINEMENT_MAX_NODES`; the result's
        ``start_note`` says so and its ``settings.nodes`` is the grid used. False: return
        (raise) at the first stall.

    Returns
    -------
    TransientSolution
        Every accepted step. If the run cannot continue (Newton fails even at the smallest
        step) it raises :class:`ConvergenceError` whose ``partial`` attribute is the
        ``TransientSolution`` of the steps already computed (``completed=False``).
    """
    from kneetribo.solvers.ehl_stepper import TransientStepper

    settings = settings or SolverSettings()
    refinements = []
    while True:
        stepper = TransientStepper(
            contact,
            time_s,
            load_per_length_N_per_m,
            entrainment_velocity_m_per_s,
            sliding_velocity_m_per_s,
            settings=settings,
            time_settings=time_settings,
            initial_separation_m=initial_separation_m,
            progress=progress,
        )
        stepper.run()
        solution = stepper.solution()
        if (
            solution.status != "stalled"
            or not refine_on_stall
            or settings.nodes >= STALL_REFINEMENT_MAX_NODES
        ):
            break
        finer = min(2 * settings.nodes - 1, STALL_REFINEMENT_MAX_NODES)
        refinements.append(
            f"stalled at t = {float(solution.time_s[-1]):.6g} s on {settings.nodes} nodes, "
            f"run again from the start on {finer}"
        )
        settings = replace(settings, nodes=finer)
    if refinements:
        note = "; ".join([n for n in (solution.start_note, *refinements) if n])
        solution = dataclasses.replace(solution, start_note=note)
    if not solution.completed:
        raise ConvergenceError(solution.message, partial=solution)
    return solution


__all__ = [
    "ContactProfiles",
    "ContactSummary",
    "LineContact",
    "NewtonReport",
    "Scales",
    "SolverSettings",
    "SteadySolution",
    "TimeSettings",
    "TransientSolution",
    "solve_steady",
    "solve_transient",
    "STEADY_DEFAULT_SETTINGS",
    "core_grid",
    "graded_grid",
    "steady_domain",
]
